"""Datasets equal the Rust learners' and the Gymnasium environment follows the lab's P."""

import numpy as np
import pytest

import urlab
from conftest import random_map


def test_full_dataset_is_every_free_pair_in_state_major_order():
    env = urlab.Env.four_room()
    d = urlab.data.collect(env, kind="full", seed=0)
    assert set(d) == {"observations", "actions", "next_observations", "terminals"}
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


def test_check_env_passes():
    gym_utils = pytest.importorskip("gymnasium.utils.env_checker")
    from urlab.gym import FourRoomEnv, GridEnv

    gym_utils.check_env(FourRoomEnv(), skip_render_check=True)
    gym_utils.check_env(GridEnv.from_map("#####\n#S T#\n#   #\n#####"), skip_render_check=True)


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
