//! `sf`: successor features over any representation's state features (X+SF in the paper;
//! HILP and CSF use this phase as their own). Needs `Caps::FEATURES`.
//!
//! # Reward-free preparation (once per representation)
//!
//! Features `phi` (S x d) are whitened over the dataset's states (`phi V L^{-1/2}` from
//! `E[phi phi^T] = V L V^T`; `SfParams::whiten`, measured there) and rescaled by one constant
//! so that `mean_{s in data} ||phi(s)||^2 = 1`. Both are invertible maps of the span, so the
//! projected reward, the ceiling and the optimal policies do not depend on them. The cumulant `c(s, s')` is the one the
//! representation declares ([`crate::contract::StateFeatures::cumulant`], overridable by
//! `SfParams::cumulant`): `phi(s')` ([`Cumulant::Next`], the default: FB, HILP, PVF, PSM, ACRO,
//! WM, DIAYN) or `phi(s') - phi(s)` ([`Cumulant::Difference`], CSF's paper). A two-headed network
//! `psi_k(s, a, z)` (the FB forward network [`crate::numerics::forward::ForwardNet`], input
//! `[onehot(s), z / sqrt(d)]`, zero-initialised output) is trained with the TD loss of
//! successor features, in `(1 - gamma)`-normalised units, for the greedy policies
//! `pi_z(s) = argmax_a min_k psi_k(s, a, z)^T z`:
//!
//! `L = 0.5 sum_k mean_i || psi_k(s_i, a_i, z_i) - y_i ||^2`,
//! `y_i = (1 - gamma) c(s_i, s'_i) + gamma psibar_{k*}(s'_i, a*_i, z_i)`,
//!
//! with `(a*_i, k*)` the greedy action of the target network and the head attaining the min
//! there (Polyak targets, `tau`). Its fixed point is `psi^{pi_z}(s, a) = (1 - gamma) sum_t
//! gamma^t E[c(s_t, s_{t+1}) | s_0 = s, a_0 = a]`; [`SfPrepared::successor_features`] divides by
//! `1 - gamma`, giving the units of the [measure convention](crate::exact#measure-convention) (`s_{t+1}` counted from `t = 0`: with one-hot `phi` and
//! cumulant `phi(s')`, `psi = M^{pi_z} phi`, exact FB with `B` fixed to `phi`). The gradient
//! is gradchecked in `tests/sm_families.rs`.
//!
//! Latents `z_i`: uniform on the sphere of radius `sqrt(d)`, or, for a `mix_ratio` fraction of
//! the batch, the (renormalised) least-squares latent of a goal task `r = e_g` for a random
//! dataset state `g` (the latents inference will produce for goal tasks; FB's analogue is
//! `B(g)`). Full batch over the dataset when `batch >= |D|`.
//!
//! # Inference
//!
//! `z = argmin_z sum_{(s,a,s') in D} (c(s, s')^T z - r(s'))^2` (minimum-norm least squares by a
//! thin SVD over the dataset transitions, i.e. over arrival states weighted by `rho`), rescaled
//! to norm `sqrt(d)` for the network's input (positive scaling does not change the greedy
//! policy); policy `pi_z`. 0 trainable parameters. No predicted measure (successor features
//! predict `psi`, not `M`).
//!
//! HILP allows either cumulant and keeps the default `Next` (measured better or equal with
//! `examples/tune_sm.rs`); CSF declares `Difference`, its paper's cumulant.
//!
//! With `Cumulant::Difference` a state reward `r(s')` is fitted by `(phi(s') - phi(s))^T z`, a
//! potential-shaped reward; the fit is exact only for rewards of that form (the self-loop rows
//! `s' = s` have zero features).
//!
//! # Deviations
//!
//! * HILP's and CSF's papers train `psi` with IQL-style / online objectives over their own
//!   policies; here every representation shares this one-step TD learner (the paper's X+SF).
//! * The goal-task latents in the prior are ours (see above); sizes and budgets are ours (see
//!   the profile); `(1 - gamma)` normalisation only rescales `psi`.
//! * The TD phase trains at `train_gamma = 0.95` (the paper gives no discount; scoring stays at
//!   0.99; the policies optimal at 0.95 are optimal at 0.99 on 100% / 99.97% of the goal / RNI
//!   (task, state) pairs, `tests/fb_sf.rs`) with state-major sweeps (`sweep_latents = K`): `K`
//!   latents per step, each over every free state and all five action heads, the target from
//!   the same forward pass at the table's successor (whose target side reads only the greedy
//!   blocks, [`crate::numerics::forward::Heads::greedy_targets`]); legal because the dataset
//!   covers every transition. See [`SfParams`] for the measurements behind both.
//! * The values of `psi` converge more slowly than its greedy policy (`O(1/(1-gamma))` target
//!   iterations over every `(s, a, z)`); `tests/fb_sf.rs` checks `psi = M phi` at `gamma = 0.5`.
//!
//! # Unseen pairs and the training regime
//!
//! As FB: sweeps only on a state-complete dataset under the full-batch regime, else batches
//! of dataset transitions (the regime's minibatch size when set); the least squares of `z`
//! and the TD rows use the dataset's transitions only, and the greedy bootstrap ranges over
//! every action.
//!
//! # Ceiling and curves
//!
//! The ceiling ([`crate::ceiling::projected_reward_policy`]) is the optimal policy of the
//! projected reward `phi z` at the discount the phase trains at (`train_gamma`): what this
//! phase acts with once its TD fixed point is reached; scored at the lab's discount. An
//! exact-learning limit, not a bound (accuracy is not monotone in the fit). Snapshots at ten evenly spaced steps feed
//! `results/figures/curves_sf.svg`.

use super::{Inference, Prepared};
use crate::contract::Inferred;
use crate::contract::{Context, Cumulant, Representation};
use crate::data::Dataset;
use crate::data::StateTable;
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::Mlp;
use crate::numerics::forward::{ForwardInput, ForwardNet, Heads, to_sphere};
use crate::numerics::linalg::{col_slice as col, col_slice_mut as col_mut, pinv_solve};
use crate::numerics::td::{Batches, Nets, TdConfig, curve_steps, train};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy::Policy;
use crate::rng::{rng, sphere_rejecting};
use crate::tasks::Task;
use faer::Mat;
use rand::RngExt;
use rand::rngs::StdRng;

/// `sf` hyper-parameters. Defaults: `hidden = 128`, `layers = 2`, `batch = 512` (>= the
/// dataset's 340 transitions: full batch when not sweeping), `steps = 2000`, `lr = 1e-3`,
/// `lr_final = None`, `tau = 0.1`, `mix_ratio = 0.1`, `train_gamma = 0.95`,
/// `sweep_latents = 5`, `cumulant = None` (the representation's), `whiten = true`.
///
/// `train_gamma`, the sweeps and `whiten` were chosen on held-out training seeds with
/// `examples/tune_sm.rs` (`results/tuning.md`); `results/ablations.md` (`urlab ablate`)
/// measures each on and off on the table seeds. Whitening matters for learned features that
/// are badly conditioned (a few directions dominate `E[phi phi^T]`, so the sphere prior over
/// `z` and the TD targets weight them unevenly: HILP, ACRO, CSF, WM); PVF's and PSM's are close
/// to white already, and whitening only rotates them.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SfParams {
    pub hidden: usize,
    pub layers: usize,
    pub batch: usize,
    pub steps: usize,
    pub lr: f64,
    pub tau: f64,
    pub mix_ratio: f64,
    /// Cosine decay of the learning rate from `lr` to `lr_final` (`None`: constant).
    #[serde(with = "crate::profile::opt")]
    pub lr_final: Option<f64>,
    /// The discount of the TD phase (`None`: the lab's scoring discount).
    #[serde(with = "crate::profile::opt")]
    pub train_gamma: Option<f64>,
    /// State-major full sweeps: `K` latents per step over every free state and all five
    /// action heads (`0`: batches of dataset transitions, one latent per row).
    pub sweep_latents: usize,
    /// Overrides the representation's declared cumulant (`None`: use
    /// `StateFeatures::cumulant`).
    #[serde(with = "crate::profile::opt")]
    pub cumulant: Option<Cumulant>,
    /// Whiten the features over the dataset's states before training (`phi V L^{-1/2}` from
    /// `E[phi phi^T] = V L V^T`, directions with `L` below `1e-10` of the largest dropped). An
    /// invertible map of the span: the projected reward, the ceiling and the optimal policies
    /// are unchanged; only the conditioning of the TD problem changes.
    pub whiten: bool,
}

impl Default for SfParams {
    fn default() -> Self {
        SfParams {
            hidden: 128,
            layers: 2,
            batch: 512,
            steps: 2000,
            lr: 1e-3,
            tau: 0.1,
            mix_ratio: 0.1,
            lr_final: None,
            train_gamma: Some(0.95),
            sweep_latents: 5,
            cumulant: None,
            whiten: true,
        }
    }
}

impl ParamGuard for SfParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("hidden", self.hidden)?;
        check::count("layers", self.layers)?;
        check::count("batch", self.batch)?;
        check::count("steps", self.steps)?;
        check::lr(self.lr, self.lr_final)?;
        check::train_gamma(self.train_gamma)?;
        check::step("tau", self.tau)?;
        check::unit_interval("mix_ratio", self.mix_ratio)
    }
}

/// The `sf` phase.
pub struct Sf {
    params: SfParams,
}

impl crate::profile::FromParams for Sf {
    type Params = SfParams;
    fn from_checked(params: SfParams) -> Self {
        Sf { params }
    }
}

/// Successor features trained over frozen features.
#[derive(Clone)]
pub struct SfPrepared {
    pub psi: ForwardNet,
    /// Rescaled features, `S x d`.
    pub phi: Mat<f64>,
    /// Cumulant rows over the dataset transitions (`|D| x d`), the regression design.
    pub design: Mat<f64>,
    pub cumulant: Cumulant,
    /// The discount the successor features were trained at.
    pub gamma: f64,
    next_states: Vec<usize>,
    /// Snapshots during training ([`crate::numerics::td::curve_steps`]), for learning curves.
    pub checkpoints: Vec<(usize, SfPrepared)>,
}

/// The TD loss (module doc) and its gradient with respect to both heads' `psi` rows, given
/// the regression targets `y_i = (1 - gamma) c(s_i, s'_i) + gamma psibar_i` (module doc).
pub fn sf_td_loss(psi: [&Mat<f64>; 2], y: &Mat<f64>) -> (f64, [Mat<f64>; 2]) {
    let n = y.nrows() as f64;
    let mut loss = 0.0;
    let grads = std::array::from_fn(|k| {
        Mat::from_fn(y.nrows(), y.ncols(), |i, t| {
            let r = psi[k][(i, t)] - y[(i, t)];
            r / n
        })
    });
    for p in psi {
        for i in 0..y.nrows() {
            for t in 0..y.ncols() {
                let r = p[(i, t)] - y[(i, t)];
                loss += 0.5 * r * r / n;
            }
        }
    }
    (loss, grads)
}

/// Least-squares `z` of `r` on `phi` over `states` (minimum norm).
pub fn regress(phi: &Mat<f64>, states: &[usize], r: &[f64]) -> Result<Vec<f64>> {
    let d = phi.ncols();
    let a = Mat::from_fn(states.len(), d, |i, t| phi[(states[i], t)]);
    let b = Mat::from_fn(states.len(), 1, |i, _| r[states[i]]);
    let z = pinv_solve(&a, &b, 1e-10)?;
    Ok((0..d).map(|t| z[(t, 0)]).collect())
}

/// The regression design of a cumulant over the dataset transitions: row `i` is
/// `phi(s'_i)` ([`Cumulant::Next`]) or `phi(s'_i) - phi(s_i)` ([`Cumulant::Difference`]).
pub fn cumulant_rows(phi: &Mat<f64>, data: &Dataset, cumulant: Cumulant) -> Mat<f64> {
    let d = phi.ncols();
    Mat::from_fn(data.len(), d, |i, t| {
        let tr = data.transitions[i];
        match cumulant {
            Cumulant::Next => phi[(tr.next, t)],
            Cumulant::Difference => phi[(tr.next, t)] - phi[(tr.s, t)],
        }
    })
}

/// The whitened features `phi W`, `W = V_k L_k^{-1/2}` from the second moment over `states`,
/// `E[phi phi^T] = V L V^T`, `k` the directions with `L > 1e-10 max L` (so `phi W` has `k`
/// columns), then rescaled so that the mean squared row norm over `states` is 1 (the
/// convention of the unwhitened features). The symmetric form `V L^{-1/2} V^T` is an
/// alternative of the same span (not better on average on held-out seeds).
fn whiten(phi: &Mat<f64>, states: &[usize]) -> Result<Mat<f64>> {
    let (n, d) = (states.len() as f64, phi.ncols());
    let rows = Mat::from_fn(states.len(), d, |i, t| phi[(states[i], t)]);
    let cov = rows.transpose() * &rows * (1.0 / n);
    let evd = cov
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|e| Error::Failed(format!("sf: eigendecomposition of E[phi phi^T]: {e:?}")))?;
    let vals = evd.S().column_vector();
    let top = (0..d).map(|k| vals[k]).fold(0.0, f64::max);
    let keep: Vec<usize> = (0..d).filter(|&k| vals[k] > 1e-10 * top).collect();
    let c = 1.0 / (keep.len().max(1) as f64).sqrt();
    let w = Mat::from_fn(d, keep.len(), |t, j| {
        evd.U()[(t, keep[j])] * c / vals[keep[j]].sqrt()
    });
    Ok(phi * &w)
}

/// Trains successor features over `phi_raw` with the given cumulant on the dataset (module
/// doc): the features prepared ([`prepare_features`]), the goal-task latents of the prior
/// ([`goal_latents`]), then the TD loss on the shared trainer ([`crate::numerics::td`]).
pub fn train_sf(
    phi_raw: &Mat<f64>,
    cumulant: Cumulant,
    ctx: &Context,
    p: &SfParams,
) -> Result<SfPrepared> {
    let data = ctx.data;
    let phi = prepare_features(phi_raw, data, p.whiten)?;
    let design = cumulant_rows(&phi, data, cumulant);
    let goal_z = goal_latents(&design, data)?;
    let mut rng = rng(ctx.seed, "sf/train");
    let psi = ForwardNet::new(data.n_states, phi.ncols(), p.hidden, p.layers, rng.random());
    let mut step = SfStep {
        heads: psi.heads(),
        phi,
        design,
        cumulant,
        goal_z,
        mix_ratio: p.mix_ratio,
        gamma: p.train_gamma.unwrap_or(ctx.gamma),
        next_states: data.transitions.iter().map(|t| t.next).collect(),
        sweep_cumulants: Vec::new(),
    };
    let mut nets = Nets::new(vec![psi.net], p.lr);
    let batches = Batches::new(data, p.batch, p.sweep_latents);
    if let Batches::Sweep { table, .. } = &batches {
        step.sweep_cumulants = step.sweep_cumulants(table);
    }
    let cfg = TdConfig {
        family: "sf",
        steps: p.steps,
        lr: p.lr,
        lr_final: p.lr_final,
        tau: p.tau,
    };
    let mut snapshots = Vec::new();
    train(
        &cfg,
        &mut nets,
        &curve_steps(p.steps),
        |nets| step.loss(nets, &batches, data, &mut rng),
        |s, nets, _| snapshots.push((s, step.prepared(nets, Vec::new()))),
    )?;
    Ok(step.prepared(&nets, snapshots))
}

/// The features the phase trains on: `phi_raw` rescaled by one constant so that
/// `mean_{s in data} ||phi(s)||^2 = 1`, then whitened ([`whiten`]) when asked.
pub fn prepare_features(phi_raw: &Mat<f64>, data: &Dataset, whitened: bool) -> Result<Mat<f64>> {
    let d = phi_raw.ncols();
    let n_states = data.n_states;
    if phi_raw.nrows() != n_states || d == 0 {
        return Err(Error::Failed(format!(
            "sf: features have shape {}x{}, expected {n_states} x d",
            phi_raw.nrows(),
            d
        )));
    }
    let ms: f64 = data
        .states
        .iter()
        .map(|&s| (0..d).map(|t| phi_raw[(s, t)].powi(2)).sum::<f64>())
        .sum::<f64>()
        / data.states.len() as f64;
    let scale = if ms > 0.0 { 1.0 / ms.sqrt() } else { 1.0 };
    let phi = Mat::from_fn(n_states, d, |s, t| phi_raw[(s, t)] * scale);
    if whitened {
        whiten(&phi, &data.states)
    } else {
        Ok(phi)
    }
}

/// The latents of the goal tasks `r = e_g`, `g` a dataset state (the `mix_ratio` part of the
/// prior): the least squares of `1[s'_i = g]` on the cumulant rows `design`, rescaled to norm
/// `sqrt(d)`; the zero latents are left out.
pub fn goal_latents(design: &Mat<f64>, data: &Dataset) -> Result<Vec<Vec<f64>>> {
    let d = design.ncols();
    let goal_targets = Mat::from_fn(data.len(), data.states.len(), |i, k| {
        if data.transitions[i].next == data.states[k] {
            1.0
        } else {
            0.0
        }
    });
    let goal_z = pinv_solve(design, &goal_targets, 1e-10)?;
    Ok((0..data.states.len())
        .map(|k| to_sphere(&(0..d).map(|t| goal_z[(t, k)]).collect::<Vec<_>>()))
        .filter(|z| z.iter().any(|x| *x != 0.0))
        .collect())
}

/// What an `sf` step reads besides the network: the forward layout, the prepared features
/// and their cumulant rows, the prior's goal latents and mix ratio, the training discount and
/// the transitions' successors (for the prepared phase).
struct SfStep {
    heads: Heads,
    phi: Mat<f64>,
    design: Mat<f64>,
    cumulant: Cumulant,
    goal_z: Vec<Vec<f64>>,
    mix_ratio: f64,
    gamma: f64,
    next_states: Vec<usize>,
    /// Under a state-major sweep, per action `a` the targets' cumulant part
    /// `(1 - gamma) c(s_i, a, s'_i)` (`free states x d`, the same at every step); else empty.
    sweep_cumulants: Vec<Mat<f64>>,
}

/// A step's TD rows and their regression targets.
enum SfRows {
    /// Per TD row its input row and action, and the targets (`rows x d`).
    Listed(Vec<(usize, usize)>, Mat<f64>),
    /// A state-major sweep: every input row with every action; `y[a]` holds the targets of
    /// action `a` (`input rows x d`, row `r` the TD row of input row `r` and action `a`).
    Sweep([Mat<f64>; N_ACTIONS]),
}

impl SfStep {
    /// The phase as the network gives it now.
    fn prepared(&self, nets: &Nets, checkpoints: Vec<(usize, SfPrepared)>) -> SfPrepared {
        SfPrepared {
            psi: ForwardNet::from_parts(nets.online[0].clone(), self.heads),
            phi: self.phi.clone(),
            design: self.design.clone(),
            cumulant: self.cumulant,
            gamma: self.gamma,
            next_states: self.next_states.clone(),
            checkpoints,
        }
    }

    /// The targets' cumulant part of every (free state, action) of `tab`, per action.
    fn sweep_cumulants(&self, tab: &StateTable) -> Vec<Mat<f64>> {
        let (d, g, nf) = (self.heads.d, self.gamma, tab.len());
        (0..N_ACTIONS)
            .map(|a| {
                Mat::from_fn(nf, d, |i, t| {
                    let j = tab.next[i * N_ACTIONS + a];
                    let (s, s2) = (tab.free[i], tab.free[j]);
                    let cum = match self.cumulant {
                        Cumulant::Next => self.phi[(s2, t)],
                        Cumulant::Difference => self.phi[(s2, t)] - self.phi[(s, t)],
                    };
                    (1.0 - g) * cum
                })
            })
            .collect()
    }

    /// A latent of the prior: a goal latent for a `mix_ratio` fraction, else the sphere.
    fn latent(&self, rng: &mut StdRng) -> Vec<f64> {
        let d = self.heads.d;
        if !self.goal_z.is_empty() && rng.random::<f64>() < self.mix_ratio {
            self.goal_z[rng.random_range(0..self.goal_z.len())].clone()
        } else {
            sphere_rejecting(rng, d, (d as f64).sqrt())
        }
    }

    /// The TD loss (module doc) on this step's rows and its gradient at the network's output.
    fn loss(
        &self,
        nets: &mut Nets,
        batches: &Batches,
        data: &Dataset,
        rng: &mut StdRng,
    ) -> Result<(f64, Vec<Mat<f32>>)> {
        let (input, rows) = match batches {
            Batches::Transitions { batch } => {
                self.transition_rows(&nets.target[0], data, *batch, rng)
            }
            Batches::Sweep { table, latents } => {
                self.sweep_rows(&mut nets.target[0], table, *latents, rng)
            }
        };
        let width = nets.online[0].output_dim();
        let out = input.forward_view(&mut nets.online[0]);
        let (loss, gout) = output_loss(self.heads, out, width, &rows);
        Ok((loss, vec![gout]))
    }

    /// Rows of a batch of dataset transitions, one latent each, with targets
    /// `y_i = (1 - gamma) c_i + gamma psibar_{k*}(s'_i, a*_i, z_i)` from the target network.
    fn transition_rows(
        &self,
        target: &Mlp<f32>,
        data: &Dataset,
        batch: usize,
        rng: &mut StdRng,
    ) -> (ForwardInput, SfRows) {
        let (h, d, g) = (self.heads, self.heads.d, self.gamma);
        let tb = Batches::transitions(data, batch, rng);
        let n = tb.idx.len();
        let zs: Vec<Vec<f64>> = (0..n).map(|_| self.latent(rng)).collect();
        let ft = h.input(&tb.next, &zs).predict(target);
        let mut y = Mat::<f64>::zeros(n, d);
        for i in 0..n {
            let (a, k) = h.greedy(ft.as_ref(), i, &zs[i]);
            let c = h.col(k, a);
            for t in 0..d {
                y[(i, t)] = (1.0 - g) * self.design[(tb.idx[i], t)] + g * ft[(i, c + t)] as f64;
            }
        }
        let rows: Vec<(usize, usize)> = tb.a.iter().enumerate().map(|(i, &a)| (i, a)).collect();
        (h.input(&tb.s, &zs), SfRows::Listed(rows, y))
    }

    /// Rows of a state-major sweep: `K` latents, each over every free state (input row
    /// `k * nf + i`); the target row of (free `i`, action `a`) is `k * nf + next(i, a)`, in
    /// the same forward pass of the target network.
    fn sweep_rows(
        &self,
        target: &mut Mlp<f32>,
        tab: &StateTable,
        latents: usize,
        rng: &mut StdRng,
    ) -> (ForwardInput, SfRows) {
        let (h, d, g, nf) = (self.heads, self.heads.d, self.gamma, tab.len());
        let zs: Vec<Vec<f64>> = (0..latents).map(|_| self.latent(rng)).collect();
        let input = h.sweep_input(&tab.free, &zs);
        // The target row's greedy head block `psibar_{k*}(s', a*, z)`, once per target row.
        let rows = zs.len() * nf;
        let chosen = h.greedy_targets(target, &input, &zs, nf).chosen;
        let y = std::array::from_fn(|a| {
            let mut ya = Mat::<f64>::zeros(rows, d);
            let next = &tab.next[..];
            for t in 0..d {
                let yc = col_mut(ya.as_mut(), t);
                let (ch, cum) = (
                    col(chosen.as_ref(), t),
                    col(self.sweep_cumulants[a].as_ref(), t),
                );
                for k in 0..zs.len() {
                    let (yk, chk) = (&mut yc[k * nf..(k + 1) * nf], &ch[k * nf..(k + 1) * nf]);
                    for (i, (y, &c)) in yk.iter_mut().zip(cum).enumerate() {
                        *y = c + g * chk[next[i * N_ACTIONS + a]] as f64;
                    }
                }
            }
            ya
        });
        (input, SfRows::Sweep(y))
    }
}

/// The TD loss (module doc) of the online outputs `out` (`input rows x width`) on `rows`, and
/// its gradient at `out`.
fn output_loss(
    h: Heads,
    out: faer::MatRef<'_, f32>,
    width: usize,
    rows: &SfRows,
) -> (f64, Mat<f32>) {
    let d = h.d;
    let mut gout = Mat::<f32>::zeros(out.nrows(), width);
    let loss = match rows {
        SfRows::Listed(acts, y) => {
            let n = acts.len();
            let heads: [Mat<f64>; 2] = std::array::from_fn(|k| {
                Mat::from_fn(n, d, |r, t| {
                    let (i, a) = acts[r];
                    out[(i, h.col(k, a) + t)] as f64
                })
            });
            let (loss, grad) = sf_td_loss([&heads[0], &heads[1]], y);
            for k in 0..2 {
                for (r, &(i, a)) in acts.iter().enumerate() {
                    let c = h.col(k, a);
                    for t in 0..d {
                        gout[(i, c + t)] += grad[k][(r, t)] as f32;
                    }
                }
            }
            loss
        }
        // [`sf_td_loss`] column by column: each gradient entry is the same `r / n` (the
        // sweep's TD rows are distinct output entries); the loss is summed in another order,
        // in four interleaved lanes per column (only its finiteness is read).
        SfRows::Sweep(y) => {
            let n = (out.nrows() * N_ACTIONS) as f64;
            let mut loss = 0.0;
            for k in 0..2 {
                for (a, ya) in y.iter().enumerate() {
                    for t in 0..d {
                        let c = h.col(k, a) + t;
                        let (o, yc) = (col(out, c), col(ya.as_ref(), t));
                        let g = col_mut(gout.as_mut(), c);
                        let mut lanes = [0.0f64; 4];
                        for (i, ((g, &o), &y)) in g.iter_mut().zip(o).zip(yc).enumerate() {
                            let r = o as f64 - y;
                            lanes[i % 4] += r * r;
                            *g += (r / n) as f32;
                        }
                        loss += 0.5 * lanes.iter().sum::<f64>() / n;
                    }
                }
            }
            loss
        }
    };
    (loss, gout)
}

impl SfPrepared {
    /// Least-squares `z` of the arrival reward `r(s'_i)` on the cumulant rows over the dataset
    /// transitions (minimum norm), before rescaling.
    pub fn z_of(&self, r: &[f64]) -> Result<Vec<f64>> {
        let b = Mat::from_fn(self.next_states.len(), 1, |i, _| r[self.next_states[i]]);
        let z = pinv_solve(&self.design, &b, 1e-10)?;
        Ok((0..self.design.ncols()).map(|t| z[(t, 0)]).collect())
    }
    /// `psi^{pi_z}(s, a)` in the units of the [measure convention](crate::exact#measure-convention) (`sum_t gamma^t E[c_{t+1}]`, the network's
    /// `(1 - gamma)`-normalised output divided by `1 - gamma`), `(S*A) x d`, head mean.
    pub fn successor_features(&self, z: &[f64]) -> Mat<f64> {
        let m = self.psi.mean_heads(z);
        Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)] / (1.0 - self.gamma))
    }
}

impl Inference for Sf {
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>> {
        let f = rep.require_features()?;
        let cumulant = self.params.cumulant.unwrap_or_else(|| f.cumulant());
        Ok(Box::new(train_sf(f.phi(), cumulant, ctx, &self.params)?))
    }
}

impl Prepared for SfPrepared {
    fn infer(&self, task: &Task, _ctx: &Context) -> Result<Inferred> {
        let z = to_sphere(&self.z_of(&task.reward)?);
        Ok(Inferred::new(self.psi.policy(&z), 0))
    }
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        self.checkpoints
            .iter()
            .map(|(s, p)| (*s, Box::new(p.clone()) as Box<dyn Prepared>))
            .collect()
    }
    /// The optimal policy of the projected reward `phi z` at the discount the successor
    /// features trained at (`train_gamma`; an exact-learning limit).
    fn ceiling(&self, task: &Task, ctx: &Context, _: &Inferred) -> Option<Result<Policy>> {
        Some(crate::ceiling::projected_reward_policy(
            ctx.env,
            &self.phi,
            &self.design,
            &self.next_states,
            &task.reward,
            self.gamma,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The sweep layout (targets per action, columns) gives the listed layout's gradient bit for
    /// bit and its loss up to the order of summation.
    #[test]
    fn sweep_rows_give_the_listed_rows_gradient() {
        let (h, n_in) = (Heads { n_states: 7, d: 3 }, 6);
        let width = 2 * N_ACTIONS * h.d;
        let mut rng = StdRng::seed_from_u64(3);
        let out = Mat::<f32>::from_fn(n_in, width, |_, _| rng.random_range(-1.0..1.0));
        let y: [Mat<f64>; N_ACTIONS] =
            std::array::from_fn(|_| Mat::from_fn(n_in, h.d, |_, _| rng.random_range(-1.0..1.0)));
        let acts: Vec<(usize, usize)> = (0..n_in)
            .flat_map(|i| (0..N_ACTIONS).map(move |a| (i, a)))
            .collect();
        let listed = Mat::from_fn(acts.len(), h.d, |r, t| y[acts[r].1][(acts[r].0, t)]);
        let (l_sweep, g_sweep) = output_loss(h, out.as_ref(), width, &SfRows::Sweep(y));
        let (l_list, g_list) = output_loss(h, out.as_ref(), width, &SfRows::Listed(acts, listed));
        assert!(
            (l_sweep - l_list).abs() <= 1e-12 * l_list.abs(),
            "{l_sweep} vs {l_list}"
        );
        assert!(l_list > 0.0);
        for i in 0..n_in {
            for c in 0..width {
                assert_eq!(
                    g_sweep[(i, c)].to_bits(),
                    g_list[(i, c)].to_bits(),
                    "({i}, {c})"
                );
            }
        }
    }
}
