"""Exact dynamic programming on the tabular MDP (the lab's ground truth, ``src/exact.rs``).

* ``P_pi(s, s') = sum_a pi(a|s) P(s'|s, a)`` (each policy row divided by its sum).
* ``successor_measure``: ``M^pi(s, a, s+) = sum_{t>=0} gamma^t Pr(s_{t+1} = s+ | s_0 = s,
  a_0 = a, pi)``, in matrix form ``M^pi = P (I - gamma P_pi)^{-1}``, shape ``(S*A, S)``, row
  ``s*A + a``; rows sum to ``1/(1-gamma)``; a wall's rows are ``e_w / (1 - gamma)``.
* ``q_pi = M^pi r`` as ``(S, A)``; ``v_pi`` solves ``(I - gamma P_pi) V = P_pi r``.
* ``q_star``: ``Q*(s, a) = sum_s' P(s'|s, a) (r(s') + gamma V*(s'))``, by policy iteration with
  exact evaluations, certified a posteriori (refused for ``gamma > GAMMA_MAX_Q_STAR``).
* ``optimal_actions(env, r, gamma)``: the lab's optimal sets (what the scorer uses): ``a`` is
  optimal at ``s`` when ``max_a' Q(s,a') - Q(s,a) <= 2 (B + e(s))``, ``B`` the certified error
  bound of ``Q*`` and ``e(s)`` the rounding of ``Q(s, .)``; ValueError where a real gap lies below
  that resolution. ``optimal_actions_of(q)``: the fixed-magnitude rule ``Q(s,a) >= max_a' Q(s,a')
  - 1e-6 (1 + |max_a' Q(s,a')|)`` for any table (the two agree on the committed suites up to
  gamma 0.999).
* ``occupancy_lp``: ``max_d sum_{s,a} d(s,a) rbar(s,a)`` subject to ``sum_a d(s',a) = (1-gamma)
  mu(s') + gamma sum_{s,a} P(s'|s,a) d(s,a)`` for every free ``s'``, ``d >= 0``, with ``rbar(s,a)
  = sum_s' P(s'|s,a) r(s')`` and ``mu`` uniform over free cells; optimum ``(1-gamma) mu^T V*``.

Policies are ``(S, A)`` arrays of action probabilities (rows are distributions: entries in
[0, 1] summing to 1 within 1e-6); rewards are ``(S,)`` state rewards on arrival.
"""

import numpy as np

from . import _core
from ._arrays import f64, gamma_of

GAMMA_MAX_Q_STAR = _core.GAMMA_MAX_Q_STAR


def successor_measure(env, pi, gamma=0.99):
    """``M^pi = P (I - gamma P_pi)^{-1}``, shape ``(S*A, S)``, row ``s*A + a``."""
    return _core.successor_measure(env, f64(pi, "policy"), gamma_of(gamma))


def v_pi(env, pi, r, gamma=0.99):
    """``V^pi``, shape ``(S,)``: ``(I - gamma P_pi) V = P_pi r`` (walls: ``r(w)/(1-gamma)``)."""
    return _core.v_pi(env, f64(pi, "policy"), f64(r, "reward"), gamma_of(gamma))


def q_pi(env, pi, r, gamma=0.99):
    """``Q^pi(s, a) = r(s') + gamma V^pi(s')`` (``s'`` the successor of ``(s, a)``), ``(S, A)``;
    equal to ``M^pi r``."""
    return _core.q_pi(env, f64(pi, "policy"), f64(r, "reward"), gamma_of(gamma))


def q_star(env, r, gamma=0.99):
    """``Q*``, shape ``(S, A)``, certified to within a tenth of the optimality tolerance."""
    return _core.q_star(env, f64(r, "reward"), gamma_of(gamma))


def optimal_actions(env, r, gamma=0.99):
    """Boolean ``(S, A)`` mask of the optimal actions of task ``r`` (the lab's sets, above)."""
    return _core.optimal_q_and_actions(env, f64(r, "reward"), gamma_of(gamma))[1]


def optimal_actions_of(q):
    """Boolean ``(S, A)`` mask of a ``Q`` table by the fixed-magnitude rule (above)."""
    return _core.optimal_actions(f64(q, "Q")).astype(bool)


def optimality_tol(max_q):
    """The optimality tolerance ``1e-6 (1 + |max_q|)``."""
    return _core.optimality_tol(float(max_q))


def occupancy_lp(env, r, gamma=0.99):
    """Solves the occupancy LP: ``(value, d)`` with ``d`` the optimal occupancy ``(S, A)``
    (zero on walls) and ``value = (1 - gamma) mu^T V*``."""
    return _core.occupancy_lp(env, f64(r, "reward"), gamma_of(gamma))


def state_transition(env, pi):
    """``P_pi``, shape ``(S, S)``: ``sum_a pi(a|s) P(s'|s, a)`` (rows of ``pi`` normalised)."""
    pi = f64(pi, "policy")
    _core.v_pi(env, pi, np.zeros(env.n_states), 0.5)  # validates the policy
    pi = pi / pi.sum(axis=1, keepdims=True)
    return np.einsum("sa,sat->st", pi, env.P.reshape(env.n_states, env.n_actions, env.n_states))


def uniform_policy(env):
    """The uniform policy, ``(S, A)`` of ``1/A``."""
    return np.full((env.n_states, env.n_actions), 1.0 / env.n_actions)


def greedy(q):
    """The deterministic greedy policy of an ``(S, A)`` table (ties: lowest action index)."""
    q = f64(q, "Q")
    pi = np.zeros_like(q)
    pi[np.arange(q.shape[0]), np.argmax(q, axis=1)] = 1.0
    return pi
