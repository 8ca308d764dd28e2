//! PSM: proto successor measures, learned (Agarwal et al. 2024, arXiv 2411.19418; the
//! discrete, url_benchmark-style agent described in REFERENCE.md).
//!
//! # Model (tabular parameterisation — our choice for one-hot states)
//!
//! `M_z(s, a, s+) = phi(s, a, s+)^T w(z) + b(s, a, s+)` over free `(s, a)` rows and free `s+`
//! columns, with `phi` a free table (`(68*5*68) x d`), `b` a free table, and `w(z)` a free
//! vector per code, used through `w = sqrt(d) u / ||u||` (on the sphere of radius `sqrt(d)`).
//! The codebook has `codes` deterministic random policies: code `z` is a random 16-bit
//! integer and `pi_z(s)` is a uniformly random action from an RNG seeded with
//! `(z, s)` (`rng::derive_seed(z, "psm/<s>")`).
//!
//! # Loss (full batch: every dataset transition `i`, every next state `j`)
//!
//! `L = mean_z [ 0.5 mean_i sum_j rho(j) (M_z(i, j) - gamma Mbar_z(s'_i pi_z(s'_i), j))^2
//!              - (1 - gamma) mean_i M_z(i, s'_i) ]`,
//!
//! the reference's `0.5 mean_{i != j} (M_ij - gamma target_ij)^2 - (1 - gamma) mean_i M_ii` in
//! expectation (`s+ ~ rho`, the next-state marginal; the `i = j` term is not removed). `Mbar`
//! uses Polyak-averaged target tables. Adam on `phi`, `b`, `u`; the gradients are plain
//! matrix products (gradchecked in `tests/sm_families.rs`).
//!
//! # Successor-measure convention
//!
//! The fixed point is `M_z(s, a, s+) rho(s+) = (1 - gamma) M^{pi_z}(s, a, s+)` (DESIGN.md's
//! measure, counting `s_{t+1}` from `t = 0`), so the predicted measure is
//! `M_hat = rho(s+) M_z / (1 - gamma)`.
//!
//! # Inference (native and `ff`'s start point)
//!
//! `max_w mean_{(s,a)} sum_{s+} (phi w + b)(s, a, s+) r(s+)` subject to `phi w + b >= 0` on
//! every free `(s, a, s+)` triple and `||w|| <= sqrt(d)`, by row generation
//! ([`crate::infer::lp`]), with the nonnegativity relaxed to `>= -slack`, `slack` the largest
//! violation among the trained codes' own measures (without it the program is infeasible: the
//! learned measures dip slightly below zero); then `Q = (phi w* + b) r` and the greedy policy. The objective
//! "return from the free start states" is the mean `Q` over free states and all first actions
//! (linear in `w`). Trainable parameters: `d`.
//!
//! State features (for `sf`/`rl`): `phi_state(s+) = U_d Sigma_d`, the top-`d` left singular
//! vectors (scaled) of the `68 x (340 (d + 1))` matrix whose row `s+` lists `phi(., ., s+)`
//! and `b(., ., s+)`; zero rows on walls.
//!
//! # Deviations
//!
//! * Tabular `phi`, `b`, `w` instead of networks (exact for one-hot states, full batch).
//! * The published inference is gradient descent-ascent; we solve the program exactly with
//!   clarabel, with a norm-ball bound on `w` (a second-order cone) instead of a box.

use super::{Context, LatentPolicies, Learner, NativeInference, Representation, StateFeatures};
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::infer::Inferred;
use crate::infer::lp::{self, Program, RowGen, WBound};
use crate::learn::fb::{gaussian, next_state_marginal, normalise_rows, normalise_rows_backward};
use crate::nn::Adam;
use crate::policy::{self, Policy};
use crate::rng::{derive_seed, rng};
use crate::tasks::Task;
use faer::Mat;
use rand::RngExt;

/// PSM hyper-parameters. Defaults: `d = 50`, `codes = 32`, `steps = 2000`, `lr = 3e-3`,
/// `tau = 0.01`.
#[derive(Clone, Debug)]
pub struct PsmParams {
    pub d: usize,
    pub codes: usize,
    pub steps: usize,
    pub lr: f64,
    pub tau: f64,
}

impl Default for PsmParams {
    fn default() -> Self {
        PsmParams {
            d: 50,
            codes: 32,
            steps: 2000,
            lr: 3e-3,
            tau: 0.01,
        }
    }
}

impl PsmParams {
    pub fn validate(&self) -> Result<()> {
        for (v, f) in [(self.d, "d"), (self.codes, "codes"), (self.steps, "steps")] {
            if v == 0 {
                return Err(Error::param("psm", f, "must be at least 1"));
            }
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(Error::param("psm", "lr", "must be positive"));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(Error::param("psm", "tau", "must lie in (0, 1]"));
        }
        Ok(())
    }
}

/// The learned-PSM learner.
#[derive(Clone, Debug)]
pub struct PsmLearner {
    pub params: PsmParams,
}

impl PsmLearner {
    pub fn new(params: PsmParams) -> Result<Self> {
        params.validate()?;
        Ok(PsmLearner { params })
    }
}

/// The trained basis.
pub struct PsmRep {
    pub free: Vec<usize>,
    /// `(68*5*68) x d`, row `(i*A + a) * 68 + j` for free indices `i`, `j`.
    pub phi: Mat<f64>,
    pub b: Vec<f64>,
    pub rho: Vec<f64>,
    pub gamma: f64,
    pub d: usize,
    pub state_features: Mat<f64>,
    pub final_loss: f64,
    pub n_states: usize,
    /// Slack of the nonnegativity constraint: the largest violation `max(0, -min M_z)` among
    /// the trained codebook's own measures (so every trained code is feasible).
    pub slack: f64,
}

/// `pi_z(s)` of codebook code `z`.
pub fn code_action(z: u64, s: usize) -> usize {
    (derive_seed(z, &format!("psm/{s}")) % N_ACTIONS as u64) as usize
}

/// The loss (module doc) for codes with weights `w` (`K x d`, already on the sphere) and its
/// semi-gradients w.r.t. `phi`, `b` and `w` (the target `phi_t w_t + b_t` is held fixed, as
/// target networks are; training passes the current `w` as `w_t`). `next_row[i]` is, per code, the row index of
/// `(s'_i, pi_z(s'_i))`; `phi_t`, `b_t` are the target tables.
#[allow(clippy::too_many_arguments)]
pub fn psm_loss(
    phi: &Mat<f64>,
    b: &[f64],
    w: &Mat<f64>,
    w_t: &Mat<f64>,
    phi_t: &Mat<f64>,
    b_t: &[f64],
    next_col: &[usize],
    next_row: &[Vec<usize>],
    rho_free: &[f64],
    gamma: f64,
) -> (f64, Mat<f64>, Vec<f64>, Mat<f64>) {
    let nf = rho_free.len();
    let n_rows = phi.nrows() / nf;
    let k = w.nrows();
    let m = phi * w.transpose(); // (rows*nf) x K
    let mt = phi_t * w_t.transpose();
    let mut g = Mat::<f64>::zeros(m.nrows(), k);
    let mut loss = 0.0;
    let scale = 1.0 / (n_rows as f64 * k as f64);
    for z in 0..k {
        for i in 0..n_rows {
            let ti = next_row[z][i];
            for j in 0..nf {
                let idx = i * nf + j;
                let val = m[(idx, z)] + b[idx];
                let tv = mt[(ti * nf + j, z)] + b_t[ti * nf + j];
                let r = val - gamma * tv;
                loss += 0.5 * scale * rho_free[j] * r * r;
                g[(idx, z)] += scale * rho_free[j] * r;
            }
            let idx = i * nf + next_col[i];
            loss -= (1.0 - gamma) * scale * (m[(idx, z)] + b[idx]);
            g[(idx, z)] -= (1.0 - gamma) * scale;
        }
    }
    let dphi = &g * w;
    let db: Vec<f64> = (0..g.nrows())
        .map(|r| (0..k).map(|z| g[(r, z)]).sum())
        .collect();
    let dw = g.transpose() * phi;
    (loss, dphi, db, dw)
}

impl Learner for PsmLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(self.fit(ctx)?))
    }
}

impl PsmLearner {
    /// Trains and returns the concrete representation.
    pub fn fit(&self, ctx: &Context) -> Result<PsmRep> {
        let p = &self.params;
        let data = ctx.data;
        let free = data.states.clone();
        let nf = free.len();
        let mut index = vec![usize::MAX; data.n_states];
        for (i, &s) in free.iter().enumerate() {
            index[s] = i;
        }
        let n_rows = nf * N_ACTIONS;
        // Row i = free index * A + a; its next state's free index.
        let mut next_col = vec![0; n_rows];
        for (i, &s) in free.iter().enumerate() {
            for a in 0..N_ACTIONS {
                let t = data.next_of(s, a).ok_or_else(|| {
                    Error::Failed("psm: needs a full-coverage dataset (every free (s, a))".into())
                })?;
                next_col[i * N_ACTIONS + a] = index[t];
            }
        }
        let rho_all = next_state_marginal(data);
        let rho_free: Vec<f64> = free.iter().map(|&s| rho_all[s]).collect();
        let mut rng = rng(ctx.seed, "psm/train");
        let codes: Vec<u64> = (0..p.codes)
            .map(|_| rng.random_range(0..65536u64))
            .collect();
        let next_row: Vec<Vec<usize>> = codes
            .iter()
            .map(|&z| {
                (0..n_rows)
                    .map(|i| {
                        let j = next_col[i];
                        j * N_ACTIONS + code_action(z, free[j])
                    })
                    .collect()
            })
            .collect();
        let d = p.d;
        let n_par = n_rows * nf;
        let mut phi = Mat::from_fn(n_par, d, |_, _| 0.01 * gaussian(&mut rng));
        let mut b = vec![0.0; n_par];
        let mut u = Mat::from_fn(p.codes, d, |_, _| gaussian(&mut rng));
        let mut phi_t = phi.clone();
        let mut b_t = b.clone();
        let total = n_par * d + n_par + p.codes * d;
        let mut opt = Adam::<f64>::new(total, p.lr);
        let mut params = vec![0.0; total];
        let mut grads = vec![0.0; total];
        let mut last = 0.0;
        for _ in 0..p.steps {
            let w = normalise_rows(&u);
            let (loss, dphi, db, dw) = psm_loss(
                &phi, &b, &w, &w, &phi_t, &b_t, &next_col, &next_row, &rho_free, ctx.gamma,
            );
            if !loss.is_finite() {
                return Err(Error::Failed("psm: loss is not finite".into()));
            }
            last = loss;
            let du = normalise_rows_backward(&u, &dw);
            // Pack, step, unpack.
            let mut o = 0;
            for c in 0..d {
                for r in 0..n_par {
                    params[o] = phi[(r, c)];
                    grads[o] = dphi[(r, c)];
                    o += 1;
                }
            }
            for r in 0..n_par {
                params[o] = b[r];
                grads[o] = db[r];
                o += 1;
            }
            for c in 0..d {
                for r in 0..p.codes {
                    params[o] = u[(r, c)];
                    grads[o] = du[(r, c)];
                    o += 1;
                }
            }
            opt.step_slices(&mut params, &grads);
            let mut o = 0;
            for c in 0..d {
                for r in 0..n_par {
                    phi[(r, c)] = params[o];
                    phi_t[(r, c)] += p.tau * (params[o] - phi_t[(r, c)]);
                    o += 1;
                }
            }
            for r in 0..n_par {
                b[r] = params[o];
                b_t[r] += p.tau * (params[o] - b_t[r]);
                o += 1;
            }
            for c in 0..d {
                for r in 0..p.codes {
                    u[(r, c)] = params[o];
                    o += 1;
                }
            }
        }
        let wfin = normalise_rows(&u);
        let mfin = &phi * wfin.transpose();
        let mut slack: f64 = 0.0;
        for r in 0..n_par {
            for z in 0..p.codes {
                slack = slack.max(-(mfin[(r, z)] + b[r]));
            }
        }
        // State features: top-d left singular vectors of the per-s+ table.
        let width = n_rows * (d + 1);
        let x = Mat::from_fn(nf, width, |j, col| {
            let (row, c) = (col / (d + 1), col % (d + 1));
            let idx = row * nf + j;
            if c < d { phi[(idx, c)] } else { b[idx] }
        });
        let svd = x
            .thin_svd()
            .map_err(|e| Error::Failed(format!("psm: svd: {e:?}")))?;
        let sv = svd.S().column_vector();
        let kf = d.min(nf);
        let mut state_features = Mat::zeros(data.n_states, d);
        for (j, &s) in free.iter().enumerate() {
            for c in 0..kf {
                state_features[(s, c)] = svd.U()[(j, c)] * sv[c];
            }
        }
        Ok(PsmRep {
            free,
            phi,
            b,
            rho: rho_free,
            gamma: ctx.gamma,
            d,
            state_features,
            final_loss: last,
            n_states: data.n_states,
            slack,
        })
    }
}

impl PsmRep {
    fn nf(&self) -> usize {
        self.free.len()
    }
    /// Raw `M_w = phi w + b` over (free row, free column) index `row * 68 + j`.
    fn raw(&self, w: &[f64]) -> Vec<f64> {
        (0..self.phi.nrows())
            .map(|r| self.b[r] + (0..self.d).map(|c| self.phi[(r, c)] * w[c]).sum::<f64>())
            .collect()
    }
    /// The inference program's solution `w*` for reward `r`.
    pub fn solve(&self, r: &[f64], row_generation: bool) -> Result<lp::Solution> {
        let nf = self.nf();
        let n_rows = self.phi.nrows() / nf;
        let c: Vec<f64> = (0..self.d)
            .map(|k| {
                (0..self.phi.nrows())
                    .map(|idx| self.phi[(idx, k)] * r[self.free[idx % nf]])
                    .sum::<f64>()
                    / n_rows as f64
            })
            .collect();
        let h: Vec<f64> = self.b.iter().map(|v| v + self.slack).collect();
        let prog = Program {
            c: &c,
            g: &self.phi,
            h: &h,
            bound: WBound::Ball {
                radius: (self.d as f64).sqrt(),
            },
        };
        if row_generation {
            lp::solve_rowgen(
                &prog,
                &RowGen {
                    initial: 512,
                    batch: 512,
                    tol: 1e-6,
                    max_rounds: 200,
                },
            )
        } else {
            lp::solve_full(&prog)
        }
    }
}

impl Representation for PsmRep {
    fn native(&self) -> Option<&dyn NativeInference> {
        Some(self)
    }
    fn features(&self) -> Option<&dyn StateFeatures> {
        Some(self)
    }
    fn latent(&self) -> Option<&dyn LatentPolicies> {
        Some(self)
    }
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![
            ("psm_loss".into(), self.final_loss),
            ("psm_slack".into(), self.slack),
        ]
    }
}

impl StateFeatures for PsmRep {
    fn phi(&self) -> &Mat<f64> {
        &self.state_features
    }
}

impl LatentPolicies for PsmRep {
    fn dim(&self) -> usize {
        self.d
    }
    fn infer_z(&self, task: &Task, _ctx: &Context) -> Result<Vec<f64>> {
        Ok(self.solve(&task.reward, true)?.w)
    }
    fn policy(&self, z: &[f64], task: &Task) -> Policy {
        let m = self.predicted_measure(z);
        policy::greedy(&crate::exact::q_from_measure(&m, &task.reward))
    }
    fn predicted_measure(&self, z: &[f64]) -> Mat<f64> {
        let raw = self.raw(z);
        let nf = self.nf();
        let n_states = self.n_states;
        let mut m = Mat::zeros(n_states * N_ACTIONS, n_states);
        for (i, &s) in self.free.iter().enumerate() {
            for a in 0..N_ACTIONS {
                for (j, &t) in self.free.iter().enumerate() {
                    m[(s * N_ACTIONS + a, t)] =
                        raw[(i * N_ACTIONS + a) * nf + j] * self.rho[j] / (1.0 - self.gamma);
                }
            }
        }
        m
    }
}

impl NativeInference for PsmRep {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let z = self.infer_z(task, ctx)?;
        let m = self.predicted_measure(&z);
        let pi = policy::greedy(&crate::exact::q_from_measure(&m, &task.reward));
        Ok(Inferred::new(pi, self.d).with_measure(m))
    }
}
