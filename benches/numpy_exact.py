"""numpy/scipy reference timings for benches/exact.rs (same MDP, same inputs, one thread).

Run from the crate root, one thread each:
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 python3 benches/numpy_exact.py
Prints the median seconds per call of the dense successor measure P @ inv(I - gamma P_pi),
vectorised value iteration to a sup-norm change of 1e-12 (1 + |Q|), and scipy's HiGHS on the
occupancy LP, for the four-room map, the uniform policy and RNI task 0 (tasks/rni.csv).
"""
import sys, timeit
import numpy as np

FOUR_ROOM = """###########
#    #    #
#         #
#    #    #
#    #    #
## #### ###
#    #    #
#    #    #
#         #
#    #    #
###########""".split("\n")
DELTAS = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)]
rows, cols = len(FOUR_ROOM), len(FOUR_ROOM[0])
free = np.array([FOUR_ROOM[r][c] != "#" for r in range(rows) for c in range(cols)])
S, A = rows * cols, 5
nxt = np.zeros((S, A), dtype=int)
for s in range(S):
    r, c = divmod(s, cols)
    for a, (dr, dc) in enumerate(DELTAS):
        t = (r + dr) * cols + (c + dc) if free[s] else s
        nxt[s, a] = t if free[s] and free[t] else s
P = np.zeros((S * A, S))
P[np.arange(S * A), nxt.reshape(-1)] = 1.0
pi = np.full((S, A), 1.0 / A)
with open("tasks/rni.csv") as f:
    f.readline()
    r = np.array([float(x) for x in f.readline().strip().split(",")[1:]])


P_PI = np.einsum("sa,sat->st", pi, P.reshape(S, A, S))  # built outside the timed call


def measure(gamma):
    return P @ np.linalg.inv(np.eye(S) - gamma * P_PI)


def value_iteration(gamma):
    v = np.zeros(S)
    rt = r[nxt]
    while True:
        q = rt + gamma * v[nxt]
        v_new = q.max(axis=1)
        if np.abs(v_new - v).max() <= 1e-12 * (1 + np.abs(v_new).max()):
            return q
        v = v_new


def occupancy_lp(gamma):
    from scipy.optimize import linprog
    fs = np.flatnonzero(free)
    idx = -np.ones(S, dtype=int)
    idx[fs] = np.arange(len(fs))
    nf = len(fs)
    a_eq = np.zeros((nf, nf * A))
    c = np.zeros(nf * A)
    for i, s in enumerate(fs):
        for a in range(A):
            t = nxt[s, a]
            a_eq[i, i * A + a] += 1.0
            a_eq[idx[t], i * A + a] -= gamma
            c[i * A + a] = -r[t]
    b = np.full(nf, (1 - gamma) / nf)
    return linprog(c, A_eq=a_eq, b_eq=b, bounds=(0, None), method="highs")


for gamma in [0.9, 0.99]:
    for name, fn in [("successor_measure", measure), ("value_iteration", value_iteration),
                     ("occupancy_lp", occupancy_lp)]:
        n = 20 if name == "value_iteration" else 200
        t = timeit.repeat(lambda: fn(gamma), number=1, repeat=n)
        print(f"{name}/gamma={gamma}: median {np.median(t) * 1e3:.3f} ms")
