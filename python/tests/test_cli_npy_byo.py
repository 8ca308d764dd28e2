"""NPY from the command line, bring-your-own scoring from the CLI and from Python, and the
example's committed row."""

import csv
import subprocess
import sys

import numpy as np
import pytest

import urlab

# Columns that are measured, not computed: never compared.
MEASURED = {"inference_seconds_per_task", "train_s"}


def read_records(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_measure_npy_loads_in_numpy(cli, tmp_path):
    env = urlab.Env.four_room()
    out = tmp_path / "m.npy"
    cli("measure", "--gamma", "0.9", "--format", "npy", "--out", out)
    M = np.load(out)
    assert M.shape == (605, 121) and M.dtype == np.float64
    assert np.array_equal(M, urlab.exact.successor_measure(env, urlab.exact.uniform_policy(env), 0.9))
    # A policy NPY file is accepted wherever a policy CSV is.
    rng = np.random.default_rng(0)
    pi = rng.random((121, 5))
    pi /= pi.sum(axis=1, keepdims=True)
    np.save(tmp_path / "pi.npy", pi)
    cli("measure", "--policy", tmp_path / "pi.npy", "--format", "npy", "--out", out)
    assert np.array_equal(np.load(out), urlab.exact.successor_measure(env, pi, 0.99))
    np.save(tmp_path / "bad.npy", pi[:-1])
    p = cli("measure", "--policy", tmp_path / "bad.npy", "--out", out, check=False)
    assert p.returncode == 2 and "policy array has shape (120, 5), expected (121, 5)" in p.stderr


def test_oracle_npy_loads_in_numpy(cli, repo, tmp_path):
    out = tmp_path / "o.npy"
    cli("oracle", "--tasks", repo / "tasks" / "rni.csv", "--format", "npy", "--out", out)
    q, opt = np.load(out), np.load(tmp_path / "o.optimal.npy")
    assert q.shape == opt.shape == (50, 121, 5)
    env, suite = urlab.Env.four_room(), urlab.tasks.rni()
    for k in [0, 31]:
        qk = urlab.exact.q_star(env, suite.rewards[k])
        assert np.array_equal(q[k], qk)
        assert np.array_equal(opt[k].astype(bool), urlab.exact.optimal_actions(env, suite.rewards[k]))


def test_cli_and_python_byo_records_agree(cli, tmp_path):
    env, suite = urlab.Env.four_room(), urlab.tasks.goal(profile="quick")
    rng = np.random.default_rng(1)
    pis = rng.random((len(suite), 121, 5))
    pis /= pis.sum(axis=2, keepdims=True)
    np.save(tmp_path / "p.npy", pis)
    cli("score", "--policies", tmp_path / "p.npy", "--name", "mine", "--suite", "goal",
        "--profile", "quick", "--out", tmp_path / "cli")
    res = urlab.score_into_table(pis, "mine", suite=suite, profile="quick", out=tmp_path / "py")
    a = read_records(tmp_path / "cli" / "beyond.csv")
    b = read_records(tmp_path / "py" / "beyond.csv")
    assert a == b and len(a) == 1 and a[0]["status"] == "ok" and a[0]["inference"] == "byo"
    # The record's means are the Rust sums over tasks divided by T (summed in task order).
    assert float(a[0]["accuracy"]) == sum(res.accuracy.tolist()) / len(suite)
    ret = urlab.score(env, pis, suite).normalised_return
    assert float(a[0]["normalised_return"]) == sum(ret.tolist()) / len(suite)
    # Same provenance columns as the lab's own quick rows.
    ref = read_records(urlab_repo() / "results" / "quick" / "table3.csv")[0]
    for col in ["gamma", "map_fingerprint", "goal_fingerprint", "rni_fingerprint",
                "profile_fingerprint", "n_seeds", "urlab_version", "profile"]:
        assert a[0][col] == ref[col], col
    assert list(a[0]) == list(ref)
    # Scoring again replaces the record; a table of another provenance is refused.
    cli("score", "--policies", tmp_path / "p.npy", "--name", "mine", "--profile", "quick",
        "--out", tmp_path / "cli")
    assert len(read_records(tmp_path / "cli" / "beyond.csv")) == 1
    p = cli("score", "--policies", tmp_path / "p.npy", "--name", "mine", "--profile", "quick",
            "--gamma", "0.9", "--out", tmp_path / "cli", check=False)
    assert p.returncode == 2 and "field gamma is \"0.99\" in the records but \"0.9\"" in p.stderr


def test_byo_refuses_a_mismatched_suite(cli, tmp_path):
    pis = np.full((68, 121, 5), 0.2)
    np.save(tmp_path / "p.npy", pis)
    p = cli("score", "--policies", tmp_path / "p.npy", "--name", "x", "--profile", "quick",
            "--out", tmp_path, check=False)
    assert p.returncode == 2 and "policy array has 68 tasks (shape (68, 121, 5)) but suite goal has 8" in p.stderr
    p = cli("score", "--policies", tmp_path / "p.npy", "--name", "x", "--fingerprint", "0123456789abcdef",
            "--out", tmp_path, check=False)
    assert p.returncode == 2 and "fingerprint 0123456789abcdef" in p.stderr
    with pytest.raises(ValueError, match="fingerprint"):
        urlab.score_into_table(pis[:8], "x", suite=urlab.tasks.goal(profile="quick"), out=tmp_path)


def urlab_repo():
    import pathlib

    return pathlib.Path(__file__).resolve().parents[2]


def test_example_row_reproduces(repo, tmp_path):
    committed = repo / "results" / "byo" / "beyond.csv"
    subprocess.run([sys.executable, str(repo / "examples" / "python" / "sf_gpi.py"), "--out", str(tmp_path)],
                   check=True, cwd=repo, capture_output=True)
    fresh = read_records(tmp_path / "beyond.csv")
    mine = [r for r in read_records(committed) if r["row"] == "numpy SF+GPI"]
    assert len(fresh) == len(mine) == 2
    for a, b in zip(fresh, mine):
        assert {k: v for k, v in a.items() if k not in MEASURED} == {k: v for k, v in b.items() if k not in MEASURED}
