//! `psm-exact`: the exact counterpart of Proto Successor Measures (Agarwal et al. 2024,
//! arXiv 2411.19418), built from the true dynamics (it is oracle-like, like `oracle`).
//!
//! # The affine set
//!
//! Let `D(s0; s, a) = sum_{t>=0} gamma^t Pr(s_t = s, a_t = a | s_0 = s0)` be the discounted
//! state-action occupancy from a free start state `s0` (counting `t = 0`). For every policy it
//! satisfies the Bellman flow equations, which do not involve the policy:
//!
//! `sum_a D(s0; s, a) - gamma sum_{s'', a''} P(s | s'', a'') D(s0; s'', a'') = 1[s = s0]`
//! for every free `s`,
//!
//! and conversely every `D >= 0` satisfying them is the occupancy of some (per-`s0`) policy. So
//! the set of all occupancies is `{Phi w + b : w} ∩ {>= 0}`, an affine set (paper, Theorem 1).
//! We use a sparse basis of the null space of the flow operator: the free coordinates `w` are
//! `D(s0; s, a)` for the non-stay actions (`68 * 4 = 272` per start), and the stay coordinate is
//! eliminated (its coefficient in the flow row of `s` is `1 - gamma`, since staying returns to
//! `s`):
//!
//! `D(s0; s, stay) = (1[s = s0] - sum_{a != stay} D(s0; s, a)
//!                    + gamma sum_{(s'', a'') : a'' != stay, s''a'' -> s} D(s0; s'', a'')) / (1 - gamma)`.
//!
//! Hence `Phi` (340 x 272, at most 3 non-zeros per column) spans the null space and
//! `b = e_{(s0, stay)} / (1 - gamma)` (the always-stay policy) is a particular solution. The
//! tests check `L Phi = 0` and `L b = e_{s0}` on the true `P`.
//!
//! # Inference (an LP, [`crate::numerics::lp`])
//!
//! For each free start `s0`: `max_w rbar^T (Phi w + b)` subject to `Phi w + b >= 0` on every
//! free `(s, a)` and `|w_k| <= 1/(1-gamma)` (implied by the flow, it only keeps every round of
//! row generation bounded), with `rbar(s, a) = r(s')` the arrival reward. The optimum is
//! `V*(s0)`; the 68 programs are independent (the objective "return from the free start
//! states" is their sum). The successor measure in the [measure convention](crate::exact#measure-convention) is
//! `M(s, a, s+) = sum_{s'} P(s'|s, a) sum_{a+} D(s'; s+, a+)` (it counts `s_{t+1}` from
//! `t = 0`), then `Q = M r` and the policy is greedy. Under a slip preset the flow rows carry
//! `P(s|s'', a'')` and `rbar(s, a) = sum_s' P(s'|s, a) r(s')`; stay stays deterministic, so the
//! elimination of the stay coordinate is unchanged. 0 trainable parameters
//! (the LP variables are solved, not trained; reported as 0).
//!
//! # Deviations
//!
//! * The paper's affine set is over state-action visitation; the state measure of the [measure convention](crate::exact#measure-convention)
//!   `M(s, a, s+)` of all policies is not an affine set (it needs the policy to combine rows),
//!   so the exact program is written over `D` and `M` is read off it.
//! * Exact, not learned: `Phi`, `b` come from the true `P`.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation};
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::Result;
use crate::numerics::lp::{self, Program, RowGen, WBound};
use crate::policy;
use crate::tasks::Task;
use faer::Mat;
use rayon::prelude::*;

/// Exact PSM has no hyper-parameters beyond the solver choice. Default: the full LP.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PsmExactParams {
    /// Use row generation instead of the full LP.
    pub row_generation: bool,
}

/// The exact-PSM learner.
#[derive(Clone, Debug, Default)]
pub struct PsmExactLearner {
    row_generation: bool,
}

impl crate::params::ParamGuard for PsmExactParams {
    fn validate(&self) -> std::result::Result<(), crate::params::ParamError> {
        Ok(())
    }
}

impl crate::profile::FromParams for PsmExactLearner {
    type Params = PsmExactParams;
    fn from_checked(params: PsmExactParams) -> Self {
        PsmExactLearner {
            row_generation: params.row_generation,
        }
    }
}

/// The sparse null-space basis and the per-start particular solutions.
pub struct ExactPsm {
    /// Free states, ascending.
    pub free: Vec<usize>,
    /// `(68 * 5) x 272`: rows `(i, a)` = `i * A + a` over free-state index `i`.
    pub phi: Mat<f64>,
    /// Column of `w` for (free index, non-stay action).
    pub gamma: f64,
    pub row_generation: bool,
    /// Successor distribution of every row `s * A + a` (the true dynamics, slip included).
    succ: Vec<Vec<(usize, f64)>>,
}

/// Per-task solution: `V*(s0)` per start and the measure.
pub struct ExactPsmSolution {
    /// Sum over free starts of the optimal value (`sum_s0 V(s0)`).
    pub value: f64,
    /// `(S*A) x S`, the [measure convention](crate::exact#measure-convention).
    pub measure: Mat<f64>,
    /// Solver rounds summed over starts.
    pub rounds: usize,
}

impl ExactPsm {
    pub fn new(env: &GridWorld, gamma: f64, row_generation: bool) -> Self {
        let free = env.free_states().to_vec();
        let nf = free.len();
        let mut index = vec![usize::MAX; env.n_states()];
        for (i, &s) in free.iter().enumerate() {
            index[s] = i;
        }
        let succ: Vec<Vec<(usize, f64)>> = (0..env.n_states() * N_ACTIONS)
            .map(|r| env.successors(r / N_ACTIONS, r % N_ACTIONS).to_vec())
            .collect();
        let n_w = nf * (N_ACTIONS - 1);
        let mut phi = Mat::zeros(nf * N_ACTIONS, n_w);
        let inv = 1.0 / (1.0 - gamma);
        for (i, &s) in free.iter().enumerate() {
            for a in 1..N_ACTIONS {
                let col = i * (N_ACTIONS - 1) + (a - 1);
                phi[(i * N_ACTIONS + a, col)] = 1.0;
                phi[(i * N_ACTIONS, col)] -= inv;
                for &(t, p) in &succ[s * N_ACTIONS + a] {
                    phi[(index[t] * N_ACTIONS, col)] += gamma * p * inv;
                }
            }
        }
        ExactPsm {
            free,
            phi,
            gamma,
            row_generation,
            succ,
        }
    }

    /// `b` for start `i0` (free index).
    pub fn particular(&self, i0: usize) -> Vec<f64> {
        let mut b = vec![0.0; self.phi.nrows()];
        b[i0 * N_ACTIONS] = 1.0 / (1.0 - self.gamma);
        b
    }

    /// The flow operator `L` (68 x 340) applied to an occupancy vector over free (s, a).
    pub fn flow(&self, env: &GridWorld, d: &[f64]) -> Vec<f64> {
        let nf = self.free.len();
        let mut index = vec![usize::MAX; env.n_states()];
        for (i, &s) in self.free.iter().enumerate() {
            index[s] = i;
        }
        let mut out = vec![0.0; nf];
        for (i, &s) in self.free.iter().enumerate() {
            for a in 0..N_ACTIONS {
                let v = d[i * N_ACTIONS + a];
                out[i] += v;
                for &(t, p) in env.successors(s, a) {
                    out[index[t]] -= self.gamma * v * p;
                }
            }
        }
        out
    }

    /// Solves the 68 start-state programs for reward `r` (module doc).
    pub fn solve(&self, r: &[f64]) -> Result<ExactPsmSolution> {
        let nf = self.free.len();
        let n_rows = nf * N_ACTIONS;
        let rbar = self.expected_reward(r);
        let c: Vec<f64> = (0..self.phi.ncols())
            .map(|k| (0..n_rows).map(|row| self.phi[(row, k)] * rbar[row]).sum())
            .collect();
        // The flow rows with D >= 0 already bound w; the box only keeps the rounds of row
        // generation bounded, so the full program goes without it.
        let bound = if self.row_generation {
            WBound::Box {
                lo: -1.0 / (1.0 - self.gamma),
                hi: 1.0 / (1.0 - self.gamma),
            }
        } else {
            WBound::Free
        };
        let mut value = 0.0;
        let mut rounds = 0;
        // N(s0, s+) = sum_a+ D(s0; s+, a+), per free start.
        let mut n_mat = Mat::<f64>::zeros(nf, nf);
        // The 68 programs are independent: solve them in parallel, combine in order.
        let sols: Vec<Result<lp::Solution>> = (0..nf)
            .into_par_iter()
            .map(|i0| {
                let h = self.particular(i0);
                let prog = Program {
                    c: &c,
                    g: &self.phi,
                    h: &h,
                    bound,
                };
                if self.row_generation {
                    lp::solve_rowgen(
                        &prog,
                        &RowGen {
                            initial: 68,
                            batch: 68,
                            ..RowGen::default()
                        },
                    )
                } else {
                    lp::solve_full(&prog)
                }
            })
            .collect();
        for (i0, sol) in sols.into_iter().enumerate() {
            let sol = sol?;
            let h = self.particular(i0);
            rounds += sol.rounds;
            let const_term: f64 = h.iter().zip(&rbar).map(|(a, b)| a * b).sum();
            value += sol.value + const_term;
            for row in 0..n_rows {
                let d: f64 = h[row]
                    + (0..self.phi.ncols())
                        .map(|k| self.phi[(row, k)] * sol.w[k])
                        .sum::<f64>();
                n_mat[(i0, row / N_ACTIONS)] += d.max(0.0);
            }
        }
        Ok(ExactPsmSolution {
            value,
            measure: self.measure_from_starts(&n_mat, r.len()),
            rounds,
        })
    }

    /// `rbar(s, a) = sum_s' P(s' | s, a) r(s')` over the free-state rows of the program.
    fn expected_reward(&self, r: &[f64]) -> Vec<f64> {
        (0..self.free.len() * N_ACTIONS)
            .map(|row| {
                let (i, a) = (row / N_ACTIONS, row % N_ACTIONS);
                match self.succ[self.free[i] * N_ACTIONS + a].as_slice() {
                    [(t, _)] => r[*t],
                    succ => succ.iter().map(|&(t, p)| p * r[t]).sum(),
                }
            })
            .collect()
    }

    /// `M(s, a, t) = sum_s' P(s' | s, a) N(s', t)` from the per-start state measures `N`
    /// (free-state indices), as an `(n_s * A) x n_s` matrix over all cells.
    fn measure_from_starts(&self, n_mat: &Mat<f64>, n_s: usize) -> Mat<f64> {
        let mut index = vec![usize::MAX; n_s];
        for (i, &s) in self.free.iter().enumerate() {
            index[s] = i;
        }
        let mut measure = Mat::zeros(n_s * N_ACTIONS, n_s);
        for &s in &self.free {
            for a in 0..N_ACTIONS {
                for &(t2, p) in &self.succ[s * N_ACTIONS + a] {
                    let j = index[t2];
                    for (k, &t) in self.free.iter().enumerate() {
                        let row = s * N_ACTIONS + a;
                        if p == 1.0 {
                            measure[(row, t)] = n_mat[(j, k)];
                        } else {
                            measure[(row, t)] += p * n_mat[(j, k)];
                        }
                    }
                }
            }
        }
        measure
    }
}

impl Learner for PsmExactLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        crate::error::check_gamma(ctx.gamma)?;
        Ok(Box::new(ExactPsm::new(
            ctx.env,
            ctx.gamma,
            self.row_generation,
        )))
    }
}

capabilities!(ExactPsm: native);

impl Prepared for ExactPsm {
    fn infer(&self, task: &Task, _ctx: &Context) -> Result<Inferred> {
        let sol = self.solve(&task.reward)?;
        let q = crate::exact::q_from_measure(&sol.measure, &task.reward);
        Ok(Inferred::new(policy::greedy(&q), 0).with_measure(sol.measure))
    }
}
