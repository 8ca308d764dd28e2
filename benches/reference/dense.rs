//! The dense reference paths of the exact core, as they were before the banded GTH solver and
//! policy iteration (shared by `benches/exact.rs` and `tests/exact_core.rs` through `#[path]`):
//! a pivoted dense LU of the full `S x S` matrix `I - gamma P_pi`, and value iteration to a
//! sup-norm change of `1e-12 (1 + |V|)` polished by one exact evaluation of its greedy policy.
#![allow(dead_code)]

use faer::Mat;
use faer::prelude::Solve;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::exact;
use urlab::policy::{self, Policy};

/// `I - gamma P_pi`, dense `S x S`.
fn resolvent_base(env: &GridWorld, pi: &Policy, gamma: f64) -> Mat<f64> {
    let p_pi = exact::state_transition(env, pi);
    let n = env.n_states();
    Mat::from_fn(n, n, |i, j| {
        (if i == j { 1.0 } else { 0.0 }) - gamma * p_pi[(i, j)]
    })
}

/// `M^pi = P (I - gamma P_pi)^{-1}` by a dense pivoted LU.
pub fn successor_measure(env: &GridWorld, pi: &Policy, gamma: f64) -> Mat<f64> {
    resolvent_base(env, pi, gamma)
        .partial_piv_lu()
        .rsolve(env.transition_matrix())
}

/// `V^pi` by a dense pivoted LU of `(I - gamma P_pi) V = P_pi r`.
pub fn v_pi(env: &GridWorld, pi: &Policy, gamma: f64, r: &[f64]) -> Vec<f64> {
    let n = env.n_states();
    let p_pi = exact::state_transition(env, pi);
    let rhs = Mat::from_fn(n, 1, |s, _| {
        (0..n).map(|j| p_pi[(s, j)] * r[j]).sum::<f64>()
    });
    let v = resolvent_base(env, pi, gamma).partial_piv_lu().solve(rhs);
    (0..n).map(|s| v[(s, 0)]).collect()
}

/// Value iteration to the floating-point fixed point (or 100k sweeps), then the exact `Q` of
/// the greedy policy when it is within `1e-6` of the iterate.
pub fn value_iteration(env: &GridWorld, r: &[f64], gamma: f64) -> Mat<f64> {
    let n = env.n_states();
    let mut v = vec![0.0; n];
    let mut v_new = vec![0.0; n];
    let mut q = Mat::zeros(n, N_ACTIONS);
    for _ in 0..100_000 {
        let mut delta: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for s in 0..n {
            let mut best = f64::NEG_INFINITY;
            for a in 0..N_ACTIONS {
                let t = env.next_state(s, a);
                let val = r[t] + gamma * v[t];
                q[(s, a)] = val;
                best = best.max(val);
            }
            v_new[s] = best;
            delta = delta.max((best - v[s]).abs());
            scale = scale.max(best.abs());
        }
        std::mem::swap(&mut v, &mut v_new);
        if delta <= 1e-12 * (1.0 + scale) {
            break;
        }
    }
    let pi = policy::greedy(&q);
    let v_exact = v_pi(env, &pi, gamma, r);
    let q_exact = Mat::from_fn(n, N_ACTIONS, |s, a| {
        let t = env.next_state(s, a);
        r[t] + gamma * v_exact[t]
    });
    let max_gap = (0..n)
        .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a)))
        .map(|(s, a)| (q_exact[(s, a)] - q[(s, a)]).abs())
        .fold(0.0, f64::max);
    if max_gap < 1e-6 { q_exact } else { q }
}
