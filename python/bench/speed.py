"""Side-by-side speed of urlab against plain numpy, in one process.

* successor_measure: urlab.exact.successor_measure(env, pi, gamma) against numpy's
  P @ inv(I - gamma P_pi) (P and P_pi precomputed, so numpy is timed on the solve alone).
* scoring: urlab.score with one policy per task on all 118 committed tasks (goal 68 + RNI 50),
  warm (the exact truth of each suite cached, as repeated scoring uses it) and cold (the truth
  computed too: Q*, J*, J(uniform) per task).

    python python/bench/speed.py [--repeat 200]
    OPENBLAS_NUM_THREADS=1 python python/bench/speed.py   # numpy on one thread, like urlab

Prints the median of each timing (seconds) and the ratio; state the machine with the numbers.
"""

import argparse
import os
import platform
import time

import numpy as np

import urlab


def median_time(f, repeat):
    """Median seconds of ``f`` over ``repeat`` calls, after ``repeat // 4`` warm-up calls."""
    for _ in range(max(1, repeat // 4)):
        f()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--repeat", type=int, default=200)
    args = p.parse_args()
    env = urlab.Env.four_room()
    S, A, gamma = env.n_states, env.n_actions, 0.99
    rng = np.random.default_rng(0)
    pi = rng.random((S, A))
    pi /= pi.sum(axis=1, keepdims=True)
    P = env.P
    P_pi = np.einsum("sa,sat->st", pi, P.reshape(S, A, S))
    eye = np.eye(S)

    t_urlab = median_time(lambda: urlab.exact.successor_measure(env, pi, gamma), args.repeat)
    t_numpy = median_time(lambda: P @ np.linalg.inv(eye - gamma * P_pi), args.repeat)
    err = np.abs(urlab.exact.successor_measure(env, pi, gamma) - P @ np.linalg.inv(eye - gamma * P_pi)).max()

    # A larger map: a 30 x 30 room (900 states, 784 free), where numpy's dense solve is O(S^3).
    big = urlab.Env.from_map("\n".join(["#" * 30] + ["#" + " " * 28 + "#"] * 28 + ["#" * 30]))
    pb = rng.random((big.n_states, A))
    pb /= pb.sum(axis=1, keepdims=True)
    Pb = big.P
    Pb_pi = np.einsum("sa,sat->st", pb, Pb.reshape(big.n_states, A, big.n_states))
    eye_b = np.eye(big.n_states)
    rep_b = max(3, args.repeat // 30)
    tb_urlab = median_time(lambda: urlab.exact.successor_measure(big, pb, gamma), rep_b)
    tb_numpy = median_time(lambda: Pb @ np.linalg.inv(eye_b - gamma * Pb_pi), rep_b)

    goal, rni = urlab.tasks.goal(), urlab.tasks.rni()
    pols = {}
    for suite in (goal, rni):
        M = urlab.exact.successor_measure(env, urlab.exact.uniform_policy(env), gamma)
        q = (suite.rewards @ M.T).reshape(len(suite), S, A)
        pols[suite.name] = np.stack([urlab.exact.greedy(qk) for qk in q])

    def score_all():
        urlab.score(env, pols["goal"], goal, gamma)
        urlab.score(env, pols["rni"], rni, gamma)

    def score_cold():
        urlab.Scorer(env, goal, gamma)(pols["goal"])
        urlab.Scorer(env, rni, gamma)(pols["rni"])

    t_score = median_time(score_all, args.repeat)
    t_cold = median_time(score_cold, max(5, args.repeat // 10))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} "
          f"{platform.python_version()}, numpy {np.__version__}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"successor_measure (four-room, S=121, gamma={gamma}): urlab {t_urlab * 1e6:.0f} us, "
          f"numpy P @ inv(I - gamma P_pi) {t_numpy * 1e6:.0f} us, ratio {t_numpy / t_urlab:.1f}x "
          f"(max abs difference {err:.1e})")
    print(f"successor_measure (30x30 room, S=900): urlab {tb_urlab * 1e3:.1f} ms, numpy "
          f"{tb_numpy * 1e3:.1f} ms, ratio {tb_numpy / tb_urlab:.1f}x")
    print(f"score, one policy per task, 118 tasks: {t_score * 1e3:.2f} ms warm (truth cached), "
          f"{t_cold * 1e3:.2f} ms cold (truth computed)")


if __name__ == "__main__":
    main()
