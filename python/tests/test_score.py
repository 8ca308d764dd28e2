"""The scorer and the task suites against the Rust side's committed files."""

import csv

import numpy as np
import pytest

import urlab


def committed_suite(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return [r[0] for r in rows[1:]], np.array([[float(x) for x in r[1:]] for r in rows[1:]])


def raw_records(path, row):
    with open(path) as f:
        return [r for r in csv.DictReader(f) if r["row"] == row and r["seed"] == "0"]


def test_suites_are_the_committed_files(repo):
    for suite, name, n in [(urlab.tasks.goal(), "goal", 68), (urlab.tasks.rni(), "rni", 50)]:
        names, rewards = committed_suite(repo / "tasks" / f"{name}.csv")
        assert suite.name == name and len(suite) == n
        assert suite.names == names
        assert np.array_equal(suite.rewards, rewards)
    # The fingerprints are the ones every committed record carries.
    rec = raw_records(repo / "results" / "table3.csv", "Oracle")[0]
    assert urlab.tasks.goal().fingerprint == rec["goal_fingerprint"]
    assert urlab.tasks.rni().fingerprint == rec["rni_fingerprint"]
    assert urlab.Env.four_room().fingerprint == rec["map_fingerprint"]
    quick = raw_records(repo / "results" / "quick" / "table3.csv", "Oracle")[0]
    assert len(urlab.tasks.goal(profile="quick")) == 8
    assert urlab.tasks.goal(profile="quick").fingerprint == quick["goal_fingerprint"]


def one_step_policies(env, suite, gamma=0.99):
    """Greedy on the exact Q of the uniform policy, per task (the 1-step (exact) row)."""
    M = urlab.exact.successor_measure(env, urlab.exact.uniform_policy(env), gamma)
    q = (suite.rewards @ M.T).reshape(len(suite), env.n_states, 5)
    return np.stack([urlab.exact.greedy(qk) for qk in q])


@pytest.mark.parametrize("suite_name", ["goal", "rni"])
def test_scores_reproduce_committed_rows(repo, suite_name):
    env = urlab.Env.four_room()
    suite = getattr(urlab.tasks, suite_name)()
    table = repo / "results" / "table3.csv"
    for row, policies in [
        ("1-step (exact)", one_step_policies(env, suite)),
        ("Oracle", np.stack([urlab.exact.greedy(urlab.exact.q_star(env, r)) for r in suite.rewards])),
    ]:
        rec = [r for r in raw_records(table, row) if r["suite"] == suite_name][0]
        s = urlab.score(env, policies, suite)
        assert s.accuracy.shape == (len(suite),) and s.names == suite.names
        assert abs(s.mean_accuracy - float(rec["accuracy"])) <= 1e-12
        assert abs(s.mean_normalised_return - float(rec["normalised_return"])) <= 1e-12


def test_definitions_hold_on_a_stochastic_policy():
    env = urlab.Env.four_room()
    suite = urlab.tasks.rni()
    rng = np.random.default_rng(3)
    pi = rng.random((121, 5))
    pi /= pi.sum(axis=1, keepdims=True)
    s = urlab.score(env, pi, suite)
    free = env.free
    u = urlab.exact.uniform_policy(env)
    for k in [0, 17, 49]:
        r = suite.rewards[k]
        q = urlab.exact.q_star(env, r)
        opt = urlab.exact.optimal_actions(env, r)
        acc = (pi * opt)[free].sum(axis=1).mean()
        j = lambda p: urlab.exact.v_pi(env, p, r)[free].mean()  # noqa: E731
        j_star = q.max(axis=1)[free].mean()
        ret = (j(pi) - j(u)) / (j_star - j(u))
        assert abs(s.accuracy[k] - acc) <= 1e-12
        assert abs(s.normalised_return[k] - ret) <= 1e-9
    # One policy for every task equals the same policy repeated per task.
    s2 = urlab.score(env, np.repeat(pi[None], len(suite), axis=0), suite)
    assert np.array_equal(s.accuracy, s2.accuracy)
