//! DIAYN (Eysenbach et al. 2018, "Diversity is All You Need"): the paper's MISL representative
//! (Table 3 row MISL = `diayn` + `native`), trained offline on the full-coverage dataset.
//!
//! # Objective
//!
//! `K` categorical skills with a uniform prior `p(z) = 1/K` (K = 10 as in the paper). A
//! discriminator `q_theta(z | s)` (MLP `S -> h -> K` on one-hot cells, ReLU) and one
//! max-entropy policy `pi_z` per skill maximise `I(S; Z) + H(A | S, Z)`:
//!
//! * discriminator, cross-entropy on states from each skill's own occupancy:
//!   `L(theta) = sum_z p(z) sum_s d_z(s) * (-log q_theta(z | s))`;
//! * skill `z`, intrinsic reward on arrival `r_z(s') = log q_theta(z | s') - log p(z)`, solved
//!   by soft Q-learning with temperature `alpha` on the dataset:
//!   `Q_z(s, a) = r_z(s') + gamma * V_z(s')`, `V_z(s) = alpha * log sum_a exp(Q_z(s, a) / alpha)`
//!   for every dataset transition `(s, a, s')`, `pi_z(a | s) = exp((Q_z(s, a) - V_z(s)) / alpha)`.
//!
//! Training alternates `rounds` times: (1) rewards from the current discriminator, (2)
//! `sweeps` soft-Q sweeps over all dataset transitions per skill (tabular, warm-started: with
//! full coverage and one-hot states, fitted soft Q iteration over the whole dataset *is* the
//! tabular sweep), (3) each skill's occupancy `d_z` from the dataset's empirical transition
//! table, (4) `disc_steps` full-batch Adam steps on `L(theta)`.
//!
//! # Avoiding the offline collapse
//!
//! A discriminator trained on dataset states with random skill labels sees the same state
//! distribution for every label and collapses to the prior. Here the states come from each
//! skill's own occupancy, computed exactly on the *empirical* transition table
//! (the counts `p_hat` of [`Dataset::p_hat`], never the true `P`): `mu_0` uniform over
//! dataset states, `mu_{t+1}(s') = sum_{s,a} mu_t(s) pi_z(a|s) p_hat(s'|s,a)`, and
//! `d_z = (1/H) sum_{t=1..H} mu_t` with `H = horizon` (the paper's episode length, 100). The
//! loss uses these weights directly (an exact expectation instead of sampled rollouts).
//!
//! # Native inference (0 trainable parameters)
//!
//! For a task `r`, each skill is evaluated with its own empirical successor measure
//! `M_z = P_hat (I - gamma P_hat_{pi_z})^{-1}` (the [measure convention](crate::exact#measure-convention): `(S*A) x S`, counts
//! `s_{t+1}`, rows sum to `1/(1-gamma)`; `P_hat` from the dataset's transition table), its
//! estimated return `J_z = mean_{s in data} sum_a pi_z(a|s) (M_z r)(s, a)`, and the best skill's
//! policy is returned with `M_z` as its predicted measure. The policy acted with is the skill's
//! mode (greedy in `Q_z`, lowest-index tie-break), the deterministic skill used at evaluation.
//!
//! # Features
//!
//! `phi(s) = log q_theta(. | s)` (K columns, all 121 rows): the log-posterior over skills. The
//! skills' intrinsic rewards are linear in it (`r_z = phi_z + log K`), so successor features
//! over `phi` span every skill's value.
//!
//! # Diagnostics
//!
//! `disc_accuracy` = `sum_z p(z) sum_s d_z(s) 1[argmax q(.|s) = z]` (chance = 1/K) and
//! `distinct_modes` = number of distinct cells among the skills' most-visited cells.
//!
//! # Deviations from the paper
//!
//! * Offline (the paper's DIAYN collects its own data online); occupancies come from the
//!   empirical transition table instead of environment rollouts, as an exact expectation.
//! * Tabular soft Q iteration per skill instead of SAC networks; the discriminator is a small
//!   MLP trained full-batch.
//! * Unseen pairs: the soft policies put no mass on them (a state with no seen action keeps the
//!   uniform row and its occupancy stops there: `p_hat` has no row for it), `Q_z` is the
//!   expectation over `p_hat` of each seen pair, and the empirical measures carry zero rows
//!   for unseen pairs. DIAYN needs no episodes: its occupancies are exact on `p_hat`.
//! * Inference picks one skill by estimated return (the paper's "search over skills"); the
//!   estimate uses the empirical measure, which with full coverage equals the true one.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation, StateFeatures};
use crate::data::Dataset;
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::{Adam, Mlp, MlpBuilder, loss};
use crate::numerics::cells::{all_cells, to_f64};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy::{self, Policy};
use crate::rng::derive_seed;
use crate::tasks::Task;
use faer::Mat;
use faer::prelude::Solve;

/// DIAYN hyper-parameters. Defaults ([`DiaynParams::default`]): 10 skills, `alpha = 0.3`,
/// 40 rounds of 100 soft-Q sweeps and 50 discriminator steps, hidden width 64, lr 3e-3,
/// horizon 100.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiaynParams {
    /// Number of skills `K`.
    pub n_skills: usize,
    /// Soft-Q temperature `alpha > 0`.
    pub alpha: f64,
    /// Alternation rounds.
    pub rounds: usize,
    /// Soft-Q sweeps per round.
    pub sweeps: usize,
    /// Discriminator Adam steps per round.
    pub disc_steps: usize,
    /// Discriminator hidden width.
    pub hidden: usize,
    /// Discriminator learning rate.
    pub lr: f64,
    /// Episode length `H` of the occupancy.
    pub horizon: usize,
}

impl Default for DiaynParams {
    fn default() -> Self {
        DiaynParams {
            n_skills: 10,
            alpha: 0.3,
            rounds: 40,
            sweeps: 100,
            disc_steps: 50,
            hidden: 64,
            lr: 3e-3,
            horizon: 100,
        }
    }
}

impl ParamGuard for DiaynParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::at_least("n_skills", self.n_skills, 2)?;
        check::positive("alpha", self.alpha)?;
        check::count("rounds", self.rounds)?;
        check::count("sweeps", self.sweeps)?;
        check::count("disc_steps", self.disc_steps)?;
        check::count("hidden", self.hidden)?;
        check::positive("lr", self.lr)?;
        check::count("horizon", self.horizon)
    }
}

/// The DIAYN learner.
#[derive(Clone, Debug)]
pub struct Diayn {
    params: DiaynParams,
}

impl crate::profile::FromParams for Diayn {
    type Params = DiaynParams;
    fn from_checked(params: DiaynParams) -> Self {
        Diayn { params }
    }
}

/// Trained skills.
pub struct DiaynModel {
    /// `log q(z | s)`, `S x K`.
    log_q: Mat<f64>,
    /// Soft skill policies `pi_z` (`S x A`).
    pub soft_policies: Vec<Policy>,
    /// Mode policies (greedy in `Q_z`), the ones inference acts with.
    pub mode_policies: Vec<Policy>,
    /// Empirical successor measure of each mode policy, `(S*A) x S`.
    measures: Vec<Mat<f64>>,
    /// Occupancy `d_z` of each soft skill (length S).
    pub occupancy: Vec<Vec<f64>>,
    states: Vec<usize>,
}

/// Empirical `(S*A) x S` transition matrix from the dataset's table (rows of pairs absent from
/// the data are zero).
pub(crate) fn empirical_p(data: &Dataset) -> Mat<f64> {
    let s_n = data.n_states;
    let mut p = Mat::zeros(s_n * N_ACTIONS, s_n);
    for s in 0..s_n {
        for a in 0..N_ACTIONS {
            for (t, q) in data.p_hat(s, a) {
                p[(s * N_ACTIONS + a, t)] = q;
            }
        }
    }
    p
}

/// Empirical successor measure `P_hat (I - gamma P_hat_pi)^{-1}` (the [measure convention](crate::exact#measure-convention)).
pub(crate) fn empirical_measure(data: &Dataset, pi: &Policy, gamma: f64) -> Mat<f64> {
    let s_n = data.n_states;
    let p = empirical_p(data);
    let mut a_mat = Mat::<f64>::identity(s_n, s_n);
    for s in 0..s_n {
        for a in 0..N_ACTIONS {
            for (t, q) in data.p_hat(s, a) {
                a_mat[(s, t)] -= gamma * pi[(s, a)] * q;
            }
        }
    }
    let inv = a_mat.partial_piv_lu().solve(Mat::<f64>::identity(s_n, s_n));
    &p * &inv
}

/// Occupancy `(1/H) sum_{t=1..H} mu_t` from `mu_0` uniform over dataset states, on the
/// empirical table.
fn occupancy(data: &Dataset, pi: &Policy, horizon: usize) -> Vec<f64> {
    let s_n = data.n_states;
    let mut mu = vec![0.0; s_n];
    for &s in &data.states {
        mu[s] = 1.0 / data.states.len() as f64;
    }
    let mut acc = vec![0.0; s_n];
    for _ in 0..horizon {
        let mut next = vec![0.0; s_n];
        for &s in &data.states {
            if mu[s] == 0.0 {
                continue;
            }
            for a in 0..N_ACTIONS {
                for (t, q) in data.p_hat(s, a) {
                    next[t] += mu[s] * pi[(s, a)] * q;
                }
            }
        }
        mu = next;
        for s in 0..s_n {
            acc[s] += mu[s] / horizon as f64;
        }
    }
    acc
}

/// Soft Q sweeps for one skill on the dataset; returns the soft policy.
fn soft_q(data: &Dataset, q: &mut Mat<f64>, reward: &[f64], alpha: f64, gamma: f64, sweeps: usize) {
    let s_n = data.n_states;
    let mut v = vec![0.0; s_n];
    for _ in 0..sweeps {
        for &s in &data.states {
            v[s] = soft_value(data, q, s, alpha);
        }
        for &s in &data.states {
            for a in 0..N_ACTIONS {
                q[(s, a)] = match data.sole_next(s, a) {
                    Some(t) => reward[t] + gamma * v[t],
                    None if data.seen(s, a) => data
                        .p_hat(s, a)
                        .iter()
                        .map(|&(t, p)| p * (reward[t] + gamma * v[t]))
                        .sum(),
                    None => continue,
                };
            }
        }
    }
}

fn soft_value(data: &Dataset, q: &Mat<f64>, s: usize, alpha: f64) -> f64 {
    let acts: Vec<usize> = (0..N_ACTIONS).filter(|&a| data.seen(s, a)).collect();
    if acts.is_empty() {
        return 0.0;
    }
    let m = acts.iter().map(|&a| q[(s, a)]).fold(f64::MIN, f64::max);
    let sum: f64 = acts.iter().map(|&a| ((q[(s, a)] - m) / alpha).exp()).sum();
    m + alpha * sum.ln()
}

/// Soft policy over dataset actions (uniform on states without data).
fn soft_policy(data: &Dataset, q: &Mat<f64>, alpha: f64) -> Policy {
    let s_n = data.n_states;
    let mut pi = Mat::from_fn(s_n, N_ACTIONS, |_, _| 1.0 / N_ACTIONS as f64);
    for &s in &data.states {
        let v = soft_value(data, q, s, alpha);
        for a in 0..N_ACTIONS {
            pi[(s, a)] = if data.seen(s, a) {
                ((q[(s, a)] - v) / alpha).exp()
            } else {
                0.0
            };
        }
        let z: f64 = (0..N_ACTIONS).map(|a| pi[(s, a)]).sum();
        for a in 0..N_ACTIONS {
            pi[(s, a)] /= z;
        }
    }
    pi
}

/// Discriminator loss on all cells: `logits` is `S x K`, `weights[s][z] = p(z) d_z(s)`.
/// Returns `(sum_{s,z} w * -log softmax, dL/dlogits)`.
pub fn disc_loss<T: crate::nn::Scalar>(
    logits: faer::MatRef<'_, T>,
    weights: faer::MatRef<'_, T>,
) -> (T, Mat<T>) {
    // soft_cross_entropy averages over rows; rescale to a sum (an expectation under the
    // weights, which sum to 1).
    let n = T::from_f64(logits.nrows() as f64);
    let (l, mut g) = loss::soft_cross_entropy(logits, weights);
    for j in 0..g.ncols() {
        for i in 0..g.nrows() {
            g[(i, j)] *= n;
        }
    }
    (l * n, g)
}

impl Learner for Diayn {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let p = &self.params;
        let data = ctx.data;
        let s_n = data.n_states;
        let k = p.n_skills;
        let log_p = -(k as f64).ln();
        let mut disc: Mlp<f32> =
            MlpBuilder::new(&[s_n, p.hidden, k]).build(derive_seed(ctx.seed, "diayn/disc"));
        let mut opt = Adam::for_mlp(&disc, p.lr);
        let cells = all_cells(s_n);
        let mut qs: Vec<Mat<f64>> = (0..k).map(|_| Mat::zeros(s_n, N_ACTIONS)).collect();
        let mut log_q = Mat::<f64>::zeros(s_n, k);
        let mut pis: Vec<Policy> = Vec::new();
        let mut occ: Vec<Vec<f64>> = Vec::new();
        for _round in 0..p.rounds {
            log_q = loss::log_softmax_rows(to_f64(&disc.predict_one_hot(&cells)).as_ref());
            pis.clear();
            occ.clear();
            for (z, q) in qs.iter_mut().enumerate() {
                let r: Vec<f64> = (0..s_n).map(|s| log_q[(s, z)] - log_p).collect();
                soft_q(data, q, &r, p.alpha, ctx.gamma, p.sweeps);
                let pi = soft_policy(data, q, p.alpha);
                occ.push(occupancy(data, &pi, p.horizon));
                pis.push(pi);
            }
            let w = Mat::<f32>::from_fn(s_n, k, |s, z| (occ[z][s] / k as f64) as f32);
            for _ in 0..p.disc_steps {
                disc.zero_grad();
                let logits = disc.forward_one_hot(&cells).to_owned();
                let (l, g) = disc_loss(logits.as_ref(), w.as_ref());
                if !l.is_finite() {
                    return Err(Error::Failed("diayn: discriminator loss diverged".into()));
                }
                disc.backward_params(g.as_ref());
                opt.step(&mut disc);
            }
        }
        // Final policies against the final discriminator.
        log_q = {
            let _ = log_q;
            loss::log_softmax_rows(to_f64(&disc.predict_one_hot(&cells)).as_ref())
        };
        pis.clear();
        occ.clear();
        let mut modes = Vec::new();
        let mut measures = Vec::new();
        for (z, q) in qs.iter_mut().enumerate() {
            let r: Vec<f64> = (0..s_n).map(|s| log_q[(s, z)] - log_p).collect();
            soft_q(data, q, &r, p.alpha, ctx.gamma, p.sweeps);
            let pi = soft_policy(data, q, p.alpha);
            occ.push(occupancy(data, &pi, p.horizon));
            pis.push(pi);
            let masked = Mat::from_fn(s_n, N_ACTIONS, |s, a| {
                if data.seen(s, a) {
                    q[(s, a)]
                } else {
                    f64::NEG_INFINITY
                }
            });
            let mode = policy::greedy(&masked);
            measures.push(empirical_measure(data, &mode, ctx.gamma));
            modes.push(mode);
        }
        Ok(Box::new(DiaynModel {
            log_q,
            soft_policies: pis,
            mode_policies: modes,
            measures,
            occupancy: occ,
            states: data.states.clone(),
        }))
    }
}

impl DiaynModel {
    pub fn n_skills(&self) -> usize {
        self.log_q.ncols()
    }
    /// `sum_z p(z) sum_s d_z(s) 1[argmax q(.|s) = z]`.
    pub fn disc_accuracy(&self) -> f64 {
        let k = self.n_skills();
        let mut acc = 0.0;
        for (z, d) in self.occupancy.iter().enumerate() {
            for &s in &self.states {
                let best = policy::argmax((0..k).map(|j| self.log_q[(s, j)]));
                if best == z {
                    acc += d[s] / k as f64;
                }
            }
        }
        acc
    }
    /// Number of distinct cells among the skills' most-visited cells.
    pub fn distinct_modes(&self) -> usize {
        let mut modes: Vec<usize> = self
            .occupancy
            .iter()
            .map(|d| policy::argmax(d.iter().copied()))
            .collect();
        modes.sort();
        modes.dedup();
        modes.len()
    }
    /// Estimated return `J_z` of each skill's mode policy on reward `r`.
    pub fn skill_returns(&self, r: &[f64]) -> Vec<f64> {
        self.measures
            .iter()
            .zip(&self.mode_policies)
            .map(|(m, pi)| {
                let q = m * Mat::from_fn(r.len(), 1, |i, _| r[i]);
                let tot: f64 = self
                    .states
                    .iter()
                    .map(|&s| {
                        (0..N_ACTIONS)
                            .map(|a| pi[(s, a)] * q[(s * N_ACTIONS + a, 0)])
                            .sum::<f64>()
                    })
                    .sum();
                tot / self.states.len() as f64
            })
            .collect()
    }
}

capabilities! {
    DiaynModel: native, features, policy_set;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![
            ("disc_accuracy".into(), self.disc_accuracy()),
            ("distinct_modes".into(), self.distinct_modes() as f64),
        ]
    }
}

impl StateFeatures for DiaynModel {
    fn phi(&self) -> &Mat<f64> {
        &self.log_q
    }
}

impl Prepared for DiaynModel {
    fn infer(&self, task: &Task, _ctx: &Context) -> Result<Inferred> {
        let j = self.skill_returns(&task.reward);
        let z = policy::argmax(j.iter().copied());
        Ok(Inferred::new(self.mode_policies[z].clone(), 0).with_measure(self.measures[z].clone()))
    }
}

/// The skills' mode policies with their empirical measures (the set `native` searches).
impl crate::contract::PolicySet for DiaynModel {
    fn members(
        &self,
        _task: &Task,
        _ctx: &Context,
        _sampled_latents: usize,
    ) -> Result<Vec<crate::contract::SetMember>> {
        Ok(self
            .mode_policies
            .iter()
            .zip(&self.measures)
            .map(|(p, m)| crate::contract::SetMember {
                policy: p.clone(),
                measure: m.clone(),
            })
            .collect())
    }
}
