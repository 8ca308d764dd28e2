//! The forward-backward training core shared by the FB families (`learn::fb`, and
//! `learn::cfb` with its value-conservative penalty): FB's params, its all-pairs loss, the
//! trained representation and the training loop (transition batches or state-major sweeps).
//! The objective, conventions and deviations are specified in `learn::fb`'s module doc; the
//! penalty in `learn::cfb`'s.

use crate::contract::Context;
use crate::data::StateTable;
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::{Adam, Mlp, MlpBuilder, polyak};
use crate::numerics::cells::{onehot, to_f64};
use crate::numerics::forward::{ForwardNet, scheduled_lr, sweep_rows};
use crate::numerics::measure_loss::{
    normalise_rows, normalise_rows_backward, ortho_loss, sweep_loss, value_conservative_penalty,
};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::rng::{rng, sphere_rejecting};
use faer::Mat;
use rand::RngExt;
use rand::rngs::StdRng;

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

/// Networks, targets and optimisers of one FB training run.
pub struct FbState {
    fwd: ForwardNet,
    bnet: Mlp<f32>,
    f_target: Mlp<f32>,
    b_target: Mlp<f32>,
    opt_f: Adam<f32>,
    opt_b: Adam<f32>,
    rng: StdRng,
}

/// FB's trainer: its params and the weight `conservative` of the value-conservative penalty
/// (0: plain FB).
#[derive(Clone, Debug)]
pub struct FbCore {
    pub params: FbParams,
    pub conservative: f64,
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
        let table =
            if p.sweep_latents > 0 && ctx.data.minibatch.is_none() && self.conservative == 0.0 {
                StateTable::try_new(ctx.data)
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
        let full = ctx.data.minibatch.is_none() && p.batch >= ctx.data.len();
        let n = if full {
            ctx.data.len()
        } else {
            ctx.data.minibatch.unwrap_or(p.batch)
        };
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
        let (mut loss, dfs, db) = fb_loss_weighted(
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
        if self.conservative > 0.0 {
            loss += self.conservative * self.penalty(st, &fo, &zs, &a, &mut gf);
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

    /// The value-conservative penalty ([`value_conservative_penalty`]) of the online outputs
    /// `fo` (every action column of both heads, one latent per row), its gradient times
    /// `self.conservative` added into `gf`; returns the penalty.
    fn penalty(
        &self,
        st: &FbState,
        fo: &Mat<f32>,
        zs: &[Vec<f64>],
        a: &[usize],
        gf: &mut Mat<f32>,
    ) -> f64 {
        let (n, d) = (zs.len(), self.params.d);
        let q: Vec<Mat<f64>> = (0..2)
            .map(|k| {
                Mat::from_fn(n, N_ACTIONS, |i, act| {
                    let c = st.fwd.col(k, act);
                    (0..d).map(|t| fo[(i, c + t)] as f64 * zs[i][t]).sum()
                })
            })
            .collect();
        let (pen, dq) = value_conservative_penalty(&q, a);
        for (k, g) in dq.iter().enumerate() {
            for i in 0..n {
                for act in 0..N_ACTIONS {
                    let c = st.fwd.col(k, act);
                    let w = self.conservative * g[(i, act)];
                    for t in 0..d {
                        gf[(i, c + t)] += (w * zs[i][t]) as f32;
                    }
                }
            }
        }
        pen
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
