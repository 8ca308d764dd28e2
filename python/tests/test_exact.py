"""The exact core against plain numpy dense solves, on the four-room and random maps."""

import numpy as np
import pytest

import urlab
from conftest import random_map, random_policy


def dense(env, pi, gamma):
    """numpy's M^pi = P (I - gamma P_pi)^{-1} and P_pi, from env.P alone."""
    s, a = env.n_states, env.n_actions
    P = env.P
    pin = pi / pi.sum(axis=1, keepdims=True)
    P_pi = np.einsum("sa,sat->st", pin, P.reshape(s, a, s))
    return P @ np.linalg.solve(np.eye(s) - gamma * P_pi, np.eye(s)), P_pi


def rel(x, ref):
    return np.abs(x - ref).max() / np.abs(ref).max()


def envs():
    rng = np.random.default_rng(0)
    out = [urlab.Env.four_room()]
    for k in range(6):
        out.append(urlab.Env.from_map(random_map(rng, 5 + k, 7 + 2 * k, terminal=k % 2 == 1)))
    # Slip presets (stochastic P).
    out.append(urlab.Env.four_room(slip="aima"))
    out.append(urlab.Env.from_map(random_map(rng, 7, 9), slip=0.3))
    return out


@pytest.mark.parametrize("env", envs(), ids=repr)
@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
def test_successor_measure_matches_numpy(env, gamma):
    rng = np.random.default_rng(env.n_states)
    for pi in [urlab.exact.uniform_policy(env), random_policy(rng, env.n_states)]:
        M = urlab.exact.successor_measure(env, pi, gamma)
        ref, _ = dense(env, pi, gamma)
        assert M.shape == (env.n_states * 5, env.n_states)
        assert rel(M, ref) <= 1e-12
        np.testing.assert_allclose(M.sum(axis=1), 1 / (1 - gamma), rtol=1e-13)


@pytest.mark.parametrize("env", envs()[:4] + envs()[-2:], ids=repr)
def test_values_match_numpy(env):
    rng = np.random.default_rng(1)
    gamma = 0.95
    pi = random_policy(rng, env.n_states)
    r = rng.standard_normal(env.n_states)
    M, P_pi = dense(env, pi, gamma)
    q = urlab.exact.q_pi(env, pi, r, gamma)
    v = urlab.exact.v_pi(env, pi, r, gamma)
    assert rel(q, (M @ r).reshape(env.n_states, 5)) <= 1e-12
    assert rel(v, np.linalg.solve(np.eye(env.n_states) - gamma * P_pi, P_pi @ r)) <= 1e-12
    np.testing.assert_allclose(urlab.exact.state_transition(env, pi), P_pi, atol=1e-15)


@pytest.mark.parametrize("env", envs()[:4] + envs()[-2:], ids=repr)
def test_q_star_matches_value_iteration_and_the_lp(env):
    rng = np.random.default_rng(2)
    gamma = 0.9
    r = rng.standard_normal(env.n_states)
    P = env.P
    v = np.zeros(env.n_states)
    for _ in range(2000):
        q_vi = (P @ (r + gamma * v)).reshape(env.n_states, 5)
        v = q_vi.max(axis=1)
    q = urlab.exact.q_star(env, r, gamma)
    free = env.free
    np.testing.assert_allclose(q[free], q_vi[free], rtol=0, atol=1e-10)
    opt = urlab.exact.optimal_actions_of(q)
    tol = 1e-6 * (1 + np.abs(q.max(axis=1, keepdims=True)))
    assert opt.dtype == bool and np.array_equal(opt, q >= q.max(axis=1, keepdims=True) - tol)
    # The lab's certified sets agree with the magnitude rule here.
    assert np.array_equal(urlab.exact.optimal_actions(env, r, gamma)[free], opt[free])
    value, d = urlab.exact.occupancy_lp(env, r, gamma)
    assert d.shape == (env.n_states, 5)
    assert abs(value - (1 - gamma) * v[free].mean()) <= 1e-6 * (1 + abs(value))


def test_env_shapes_and_conventions():
    env = urlab.Env.four_room()
    assert (env.n_states, env.n_actions, env.rows, env.cols) == (121, 5, 11, 11)
    assert env.free.sum() == 68 and env.free_states.shape == (68,)
    P = env.P
    assert P.shape == (605, 121) and np.array_equal(P.sum(axis=1), np.ones(605))
    s = 1 * 11 + 1  # (1, 1): a wall above and to the left
    nxt = env.next_states[s]
    assert list(nxt) == [s, s, s + 11, s, s + 1]  # stay, up, down, left, right
    assert np.array_equal(P.argmax(axis=1).reshape(121, 5), env.next_states)


def test_slip_presets_follow_the_definition():
    det, slip = urlab.Env.four_room(), urlab.Env.four_room(slip="aima")
    assert slip.slip == "aima" and not slip.deterministic and det.deterministic
    assert np.allclose(slip.P.sum(axis=1), 1.0)
    s = 5 * 11 + 5  # the centre (5, 5) of ... a wall; take a free cell with free neighbours
    s = 2 * 11 + 2
    row = slip.P[s * 5 + 1]  # intended up: 0.8 up, 0.1 left, 0.1 right
    nxt = det.next_states[s]
    expect = np.zeros(121)
    for a, p in [(1, 0.8), (3, 0.1), (4, 0.1)]:
        expect[nxt[a]] += p
    np.testing.assert_allclose(row, expect, atol=1e-15)
    assert sum(p for _, p in slip.successors(s, 1)) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="invalid parameter env.slip"):
        urlab.Env.four_room(slip="bogus")
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]"):
        urlab.Env.four_room(slip=1.5)
