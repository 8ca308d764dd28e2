//! Exact ceilings (the README's Conventions): the policy a family acts with when its own assumption is kept
//! and its learning is exact, on the true dynamics, each computed by its own procedure (never
//! read off the row's inferred policy). A learned row is read against its ceiling: a gap to the
//! ceiling is training, a gap from the ceiling to the optimum is the assumption.
//!
//! Accuracy is not monotone in approximation quality (a better fit of a measure or a reward can
//! select fewer optimal actions), so a ceiling is in general an *exact-learning limit*, not an
//! upper bound on the row; [`CeilingKind`] says which, and the tables mark the limits.
//!
//! * X+SF, FB: with `z` the least squares of the task reward on the family's regression design
//!   (its cumulant rows over the dataset's transitions), a converged TD phase acts with the
//!   optimal policy of the projected reward *at the discount it trained at* (`train_gamma`).
//!   For the cumulant `phi(s')` that reward is the
//!   state reward `phi z` on arrival. For `phi(s') - phi(s)` it is the potential difference
//!   `Phi(s') - Phi(s)` with `Phi = phi z`, whose discounted return from `(s, a)` is
//!   `(1 - gamma) Q_Phi(s, a) - Phi(s)`: the same greedy actions as the state reward `Phi`. So
//!   both are [`projected_reward_policy`]: the exact optimum (`exact::optimal_q`) of `phi z`.
//!   Scored, like every row, at the lab's discount. Limit.
//! * PSM: [`span_occupancy_policy`], the best valid occupancy inside the learned affine span
//!   (an LP on the true dynamics). Limit. Its program has about 23,000 occupancy variables
//!   (one flow per start) coupled through the span and takes seconds a task, so the tables
//!   carry no PSM ceiling; `examples/psm_ceiling_probe.rs` and `tests/ceilings.rs` measure it.
//! * PVF: [`QProjection`] (greedy on the projection of `Q*` onto the span) or the best
//!   LSPI iterate, whichever scores higher (the family's ceiling code). A bound on the LSPI
//!   iterates the row can select.
//! * One-step FB: [`rank_limited_measure`] of the behaviour's exact measure, then one greedy
//!   step. Limit.
//!
//! A ceiling policy is uniform over the actions that are optimal for its own `Q`
//! (the [optimality tolerance](crate::exact#optimal-actions)), so exact ties (for example far from every rewarded cell) are not
//! broken in the family's favour or against it.

use crate::data::Dataset;
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::Result;
use crate::exact;
use crate::numerics::linalg::{Pinv, pinv_solve};
use crate::policy::Policy;
use clarabel::algebra::CscMatrix;
use faer::Mat;

/// Whether a ceiling is an upper bound on what the row's inference can select, or the
/// exact-learning limit of its assumption (accuracy is not monotone in approximation quality).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CeilingKind {
    /// At least the accuracy of every policy the row's inference can select (tested).
    Bound,
    /// The policy exact learning would act with; not an upper bound.
    Limit,
}

/// The lab's accuracy (the mean over free states of the probability on optimal actions) of
/// `pi` against the optimal action sets `optimal` (`exact::optimal_actions`).
pub fn accuracy_on(env: &GridWorld, pi: &Policy, optimal: &[[bool; N_ACTIONS]]) -> f64 {
    let free = env.free_states();
    let total: f64 = free
        .iter()
        .map(|&s| {
            (0..N_ACTIONS)
                .filter(|&a| optimal[s][a])
                .map(|a| pi[(s, a)])
                .sum::<f64>()
        })
        .sum();
    total / free.len() as f64
}

/// Uniform over the actions that are optimal for `q` (`exact::optimal_actions`' tolerance).
pub fn q_set_policy(q: &Mat<f64>) -> Policy {
    set_policy(&exact::optimal_actions(q))
}

/// Uniform over each state's action set (an empty set gets the uniform row).
pub fn set_policy(sets: &[[bool; N_ACTIONS]]) -> Policy {
    Mat::from_fn(sets.len(), N_ACTIONS, |s, a| {
        let n = sets[s].iter().filter(|&&b| b).count();
        match n {
            0 => 1.0 / N_ACTIONS as f64,
            _ if sets[s][a] => 1.0 / n as f64,
            _ => 0.0,
        }
    })
}

/// Uniform over the optimal actions of the state reward `r` (on arrival) at `gamma`, by exact
/// policy iteration on the true dynamics (`exact::optimal_q`).
pub fn optimal_policy(env: &GridWorld, r: &[f64], gamma: f64) -> Result<Policy> {
    let (_, sets) = exact::optimal_q_and_actions(env, r, gamma)?;
    Ok(set_policy(&sets))
}

/// The optimal policy of the projected reward `phi z`, `z` the minimum-norm least squares of
/// `r(s'_i)` on the design rows (`design` row `i` is the cumulant of dataset transition `i`,
/// `arrivals[i]` its next state).
pub fn projected_reward_policy(
    env: &GridWorld,
    phi: &Mat<f64>,
    design: &Mat<f64>,
    arrivals: &[usize],
    r: &[f64],
    gamma: f64,
) -> Result<Policy> {
    let b = Mat::from_fn(arrivals.len(), 1, |i, _| r[arrivals[i]]);
    let z = pinv_solve(design, &b, 1e-10)?;
    let projected: Vec<f64> = (0..phi.nrows())
        .map(|s| (0..phi.ncols()).map(|t| phi[(s, t)] * z[(t, 0)]).sum())
        .collect();
    optimal_policy(env, &projected, gamma)
}

/// Whether the dataset's transition table is the true dynamics: the dynamics are
/// deterministic and every free `(s, a)` is in it, with the true successor.
pub fn data_is_exact(env: &GridWorld, data: &Dataset) -> bool {
    env.is_deterministic()
        && env
            .free_states()
            .iter()
            .all(|&s| (0..N_ACTIONS).all(|a| data.sole_next(s, a) == Some(env.next_state(s, a))))
}

/// An affine family of state measures over free cells: `N_w(s0, s+) = centre(s0, s+) +
/// sum_c dirs((s0 * nf + s+), c) w_c` (free indices, the units of the [measure convention](crate::exact#measure-convention): `N(s0, .)`
/// counts `s_t = s+` from `t = 0` at `s0`, so `M(s, a, s+) = N(s', s+)` for the successor `s'`).
pub struct MeasureSpan {
    /// `nf x nf`.
    pub centre: Mat<f64>,
    /// `(nf * nf) x d`.
    pub dirs: Mat<f64>,
}

/// The solution of [`span_occupancy_policy`]'s program.
pub struct SpanOccupancy {
    /// Uniform over the optimal actions of `Q(s, a) = sum_s+ N*(s', s+) r(s+)`.
    pub policy: Policy,
    /// `w*` (the span coordinates of the optimum).
    pub w: Vec<f64>,
    /// The objective at the optimum: mean over free `(s, a)` of `Q(s, a)`.
    pub value: f64,
    /// `N*`, `nf x nf`.
    pub measure: Mat<f64>,
}

/// The best valid occupancy inside an affine span of state measures, on the true dynamics:
///
/// `max_{w, D} mean_{free (s, a)} sum_{s+} N(s', s+) r(s+)` over `D(s0; s, a) >= 0` (one
/// occupancy per free start `s0`, counting `t = 0`) subject to the Bellman flow
/// `sum_a D(s0; s, a) - gamma sum_{(s'', a'') -> s} D(s0; s'', a'') = 1[s = s0]` and to the span
/// `N(s0, s+) = sum_a D(s0; s+, a) = N_w(s0, s+)` ([`MeasureSpan`]), with `s'` the true
/// successor of `(s, a)`. Every feasible `N` is a measure the true dynamics can realise from each
/// start (the flow with `D >= 0` characterises occupancies), and it lies in the span, so this is
/// PSM's inference program with its learned constraints `phi w + b >= 0` replaced by the true
/// ones. The acting policy is uniform over the optimal actions of `Q = M r` (`M` read off `N*`).
/// An LP solved by clarabel (equalities as a zero cone; each start couples to its own copy of
/// `w`, linked to `w` by equalities, which keeps the KKT system block-sparse). `Err` when the
/// program is infeasible (no member of the span is a valid measure). Cost: about 40 interior-point
/// iterations, several seconds a task at `d = 50` on the four-room.
pub fn span_occupancy_policy(
    env: &GridWorld,
    span: &MeasureSpan,
    r: &[f64],
    gamma: f64,
) -> Result<SpanOccupancy> {
    use crate::error::Error;
    let free = env.free_states();
    let nf = free.len();
    let d = span.dirs.ncols();
    if span.centre.nrows() != nf || span.centre.ncols() != nf || span.dirs.nrows() != nf * nf {
        return Err(Error::Failed(format!(
            "span occupancy: span of {}x{} / {}x{d} does not match {nf} free cells",
            span.centre.nrows(),
            span.centre.ncols(),
            span.dirs.nrows()
        )));
    }
    let mut index = vec![usize::MAX; env.n_states()];
    for (i, &s) in free.iter().enumerate() {
        index[s] = i;
    }
    let succ: Vec<usize> = (0..nf * N_ACTIONS)
        .map(|row| index[env.next_state(free[row / N_ACTIONS], row % N_ACTIONS)])
        .collect();
    // Objective weight of start s0: the share of free (s, a) whose successor is s0.
    let mut weight = vec![0.0; nf];
    for &j in &succ {
        weight[j] += 1.0 / (nf * N_ACTIONS) as f64;
    }
    let per_start = nf * N_ACTIONS;
    let n_d = nf * per_start;
    // Variables: D, then (from `n_d`) a copy u(s0) of w per start (so that each start's span rows couple
    // only its own copy: the KKT system stays block-sparse), then w.
    let w0 = n_d + nf * d;
    let n_var = w0 + d;
    // Rows: flow (nf * nf), span (nf * nf), link u(s0) - w = 0 (nf * d), then -D <= 0 (n_d).
    let (flow0, span0, link0) = (0, nf * nf, 2 * nf * nf);
    let nonneg0 = link0 + nf * d;
    let mut colptr = Vec::with_capacity(n_var + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    let mut q = vec![0.0; n_var];
    colptr.push(0);
    for i0 in 0..nf {
        for (row, &j) in succ.iter().enumerate() {
            let k = row / N_ACTIONS;
            let var = i0 * per_start + row;
            // N(s0, k) = sum_a D(s0; k, a), so D(s0; k, a) enters Q of every (s, a) leading
            // to s0 with the reward of k: objective weight(s0) r(k).
            q[var] = -weight[i0] * r[free[k]];
            let mut entries: Vec<(usize, f64)> = vec![(flow0 + i0 * nf + k, 1.0)];
            if j == k {
                entries[0].1 -= gamma;
            } else {
                entries.push((flow0 + i0 * nf + j, -gamma));
            }
            entries.sort_by_key(|e| e.0);
            for (rw, v) in entries {
                rowval.push(rw);
                nzval.push(v);
            }
            rowval.push(span0 + i0 * nf + k);
            nzval.push(1.0);
            rowval.push(nonneg0 + var);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
    }
    for i0 in 0..nf {
        for c in 0..d {
            for k in 0..nf {
                let v = span.dirs[(i0 * nf + k, c)];
                if v != 0.0 {
                    rowval.push(span0 + i0 * nf + k);
                    nzval.push(-v);
                }
            }
            rowval.push(link0 + i0 * d + c);
            nzval.push(1.0);
            colptr.push(rowval.len());
        }
    }
    for c in 0..d {
        for i0 in 0..nf {
            rowval.push(link0 + i0 * d + c);
            nzval.push(-1.0);
        }
        colptr.push(rowval.len());
    }
    let n_rows = nonneg0 + n_d;
    let a_mat = CscMatrix::new(n_rows, n_var, colptr, rowval, nzval);
    let mut b = vec![0.0; n_rows];
    for i0 in 0..nf {
        b[flow0 + i0 * nf + i0] = 1.0;
        for k in 0..nf {
            b[span0 + i0 * nf + k] = span.centre[(i0, k)];
        }
    }
    let x = &crate::exact::solve_lp(
        &q,
        &a_mat,
        &b,
        nonneg0,
        n_d,
        crate::exact::LpTol::Loose,
        "span occupancy LP (no valid measure in the span?)",
    )?;
    let mut measure = Mat::zeros(nf, nf);
    for i0 in 0..nf {
        for row in 0..per_start {
            measure[(i0, row / N_ACTIONS)] += x[i0 * per_start + row].max(0.0);
        }
    }
    let mut qm = Mat::zeros(env.n_states(), N_ACTIONS);
    let mut value = 0.0;
    for (row, &j) in succ.iter().enumerate() {
        let v: f64 = (0..nf).map(|k| measure[(j, k)] * r[free[k]]).sum();
        qm[(free[row / N_ACTIONS], row % N_ACTIONS)] = v;
        value += v / (nf * N_ACTIONS) as f64;
    }
    Ok(SpanOccupancy {
        policy: q_set_policy(&qm),
        w: x[w0..].to_vec(),
        value,
        measure,
    })
}

/// The projection onto the span of the state-action features `f(s, a) = e_a (x) phi(s)`
/// (least squares over free `(s, a)`, minimum norm), factored once for every task.
pub struct QProjection {
    free: Vec<usize>,
    design: Mat<f64>,
    pinv: Pinv,
}

impl QProjection {
    pub fn new(env: &GridWorld, phi: &Mat<f64>) -> Result<QProjection> {
        let free = env.free_states();
        let k = phi.ncols();
        let n = free.len() * N_ACTIONS;
        let design = Mat::from_fn(n, k * N_ACTIONS, |row, col| {
            let (s, a) = (free[row / N_ACTIONS], row % N_ACTIONS);
            if col / k == a { phi[(s, col % k)] } else { 0.0 }
        });
        let pinv = Pinv::new(&design, 1e-10)?;
        Ok(QProjection {
            free: free.to_vec(),
            design,
            pinv,
        })
    }

    /// Whether this projection was factored over `env`'s free cells.
    pub fn covers(&self, env: &GridWorld) -> bool {
        self.free.as_slice() == env.free_states()
    }

    /// `q_star` (`S x A`) projected onto the span, and the policy uniform over its optimal
    /// actions.
    pub fn policy(&self, q_star: &Mat<f64>) -> Policy {
        let free = &self.free;
        let target = Mat::from_fn(self.design.nrows(), 1, |row, _| {
            q_star[(free[row / N_ACTIONS], row % N_ACTIONS)]
        });
        let w = self.pinv.solve(&target);
        let mut q = Mat::zeros(q_star.nrows(), N_ACTIONS);
        for (row, val) in (&self.design * &w).col(0).iter().enumerate() {
            q[(free[row / N_ACTIONS], row % N_ACTIONS)] = *val;
        }
        q_set_policy(&q)
    }
}

/// The best rank-`d` approximation of a measure `M` (`(S*A) x S`, free rows and columns) in the
/// norm a measure loss weighted by `rho(s+)` minimises (`sum rho (M / rho)^2`, i.e. the
/// Frobenius norm of `M diag(rho)^{-1/2}`): truncated SVD of the rescaled matrix, rescaled back.
/// Columns with `rho = 0` are dropped (zero in the result).
pub fn rank_limited_measure(
    env: &GridWorld,
    m: &Mat<f64>,
    rho: &[f64],
    d: usize,
) -> Result<Mat<f64>> {
    use crate::error::Error;
    let free = env.free_states();
    let cols: Vec<usize> = free.iter().copied().filter(|&t| rho[t] > 0.0).collect();
    let rows: Vec<usize> = free
        .iter()
        .flat_map(|&s| (0..N_ACTIONS).map(move |a| s * N_ACTIONS + a))
        .collect();
    let x = Mat::from_fn(rows.len(), cols.len(), |i, j| {
        m[(rows[i], cols[j])] / rho[cols[j]].sqrt()
    });
    let svd = x
        .thin_svd()
        .map_err(|e| Error::Failed(format!("rank-limited measure: svd: {e:?}")))?;
    let kk = d.min(cols.len()).min(rows.len());
    let (u, sv, v) = (svd.U(), svd.S().column_vector(), svd.V());
    let mut out = Mat::zeros(m.nrows(), m.ncols());
    for (i, &row) in rows.iter().enumerate() {
        for (j, &t) in cols.iter().enumerate() {
            let val: f64 = (0..kk).map(|c| u[(i, c)] * sv[c] * v[(j, c)]).sum();
            out[(row, t)] = val * rho[t].sqrt();
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks;

    /// With one-hot features the projected reward is the reward itself, so the ceiling is the
    /// optimal policy: accuracy 1 on every goal task.
    #[test]
    fn one_hot_ceiling_is_the_optimum() {
        let env = GridWorld::four_room();
        let data = Dataset::full_coverage(&env);
        let n = env.n_states();
        let phi = Mat::<f64>::identity(n, n);
        let design = Mat::from_fn(data.len(), n, |i, t| phi[(data.transitions[i].next, t)]);
        let arrivals: Vec<usize> = data.transitions.iter().map(|t| t.next).collect();
        for task in tasks::goal_suite(&env).tasks.iter().step_by(7) {
            let pi = projected_reward_policy(&env, &phi, &design, &arrivals, &task.reward, 0.99)
                .unwrap();
            let truth = crate::score::TaskTruth::new(&env, task, 0.99).unwrap();
            let acc = crate::score::accuracy(&env, &pi, &truth);
            assert!((acc - 1.0).abs() < 1e-12, "{}: {acc}", task.name);
        }
        assert!(data_is_exact(&env, &data));
        let partial = Dataset::from_transitions(n, data.transitions[1..].to_vec());
        assert!(!data_is_exact(&env, &partial));
    }

    /// A constant feature cannot tell cells apart: the ceiling is uniform (every action ties).
    #[test]
    fn constant_feature_ceiling_is_uniform() {
        let env = GridWorld::four_room();
        let data = Dataset::full_coverage(&env);
        let phi = Mat::from_fn(env.n_states(), 1, |_, _| 1.0);
        let design = Mat::from_fn(data.len(), 1, |_, _| 1.0);
        let arrivals: Vec<usize> = data.transitions.iter().map(|t| t.next).collect();
        let task = &tasks::goal_suite(&env).tasks[10];
        let pi =
            projected_reward_policy(&env, &phi, &design, &arrivals, &task.reward, 0.99).unwrap();
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                assert!((pi[(s, a)] - 0.2).abs() < 1e-12);
            }
        }
    }
}
