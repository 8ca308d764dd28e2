"""Bring your own learner: tabular successor features + GPI in plain numpy, scored by urlab.

Reward-free phase: from the lab's offline dataset alone (no access to P), learn by TD the
successor features psi_i(s, a) = sum_t gamma^t e_{s_{t+1}} of five behaviour policies (uniform,
and "mostly go up / down / left / right"), with one-hot state features, so psi_i is a tabular
successor measure. Reward-based phase: for each task r, act greedily on the GPI value
max_i psi_i(s, a) . r. Then score over both suites into results/byo/beyond.csv.

    python examples/python/sf_gpi.py [--out results/byo] [--sweeps 400]
"""

import argparse

import numpy as np

import urlab

p = argparse.ArgumentParser()
p.add_argument("--out", default="results/byo")
p.add_argument("--sweeps", type=int, default=400)
p.add_argument("--profile", default="default")
args = p.parse_args()

env = urlab.Env.four_room()
S, A, gamma = env.n_states, env.n_actions, 0.99
data = urlab.data.collect(env, kind="full", seed=0)
s, a, s2 = data["observations"], data["actions"], data["next_observations"]

# Behaviour policies: uniform, and 0.6 on one direction (1 up .. 4 right) + 0.1 elsewhere.
policies = [np.full((S, A), 1 / A)]
for d in range(1, 5):
    pi = np.full((S, A), 0.1)
    pi[:, d] = 0.6
    policies.append(pi)

def learn_sf(pi, sweeps, lr=0.5):
    """Expected-SARSA TD on the dataset: psi(s,a) <- e_{s'} + gamma sum_a' pi(a'|s') psi(s',a')."""
    psi = np.zeros((S, A, S))
    onehot = np.eye(S)[s2]
    for _ in range(sweeps):
        target = onehot + gamma * np.einsum("na,nat->nt", pi[s2], psi[s2])
        psi[s, a] += lr * (target - psi[s, a])
    return psi

psis = np.stack([learn_sf(pi, args.sweeps) for pi in policies])  # (5, S, A, S)

def act(r):
    """Greedy on max_i psi_i(s, a) . r (generalised policy improvement)."""
    q = (psis @ r).max(axis=0)  # (S, A)
    return urlab.exact.greedy(q)

for suite_name in ["goal", "rni"]:
    suite = getattr(urlab.tasks, suite_name)(profile=args.profile)
    pis = np.stack([act(r) for r in suite.rewards])  # (T, S, A)
    res = urlab.score_into_table(pis, name="numpy SF+GPI", suite=suite, table="beyond",
                                 profile=args.profile, gamma=gamma, out=args.out)
    # The learned measure of the uniform policy against the exact one (free rows and columns).
    M = urlab.exact.successor_measure(env, policies[0], gamma).reshape(S, A, S)
    f = env.free
    err = np.linalg.norm(psis[0][f][:, :, f] - M[f][:, :, f]) / np.linalg.norm(M[f][:, :, f])
    print(f"{suite_name}: accuracy {res.mean_accuracy:.4f}, normalised return "
          f"{res.mean_normalised_return:.4f} over {len(suite)} tasks "
          f"(uniform SF error {err:.3g}); wrote {res.path}")
