//! The forward-backward training core shared by the FB families (`learn::fb`, and
//! `learn::cfb` with its value-conservative penalty, an [`FbPenalty`]): FB's params, its
//! all-pairs loss, the trained representation, and FB's targets and loss for each batch
//! source (transition batches or state-major sweeps), trained by the shared TD loop
//! ([`crate::numerics::td`]). The objective, conventions and deviations are specified in
//! `learn::fb`'s module doc; the penalty in `learn::cfb`'s.

use crate::contract::Context;
use crate::data::StateTable;
use crate::env::N_ACTIONS;
use crate::error::Result;
use crate::nn::Mlp;
use crate::numerics::cells::{all_cells, to_f64};
use crate::numerics::forward::{ForwardNet, Heads, backward_net};
use crate::numerics::linalg::{col_slice, col_slice_mut};
use crate::numerics::measure_loss::{
    b_output_grad, b_rows, normalise_rows, ortho_loss, sweep_loss,
};
use crate::numerics::td::{Batches, Nets, TdConfig, curve_steps, train};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::rng::{rng, sphere_rejecting};
use faer::{Mat, MatRef};
use rand::RngExt;
use rand::rngs::StdRng;
use std::sync::Arc;

/// FB hyper-parameters. Defaults (the reference's where it has one): `d = 50`, `hidden = 192`,
/// `layers = 2`, `batch = 512` (>= the dataset's 340 transitions: full batch when not
/// sweeping), `steps = 3000`, `lr = 1e-3` (the reference's 1e-4 with its ~1M steps),
/// `lr_final = None`, `tau = 0.1` (the reference's 0.01), `ortho_coef = 0.01`,
/// `mix_ratio = 0.05`, `train_gamma = 0.95`, `sweep_latents = 5`.
///
/// The choices that differ from the reference were measured on held-out training seeds with
/// `examples/tune_sm.rs` (`results/tuning.md`); `results/ablations.md` (`urlab ablate`)
/// measures each on and off on the table seeds.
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

/// Largest embedding dimension `fb.d` accepts.
pub const MAX_D: usize = 4096;
/// Largest hidden width `fb.hidden` accepts.
pub const MAX_HIDDEN: usize = 8192;

impl ParamGuard for FbParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::size("d", self.d, 1, MAX_D)?;
        check::size("hidden", self.hidden, 1, MAX_HIDDEN)?;
        check::count("layers", self.layers)?;
        check::count("steps", self.steps)?;
        check::at_least("batch", self.batch, 2)?;
        check::lr(self.lr, self.lr_final)?;
        check::step("tau", self.tau)?;
        check::non_negative("ortho_coef", self.ortho_coef)?;
        check::unit_interval("mix_ratio", self.mix_ratio)?;
        check::train_gamma(self.train_gamma)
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

/// A term added to FB's loss on transition batches (VC-FB's value-conservative penalty,
/// `learn::cfb`): with it FB always trains on transition batches (the term reads each row's
/// dataset action).
pub trait FbPenalty: std::fmt::Debug + Send + Sync {
    /// The weighted term at the online outputs `fo` (every action column of both heads, one
    /// latent `zs[i]` and dataset action `a[i]` per row); adds its gradient into `gf` (the
    /// gradient at `fo`) and returns its value.
    fn add(
        &self,
        heads: Heads,
        fo: &Mat<f32>,
        zs: &[Vec<f64>],
        a: &[usize],
        gf: &mut Mat<f32>,
    ) -> f64;
}

/// FB's trainer: its params and an optional term added to its loss (`None`: plain FB).
#[derive(Clone, Debug)]
pub struct FbCore {
    pub params: FbParams,
    pub penalty: Option<Arc<dyn FbPenalty>>,
}

impl FbCore {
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
        let mut rng = rng(ctx.seed, "fb/train");
        let fwd = ForwardNet::new(n_states, p.d, p.hidden, p.layers, rng.random());
        let bnet = backward_net(n_states, p.hidden, p.layers, p.d, rng.random());
        let step = FbStep {
            core: self,
            ctx,
            heads: fwd.heads(),
            gamma: p.train_gamma.unwrap_or(ctx.gamma),
            rho: next_state_marginal(ctx.data),
        };
        let mut nets = Nets::new(vec![fwd.net, bnet], p.lr);
        let batches = match self.penalty {
            Some(_) => Batches::Transitions { batch: p.batch },
            None => Batches::new(ctx.data, p.batch, p.sweep_latents),
        };
        let cfg = TdConfig {
            family: "fb",
            steps: p.steps,
            lr: p.lr,
            lr_final: p.lr_final,
            tau: p.tau,
        };
        let last = train(
            &cfg,
            &mut nets,
            checkpoints,
            |nets| match &batches {
                Batches::Sweep { table, latents } => step.sweep(nets, &mut rng, table, *latents),
                Batches::Transitions { batch } => step.transitions(nets, &mut rng, *batch),
            },
            |s, nets, loss| on_checkpoint(s, &step.snapshot(nets, loss)),
        )?;
        Ok(step.snapshot(&nets, last))
    }

    /// [`FbCore::fit`] with the learning-curve snapshots ([`curve_steps`]) kept in the
    /// representation's `checkpoints`.
    pub fn fit_with_curve(&self, ctx: &Context) -> Result<FbRep> {
        let mut snapshots = Vec::new();
        let mut rep = self.fit(ctx, &curve_steps(self.params.steps), &mut |s, r| {
            snapshots.push((s, r.clone()))
        })?;
        rep.checkpoints = snapshots;
        Ok(rep)
    }
}

/// What an FB step reads besides the networks: the trainer, the context, the forward layout,
/// the training discount and the dataset's next-state marginal.
struct FbStep<'a> {
    core: &'a FbCore,
    ctx: &'a Context<'a>,
    heads: Heads,
    gamma: f64,
    rho: Vec<f64>,
}

impl FbStep<'_> {
    /// The representation the networks give now.
    fn snapshot(&self, nets: &Nets, loss: f64) -> FbRep {
        let n_states = self.heads.n_states;
        let all = all_cells(n_states);
        FbRep {
            forward: ForwardNet::from_parts(nets.online[0].clone(), self.heads),
            b: b_rows(&nets.online[1], &all),
            rho: self.rho.clone(),
            d: self.core.params.d,
            gamma: self.gamma,
            final_loss: loss,
            checkpoints: Vec::new(),
        }
    }

    /// Latents for `n` rows: the sphere, or `B(s)` (online `bnet`) of random dataset states
    /// for a `mix_ratio` fraction.
    fn latents(&self, bnet: &Mlp<f32>, rng: &mut StdRng, n: usize) -> Vec<Vec<f64>> {
        let d = self.core.params.d;
        let mix: Vec<usize> = (0..n)
            .filter(|_| rng.random::<f64>() < self.core.params.mix_ratio)
            .collect();
        let mut zs: Vec<Vec<f64>> = (0..n)
            .map(|_| sphere_rejecting(rng, d, (d as f64).sqrt()))
            .collect();
        if !mix.is_empty() {
            let ms: Vec<usize> = mix
                .iter()
                .map(|_| self.ctx.data.sample_state(rng))
                .collect();
            let bm = b_rows(bnet, &ms);
            for (r, &i) in mix.iter().enumerate() {
                zs[i] = (0..d).map(|t| bm[(r, t)]).collect();
            }
        }
        zs
    }

    /// One step on a batch of dataset transitions, one latent per row: the loss
    /// ([`fb_loss_weighted`], plus the penalty when set) and the gradients at F's and B's
    /// outputs.
    fn transitions(
        &self,
        nets: &mut Nets,
        rng: &mut StdRng,
        batch: usize,
    ) -> Result<(f64, Vec<Mat<f32>>)> {
        let p = &self.core.params;
        let (d, h) = (p.d, self.heads);
        let tb = Batches::transitions(self.ctx.data, batch, rng);
        let n = tb.idx.len();
        let zs = self.latents(&nets.online[1], rng, n);
        // Targets: T = Fbar_{k*}(s'_i, a*_i, z_i)^T Bbar(s'_j).
        let ft = h.input(&tb.next, &zs).predict(&nets.target[0]);
        let bt = b_rows(&nets.target[1], &tb.next);
        let greedy: Vec<(usize, usize)> =
            (0..n).map(|i| h.greedy(ft.as_ref(), i, &zs[i])).collect();
        let fstar = Mat::from_fn(n, d, |i, t| {
            let (a, k) = greedy[i];
            ft[(i, h.col(k, a) + t)] as f64
        });
        let target = &fstar * bt.transpose();
        let fo = h.input(&tb.s, &zs).forward(&mut nets.online[0]);
        let f_rows: [Mat<f64>; 2] = std::array::from_fn(|k| {
            Mat::from_fn(n, d, |i, t| fo[(i, h.col(k, tb.a[i]) + t)] as f64)
        });
        let by = to_f64(&nets.online[1].forward_one_hot(&tb.next).to_owned());
        let bo = normalise_rows(&by);
        let (mut loss, dfs, db) = fb_loss_weighted(
            [&f_rows[0], &f_rows[1]],
            &bo,
            &target,
            self.gamma,
            1.0 - self.gamma,
            p.ortho_coef,
            tb.full,
        );
        let mut gf = Mat::<f32>::zeros(n, nets.online[0].output_dim());
        for k in 0..2 {
            for i in 0..n {
                let c = h.col(k, tb.a[i]);
                for t in 0..d {
                    gf[(i, c + t)] = dfs[k][(i, t)] as f32;
                }
            }
        }
        if let Some(pen) = &self.core.penalty {
            loss += pen.add(h, &fo, &zs, &tb.a, &mut gf);
        }
        Ok((loss, vec![gf, b_output_grad(&by, &db)]))
    }

    /// One state-major step: `K` latents, each over every free state and every action
    /// ([`sweep_loss`], averaged over the latents), plus the `rho`-weighted
    /// orthonormality loss of `B` over the free states ([`ortho_loss`]).
    fn sweep(
        &self,
        nets: &mut Nets,
        rng: &mut StdRng,
        table: &StateTable,
        k_lat: usize,
    ) -> Result<(f64, Vec<Mat<f32>>)> {
        let p = &self.core.params;
        let (d, nf, h) = (p.d, table.len(), self.heads);
        let zs = self.latents(&nets.online[1], rng, k_lat);
        let input = h.sweep_input(&table.free, &zs);
        let bt = b_rows(&nets.target[1], &table.free);
        let by = to_f64(&nets.online[1].forward_one_hot(&table.free).to_owned());
        let bo = normalise_rows(&by);
        let width = nets.online[0].output_dim();
        // Both passes reuse their networks' buffers (the target's as `predict` computes it).
        let ft = input.forward_view(&mut nets.target[0]);
        let fo = input.forward_view(&mut nets.online[0]);
        let mut gf = Mat::<f32>::zeros(k_lat * nf, width);
        let mut db = Mat::<f64>::zeros(nf, d);
        let mut loss = 0.0;
        let inv_k = 1.0 / k_lat as f64;
        for (k, z) in zs.iter().enumerate() {
            let (l, dfs, dbk) = self.sweep_latent(table, (ft, fo), (&bt, &bo), k, z);
            loss += inv_k * l;
            db += inv_k * dbk;
            // Row `r = i * A + a` of head `hd` goes to row `k * nf + i`, action block `a`
            // (each entry written once; column by column).
            for (hd, df) in dfs.iter().enumerate() {
                for a in 0..N_ACTIONS {
                    for t in 0..d {
                        let c = h.col(hd, a) + t;
                        let (src, mut dst) = (df.col(t), gf.col_mut(c));
                        for i in 0..nf {
                            dst[k * nf + i] = (inv_k * src[i * N_ACTIONS + a]) as f32;
                        }
                    }
                }
            }
        }
        if p.ortho_coef > 0.0 {
            let (lo, dbo) = ortho_loss(&bo, &table.rho, p.ortho_coef);
            loss += lo;
            db += dbo;
        }
        Ok((loss, vec![gf, b_output_grad(&by, &db)]))
    }

    /// The sweep loss of latent `k` (`z`): its greedy target from the target outputs `ft` and
    /// target `bt`, the online heads' rows of `fo` against the normalised online `bo`.
    fn sweep_latent(
        &self,
        table: &StateTable,
        (ft, fo): (MatRef<'_, f32>, MatRef<'_, f32>),
        (bt, bo): (&Mat<f64>, &Mat<f64>),
        k: usize,
        z: &[f64],
    ) -> (f64, Vec<Mat<f64>>, Mat<f64>) {
        let (d, nf, h) = (self.core.params.d, table.len(), self.heads);
        let rows = nf * N_ACTIONS;
        let greedy: Vec<(usize, usize)> = (0..nf).map(|j| h.greedy(ft, k * nf + j, z)).collect();
        // Each free state's greedy target row once (`nf x d`) and its target measure row
        // `F*(s_j) B_target^T` once (`nf x nf`); row `r` of the target takes that of its
        // successor `next[r]` (a gather of the product's rows: the values of the product of the
        // gathered `F*` rows, a fifth of its cost); the online rows column by column.
        let star = Mat::from_fn(nf, d, |j, t| {
            let (a, hd) = greedy[j];
            ft[(k * nf + j, h.col(hd, a) + t)] as f64
        });
        let tstar = &star * bt.transpose();
        let mut target = Mat::<f64>::zeros(rows, tstar.ncols());
        for c in 0..tstar.ncols() {
            let src = col_slice(tstar.as_ref(), c);
            for (x, &j) in col_slice_mut(target.as_mut(), c)
                .iter_mut()
                .zip(&table.next)
            {
                *x = src[j];
            }
        }
        let f_rows: [Mat<f64>; 2] = std::array::from_fn(|hd| {
            let mut f = Mat::<f64>::zeros(rows, d);
            for t in 0..d {
                for a in 0..N_ACTIONS {
                    let src = &col_slice(fo, h.col(hd, a) + t)[k * nf..(k + 1) * nf];
                    let dst = col_slice_mut(f.as_mut(), t);
                    for (i, &v) in src.iter().enumerate() {
                        dst[i * N_ACTIONS + a] = v as f64;
                    }
                }
            }
            f
        });
        sweep_loss(
            &[&f_rows[0], &f_rows[1]],
            bo,
            &target,
            &table.rho,
            &table.next,
            self.gamma,
            1.0 - self.gamma,
        )
    }
}
