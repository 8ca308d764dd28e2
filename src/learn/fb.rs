//! FB: discrete forward-backward representations (Touati & Ollivier 2021; Touati, Rapin &
//! Ollivier 2023, `facebookresearch/controllable_agent`, `url_benchmark/agent/discrete_fb.py`).
//!
//! # Model
//!
//! * `F(s, z)`: an MLP over `[onehot(s), z / sqrt(d)]` (121 + d inputs; first block
//!   Linear -> LayerNorm -> tanh, the reference's "ntanh", then ReLU layers) with two heads,
//!   each `d x A` (`F_k(s, a, z) in R^d`). The output layer starts at zero.
//! * `B(s')`: an MLP over `onehot(s')`, output rescaled to norm `sqrt(d)`:
//!   `B = sqrt(d) y / ||y||`.
//! * Policies `pi_z(s) = argmax_a min_k F_k(s, a, z)^T z`.
//!
//! # Loss (per batch of `n` transitions `(s_i, a_i, s'_i)` with latents `z_i`)
//!
//! `M_k[i, j] = F_k(s_i, a_i, z_i)^T B(s'_j)`,
//! `T[i, j] = Fbar_{k*_i}(s'_i, a*_i, z_i)^T Bbar(s'_j)`, with
//! `(a*_i, k*_i) = argmax_a min_k Fbar_k(s'_i, a, z_i)^T z_i` (target networks, greedy; `k*_i`
//! the head attaining the min there),
//!
//! `L_fb = 0.5 sum_k mean_{(i,j)} (M_k[i,j] - gamma T[i,j])^2 - (1 - gamma) sum_k mean_i M_k[i,i]`,
//! `L_ortho = mean_{i != j} (B_i^T B_j)^2 - 2 mean_i B_i^T B_i` (weight `ortho_coef`, default 0.01; with
//! `||B_i||^2 = d` fixed, its diagonal part is a constant).
//!
//! `mean_{(i,j)}` is over `i != j` for a sampled batch (as the reference) and over all pairs
//! when the batch is the whole dataset (`batch >= |D|`: full batch, every transition once; the
//! `j != i` pairs would then see `s+ = s'_i` 4 times instead of 5 and overshoot `M` by 5/4).
//! `z_i`: uniform on the sphere of radius `sqrt(d)`, except a fraction `mix_ratio` of the
//! batch uses `B(s)` of random dataset states (renormalised). Adam, Polyak targets (`tau`).
//! Hand-written gradients of `L_fb + L_ortho` and of the normalisation are gradchecked in
//! `tests/fb_sf.rs` (and `tests/sm_families.rs` for the unweighted reference form
//! [`fb_loss`]).
//!
//! # Successor-measure convention (derivation)
//!
//! Write `m(s,a,s+) = F(s,a,z)^T B(s+)`, `rho` the dataset's next-state marginal and `D` its
//! (state, action) marginal. In expectation `L_fb` is
//! `0.5 E_{(s,a)~D, s+~rho} (m - gamma T)^2 - (1-gamma) E_{(s,a,s')~D} m(s,a,s')`; setting its
//! derivative in `m(s,a,s+)` to zero gives
//! `D(s,a) rho(s+) (m - gamma T) = (1-gamma) D(s,a) P(s+|s,a)`, i.e. with
//! `T = sum_{s'} P(s'|s,a) m(s', pi(s'), s+)` (the Bellman target),
//! `m rho = (1-gamma) P + gamma P_pi (m rho)`, so `m(s,a,s+) rho(s+) = (1-gamma) M^pi(s,a,s+)`
//! with `M^pi = P (I - gamma P_pi)^{-1}`: the README's (Conventions) measure (counts `s_{t+1}` from `t = 0`,
//! rows summing to `1/(1-gamma)`). The predicted measure is therefore
//! `M_hat(s,a,s+) = rho(s+) mean_k F_k(s,a,z)^T B(s+) / (1 - gamma)`, row `s*5 + a`, column
//! `s+` (all 121 cells). On the full-coverage four-room dataset `rho = 1/68` on free cells.
//!
//! # Inference
//!
//! Native: `z = sum_{s'} rho(s') r(s') B(s')` (the dataset mean of `r(s') B(s')`), rescaled to
//! norm `sqrt(d)`; 0 trainable parameters. (`Q = M r = F^T z / (1-gamma)` up to a positive
//! factor, so the greedy policy is `pi_z`.) FB exposes `B` as state features (walls' rows are
//! `B` of the wall's one-hot, never trained on) and the latent policy family.
//!
//! # Deviations from the reference
//!
//! * The cross term is weighted by `1 - gamma` (the reference uses 1, so its `F^T B rho`
//!   estimates `M` itself, entries up to `~68/(1-gamma)`); this only rescales the fixed point
//!   by `1 - gamma` (undone above), keeps network outputs `O(1)` and makes `L_ortho`'s weight
//!   relative to `L_fb` correspondingly larger.
//! * The target uses the head attaining the min of `Fbar^T z` at `a*`, not the per-entry
//!   minimum `min_k Fbar_k^T Bbar(s'_j)` of the reference, whose downward bias accumulates over
//!   the `1/(1-gamma)` horizon (with our small budgets it drove `M_hat` negative).
//! * `z` enters `F` scaled to unit norm; the output layer is zero-initialised (a random
//!   `2 A d`-wide output collapsed the network to its mean); one input block instead of the
//!   reference's separate `(s)` and `(s, z)` embeddings.
//! * Full batch over the 340 dataset transitions when `batch >= |D|` (all-pairs estimator,
//!   above); far fewer steps than the reference's ~1M and smaller networks (see the profile).
//! * The TD phase trains at `train_gamma = 0.95` (the paper gives no discount; scoring stays
//!   at the lab's 0.99). The policies optimal at 0.95 are optimal at 0.99 on every goal task and
//!   on 99.97% of the RNI (task, state) pairs (`tests/fb_sf.rs`), and the horizon is five times
//!   shorter, so the policies converge within our budget; the predicted measure is the measure
//!   at 0.95 and `sm_error` compares it with the exact measure at 0.95.
//! * State-major sweeps (`sweep_latents = K`): each step draws `K` latents and, for each,
//!   evaluates `F` on every free state and supervises all five action heads, with the loss
//!   [`sweep_loss`] over the `(s, a)` rows of the full-coverage table (the population form
//!   of the all-pairs estimator: a cell `s+` weighted by `rho(s+)`) and the orthonormality loss
//!   [`ortho_loss`] over the free cells. A synchronous backup of all 340 pairs per latent, at
//!   the cost of one full batch for `K = 5`; legal because the dataset covers every transition.
//!   Transition batches (`sweep_latents = 0`) remain available.
//! * Even at 0.95 the measure's *values* converge much more slowly than the greedy policy (the
//!   policy needs about 20 backups on this map, the values `ln(1/eps)/(1 - gamma)`), so
//!   `sm_error` stays high (1.22 on the default tables, at 0.95) while the greedy policies are
//!   already good (0.853 / 0.792); `tests/fb_sf.rs` checks the
//!   measure itself at `gamma = 0.5`, where the budget reaches the fixed point.
//! * Greedy target (the reference's Boltzmann option never takes effect; `url_benchmark/agent/discrete_fb.py`).
//! * `mix_ratio = 0.05` instead of 0.5 and `ortho_coef = 0.01` instead of 1 (measured, see
//!   [`FbParams`]).
//!
//! # Ceiling
//!
//! X+SF's with `phi = B`: the optimal policy of the projected reward `B z` at the training
//! discount (`train_gamma`), `z` the least squares of `r(s')` on `B(s')` over the dataset
//! ([`crate::ceiling`]); an exact-learning limit, scored at the lab's discount. Training snapshots at
//! ten evenly spaced steps feed the learning curves (`results/figures/curves_fb.svg`).

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{
    Context, LatentPolicies, Learner, NativeInference, Representation, StateFeatures,
};
use crate::data::StateTable;
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::{Adam, Mlp, MlpBuilder, polyak};
use crate::numerics::cells::{onehot, to_f64};
use crate::numerics::forward::{
    ForwardNet, check_lr, check_train_gamma, curve_steps, scheduled_lr, sweep_rows, to_sphere,
};
use crate::numerics::measure_loss::{
    normalise_rows, normalise_rows_backward, ortho_loss, sweep_loss,
};
use crate::policy::Policy;
use crate::rng::{rng, sphere_rejecting};
use crate::tasks::Task;
use faer::Mat;
use rand::RngExt;
use rand::rngs::StdRng;

/// FB hyper-parameters. Defaults (the reference's where it has one): `d = 50`, `hidden = 192`,
/// `layers = 2`, `batch = 512` (>= the dataset's 340 transitions: full batch when not
/// sweeping), `steps = 3000`, `lr = 1e-3` (the reference's 1e-4 with its ~1M steps; we take
/// far fewer steps), `lr_final = None`, `tau = 0.1` (the reference's 0.01),
/// `ortho_coef = 0.01`, `mix_ratio = 0.05`, `train_gamma = 0.95`, `sweep_latents = 5`.
///
/// Choices measured on held-out seeds (7 and 8, never a table seed; every committed task;
/// `examples/tune_sm.rs`), goal / RNI accuracy, default profile otherwise:
/// * the old defaults (`train_gamma` = 0.99, transition batches, ortho 1): seed 7
///   0.706 / 0.526;
/// * `train_gamma = 0.95` + `sweep_latents = 5`: seed 7 0.811 / 0.782;
/// * then `ortho_coef` 0.1: 0.815 / 0.809; 0.01: 0.814 / 0.829 (seed 8: 0.833 / 0.769 against
///   0.803 / 0.765 at 1). Under the `(1 - gamma)` weighting of the cross term, weight 1 is
///   about 1e4 times stronger relative to the FB term than in the unweighted reference;
/// * a cosine decay to 1e-5 at the same 3000 steps lost: 0.738 / 0.735;
/// * `hidden` (held-out seeds 5-8, every committed task, mean goal / RNI): 128 (the previous
///   default) 0.829 / 0.803, 192 0.865 / 0.812, 256 0.882 / 0.793; the width buys the
///   precision of `F^T z` that the goal tasks' far states need. 192 costs about 1.2x the
///   training time of 128 (quiet machine, held-out seed 9, two runs each: 38.5 / 43.3 s
///   against 46.9 / 53.7 s; seed 9 scored 0.830 / 0.773 -> 0.851 / 0.784); 256 took about
///   1.8x on a shared machine. At 192, `train_gamma`
///   0.945 (the smallest discount whose optimal policies keep >= 0.999 of the RNI accuracy at
///   0.99) gave 0.859 / 0.818, within noise of 0.95; 0.93 trades goal for RNI (256: 0.858 /
///   0.831) but its optimal policies fall below that criterion (0.99897). The trade-off along
///   `train_gamma` at 128: 0.9 0.660 / 0.862, 0.95 0.829 / 0.803, 0.97 0.846 / 0.699;
/// * measured and not taken (held-out seeds 5-8, 128 wide): `tau` 0.05 0.814 / 0.802; `lr`
///   5e-4 0.785 / 0.763 (seeds 5-7); 2000 steps 0.789 / 0.764; 10 sweep latents at 1500 steps
///   0.779 / 0.770 (seeds 5-6); acting with a moving average of the weights (rate 0.01 / 0.03)
///   0.832 / 0.805 and 0.834 / 0.805; training latents drawn as the native latents of
///   Gaussian rewards instead of the sphere 0.820 / 0.791 (with `mix_ratio` 0.2: 0.829 /
///   0.772); greedy on the mean of the two heads instead of their min: the same actions;
/// * `mix_ratio` (earlier measurement, seed 0): 0.5 -> 0.709 / 0.371, 0.2 -> 0.737 / 0.502,
///   0.05 -> 0.736 / 0.648, 0 -> 0.742 / 0.602: RNI latents are far from any `B(s)` and need
///   the sphere samples.
///
/// `results/ablations.md` measures each choice on and off on the table seeds.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FbParams {
    pub d: usize,
    pub hidden: usize,
    pub layers: usize,
    pub batch: usize,
    pub steps: usize,
    pub lr: f64,
    /// Cosine decay of the learning rate from `lr` to `lr_final` over `steps` (`None`: constant).
    #[serde(with = "crate::profile::opt")]
    pub lr_final: Option<f64>,
    pub tau: f64,
    pub ortho_coef: f64,
    pub mix_ratio: f64,
    /// The discount of the TD phase (`None`: the lab's scoring discount).
    #[serde(with = "crate::profile::opt")]
    pub train_gamma: Option<f64>,
    /// State-major full sweeps: `K` latents per step, each over every free state and all five
    /// action heads (`0`: batches of dataset transitions with one latent per row).
    pub sweep_latents: usize,
}

impl Default for FbParams {
    fn default() -> Self {
        FbParams {
            d: 50,
            hidden: 192,
            layers: 2,
            batch: 512,
            steps: 3000,
            lr: 1e-3,
            lr_final: None,
            tau: 0.1,
            ortho_coef: 0.01,
            mix_ratio: 0.05,
            train_gamma: Some(0.95),
            sweep_latents: 5,
        }
    }
}

impl FbParams {
    pub fn validate(&self) -> Result<()> {
        let pos = |v: usize, f: &str| {
            if v == 0 {
                Err(Error::param("fb", f, "must be at least 1"))
            } else {
                Ok(())
            }
        };
        pos(self.d, "d")?;
        pos(self.hidden, "hidden")?;
        pos(self.layers, "layers")?;
        pos(self.steps, "steps")?;
        if self.batch < 2 {
            return Err(Error::param("fb", "batch", "must be at least 2"));
        }
        check_lr("fb", self.lr, self.lr_final)?;
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(Error::param("fb", "tau", "must lie in (0, 1]"));
        }
        if !(self.ortho_coef >= 0.0 && self.ortho_coef.is_finite()) {
            return Err(Error::param("fb", "ortho_coef", "must be >= 0"));
        }
        if !(0.0..=1.0).contains(&self.mix_ratio) {
            return Err(Error::param("fb", "mix_ratio", "must lie in [0, 1]"));
        }
        check_train_gamma("fb", self.train_gamma)
    }
}

/// The FB learner.
#[derive(Clone, Debug)]
pub struct FbLearner {
    params: FbParams,
}

impl crate::profile::FromParams for FbLearner {
    type Params = FbParams;
    fn new(params: FbParams) -> Result<Self> {
        params.validate()?;
        Ok(FbLearner { params })
    }
}

/// `L_fb + ortho_coef L_ortho` (module doc) and its gradients with respect to the two heads'
/// `F` rows (`n x d` each) and the normalised `B` rows (`n x d`). `t` is the `n x n` target.
pub fn fb_loss(
    f: [&Mat<f64>; 2],
    b: &Mat<f64>,
    t: &Mat<f64>,
    gamma: f64,
    ortho_coef: f64,
) -> (f64, [Mat<f64>; 2], Mat<f64>) {
    fb_loss_weighted(f, b, t, gamma, 1.0, ortho_coef, false)
}

/// [`fb_loss`] with the diagonal (cross) term weighted by `diag_coef`:
/// `0.5 sum_k mean_{i != j} (M_k[i,j] - gamma T[i,j])^2 - diag_coef sum_k mean_i M_k[i,i]
/// + ortho_coef L_ortho`. Training uses `diag_coef = 1 - gamma` (module doc). With
/// `all_pairs`, the squared term averages over every pair `(i, j)`, the diagonal included:
/// the right estimator when the batch is the whole dataset (without replacement, the `j != i`
/// pairs under-represent `s+ = s'_i`).
pub fn fb_loss_weighted(
    f: [&Mat<f64>; 2],
    b: &Mat<f64>,
    t: &Mat<f64>,
    gamma: f64,
    diag_coef: f64,
    ortho_coef: f64,
    all_pairs: bool,
) -> (f64, [Mat<f64>; 2], Mat<f64>) {
    let n = b.nrows();
    let off = if all_pairs {
        1.0 / (n * n) as f64
    } else {
        1.0 / (n * (n - 1)) as f64
    };
    let mut loss = 0.0;
    let mut db = Mat::<f64>::zeros(n, b.ncols());
    let mut dfs = [
        Mat::<f64>::zeros(n, b.ncols()),
        Mat::<f64>::zeros(n, b.ncols()),
    ];
    for k in 0..2 {
        let m = f[k] * b.transpose();
        let mut g = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                if i == j {
                    loss -= diag_coef * m[(i, i)] / n as f64;
                    g[(i, i)] = -diag_coef / n as f64;
                }
                if i != j || all_pairs {
                    let r = m[(i, j)] - gamma * t[(i, j)];
                    loss += 0.5 * off * r * r;
                    g[(i, j)] += off * r;
                }
            }
        }
        dfs[k] = &g * b;
        db += g.transpose() * f[k];
    }
    if ortho_coef > 0.0 {
        let c = b * b.transpose();
        let mut g = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                if i == j {
                    loss -= ortho_coef * 2.0 * c[(i, i)] / n as f64;
                    g[(i, i)] = -ortho_coef * 4.0 / n as f64;
                } else {
                    loss += ortho_coef * off * c[(i, j)] * c[(i, j)];
                    g[(i, j)] = ortho_coef * 4.0 * off * c[(i, j)];
                }
            }
        }
        // dL/dB = G_sym B with the factors above (C symmetric: both (i,j) and (j,i) counted).
        let gs = Mat::from_fn(n, n, |i, j| 0.5 * (g[(i, j)] + g[(j, i)]));
        db += &gs * b;
    }
    (loss, dfs, db)
}

/// The trained FB representation.
#[derive(Clone)]
pub struct FbRep {
    pub forward: ForwardNet,
    /// `S x d`, normalised `B` of every cell.
    pub b: Mat<f64>,
    /// Next-state marginal `rho(s+)` of the dataset.
    pub rho: Vec<f64>,
    pub d: usize,
    /// The discount the representation was trained with.
    pub gamma: f64,
    pub final_loss: f64,
    /// Snapshots during training ([`curve_steps`]), for learning curves.
    pub checkpoints: Vec<(usize, FbRep)>,
}

/// The dataset's next-state marginal.
pub fn next_state_marginal(data: &crate::data::Dataset) -> Vec<f64> {
    let mut rho = vec![0.0; data.n_states];
    for t in &data.transitions {
        rho[t.next] += 1.0 / data.len() as f64;
    }
    rho
}

impl Learner for FbLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let mut snapshots = Vec::new();
        let mut rep = self.fit(ctx, &curve_steps(self.params.steps), &mut |step, rep| {
            snapshots.push((step, rep.clone()))
        })?;
        rep.checkpoints = snapshots;
        Ok(Box::new(rep))
    }
}

/// Networks, targets and optimisers of one FB training run.
struct FbState {
    fwd: ForwardNet,
    bnet: Mlp<f32>,
    f_target: Mlp<f32>,
    b_target: Mlp<f32>,
    opt_f: Adam<f32>,
    opt_b: Adam<f32>,
    rng: StdRng,
}

impl FbLearner {
    /// Trains FB and returns the concrete representation; `on_checkpoint(step, rep)` sees a
    /// snapshot after each step listed in `checkpoints` (learning curves).
    pub fn fit(
        &self,
        ctx: &Context,
        checkpoints: &[usize],
        on_checkpoint: &mut dyn FnMut(usize, &FbRep),
    ) -> Result<FbRep> {
        let p = &self.params;
        let n_states = ctx.data.n_states;
        let gamma = p.train_gamma.unwrap_or(ctx.gamma);
        let mut rng = rng(ctx.seed, "fb/train");
        let fwd = ForwardNet::new(n_states, p.d, p.hidden, p.layers, rng.random());
        let mut b_sizes = vec![n_states];
        b_sizes.extend(std::iter::repeat_n(p.hidden, p.layers));
        b_sizes.push(p.d);
        let bnet: Mlp<f32> = MlpBuilder::new(&b_sizes).build(rng.random());
        let mut st = FbState {
            f_target: fwd.net.clone(),
            b_target: bnet.clone(),
            opt_f: Adam::for_mlp(&fwd.net, p.lr),
            opt_b: Adam::for_mlp(&bnet, p.lr),
            fwd,
            bnet,
            rng,
        };
        let table = if p.sweep_latents > 0 {
            Some(StateTable::new(ctx.data)?)
        } else {
            None
        };
        let rho = next_state_marginal(ctx.data);
        let mut last = 0.0;
        for step in 0..p.steps {
            let lr = scheduled_lr(p.lr, p.lr_final, step, p.steps);
            st.opt_f.lr = lr;
            st.opt_b.lr = lr;
            last = match &table {
                Some(t) => self.step_sweep(&mut st, ctx, t, gamma)?,
                None => self.step_transitions(&mut st, ctx, gamma)?,
            };
            polyak(&mut st.f_target, &st.fwd.net, p.tau);
            polyak(&mut st.b_target, &st.bnet, p.tau);
            if checkpoints.contains(&(step + 1)) {
                on_checkpoint(step + 1, &self.snapshot(&st, &rho, gamma, last));
            }
        }
        Ok(self.snapshot(&st, &rho, gamma, last))
    }

    fn snapshot(&self, st: &FbState, rho: &[f64], gamma: f64, loss: f64) -> FbRep {
        let n_states = st.fwd.n_states;
        let all: Vec<usize> = (0..n_states).collect();
        let b = normalise_rows(&to_f64(&st.bnet.predict(onehot(&all, n_states).as_ref())));
        FbRep {
            forward: st.fwd.clone(),
            b,
            rho: rho.to_vec(),
            d: self.params.d,
            gamma,
            final_loss: loss,
            checkpoints: Vec::new(),
        }
    }

    /// Latents for `n` rows: the sphere, or `B(s)` of random dataset states for a `mix_ratio`
    /// fraction.
    fn latents(&self, st: &mut FbState, ctx: &Context, n: usize) -> Vec<Vec<f64>> {
        let (d, n_states) = (self.params.d, ctx.data.n_states);
        let mix: Vec<usize> = (0..n)
            .filter(|_| st.rng.random::<f64>() < self.params.mix_ratio)
            .collect();
        let mut zs: Vec<Vec<f64>> = (0..n)
            .map(|_| sphere_rejecting(&mut st.rng, d, (d as f64).sqrt()))
            .collect();
        if !mix.is_empty() {
            let ms: Vec<usize> = mix
                .iter()
                .map(|_| ctx.data.sample_state(&mut st.rng))
                .collect();
            let bm = normalise_rows(&to_f64(&st.bnet.predict(onehot(&ms, n_states).as_ref())));
            for (r, &i) in mix.iter().enumerate() {
                zs[i] = (0..d).map(|t| bm[(r, t)]).collect();
            }
        }
        zs
    }

    /// One step on a batch of dataset transitions, one latent per row.
    fn step_transitions(&self, st: &mut FbState, ctx: &Context, gamma: f64) -> Result<f64> {
        let p = &self.params;
        let (d, n_states) = (p.d, ctx.data.n_states);
        let full = p.batch >= ctx.data.len();
        let n = if full { ctx.data.len() } else { p.batch };
        let idx: Vec<usize> = if full {
            (0..n).collect()
        } else {
            ctx.data.sample_indices(&mut st.rng, n)
        };
        let tr: Vec<_> = idx.iter().map(|&i| ctx.data.transitions[i]).collect();
        let s: Vec<usize> = tr.iter().map(|t| t.s).collect();
        let a: Vec<usize> = tr.iter().map(|t| t.a).collect();
        let s2: Vec<usize> = tr.iter().map(|t| t.next).collect();
        let zs = self.latents(st, ctx, n);
        let fwd = &st.fwd;
        // Targets: T = Fbar_{k*}(s'_i, a*_i, z_i)^T Bbar(s'_j).
        let ft = st.f_target.predict(fwd.input(&s2, &zs).as_ref());
        let bt = normalise_rows(&to_f64(
            &st.b_target.predict(onehot(&s2, n_states).as_ref()),
        ));
        let greedy: Vec<(usize, usize)> = (0..n).map(|i| fwd.greedy(&ft, i, &zs[i])).collect();
        let fstar = Mat::from_fn(n, d, |i, t| {
            let (a, k) = greedy[i];
            ft[(i, fwd.col(k, a) + t)] as f64
        });
        let target = &fstar * bt.transpose();
        let fo = st.fwd.net.forward(st.fwd.input(&s, &zs).as_ref());
        let f_rows: [Mat<f64>; 2] = std::array::from_fn(|k| {
            Mat::from_fn(n, d, |i, t| fo[(i, st.fwd.col(k, a[i]) + t)] as f64)
        });
        let by = to_f64(&st.bnet.forward(onehot(&s2, n_states).as_ref()));
        let bo = normalise_rows(&by);
        let (loss, dfs, db) = fb_loss_weighted(
            [&f_rows[0], &f_rows[1]],
            &bo,
            &target,
            gamma,
            1.0 - gamma,
            p.ortho_coef,
            full,
        );
        if !loss.is_finite() {
            return Err(Error::Failed("fb: loss is not finite".into()));
        }
        let mut gf = Mat::<f32>::zeros(n, st.fwd.net.output_dim());
        for k in 0..2 {
            for i in 0..n {
                let c = st.fwd.col(k, a[i]);
                for t in 0..d {
                    gf[(i, c + t)] = dfs[k][(i, t)] as f32;
                }
            }
        }
        self.apply(st, &gf, &by, &db);
        Ok(loss)
    }

    /// One state-major step: `K` latents, each over every free state and every action
    /// ([`sweep_loss`], averaged over the latents), plus the `rho`-weighted
    /// orthonormality loss of `B` over the free states ([`ortho_loss`]).
    fn step_sweep(
        &self,
        st: &mut FbState,
        ctx: &Context,
        table: &StateTable,
        gamma: f64,
    ) -> Result<f64> {
        let p = &self.params;
        let (d, n_states, nf, k_lat) = (p.d, ctx.data.n_states, table.len(), p.sweep_latents);
        let zs = self.latents(st, ctx, k_lat);
        let (states, zrows) = sweep_rows(&table.free, &zs);
        let input = st.fwd.input(&states, &zrows);
        let ft = st.f_target.predict(input.as_ref());
        let fo = st.fwd.net.forward(input.as_ref());
        let bt = normalise_rows(&to_f64(
            &st.b_target.predict(onehot(&table.free, n_states).as_ref()),
        ));
        let by = to_f64(&st.bnet.forward(onehot(&table.free, n_states).as_ref()));
        let bo = normalise_rows(&by);
        let rows = nf * N_ACTIONS;
        let mut gf = Mat::<f32>::zeros(k_lat * nf, st.fwd.net.output_dim());
        let mut db = Mat::<f64>::zeros(nf, d);
        let mut loss = 0.0;
        let inv_k = 1.0 / k_lat as f64;
        for (k, z) in zs.iter().enumerate() {
            let fwd = &st.fwd;
            let greedy: Vec<(usize, usize)> =
                (0..nf).map(|j| fwd.greedy(&ft, k * nf + j, z)).collect();
            let fstar = Mat::from_fn(rows, d, |r, t| {
                let j = table.next[r];
                let (a, h) = greedy[j];
                ft[(k * nf + j, fwd.col(h, a) + t)] as f64
            });
            let target = &fstar * bt.transpose();
            let f_rows: [Mat<f64>; 2] = std::array::from_fn(|h| {
                Mat::from_fn(rows, d, |r, t| {
                    let (i, a) = (r / N_ACTIONS, r % N_ACTIONS);
                    fo[(k * nf + i, fwd.col(h, a) + t)] as f64
                })
            });
            let (l, dfs, dbk) = sweep_loss(
                &[&f_rows[0], &f_rows[1]],
                &bo,
                &target,
                &table.rho,
                &table.next,
                gamma,
                1.0 - gamma,
            );
            loss += inv_k * l;
            db += inv_k * dbk;
            for h in 0..2 {
                for r in 0..rows {
                    let (i, a) = (r / N_ACTIONS, r % N_ACTIONS);
                    let c = fwd.col(h, a);
                    for t in 0..d {
                        gf[(k * nf + i, c + t)] = (inv_k * dfs[h][(r, t)]) as f32;
                    }
                }
            }
        }
        if p.ortho_coef > 0.0 {
            let (lo, dbo) = ortho_loss(&bo, &table.rho, p.ortho_coef);
            loss += lo;
            db += dbo;
        }
        if !loss.is_finite() {
            return Err(Error::Failed("fb: loss is not finite".into()));
        }
        self.apply(st, &gf, &by, &db);
        Ok(loss)
    }

    /// Backward through both networks (`gf`: gradient at F's output rows; `db`: at the
    /// normalised `B` rows, whose pre-normalisation outputs are `by`) and one Adam step each.
    fn apply(&self, st: &mut FbState, gf: &Mat<f32>, by: &Mat<f64>, db: &Mat<f64>) {
        let gy = normalise_rows_backward(by, db);
        let gy32 = Mat::from_fn(gy.nrows(), gy.ncols(), |i, t| gy[(i, t)] as f32);
        st.fwd.net.zero_grad();
        st.fwd.net.backward_params(gf.as_ref());
        st.opt_f.step(&mut st.fwd.net);
        st.bnet.zero_grad();
        st.bnet.backward_params(gy32.as_ref());
        st.opt_b.step(&mut st.bnet);
    }
}

impl FbRep {
    /// `z = sum_s' rho(s') r(s') B(s')`, rescaled to norm `sqrt(d)`.
    pub fn z_of(&self, r: &[f64]) -> Vec<f64> {
        let z: Vec<f64> = (0..self.d)
            .map(|t| {
                (0..r.len())
                    .map(|s| self.rho[s] * r[s] * self.b[(s, t)])
                    .sum()
            })
            .collect();
        to_sphere(&z)
    }
}

capabilities! {
    FbRep: native, features, latent, policy_set;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![("fb_loss".into(), self.final_loss)]
    }
}

impl StateFeatures for FbRep {
    fn phi(&self) -> &Mat<f64> {
        &self.b
    }
}

impl LatentPolicies for FbRep {
    fn dim(&self) -> usize {
        self.d
    }
    fn infer_z(&self, task: &Task, _ctx: &Context) -> Result<Vec<f64>> {
        Ok(self.z_of(&task.reward))
    }
    fn policy(&self, z: &[f64], _task: &Task) -> Policy {
        self.forward.policy(z)
    }
    fn measure_gamma(&self) -> Option<f64> {
        Some(self.gamma)
    }
    fn predicted_measure(&self, z: &[f64]) -> Mat<f64> {
        self.measure_of(&self.forward.mean_heads(z))
    }
    fn policy_and_measure(&self, z: &[f64], _task: &Task) -> (Policy, Mat<f64>) {
        let (pi, f) = self.forward.policy_and_mean_heads(z);
        (pi, self.measure_of(&f))
    }
}

impl FbRep {
    /// `M_hat = rho(s+) F^T B(s+) / (1 - gamma)` from the mean of the heads, `(S*A) x d`.
    fn measure_of(&self, f: &Mat<f64>) -> Mat<f64> {
        let m = f * self.b.transpose();
        let c = 1.0 / (1.0 - self.gamma);
        Mat::from_fn(m.nrows(), m.ncols(), |i, j| c * m[(i, j)] * self.rho[j])
    }
}

impl NativeInference for FbRep {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let z = self.infer_z(task, ctx)?;
        let (pi, m) = self.policy_and_measure(&z, task);
        Ok(Inferred::new(pi, 0).with_measure_at(m, self.measure_gamma()))
    }
    fn checkpoints(&self) -> Vec<(usize, &dyn NativeInference)> {
        self.checkpoints
            .iter()
            .map(|(s, r)| (*s, r as &dyn NativeInference))
            .collect()
    }
    /// X+SF's ceiling with `phi = B` (cumulant `B(s')`): the optimal policy of `B z` at the
    /// training discount, `z` the least squares of `r(s')` on `B(s')` over the dataset's
    /// transitions (an exact-learning limit).
    fn ceiling(&self, task: &Task, ctx: &Context, _: &Inferred) -> Option<Result<Policy>> {
        let arrivals: Vec<usize> = ctx.data.transitions.iter().map(|t| t.next).collect();
        let design = Mat::from_fn(arrivals.len(), self.d, |i, t| self.b[(arrivals[i], t)]);
        Some(crate::ceiling::projected_reward_policy(
            ctx.env,
            &self.b,
            &design,
            &arrivals,
            &task.reward,
            self.gamma,
        ))
    }
}
