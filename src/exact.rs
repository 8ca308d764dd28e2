//! Exact dynamic programming on the tabular MDP: the ground truth every learned quantity is
//! checked against.
//!
//! * `P_pi(s, s') = sum_a pi(a|s) P(s'|s, a)`, the `S x S` state transition under `pi` (each
//!   policy row is divided by its sum, so `P_pi` is exactly row-stochastic).
//! * Successor measure: [below](#measure-convention).
//! * Rewards are state rewards received on arrival: `Q^pi = M^pi r`,
//!   `Q*(s, a) = sum_s' P(s'|s, a) (r(s') + gamma V*(s'))`.
//! * Occupancy LP: `max_d sum_{s,a} d(s,a) rbar(s,a)` subject to
//!   `sum_a d(s',a) = (1-gamma) mu(s') + gamma sum_{s,a} P(s'|s,a) d(s,a)` for every free `s'`
//!   and `d >= 0`, with `rbar(s,a) = sum_s' P(s'|s,a) r(s')` and `mu` uniform over free cells.
//!   Its optimum is `(1 - gamma) mu^T V*`.
//!
//! # Measure convention
//!
//! Every successor measure in the crate, predicted or exact, is stated in one convention
//! (paper, Section 3):
//!
//! `M^pi(s, a, s+) = sum_{t>=0} gamma^t Pr(s_{t+1} = s+ | s_0 = s, a_0 = a, pi)`,
//!
//! in matrix form `M^pi = P (I - gamma P_pi)^{-1}`, shape `(S*A) x S` (row `s * A + a`, one
//! column per cell, walls included). It counts `s_{t+1}` from `t = 0`, so its rows sum to
//! `1 / (1 - gamma)`, and with state rewards received on arrival `Q^pi = M^pi r`. A family
//! whose own objective uses another convention (the `(1 - gamma)`-normalised measure, a
//! density against the dataset's marginal `rho`, counting from `s_t`) converts at its
//! boundary, and its module doc states the conversion. A measure predicted at a family's own
//! training discount is in this convention at that discount.
//!
//! # How it is computed
//!
//! Every successor of a free state is free (a move into a wall stays), so the free states form
//! a closed class and every wall is an absorbing self-loop. So `R = (I - gamma P_pi)^{-1}` is
//! block diagonal: `1/(1-gamma)` on each wall, and on the free states the inverse of the
//! `F x F` block `A = I - gamma P_ff` (`F = 68` on the four-room map). Row `(s, a)` of `M^pi`
//! is `sum_s' P(s'|s, a) R(s', :)`: one small inverse, gathered by next state when the
//! dynamics are deterministic (`P` a 0/1 selection matrix), mixed over the successors of
//! `(s, a)` under a slip preset.
//!
//! `A` is a row diagonally dominant M-matrix whose row sums are exactly `1 - gamma`. It is
//! factorised `A = L U` without pivoting in the GTH style (Grassmann, Taksar & Heyman 1985;
//! Alfa, Xue & Ye 2002): the off-diagonal magnitudes `gamma p_ij` and the row sums are carried,
//! and each pivot is recomputed as `u_kk = rowsum_k + sum_{j>k} |a_kj|` instead of by
//! subtraction. Every operation then adds non-negative numbers, so `L`, `U` and
//! `A^{-1} = U^{-1} L^{-1}` are accurate entry by entry to a few ulps *whatever the
//! conditioning*: the rows of `M^pi` sum to `1/(1-gamma)` within `2e-15` relative even at
//! `gamma = 1 - 2^-53`, where a pivoted dense LU is off by 10 %. The free states
//! are numbered row-major, so `A` is banded (bandwidth `b` = the largest index gap between a
//! state and any of its successors, over every action and every slip outcome: 9 on the
//! four-room map); fill-in stays in the band and the inverse costs `O(F^2 b)`.
//!
//! `Q*` is computed by policy iteration. A deterministic policy on deterministic dynamics is a
//! functional graph (each state has one successor), so its exact evaluation is `O(S)`: on each
//! cycle `c_0 -> ... -> c_{L-1} -> c_0`,
//! `V(c_0) = sum_{k<L} gamma^k r(c_{k+1}) / (1 - gamma^L)` (with `1 - gamma^L` as
//! `-expm1(L ln gamma)`), then `V(s) = r(s') + gamma V(s')` back along the cycle and the trees
//! that feed it. Under a slip preset each policy is evaluated by the banded GTH solve above
//! (`O(F b^2)`). A state switches action only when the gain exceeds a few ulps of the values
//! involved, so rounding alone does not make it switch. The result is then certified a
//! posteriori:
//! `|Q - Q*| <= B = gamma ||T V - V||_inf / (1 - gamma)` (`T` the Bellman optimality operator;
//! the residual includes a bound on the rounding of computing `T V`), and `Q*` is returned only when
//! `B <= CERTIFIED_FRACTION x` the optimality tolerance at every free state; otherwise it is an
//! error.
//!
//! # Optimal actions
//!
//! [`optimal_q_and_actions`] marks `a` optimal at `s` when its computed gap
//! `max_a' Q(s, a') - Q(s, a)` is at most `2 (B + e(s))`, `e(s)` the rounding of the computed
//! `Q(s, .)`: the tolerance follows the certified error of `Q*`, not its magnitude, so it stays
//! below the real action gaps as `gamma -> 1` (where `|Q*| ~ 1/(1-gamma)` and a relative
//! tolerance would swallow them). An action inside the tolerance whose gap, recomputed as
//! `Delta r + gamma Delta V`, is certainly non-zero is a real gap below what f64 resolves (for
//! example every gap at `gamma = 1e-300`): the call refuses with a parameter error naming
//! `gamma`.
//!
//! `optimal_q` and `occupancy_lp` refuse `gamma > GAMMA_MAX_Q_STAR` (see its doc for the
//! measurement behind it); the successor measure and `V^pi` take any gamma in (0, 1).
//!
//! Deviation from a textbook: none in the definitions.

use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result, check_gamma};
use crate::policy::{self, Policy};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use faer::Mat;

/// The largest discount at which [`optimal_q`] (and the [`occupancy_lp`] checked against it)
/// runs. Chosen by measurement (tests/exact_core.rs,
/// `q_star_certifies_on_every_committed_task_up_to_gamma_max`): on the four-room map every goal
/// and RNI task certifies up to `1 - 2e-8`, 5x beyond this bound, and 6 of 118 fail at
/// `1 - 1e-8`, where the certificate `B ~ ulp(|V|) / (1 - gamma)` overtakes
/// `CERTIFIED_FRACTION x 1e-6 (1 + |V|)`. The successor measure and `V^pi` have no such
/// bound: their rows sum to `1/(1-gamma)` within `2e-15` relative at every gamma in (0, 1),
/// `1 - 2^-53` included.
pub const GAMMA_MAX_Q_STAR: f64 = 0.999_999_9;

/// `Q*` is returned only when its certified error bound is at most this fraction of the
/// optimality tolerance at every free state.
pub const CERTIFIED_FRACTION: f64 = 0.1;

/// Checks `0 < gamma <= GAMMA_MAX_Q_STAR`.
fn check_q_star_gamma(gamma: f64) -> Result<()> {
    check_gamma(gamma)?;
    if gamma > GAMMA_MAX_Q_STAR {
        return Err(Error::param(
            "mdp",
            "gamma",
            format!(
                "{gamma} is above {GAMMA_MAX_Q_STAR}, the largest discount at which Q* can be certified in f64"
            ),
        ));
    }
    Ok(())
}

fn check_reward(env: &GridWorld, r: &[f64]) -> Result<()> {
    if r.len() != env.n_states() {
        return Err(Error::Input(format!(
            "reward has {} entries, expected one per state ({})",
            r.len(),
            env.n_states()
        )));
    }
    if let Some(s) = r.iter().position(|x| !x.is_finite()) {
        return Err(Error::Input(format!(
            "reward at state {s} is {}, not a finite number",
            r[s]
        )));
    }
    Ok(())
}

/// `sum_s' P(s'|s, a) f(s')`; exactly `f(next(s, a))` when (s, a) has one successor, so
/// deterministic dynamics give bit-identical results to a plain gather.
#[inline]
pub fn expect(env: &GridWorld, s: usize, a: usize, f: impl Fn(usize) -> f64) -> f64 {
    match env.successors(s, a) {
        [(t, _)] => f(*t),
        succ => succ.iter().map(|&(t, p)| p * f(t)).sum(),
    }
}

/// `P_pi`, the `S x S` state transition matrix under `pi` (dense; for callers that need it).
pub fn state_transition(env: &GridWorld, pi: &Policy) -> Mat<f64> {
    let n = env.n_states();
    let mut p_pi = Mat::zeros(n, n);
    for s in 0..n {
        for a in 0..N_ACTIONS {
            for &(t, p) in env.successors(s, a) {
                p_pi[(s, t)] += pi[(s, a)] * p;
            }
        }
    }
    p_pi
}

/// The free states numbered `0..F` in ascending state order, and the bandwidth of the
/// transition graph in that numbering.
struct FreeBlock<'a> {
    free: &'a [usize],
    /// `index[s]`: the number of free state `s`; `usize::MAX` on walls.
    index: Vec<usize>,
    band: usize,
}

impl<'a> FreeBlock<'a> {
    fn new(env: &'a GridWorld) -> Self {
        let free = env.free_states();
        let mut index = vec![usize::MAX; env.n_states()];
        for (i, &s) in free.iter().enumerate() {
            index[s] = i;
        }
        let band = free
            .iter()
            .flat_map(|&s| {
                (0..N_ACTIONS)
                    .flat_map(move |a| env.successors(s, a))
                    .map(move |e| (s, e.0))
            })
            .map(|(s, t)| index[s].abs_diff(index[t]))
            .max()
            .unwrap_or(0);
        FreeBlock { free, index, band }
    }

    fn len(&self) -> usize {
        self.free.len()
    }
}

/// `A = L U`, the GTH-style factorisation of the free block of `I - gamma P_pi` (module doc).
/// One dense row-major `F x F` array holds, in magnitudes, `|l_ik|` below the diagonal, the
/// pivots `u_kk` on it and `|u_kj|` above it; all entries outside the band are zero.
struct Resolvent {
    n: usize,
    band: usize,
    lu: Vec<f64>,
}

impl Resolvent {
    /// Factorises the free block of `I - gamma P_pi`; `pi` must be a validated policy.
    fn new(env: &GridWorld, block: &FreeBlock, pi: &Policy, gamma: f64) -> Self {
        let (n, band) = (block.len(), block.band);
        let mut lu = vec![0.0; n * n];
        for (i, &s) in block.free.iter().enumerate() {
            let total: f64 = (0..N_ACTIONS).map(|a| pi[(s, a)]).sum();
            for a in 0..N_ACTIONS {
                for &(t, p) in env.successors(s, a) {
                    let j = block.index[t];
                    if j != i {
                        lu[i * n + j] += gamma * (pi[(s, a)] / total * p);
                    }
                }
            }
        }
        // Row sums of the active submatrix: exactly 1 - gamma before any elimination.
        let mut rowsum = vec![1.0 - gamma; n];
        for k in 0..n {
            let hi = (k + band + 1).min(n);
            let (upper, lower) = lu.split_at_mut((k + 1) * n);
            let row_k = &mut upper[k * n..];
            let pivot = rowsum[k] + row_k[k + 1..hi].iter().sum::<f64>();
            row_k[k] = pivot;
            for i in k + 1..hi {
                let row_i = &mut lower[(i - k - 1) * n..(i - k) * n];
                if row_i[k] == 0.0 {
                    continue;
                }
                let l = row_i[k] / pivot;
                row_i[k] = l;
                for j in k + 1..hi {
                    if j != i {
                        row_i[j] += l * row_k[j];
                    }
                }
                rowsum[i] += l * rowsum[k];
            }
        }
        Resolvent { n, band, lu }
    }

    /// Solves `A x = b` in place (`b` in free-state numbering).
    fn solve(&self, x: &mut [f64]) {
        let (n, band, lu) = (self.n, self.band, &self.lu);
        for i in 1..n {
            let lo = i.saturating_sub(band);
            x[i] += dot(&lu[i * n + lo..i * n + i], &x[lo..i]);
        }
        for i in (0..n).rev() {
            let hi = (i + band + 1).min(n);
            x[i] = (x[i] + dot(&lu[i * n + i + 1..i * n + hi], &x[i + 1..hi])) / lu[i * n + i];
        }
    }

    /// `A^{-1}`, row-major, as `U^{-1} (L^{-1})`: whole rows at a time, so every update is an
    /// `axpy` over a contiguous row.
    fn inverse(&self) -> Vec<f64> {
        let (n, band, lu) = (self.n, self.band, &self.lu);
        let mut x = vec![0.0; n * n];
        // Y = L^{-1}: row i is e_i + sum_k |l_ik| Y[k, :], and Y[k, :] is zero beyond k.
        for i in 0..n {
            let (done, rest) = x.split_at_mut(i * n);
            let row_i = &mut rest[..n];
            row_i[i] = 1.0;
            for k in i.saturating_sub(band)..i {
                let l = lu[i * n + k];
                if l != 0.0 {
                    axpy(l, &done[k * n..k * n + k + 1], &mut row_i[..k + 1]);
                }
            }
        }
        // X = U^{-1} Y: row i is (Y[i, :] + sum_{k>i} |u_ik| X[k, :]) / u_ii.
        for i in (0..n).rev() {
            let (head, done) = x.split_at_mut((i + 1) * n);
            let row_i = &mut head[i * n..];
            for k in i + 1..(i + band + 1).min(n) {
                let c = lu[i * n + k];
                if c != 0.0 {
                    axpy(c, &done[(k - i - 1) * n..(k - i) * n], row_i);
                }
            }
            let pivot = lu[i * n + i];
            row_i.iter_mut().for_each(|v| *v /= pivot);
        }
        x
    }
}

/// `y += alpha x`.
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The successor measure `M^pi = P (I - gamma P_pi)^{-1}`, `(S*A) x S`, row `s*A + a` (every
/// state and cell, walls included: a wall's rows are `e_w / (1 - gamma)`).
pub fn successor_measure(env: &GridWorld, pi: &Policy, gamma: f64) -> Result<Mat<f64>> {
    check_gamma(gamma)?;
    policy::validate(env, pi, "successor_measure")?;
    let block = FreeBlock::new(env);
    let inv = Resolvent::new(env, &block, pi, gamma).inverse();
    let n = block.len();
    let rows = env.n_states() * N_ACTIONS;
    let mut m = Mat::zeros(rows, env.n_states());
    if env.is_deterministic() {
        // Free-state number of next(s, a) for every row; usize::MAX on wall rows.
        let next_index: Vec<usize> = (0..rows)
            .map(|row| block.index[env.next_state(row / N_ACTIONS, row % N_ACTIONS)])
            .collect();
        for (j, &t) in block.free.iter().enumerate() {
            for (x, &i) in m.col_as_slice_mut(t).iter_mut().zip(&next_index) {
                if i != usize::MAX {
                    *x = inv[i * n + j];
                }
            }
        }
    } else {
        // Row (s, a) = sum_s' P(s'|s, a) R(s', :), over free s (walls below).
        let mut row_buf = vec![0.0; n];
        for &s in block.free {
            for a in 0..N_ACTIONS {
                row_buf.iter_mut().for_each(|x| *x = 0.0);
                for &(t, p) in env.successors(s, a) {
                    let i = block.index[t];
                    axpy(p, &inv[i * n..(i + 1) * n], &mut row_buf);
                }
                let row = s * N_ACTIONS + a;
                for (j, &t) in block.free.iter().enumerate() {
                    m[(row, t)] = row_buf[j];
                }
            }
        }
    }
    for w in (0..env.n_states()).filter(|&w| !env.is_free(w)) {
        for a in 0..N_ACTIONS {
            m[(w * N_ACTIONS + a, w)] = 1.0 / (1.0 - gamma);
        }
    }
    Ok(m)
}

/// `Q = M r` as an `S x A` table, from any `(S*A) x S` measure.
pub fn q_from_measure(m: &Mat<f64>, r: &[f64]) -> Mat<f64> {
    let n = m.nrows() / N_ACTIONS;
    Mat::from_fn(n, N_ACTIONS, |s, a| {
        let row = s * N_ACTIONS + a;
        (0..m.ncols()).map(|j| m[(row, j)] * r[j]).sum()
    })
}

/// `V^pi`, solving `(I - gamma P_pi) V = P_pi r` on the free block (a wall's value is
/// `r(w) / (1 - gamma)`).
pub fn v_pi(env: &GridWorld, pi: &Policy, gamma: f64, r: &[f64]) -> Result<Vec<f64>> {
    check_gamma(gamma)?;
    check_reward(env, r)?;
    policy::validate(env, pi, "v_pi")?;
    let block = FreeBlock::new(env);
    let mut x: Vec<f64> = block
        .free
        .iter()
        .map(|&s| {
            let total: f64 = (0..N_ACTIONS).map(|a| pi[(s, a)]).sum();
            (0..N_ACTIONS)
                .map(|a| pi[(s, a)] / total * expect(env, s, a, |t| r[t]))
                .sum()
        })
        .collect();
    Resolvent::new(env, &block, pi, gamma).solve(&mut x);
    Ok((0..env.n_states())
        .map(|s| match block.index[s] {
            usize::MAX => r[s] / (1.0 - gamma),
            i => x[i],
        })
        .collect())
}

/// `Q^pi(s, a) = sum_s' P(s'|s, a) (r(s') + gamma V^pi(s'))`.
pub fn q_pi(env: &GridWorld, pi: &Policy, gamma: f64, r: &[f64]) -> Result<Mat<f64>> {
    let v = v_pi(env, pi, gamma, r)?;
    Ok(q_from_values(env, r, gamma, &v))
}

/// `Q(s, a) = sum_s' P(s'|s, a) (r(s') + gamma V(s'))`.
fn q_from_values(env: &GridWorld, r: &[f64], gamma: f64, v: &[f64]) -> Mat<f64> {
    Mat::from_fn(env.n_states(), N_ACTIONS, |s, a| {
        expect(env, s, a, |t| r[t] + gamma * v[t])
    })
}

/// Exact `V` of the deterministic policy `actions` under any dynamics: the `O(S)` functional
/// graph walk when the dynamics are deterministic, the banded GTH solve otherwise.
fn evaluate_actions(env: &GridWorld, actions: &[usize], r: &[f64], gamma: f64) -> Vec<f64> {
    if env.is_deterministic() {
        return evaluate_deterministic(env, actions, r, gamma);
    }
    let pi = Mat::from_fn(env.n_states(), N_ACTIONS, |s, a| {
        f64::from(u8::from(actions[s] == a))
    });
    let block = FreeBlock::new(env);
    let mut x: Vec<f64> = block
        .free
        .iter()
        .map(|&s| expect(env, s, actions[s], |t| r[t]))
        .collect();
    Resolvent::new(env, &block, &pi, gamma).solve(&mut x);
    (0..env.n_states())
        .map(|s| match block.index[s] {
            usize::MAX => r[s] / (1.0 - gamma),
            i => x[i],
        })
        .collect()
}

/// Exact `V` of the deterministic policy `actions` (one action per state) on the functional
/// graph `s -> next(s, actions[s])`: closed form on each cycle, then back along the trees
/// (module doc). `O(S)`.
fn evaluate_deterministic(env: &GridWorld, actions: &[usize], r: &[f64], gamma: f64) -> Vec<f64> {
    const NEW: u8 = 0;
    const ON_PATH: u8 = 1;
    const DONE: u8 = 2;
    let n = env.n_states();
    let succ = |s: usize| env.next_state(s, actions[s]);
    let mut v = vec![0.0; n];
    let mut mark = vec![NEW; n];
    let mut path = Vec::with_capacity(n);
    let ln_gamma = gamma.ln();
    for start in 0..n {
        if mark[start] == DONE {
            continue;
        }
        path.clear();
        let mut s = start;
        while mark[s] == NEW {
            mark[s] = ON_PATH;
            path.push(s);
            s = succ(s);
        }
        if mark[s] == ON_PATH {
            // path[c..] is the cycle c_0 = s -> c_1 -> ... -> c_{L-1} -> c_0.
            let c = path.iter().position(|&x| x == s).unwrap_or(0);
            let cycle = &path[c..];
            let len = cycle.len();
            let discounted = (0..len)
                .rev()
                .fold(0.0, |acc, k| r[cycle[(k + 1) % len]] + gamma * acc);
            v[cycle[0]] = discounted / -(len as f64 * ln_gamma).exp_m1();
            for k in (1..len).rev() {
                let t = cycle[(k + 1) % len];
                v[cycle[k]] = r[t] + gamma * v[t];
            }
            for &x in cycle {
                mark[x] = DONE;
            }
            path.truncate(c);
        }
        for &x in path.iter().rev() {
            let t = succ(x);
            v[x] = r[t] + gamma * v[t];
            mark[x] = DONE;
        }
    }
    v
}

/// `Q*`, by policy iteration with exact `O(S)` evaluations, certified (module doc): an error
/// when the certified bound `B` on `|Q - Q*|` exceeds `CERTIFIED_FRACTION` of the optimality
/// tolerance at some free state, or when the values overflow.
pub fn optimal_q(env: &GridWorld, r: &[f64], gamma: f64) -> Result<Mat<f64>> {
    Ok(certified_q(env, r, gamma)?.q)
}

/// `Q*` with the values it came from and its certified error bound (module doc).
struct CertifiedQ {
    q: Mat<f64>,
    v: Vec<f64>,
    /// `B`: `|Q(s, a) - Q*(s, a)| <= B` before the rounding of `Q` itself, and
    /// `||V - V*||_inf <= B / gamma`.
    bound: f64,
}

fn certified_q(env: &GridWorld, r: &[f64], gamma: f64) -> Result<CertifiedQ> {
    check_q_star_gamma(gamma)?;
    check_reward(env, r)?;
    let n = env.n_states();
    let free = env.free_states();
    let det = env.is_deterministic();
    let q_at = |v: &[f64], s: usize, a: usize| expect(env, s, a, |t| r[t] + gamma * v[t]);
    // Start from the myopic policy argmax_a E r(next(s, a)).
    let mut actions: Vec<usize> = (0..n)
        .map(|s| policy::argmax((0..N_ACTIONS).map(|a| expect(env, s, a, |t| r[t]))))
        .collect();
    let mut v = evaluate_actions(env, &actions, r, gamma);
    // Each sweep strictly improves the policy, so it stabilises in at most as many sweeps as
    // there are deterministic policies; in practice within the map's diameter.
    let max_sweeps = 10 * free.len() + 100;
    let mut stable = false;
    for _ in 0..max_sweeps {
        let mut changed = false;
        for &s in free {
            let best = policy::argmax((0..N_ACTIONS).map(|a| q_at(&v, s, a)));
            // Switch only on a gain larger than a few ulps of the terms involved.
            let margin = if det {
                let (t_best, t_now) = (env.next_state(s, best), env.next_state(s, actions[s]));
                4.0 * f64::EPSILON
                    * (r[t_best].abs() + v[t_best].abs() + r[t_now].abs() + v[t_now].abs())
            } else {
                let mag = |a: usize| expect(env, s, a, |t| r[t].abs() + v[t].abs());
                8.0 * f64::EPSILON * (mag(best) + mag(actions[s]))
            };
            if q_at(&v, s, best) > q_at(&v, s, actions[s]) + margin {
                actions[s] = best;
                changed = true;
            }
        }
        if !changed {
            stable = true;
            break;
        }
        v = evaluate_actions(env, &actions, r, gamma);
    }
    let q = q_from_values(env, r, gamma, &v);
    let bound = certify(env, r, gamma, &v, stable)?;
    Ok(CertifiedQ { q, v, bound })
}

/// Certifies `V` as `V*` (module doc): `B = gamma ||T V - V||_inf / (1 - gamma)`, where each
/// state's residual also covers the rounding of `T V` (`|fl(r + gamma v) - (r + gamma v)| <=
/// eps (|r| + |v|)` for every action). An error when `B` exceeds `CERTIFIED_FRACTION` of the
/// optimality tolerance at some free state, or when the values overflow. Returns `B`.
fn certify(env: &GridWorld, r: &[f64], gamma: f64, v: &[f64], stable: bool) -> Result<f64> {
    let free = env.free_states();
    let mut residual: f64 = 0.0;
    for &s in free {
        let (mut best, mut best_err, mut upper) = (f64::NEG_INFINITY, 0.0, f64::NEG_INFINITY);
        for a in 0..N_ACTIONS {
            let (q, err) = match env.successors(s, a) {
                [(t, _)] => (
                    r[*t] + gamma * v[*t],
                    f64::EPSILON * (r[*t].abs() + v[*t].abs()),
                ),
                // fl(sum_k p_k (r_k + gamma v_k)): at most (k + 2) rounding units of the
                // magnitudes, k the number of successors.
                succ => (
                    succ.iter().map(|&(t, p)| p * (r[t] + gamma * v[t])).sum(),
                    (succ.len() + 2) as f64
                        * f64::EPSILON
                        * succ
                            .iter()
                            .map(|&(t, p)| p * (r[t].abs() + v[t].abs()))
                            .sum::<f64>(),
                ),
            };
            if q > best {
                (best, best_err) = (q, err);
            }
            upper = upper.max(q + err);
        }
        residual = residual
            .max((upper - v[s]).abs())
            .max((best - best_err - v[s]).abs());
    }
    if !residual.is_finite() {
        let r_max = r.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        return Err(Error::Failed(format!(
            "Q* overflows f64 at gamma {gamma} (largest |reward| {r_max:e})"
        )));
    }
    let bound = gamma * residual / (1.0 - gamma);
    for &s in free {
        let allowed = CERTIFIED_FRACTION * optimality_tol(v[s]);
        if bound > allowed {
            return Err(Error::Failed(format!(
                "cannot certify Q* at gamma {gamma}: error bound {bound:e} exceeds {allowed:e} at state {s}{}",
                if stable {
                    ""
                } else {
                    " (policy iteration did not stabilise)"
                }
            )));
        }
    }
    Ok(bound)
}

/// The largest magnitude of `Q*` allowed by the certificate: `1e-6 (1 + |max_a Q*(s,a)|)`.
/// `Q*` is accepted only when its certified bound is a [`CERTIFIED_FRACTION`] of it.
pub fn optimality_tol(max_q: f64) -> f64 {
    1e-6 * (1.0 + max_q.abs())
}

/// Rounding of `fl(sum_k p_k f_k)` for `f = |r| + |v|` per successor: at most `(k + 2)` units
/// of the magnitudes (`k` successors), the same bound the certificate uses.
fn rounding(env: &GridWorld, s: usize, a: usize, f: impl Fn(usize) -> f64) -> f64 {
    let succ = env.successors(s, a);
    (succ.len() + 2) as f64 * f64::EPSILON * succ.iter().map(|&(t, p)| p * f(t)).sum::<f64>()
}

/// A discount as the user would type it: plain decimals, scientific below `1e-4`.
fn fmt_gamma(gamma: f64) -> String {
    if gamma < 1e-4 {
        format!("{gamma:e}")
    } else {
        format!("{gamma}")
    }
}

/// `Q*` and its optimal action sets, with the tolerance that follows the certified error of
/// `Q*` (the README's Conventions, module doc "Optimal actions").
///
/// With `B` the certified bound and `e(s) = max_a (k + 2) eps E_{s'|s,a}(|r(s')| + |V(s')|)`
/// the rounding of the computed `Q(s, .)`, every computed `Q(s, a)` lies within
/// `B + e(s)` of `Q*(s, a)`, so `a` is optimal at `s` when
/// `max_a' Q(s, a') - Q(s, a) <= tol(s) = 2 (B + e(s))`: every truly optimal action is in the
/// set, and every action whose computed gap exceeds `tol(s)` is certainly suboptimal. An action
/// kept within `tol(s)` is checked once more on the gap written as
/// `Delta r + gamma Delta V` (expected arrival reward and expected next value against the best
/// action's, without the cancellation of `r + gamma V`): when that is certainly non-zero, a real
/// gap lies below what `Q*` resolves in f64, and the call refuses (a parameter error naming
/// `gamma`) instead of calling a suboptimal action optimal.
pub fn optimal_q_and_actions(
    env: &GridWorld,
    r: &[f64],
    gamma: f64,
) -> Result<(Mat<f64>, Vec<[bool; N_ACTIONS]>)> {
    let CertifiedQ { q, v, bound } = certified_q(env, r, gamma)?;
    let mut sets = Vec::with_capacity(env.n_states());
    for s in 0..env.n_states() {
        let best = policy::argmax((0..N_ACTIONS).map(|a| q[(s, a)]));
        let max = q[(s, best)];
        let e = (0..N_ACTIONS)
            .map(|a| rounding(env, s, a, |t| r[t].abs() + v[t].abs()))
            .fold(0.0, f64::max);
        let tol = 2.0 * (bound + e);
        let set: [bool; N_ACTIONS] = std::array::from_fn(|a| max - q[(s, a)] <= tol);
        if env.is_free(s) {
            for a in (0..N_ACTIONS).filter(|&a| set[a] && a != best) {
                let dr = expect(env, s, best, |t| r[t]) - expect(env, s, a, |t| r[t]);
                let dv = expect(env, s, best, |t| v[t]) - expect(env, s, a, |t| v[t]);
                let gap = dr + gamma * dv;
                let err = 2.0 * bound
                    + 2.0
                        * (rounding(env, s, best, |t| r[t].abs())
                            + rounding(env, s, a, |t| r[t].abs()))
                    + 2.0
                        * gamma
                        * (rounding(env, s, best, |t| v[t].abs())
                            + rounding(env, s, a, |t| v[t].abs()));
                if gap.abs() > err {
                    let (row, col) = env.coords(s);
                    return Err(Error::param(
                        "mdp",
                        "gamma",
                        format!(
                            "at gamma {} the action gaps of Q* are below what f64 resolves: at state {s} (row {row}, col {col}) {} is {gap:e} below {}, under the resolution {tol:e} of the certified Q* (error bound {bound:e}); use a discount further from 0 and 1",
                            fmt_gamma(gamma),
                            crate::env::ACTION_NAMES[a],
                            crate::env::ACTION_NAMES[best],
                        ),
                    ));
                }
            }
        }
        sets.push(set);
    }
    Ok((q, sets))
}

/// Action sets of any `Q` table by the fixed-magnitude rule `Q(s,a) >= max_a' Q(s,a') -
/// optimality_tol(max)`, for tables without a certificate (a learned `Q`, a test's dense
/// solve). The lab's optimal sets come from [`optimal_q_and_actions`], whose tolerance follows
/// the certified error; the two agree on the committed suites up to gamma 0.999.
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
    check_q_star_gamma(gamma)?;
    check_reward(env, r)?;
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
            q[var] = -expect(env, s, a, |t| r[t]); // minimise the negated return
            let mut entries: Vec<(usize, f64)> = vec![(i, 1.0)];
            for &(t, p) in env.successors(s, a) {
                let j = index_of[t];
                if j == i {
                    entries[0].1 -= gamma * p;
                } else {
                    entries.push((j, -gamma * p));
                }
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
    let x = &solve_lp(&q, &a_mat, &b, nf, n_var, LpTol::Tight, "occupancy LP")?;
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

/// The solver tolerances of [`solve_lp`]: `Tight` (gap and feasibility `1e-10`) for the exact
/// occupancy LP, `Loose` (gap `1e-7`, feasibility `1e-8`) for the larger ceiling programs.
#[derive(Clone, Copy, Debug)]
pub(crate) enum LpTol {
    Tight,
    Loose,
}

/// `min q^T x` subject to `A x + s = b`, `s` in `{0}^n_eq x R_+^n_nonneg` (the first `n_eq`
/// rows equalities, the rest `A_i x <= b_i`), by clarabel; `what` names the program in errors
/// (a status other than solved or almost solved is an error).
pub(crate) fn solve_lp(
    q: &[f64],
    a_mat: &CscMatrix<f64>,
    b: &[f64],
    n_eq: usize,
    n_nonneg: usize,
    tol: LpTol,
    what: &str,
) -> Result<Vec<f64>> {
    let n_var = q.len();
    let p_mat = CscMatrix::<f64>::zeros((n_var, n_var));
    let cones = [ZeroConeT(n_eq), NonnegativeConeT(n_nonneg)];
    let (gap, feas) = match tol {
        LpTol::Tight => (1e-10, 1e-10),
        LpTol::Loose => (1e-7, 1e-8),
    };
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(gap)
        .tol_gap_rel(gap)
        .tol_feas(feas)
        .build()
        .map_err(|e| Error::Failed(format!("clarabel settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&p_mat, q, a_mat, b, &cones, settings)
        .map_err(|e| Error::Failed(format!("clarabel setup: {e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
        other => Err(Error::Failed(format!("{what}: solver status {other:?}"))),
    }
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
