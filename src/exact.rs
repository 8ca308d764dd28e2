//! Exact dynamic programming on the tabular MDP: the ground truth every learned quantity is
//! checked against.
//!
//! * `P_pi(s, s') = sum_a pi(a|s) P(s'|s, a)`, the `S x S` state transition under `pi`.
//! * Successor measure (DESIGN.md, paper Section 3):
//!   `M^pi(s, a, s+) = sum_{t>=0} gamma^t Pr(s_{t+1} = s+ | s_0 = s, a_0 = a, pi)`,
//!   in matrix form `M^pi = P (I - gamma P_pi)^{-1}` (shape `(S*A) x S`); rows sum to
//!   `1 / (1 - gamma)`.
//! * Rewards are state rewards received on arrival: `Q^pi = M^pi r`,
//!   `Q*(s, a) = sum_s' P(s'|s, a) (r(s') + gamma V*(s'))`.
//! * Occupancy LP: `max_d sum_{s,a} d(s,a) rbar(s,a)` subject to
//!   `sum_a d(s',a) = (1-gamma) mu(s') + gamma sum_{s,a} P(s'|s,a) d(s,a)` for every free `s'`
//!   and `d >= 0`, with `rbar(s,a) = sum_s' P(s'|s,a) r(s')` and `mu` uniform over free cells.
//!   Its optimum is `(1 - gamma) mu^T V*`.

use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result, check_gamma};
use crate::policy::Policy;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use faer::Mat;
use faer::prelude::Solve;

/// `P_pi`, the `S x S` state transition matrix under `pi`.
pub fn state_transition(env: &GridWorld, pi: &Policy) -> Mat<f64> {
    let n = env.n_states();
    let mut p_pi = Mat::zeros(n, n);
    for s in 0..n {
        for a in 0..N_ACTIONS {
            p_pi[(s, env.next_state(s, a))] += pi[(s, a)];
        }
    }
    p_pi
}

/// `I - gamma P_pi`.
fn resolvent_base(env: &GridWorld, pi: &Policy, gamma: f64) -> Mat<f64> {
    let n = env.n_states();
    let p_pi = state_transition(env, pi);
    Mat::from_fn(n, n, |i, j| {
        (if i == j { 1.0 } else { 0.0 }) - gamma * p_pi[(i, j)]
    })
}

/// The dense successor measure `M^pi = P (I - gamma P_pi)^{-1}`, `(S*A) x S`, row `s*A + a`.
pub fn successor_measure(env: &GridWorld, pi: &Policy, gamma: f64) -> Result<Mat<f64>> {
    check_gamma(gamma)?;
    let lu = resolvent_base(env, pi, gamma).partial_piv_lu();
    // M (I - gamma P_pi) = P  <=>  M = P (I - gamma P_pi)^{-1}
    Ok(lu.rsolve(env.transition_matrix()))
}

/// `Q = M r` as an `S x A` table, from any `(S*A) x S` measure.
pub fn q_from_measure(m: &Mat<f64>, r: &[f64]) -> Mat<f64> {
    let n = m.nrows() / N_ACTIONS;
    Mat::from_fn(n, N_ACTIONS, |s, a| {
        let row = s * N_ACTIONS + a;
        (0..m.ncols()).map(|j| m[(row, j)] * r[j]).sum()
    })
}

/// `V^pi`, solving `(I - gamma P_pi) V = P_pi r`.
pub fn v_pi(env: &GridWorld, pi: &Policy, gamma: f64, r: &[f64]) -> Result<Vec<f64>> {
    check_gamma(gamma)?;
    let n = env.n_states();
    let p_pi = state_transition(env, pi);
    let rhs = Mat::from_fn(n, 1, |s, _| {
        (0..n).map(|j| p_pi[(s, j)] * r[j]).sum::<f64>()
    });
    let v = resolvent_base(env, pi, gamma).partial_piv_lu().solve(rhs);
    Ok((0..n).map(|s| v[(s, 0)]).collect())
}

/// `Q^pi(s, a) = r(s') + gamma V^pi(s')` with `s'` the successor of (s, a).
pub fn q_pi(env: &GridWorld, pi: &Policy, gamma: f64, r: &[f64]) -> Result<Mat<f64>> {
    let v = v_pi(env, pi, gamma, r)?;
    Ok(Mat::from_fn(env.n_states(), N_ACTIONS, |s, a| {
        let t = env.next_state(s, a);
        r[t] + gamma * v[t]
    }))
}

/// `Q*` by value iteration, iterated to the fixed point in floating point (sup-norm change
/// below `1e-12 (1 + |Q|)` or 100k sweeps), then polished by one exact evaluation of the greedy
/// policy so that the result is `Q^{greedy}` solved directly.
pub fn value_iteration(env: &GridWorld, r: &[f64], gamma: f64) -> Result<Mat<f64>> {
    check_gamma(gamma)?;
    let n = env.n_states();
    let mut v = vec![0.0; n];
    let mut q = Mat::zeros(n, N_ACTIONS);
    for _ in 0..100_000 {
        let mut delta: f64 = 0.0;
        let mut scale: f64 = 0.0;
        let mut v_new = vec![0.0; n];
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
        v = v_new;
        if delta <= 1e-12 * (1.0 + scale) {
            break;
        }
    }
    // Policy-evaluation polish: exact Q of the greedy policy (equal to Q* once greedy is optimal).
    let pi = crate::policy::greedy(&q);
    let q_exact = q_pi(env, &pi, gamma, r)?;
    let max_gap = (0..n)
        .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a)))
        .map(|(s, a)| (q_exact[(s, a)] - q[(s, a)]).abs())
        .fold(0.0, f64::max);
    Ok(if max_gap < 1e-6 { q_exact } else { q })
}

/// Tolerance for "optimal" (DESIGN.md): `1e-6 (1 + |max_a Q*(s,a)|)`.
pub fn optimality_tol(max_q: f64) -> f64 {
    1e-6 * (1.0 + max_q.abs())
}

/// Optimal action sets: `opt[s][a]` iff `Q*(s,a) >= max_a' Q*(s,a') - tol`.
pub fn optimal_actions(q_star: &Mat<f64>) -> Vec<[bool; N_ACTIONS]> {
    (0..q_star.nrows())
        .map(|s| {
            let max = (0..N_ACTIONS)
                .map(|a| q_star[(s, a)])
                .fold(f64::NEG_INFINITY, f64::max);
            let tol = optimality_tol(max);
            std::array::from_fn(|a| q_star[(s, a)] >= max - tol)
        })
        .collect()
}

/// `J(pi) = mean over free start states of V^pi`.
pub fn mean_free_value(env: &GridWorld, v: &[f64]) -> f64 {
    let free = env.free_states();
    free.iter().map(|&s| v[s]).sum::<f64>() / free.len() as f64
}

/// Result of the occupancy LP.
#[derive(Clone, Debug)]
pub struct OccupancyLp {
    /// Optimal objective, equal to `(1 - gamma) mu^T V*`.
    pub value: f64,
    /// Optimal occupancy `d(s, a)` over all states (zero on walls), `S x A`.
    pub occupancy: Mat<f64>,
}

/// Solves the occupancy LP with clarabel (see the module doc).
pub fn occupancy_lp(env: &GridWorld, r: &[f64], gamma: f64) -> Result<OccupancyLp> {
    check_gamma(gamma)?;
    let free = env.free_states();
    let nf = free.len();
    let n_var = nf * N_ACTIONS;
    let mut index_of = vec![usize::MAX; env.n_states()];
    for (i, &s) in free.iter().enumerate() {
        index_of[s] = i;
    }
    // Equality rows (one per free s'): sum_a d(s',a) - gamma sum_{s,a} P(s'|s,a) d(s,a) = (1-g) mu(s').
    // Then -d <= 0 rows. Build A column by column (variable (i, a)).
    let mut colptr = Vec::with_capacity(n_var + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    let mut q = vec![0.0; n_var];
    for (i, &s) in free.iter().enumerate() {
        for a in 0..N_ACTIONS {
            let var = i * N_ACTIONS + a;
            let t = env.next_state(s, a);
            let j = index_of[t];
            q[var] = -r[t]; // minimise the negated return
            let mut entries: Vec<(usize, f64)> = vec![(i, 1.0)];
            if j == i {
                entries[0].1 -= gamma;
            } else {
                entries.push((j, -gamma));
            }
            entries.sort_by_key(|e| e.0);
            for (row, val) in entries {
                rowval.push(row);
                nzval.push(val);
            }
            rowval.push(nf + var);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
    }
    let a_mat = CscMatrix::new(nf + n_var, n_var, colptr, rowval, nzval);
    let mut b = vec![(1.0 - gamma) / nf as f64; nf];
    b.extend(std::iter::repeat_n(0.0, n_var));
    let p_mat = CscMatrix::<f64>::zeros((n_var, n_var));
    let cones = [ZeroConeT(nf), NonnegativeConeT(n_var)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .map_err(|e| Error::Failed(format!("clarabel settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings)
        .map_err(|e| Error::Failed(format!("clarabel setup: {e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        other => {
            return Err(Error::Failed(format!(
                "occupancy LP: solver status {other:?}"
            )));
        }
    }
    let x = &solver.solution.x;
    let mut occupancy = Mat::zeros(env.n_states(), N_ACTIONS);
    let mut value = 0.0;
    for (i, &s) in free.iter().enumerate() {
        for a in 0..N_ACTIONS {
            let d = x[i * N_ACTIONS + a];
            occupancy[(s, a)] = d;
            value -= q[i * N_ACTIONS + a] * d;
        }
    }
    Ok(OccupancyLp { value, occupancy })
}

/// Relative Frobenius error `||M_hat - M||_F / ||M||_F` over rows `(s, a)` with `s` free and
/// columns `s+` free.
pub fn measure_error(env: &GridWorld, predicted: &Mat<f64>, exact: &Mat<f64>) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for &s in env.free_states() {
        for a in 0..N_ACTIONS {
            let row = s * N_ACTIONS + a;
            for &t in env.free_states() {
                let d = predicted[(row, t)] - exact[(row, t)];
                num += d * d;
                den += exact[(row, t)] * exact[(row, t)];
            }
        }
    }
    (num / den).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy;

    #[test]
    fn measure_satisfies_bellman_and_row_sums() {
        let env = GridWorld::four_room();
        let gamma = 0.99;
        let pi = policy::uniform(&env);
        let m = successor_measure(&env, &pi, gamma).unwrap();
        let p = env.transition_matrix();
        let p_pi = state_transition(&env, &pi);
        // M = P + gamma P P_pi-style recursion: M = P + gamma P (Pi M), with (Pi M) = P_pi-weighted rows.
        // Pi M (S x S): (Pi M)(s, :) = sum_a pi(s,a) M(s a, :)
        let n = env.n_states();
        let pim = Mat::from_fn(n, n, |s, j| {
            (0..N_ACTIONS)
                .map(|a| pi[(s, a)] * m[(s * N_ACTIONS + a, j)])
                .sum::<f64>()
        });
        let rhs = &p + gamma * (&p * &pim);
        let mut max_err: f64 = 0.0;
        for i in 0..m.nrows() {
            let sum: f64 = (0..n).map(|j| m[(i, j)]).sum();
            assert!(
                (sum - 1.0 / (1.0 - gamma)).abs() < 1e-8,
                "row {i} sums to {sum}"
            );
            for j in 0..n {
                max_err = max_err.max((m[(i, j)] - rhs[(i, j)]).abs());
            }
        }
        assert!(max_err < 1e-9, "Bellman residual {max_err}");
        let _ = p_pi;
    }

    #[test]
    fn gamma_outside_unit_interval_is_rejected() {
        let env = GridWorld::four_room();
        let pi = policy::uniform(&env);
        for g in [0.0, 1.0, -0.5, f64::NAN] {
            assert!(matches!(
                successor_measure(&env, &pi, g),
                Err(Error::Param { .. })
            ));
        }
    }

    #[test]
    fn q_pi_equals_measure_times_reward() {
        let env = GridWorld::four_room();
        let pi = policy::uniform(&env);
        let r: Vec<f64> = (0..env.n_states())
            .map(|s| ((s * 7919) % 13) as f64 / 13.0 - 0.5)
            .collect();
        let m = successor_measure(&env, &pi, 0.9).unwrap();
        let q1 = q_from_measure(&m, &r);
        let q2 = q_pi(&env, &pi, 0.9, &r).unwrap();
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                assert!((q1[(s, a)] - q2[(s, a)]).abs() < 1e-9);
            }
        }
    }
}
