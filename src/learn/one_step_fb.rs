//! One-step FB: the forward-backward representation of the *behaviour* policy, then one greedy
//! improvement step (Zheng, Jayanth & Eysenbach 2026, arXiv 2602.11399). Not a row of the
//! paper: it is FB with the policy fixed, so its Bellman operator is a `gamma`-contraction and
//! the fit converges where FB's does not; `results/beyond.md` reports it.
//!
//! # Model
//!
//! * `F(s, a)`: an MLP over `onehot(s)` (the "ntanh" input block of `fb`, zero output layer)
//!   with `A * d` outputs, `F(s, a) in R^d`. No latent input: one policy, one measure.
//! * `B(s+)`: an MLP over `onehot(s+)`, rescaled to norm `sqrt(d)` (as `fb`).
//!
//! # Loss (a sweep over the dataset's rows)
//!
//! Rows `r = (s, a)` of the table (every dataset state, every action, when the dataset is
//! state-complete: [`crate::data::Dataset::is_state_complete`]; else one row per dataset
//! transition, duplicates kept), columns the cells `s+` that occur with the dataset's
//! next-state marginal `rho`, `next_r` the cell row `r` leads to:
//!
//! `M[r, j] = F(s_r, a_r)^T B(s+_j)`,
//! `T[r, j] = sum_a' beta(a' | next_r) Fbar(next_r, a')^T Bbar(s+_j)` (target networks, the
//! behaviour policy's next action averaged: `beta` the dataset's action counts at the cell,
//! uniform at a cell without seen actions; on the full dataset every action once, uniform),
//!
//! `L = 0.5 (1/n) sum_{r, j} rho_j (M - gamma T)^2 - (1 - gamma) (1/n) sum_r M[r, next_r]
//!      + ortho_coef L_ortho(B)`,
//!
//! the one-head form of `fb`'s sweep loss ([`crate::numerics::measure_loss::sweep_loss`]) with the
//! greedy target replaced by the behaviour's. Its fixed point (`fb`'s derivation with `pi` the
//! behaviour) is `F^T B rho = (1 - gamma) M^beta`, so the predicted behaviour measure is
//! `M_hat(s, a, s+) = rho(s+) F(s, a)^T B(s+) / (1 - gamma)` (the [measure convention](crate::exact#measure-convention), rows
//! summing to about `1/(1 - gamma)`), checked against the exact `M^unif` in
//! `tests/one_step_fb.rs`. Adam, Polyak targets (`tau`); the gradients are those of `fb`'s
//! gradchecked sweep and orthonormality losses.
//!
//! # Inference
//!
//! `z = sum_s rho(s) r(s) B(s)`, `Q(s, a) = F(s, a)^T z` (`= (1 - gamma) M_hat r`, a positive
//! multiple), the greedy policy: one policy-improvement step over the behaviour. 0 trainable
//! parameters. The acting policy's own measure is not predicted (only the behaviour's), so no
//! SM error is reported. `B` is exposed as state features (so `sf` and `rl` run on it).
//!
//! # Ceiling (an exact-learning limit)
//!
//! The same step on the best rank-`d` approximation of the exact behaviour measure `M^unif` at
//! the training discount, in the norm the loss weights by `rho`
//! ([`crate::ceiling::rank_limited_measure`]): what a converged fit of this representation acts
//! with. The limit at unbounded rank is the "1-step (exact)" row (greedy on `M^unif r`).
//! Snapshots at ten evenly spaced steps feed its learning curve
//! (`results/figures/curves_one_step_fb.svg`, from the Beyond table's records).
//!
//! # Deviations from the reference
//!
//! * The reference trains on sampled transitions with the dataset's actions as the
//!   behaviour's; here the behaviour's next action is averaged exactly over the dataset's
//!   action counts, and every step is a full sweep over the rows (the `[data] batch` regime
//!   does not apply).
//! * Unseen pairs: no row; `F` there is the network's extrapolation, and the greedy step may
//!   pick an unseen action (overestimation is a finding, not corrected). A cell reached but
//!   never left is followed by the uniform behaviour on the extrapolated `F`.
//! * Steps and learning rate are `fb`'s defaults; the width is 128, not `fb`'s 192 (see
//!   [`OneStepFbParams`]).
//!
//! # Measured (held-out seed 7, every committed task, scored at 0.99)
//!
//! Accuracies: `cargo run --release --example tune_sm -- one-step-fb 7 [one-step-fb.d=68]`.
//! Behaviour-measure errors: `behaviour_measure()` against `exact::successor_measure` of the
//! uniform policy (the comparison of `tests/one_step_fb.rs`), measured once with a probe.
//!
//! `d = 50` (the default, the paper's FB dimension): behaviour-measure error 0.081,
//! 0.799 goal / 0.948 RNI; `d = 68` (the rank of `M^unif`, one column per
//! free cell): error 0.058, 0.992 / 0.951; `d = 100`: 0.057, 0.992 / 0.951 — the exact
//! one-step limit at unbounded rank (0.992 / 0.953). Greedy on the best rank-50
//! approximation of `M^unif` (the ceiling) scores 0.971 / 0.953 on the committed suites
//! (`examples/ceiling_probe.rs`), so at `d = 50` rank explains at most 0.02 of the goal gap:
//! the rest is the training of the rank-50 fit (`--set one-step-fb.d=68` closes it). At
//! `gamma = 0.5` the fit reaches the exact measure within 600 steps at `d = 68` (error 0.0007)
//! and plateaus at 0.37 at `d = 50` (the rank limit; `tests/one_step_fb.rs`). `ortho_coef` 0
//! vs 0.01 and width 256 vs 128: within 0.01 (seed 3 at 0.5; no effect on the limit).

use crate::contract::{
    Context, Inferred, Learner, Prepared, Representation, StateFeatures, capabilities,
};
use crate::data::StateTable;
use crate::env::N_ACTIONS;
use crate::error::Result;
use crate::exact;
use crate::numerics::cells::{onehot, to_f64};
use crate::numerics::fb_core::next_state_marginal;
use crate::numerics::forward::{backward_net, ln_tanh_mlp};
use crate::numerics::measure_loss::{
    b_output_grad, b_rows, normalise_rows, ortho_loss, sweep_loss,
};
use crate::numerics::td::{Nets, TdConfig, curve_steps, train};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy::{self, Policy};
use crate::rng::rng;
use crate::tasks::Task;
use faer::Mat;
use rand::RngExt;

/// One-step FB hyper-parameters. Defaults `fb`'s, except `hidden = 128` (`fb`'s is 192; the
/// measurements in the module doc are at 128): `d = 50`, `layers = 2`,
/// `steps = 3000`, `lr = 1e-3`, `tau = 0.1`, `ortho_coef = 0.01`; `train_gamma = "none"`
/// (the lab's discount: the one-step policy is greedy on `Q^beta` at the scoring discount).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OneStepFbParams {
    pub d: usize,
    pub hidden: usize,
    pub layers: usize,
    pub steps: usize,
    pub lr: f64,
    pub tau: f64,
    pub ortho_coef: f64,
    /// The discount of the TD phase (`None`: the lab's scoring discount).
    #[serde(with = "crate::profile::opt")]
    pub train_gamma: Option<f64>,
}

impl Default for OneStepFbParams {
    fn default() -> Self {
        OneStepFbParams {
            d: 50,
            hidden: 128,
            layers: 2,
            steps: 3000,
            lr: 1e-3,
            tau: 0.1,
            ortho_coef: 0.01,
            train_gamma: None,
        }
    }
}

/// The one-step FB learner, built only through [`crate::profile::FromParams::new`].
pub struct OneStepFbLearner {
    params: OneStepFbParams,
}

impl crate::profile::FromParams for OneStepFbLearner {
    type Params = OneStepFbParams;
    fn from_checked(params: OneStepFbParams) -> Self {
        OneStepFbLearner { params }
    }
}

impl ParamGuard for OneStepFbParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("d", self.d)?;
        check::count("hidden", self.hidden)?;
        check::count("layers", self.layers)?;
        check::count("steps", self.steps)?;
        check::lr(self.lr, None)?;
        check::step("tau", self.tau)?;
        check::non_negative("ortho_coef", self.ortho_coef)?;
        check::train_gamma(self.train_gamma)
    }
}

/// The trained representation: `F` of every (cell, action), normalised `B` of every cell.
pub struct OneStepFbRep {
    /// `(S * A) x d`, row `s * A + a`.
    pub f: Mat<f64>,
    /// `S x d`.
    pub b: Mat<f64>,
    /// The dataset's next-state marginal.
    pub rho: Vec<f64>,
    /// The discount the representation was trained with.
    pub gamma: f64,
    pub final_loss: f64,
    /// Snapshots during training ([`curve_steps`]), for the learning curve.
    pub checkpoints: Vec<(usize, OneStepFbRep)>,
}

impl OneStepFbRep {
    /// `z = sum_s rho(s) r(s) B(s)`.
    pub fn z_of(&self, r: &[f64]) -> Vec<f64> {
        (0..self.b.ncols())
            .map(|t| {
                (0..r.len())
                    .map(|s| self.rho[s] * r[s] * self.b[(s, t)])
                    .sum()
            })
            .collect()
    }
    /// `Q(s, a) = F(s, a)^T z` as an `S x A` matrix.
    pub fn q(&self, z: &[f64]) -> Mat<f64> {
        let n = self.b.nrows();
        Mat::from_fn(n, N_ACTIONS, |s, a| {
            (0..z.len())
                .map(|t| self.f[(s * N_ACTIONS + a, t)] * z[t])
                .sum()
        })
    }
    /// The predicted measure of the behaviour policy, `rho(s+) F^T B(s+) / (1 - gamma)`
    /// (`(S*A) x S`, the [measure convention](crate::exact#measure-convention), at [`OneStepFbRep::gamma`]).
    pub fn behaviour_measure(&self) -> Mat<f64> {
        let fb = &self.f * self.b.transpose();
        let c = 1.0 / (1.0 - self.gamma);
        Mat::from_fn(fb.nrows(), fb.ncols(), |r, s| c * self.rho[s] * fb[(r, s)])
    }
}

impl Learner for OneStepFbLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(self.fit(ctx)?))
    }
}

impl OneStepFbLearner {
    /// Trains on the sweep's rows ([`Rows`]) and returns the concrete representation.
    pub fn fit(&self, ctx: &Context) -> Result<OneStepFbRep> {
        let p = &self.params;
        let n_states = ctx.data.n_states;
        let rows = Rows::new(ctx.data);
        let mut rng = rng(ctx.seed, "one-step-fb/train");
        let fnet = ln_tanh_mlp(n_states, p.hidden, p.layers, N_ACTIONS * p.d, rng.random());
        let bnet = backward_net(n_states, p.hidden, p.layers, p.d, rng.random());
        let mut nets = Nets::new(vec![fnet, bnet], p.lr);
        let step = OneStep {
            x: onehot(&rows.table.free, n_states),
            rows,
            n_states,
            d: p.d,
            gamma: p.train_gamma.unwrap_or(ctx.gamma),
            ortho_coef: p.ortho_coef,
            rho: next_state_marginal(ctx.data),
        };
        let cfg = TdConfig {
            family: "one-step-fb",
            steps: p.steps,
            lr: p.lr,
            lr_final: None,
            tau: p.tau,
        };
        let mut checkpoints = Vec::new();
        let last = train(
            &cfg,
            &mut nets,
            &curve_steps(p.steps),
            |nets| step.loss(nets),
            |s, nets, loss| checkpoints.push((s, step.snapshot(nets, loss))),
        )?;
        let mut rep = step.snapshot(&nets, last);
        rep.checkpoints = checkpoints;
        Ok(rep)
    }
}

/// What a one-step FB step reads besides the networks: the rows, their one-hot cells `x`,
/// the sizes, the training discount, the orthonormality weight and the dataset's next-state
/// marginal over every cell.
struct OneStep {
    rows: Rows,
    x: Mat<f32>,
    n_states: usize,
    d: usize,
    gamma: f64,
    ortho_coef: f64,
    rho: Vec<f64>,
}

impl OneStep {
    /// The loss (module doc) over every row and its gradients at F's and B's outputs.
    fn loss(&self, nets: &mut Nets) -> Result<(f64, Vec<Mat<f32>>)> {
        let (rows, table, d) = (&self.rows, &self.rows.table, self.d);
        let n_rows = rows.len();
        let fbar = rows.behaviour_next(&nets.target[0].predict(self.x.as_ref()), d);
        let bt = b_rows(&nets.target[1], &table.free);
        let target = &fbar * bt.transpose();
        let out = nets.online[0].forward(self.x.as_ref());
        let fo = Mat::from_fn(n_rows, d, |r, t| {
            let (i, a) = rows.at(r);
            out[(i, a * d + t)] as f64
        });
        let by = to_f64(&nets.online[1].forward(self.x.as_ref()));
        let bo = normalise_rows(&by);
        let (mut loss, dfs, mut db) = sweep_loss(
            &[&fo],
            &bo,
            &target,
            &table.rho,
            &table.next,
            self.gamma,
            1.0 - self.gamma,
        );
        if self.ortho_coef > 0.0 {
            let (lo, dbo) = ortho_loss(&bo, &table.rho, self.ortho_coef);
            loss += lo;
            db += dbo;
        }
        let gf = rows.scatter(&dfs[0], table.len(), d);
        Ok((loss, vec![gf, b_output_grad(&by, &db)]))
    }

    /// The representation the networks give now: `F` of every (cell, action), normalised `B`.
    fn snapshot(&self, nets: &Nets, final_loss: f64) -> OneStepFbRep {
        let (n_states, d) = (self.n_states, self.d);
        let all: Vec<usize> = (0..n_states).collect();
        let fo = nets.online[0].predict(onehot(&all, n_states).as_ref());
        let f = Mat::from_fn(n_states * N_ACTIONS, d, |r, t| {
            fo[(r / N_ACTIONS, (r % N_ACTIONS) * d + t)] as f64
        });
        OneStepFbRep {
            f,
            b: b_rows(&nets.online[1], &all),
            rho: self.rho.clone(),
            gamma: self.gamma,
            final_loss,
            checkpoints: Vec::new(),
        }
    }
}

/// The rows of the sweep: the state-major table of a state-complete dataset (row
/// `r = i * A + a`), else one row per dataset transition (duplicates kept), with `table.free`
/// the cells that occur (sources and successors), `table.next[r]` the index of row `r`'s
/// successor and `table.rho` the next-state marginal. `behaviour[j]` is the behaviour's action
/// distribution at cell `j` when it is not uniform over every action (the dataset's action
/// counts at a cell with seen actions; uniform at a cell without).
struct Rows {
    table: StateTable,
    /// Per row, (cell index, action); empty for the state-major table.
    pairs: Vec<(usize, usize)>,
    behaviour: Vec<Option<[f64; N_ACTIONS]>>,
}

impl Rows {
    fn new(data: &crate::data::Dataset) -> Rows {
        let behaviour_at = |s: usize| {
            let n: [usize; N_ACTIONS] = std::array::from_fn(|a| data.n(s, a));
            let tot: usize = n.iter().sum();
            (tot > 0 && n.iter().any(|&c| c != n[0]))
                .then(|| std::array::from_fn(|a| n[a] as f64 / tot as f64))
        };
        if let Some(table) = StateTable::try_new(data) {
            let behaviour = table.free.iter().map(|&s| behaviour_at(s)).collect();
            return Rows {
                table,
                pairs: Vec::new(),
                behaviour,
            };
        }
        let mut free: Vec<usize> = data
            .transitions
            .iter()
            .flat_map(|t| [t.s, t.next])
            .collect();
        free.sort_unstable();
        free.dedup();
        let mut index = vec![usize::MAX; data.n_states];
        for (i, &s) in free.iter().enumerate() {
            index[s] = i;
        }
        let pairs = data.transitions.iter().map(|t| (index[t.s], t.a)).collect();
        let next = data.transitions.iter().map(|t| index[t.next]).collect();
        let marginal = next_state_marginal(data);
        let rho = free.iter().map(|&s| marginal[s]).collect();
        let behaviour = free.iter().map(|&s| behaviour_at(s)).collect();
        Rows {
            table: StateTable { free, next, rho },
            pairs,
            behaviour,
        }
    }
    fn len(&self) -> usize {
        self.table.next.len()
    }
    /// Per row, the behaviour's next-action average of the target `F` (output `ft` over the
    /// cells) at the row's next cell: `sum_a' beta(a' | next_r) Fbar(next_r, a')`.
    fn behaviour_next(&self, ft: &Mat<f32>, d: usize) -> Mat<f64> {
        Mat::from_fn(self.len(), d, |r, t| {
            let j = self.table.next[r];
            match &self.behaviour[j] {
                None => {
                    (0..N_ACTIONS)
                        .map(|a| ft[(j, a * d + t)] as f64)
                        .sum::<f64>()
                        / N_ACTIONS as f64
                }
                Some(w) => (0..N_ACTIONS)
                    .map(|a| w[a] * ft[(j, a * d + t)] as f64)
                    .sum::<f64>(),
            }
        })
    }
    /// (cell index, action) of row `r`.
    fn at(&self, r: usize) -> (usize, usize) {
        if self.pairs.is_empty() {
            (r / N_ACTIONS, r % N_ACTIONS)
        } else {
            self.pairs[r]
        }
    }
    /// The gradient of the F network's output (`cells x A d`) from the per-row gradient.
    fn scatter(&self, df: &Mat<f64>, nf: usize, d: usize) -> Mat<f32> {
        if self.pairs.is_empty() {
            return Mat::<f32>::from_fn(nf, N_ACTIONS * d, |i, c| {
                df[(i * N_ACTIONS + c / d, c % d)] as f32
            });
        }
        let mut g = Mat::<f32>::zeros(nf, N_ACTIONS * d);
        for (r, &(i, a)) in self.pairs.iter().enumerate() {
            for t in 0..d {
                g[(i, a * d + t)] += df[(r, t)] as f32;
            }
        }
        g
    }
}

capabilities! {
    OneStepFbRep: native, features;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![("final_loss".into(), self.final_loss)]
    }
}

impl StateFeatures for OneStepFbRep {
    fn phi(&self) -> &Mat<f64> {
        &self.b
    }
}

impl Prepared for OneStepFbRep {
    fn infer(&self, task: &Task, _ctx: &Context) -> Result<Inferred> {
        let q = self.q(&self.z_of(&task.reward));
        Ok(Inferred::new(policy::greedy(&q), 0))
    }
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        self.checkpoints
            .iter()
            .map(|(s, r)| (*s, Box::new(r) as Box<dyn Prepared + '_>))
            .collect()
    }
    /// Greedy (uniform over ties) on `Q = M_d r`, `M_d` the best rank-`d` approximation of the
    /// exact behaviour measure at the training discount in the loss's `rho`-weighted norm
    /// ([`crate::ceiling::rank_limited_measure`]).
    fn ceiling(&self, task: &Task, ctx: &Context, _inferred: &Inferred) -> Option<Result<Policy>> {
        Some(
            exact::successor_measure(ctx.env, &policy::uniform(ctx.env), self.gamma)
                .and_then(|m| {
                    crate::ceiling::rank_limited_measure(ctx.env, &m, &self.rho, self.b.ncols())
                })
                .map(|m| crate::ceiling::q_set_policy(&exact::q_from_measure(&m, &task.reward))),
        )
    }
}
