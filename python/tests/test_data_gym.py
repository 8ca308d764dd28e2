"""Datasets equal the Rust learners' and the Gymnasium environment follows the lab's P."""

import numpy as np
import pytest

import urlab
from conftest import random_map


def test_full_dataset_is_every_free_pair_in_state_major_order():
    env = urlab.Env.four_room()
    d = urlab.data.collect(env, kind="full", seed=0)
    assert set(d) == {"observations", "actions", "next_observations", "terminals", "timeouts"}
    n = 68 * 5
    assert all(len(v) == n for v in d.values())
    assert np.array_equal(d["observations"], np.repeat(env.free_states, 5))
    assert np.array_equal(d["actions"], np.tile(np.arange(5), 68))
    P = env.P
    rows = d["observations"] * 5 + d["actions"]
    assert np.array_equal(d["next_observations"], P[rows].argmax(axis=1))
    assert not d["terminals"].any()
    oh = urlab.data.collect(env, one_hot=True)
    assert oh["observations"].shape == (n, 121)
    assert np.array_equal(oh["observations"].argmax(axis=1), d["observations"])


def test_dataset_on_a_map_with_terminal_cells():
    env = urlab.Env.from_map("#####\n#S T#\n#   #\n#####")
    d = urlab.data.collect(env)
    assert len(d["observations"]) == env.free.sum() * 5
    assert np.array_equal(d["next_observations"], env.next_states[d["observations"], d["actions"]])
    t = int(np.flatnonzero(env.terminal)[0])
    assert np.all(d["next_observations"][d["observations"] == t] == t)  # absorbing


def rust_dataset(cli, tmp_path, seed, *sets, profile="default"):
    out = tmp_path / f"d{seed}.csv"
    args = ["data", "--profile", profile, "--seed", seed, "--out", out]
    for st in sets:
        args += ["--set", st]
    cli(*args)
    rows = np.loadtxt(out, delimiter=",", skiprows=1, dtype=str, ndmin=2)
    s, a, n = (rows[:, k].astype(np.int64) for k in range(3))
    ep = np.array([int(e) if e else -1 for e in rows[:, 3]])
    return s, a, n, ep


@pytest.mark.parametrize(
    "kind,keys,sets",
    [
        ("full", {}, []),
        ("random-walk", {"size": 300, "episode_len": 40}, ["data.size=300", "data.episode_len=40"]),
        ("expert", {"size": 200, "goal": "goal_r1_c1", "epsilon": 0.2},
         ["data.size=200", "data.goal=goal_r1_c1", "data.epsilon=0.2"]),
        ("drop-action", {"action": 2}, ["data.action=2"]),
    ],
)
def test_datasets_equal_the_rust_cli(cli, tmp_path, kind, keys, sets):
    env = urlab.Env.four_room()
    for seed in [0, 3]:
        d = urlab.data.collect(env, kind=kind, seed=seed, **keys)
        s, a, n, ep = rust_dataset(cli, tmp_path, seed, f"data.kind={kind}", *sets)
        assert np.array_equal(d["observations"], s)
        assert np.array_equal(d["actions"], a)
        assert np.array_equal(d["next_observations"], n)
        # timeouts mark the last transition of each episode the CLI numbers.
        ends = np.zeros(len(ep), dtype=bool)
        if (ep >= 0).any():
            ends[:-1] = (ep[:-1] != ep[1:]) & (ep[:-1] >= 0)
            ends[-1] = ep[-1] >= 0
        assert np.array_equal(d["timeouts"], ends)
    if kind == "random-walk":
        d2 = urlab.data.collect(env, kind=kind, seed=1, **keys)
        assert not np.array_equal(d2["observations"], d["observations"])


def test_check_env_passes():
    gym_utils = pytest.importorskip("gymnasium.utils.env_checker")
    from urlab.gym import FourRoomEnv, GridEnv

    gym_utils.check_env(FourRoomEnv(), skip_render_check=True)
    gym_utils.check_env(GridEnv.from_map("#####\n#S T#\n#   #\n#####"), skip_render_check=True)
    gym_utils.check_env(FourRoomEnv(slip="aima"), skip_render_check=True)


def test_gym_under_slip_samples_from_p():
    pytest.importorskip("gymnasium")
    from urlab.gym import FourRoomEnv

    e = FourRoomEnv(slip="aima", max_episode_steps=None)
    s0 = 2 * 11 + 2
    counts = np.zeros(121)
    e.reset(seed=5)
    for _ in range(4000):
        e._state = s0
        s2, *_ = e.step(1)
        counts[s2] += 1
    np.testing.assert_allclose(counts / 4000, e.P[s0 * 5 + 1], atol=0.03)


def test_gym_transitions_are_the_labs():
    pytest.importorskip("gymnasium")
    from urlab.gym import FourRoomEnv, GridEnv

    e = FourRoomEnv(reward=urlab.tasks.goal().rewards[0], max_episode_steps=50)
    assert np.array_equal(e.P, urlab.Env.four_room().P)
    assert e.observation_space.n == 121 and e.action_space.n == 5
    s, _ = e.reset(seed=0)
    s_again, _ = e.reset(seed=0)
    assert s == s_again and e.urlab_env.free[s]
    rng = np.random.default_rng(0)
    goal = urlab.tasks.goal()
    for t in range(50):
        a = int(rng.integers(5))
        s2, r, term, trunc, info = e.step(a)
        assert s2 == e.P[s * 5 + a].argmax()
        assert r == goal.rewards[0][s2] and not term
        assert trunc == (t == 49)
        s = s2
    g = GridEnv.from_map(random_map(np.random.default_rng(1), 6, 9, terminal=True))
    s, _ = g.reset(seed=1)
    assert s == g.urlab_env.start
    with pytest.raises(ValueError):
        GridEnv.from_map("###\n#x#\n###")
