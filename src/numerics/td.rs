//! The TD trainer shared by the families fitted by temporal differences (FB and VC-FB through
//! [`crate::numerics::fb_core`], one-step FB, the `sf` phase, PSM's optional Adam steps): the
//! loop, the parameter stores ([`Nets`]: networks with target copies and one Adam each;
//! [`Tables`]: `f64` tables with target copies and one Adam over all of them), the learning-rate
//! schedule, the finite-loss check, Polyak averaging, checkpoints, and the batch source
//! ([`Batches`]: dataset transitions, full batch or sampled, or state-major sweeps). A family
//! supplies only its targets and its loss: one closure that reads the target parameters, builds
//! its rows and returns the loss with its gradient.
//!
//! # The loop ([`train`])
//!
//! For `t = 0, .., steps - 1`, with online parameters `theta` and targets `thetabar`
//! (initially `thetabar = theta`):
//!
//! 1. `lr_t = lr_final + (lr - lr_final) (1 + cos(pi t / steps)) / 2` (cosine decay), or
//!    `lr_t = lr` when `lr_final` is unset ([`scheduled_lr`]), on every optimiser;
//! 2. `(L_t, g_t) = loss(theta, thetabar)`: the family's step (targets from `thetabar`, its rows
//!    from its [`Batches`]); `g_t` is the gradient at each network's output (for [`Tables`],
//!    at each table);
//! 3. `L_t` must be finite, else training fails with `"<family>: loss is not finite"`;
//! 4. for each network in order: `theta <- Adam(theta, dL_t/dtheta)` (backward from `g_t`);
//! 5. for each network in order: `thetabar <- (1 - tau) thetabar + tau theta`;
//! 6. when `t + 1` is listed in `checkpoints`: `on_checkpoint(t + 1, model, L_t)` (the
//!    families' learning curves snapshot at [`curve_steps`], ten evenly spaced steps).
//!
//! It returns `L_{steps - 1}` (0 when `steps = 0`).
//!
//! # Adding a TD family
//!
//! Its targets and its loss only: build the networks, then one call to [`train`]. TD(0) values
//! of a three-cell chain `0 -> 1 -> 2 -> 2` with reward 1 on arriving at cell 2, loss
//! `L = 0.5 mean_s (V(s) - r(s') - gamma Vbar(s'))^2`:
//!
//! ```
//! use faer::Mat;
//! use urlab::nn::MlpBuilder;
//! use urlab::numerics::td::{Nets, TdConfig, train};
//!
//! let (next, r, gamma) = ([1usize, 2, 2], [0.0, 1.0, 1.0], 0.5);
//! let x = Mat::<f32>::identity(3, 3);
//! let mut nets = Nets::new(vec![MlpBuilder::new(&[3, 16, 1]).build(0)], 1e-2);
//! let cfg = TdConfig { family: "td0", steps: 2000, lr: 1e-2, lr_final: None, tau: 0.1 };
//! let loss = train(&cfg, &mut nets, &[], |nets| {
//!     let vbar = nets.target[0].predict(x.as_ref()); // the targets
//!     let v = nets.online[0].forward(x.as_ref());
//!     let mut g = Mat::<f32>::zeros(3, 1);
//!     let mut loss = 0.0;
//!     for s in 0..3 {
//!         let e = v[(s, 0)] as f64 - (r[s] + gamma * vbar[(next[s], 0)] as f64);
//!         loss += 0.5 * e * e / 3.0; // the loss and its gradient
//!         g[(s, 0)] = (e / 3.0) as f32;
//!     }
//!     Ok((loss, vec![g]))
//! }, |_, _, _| {})
//! .unwrap();
//! let v = nets.online[0].predict(x.as_ref());
//! assert!(loss < 1e-3 && (v[(2, 0)] - 2.0).abs() < 0.1); // V(2) = 1 / (1 - gamma)
//! ```
//!
//! VC-FB is the worked case in the crate: FB's targets and loss plus one penalty term
//! ([`crate::numerics::fb_core::FbPenalty`], implemented in `learn::cfb`).

use crate::data::{Dataset, StateTable};
use crate::error::{Error, Result};
use crate::nn::{Adam, Mlp, polyak};
use faer::Mat;
use rand::rngs::StdRng;

/// The loop's settings: the family's name (for errors), the number of steps, the learning
/// rate and its optional cosine-decay end point, the Polyak rate of the targets.
#[derive(Clone, Copy, Debug)]
pub struct TdConfig {
    pub family: &'static str,
    pub steps: usize,
    pub lr: f64,
    pub lr_final: Option<f64>,
    pub tau: f64,
}

/// Online parameters, their targets and their optimisers: what [`train`] updates.
pub trait TdModel {
    /// The gradient the family's loss returns (at the networks' outputs, or at the tables).
    type Grad;
    /// Sets the learning rate of every optimiser.
    fn set_lr(&mut self, lr: f64);
    /// One optimiser step per parameter group, in order, from the gradient.
    fn apply(&mut self, grad: &Self::Grad);
    /// Polyak averaging of every target towards its online parameters.
    fn polyak(&mut self, tau: f64);
}

/// The TD loop (module doc). `loss` is the family's step: its targets from the model's target
/// parameters and its loss with the gradient; `on_checkpoint(step, model, loss)` runs after
/// each step listed in `checkpoints`. Returns the last step's loss.
pub fn train<M: TdModel>(
    cfg: &TdConfig,
    model: &mut M,
    checkpoints: &[usize],
    mut loss: impl FnMut(&mut M) -> Result<(f64, M::Grad)>,
    mut on_checkpoint: impl FnMut(usize, &M, f64),
) -> Result<f64> {
    let mut last = 0.0;
    for step in 0..cfg.steps {
        model.set_lr(scheduled_lr(cfg.lr, cfg.lr_final, step, cfg.steps));
        let (l, grad) = loss(model)?;
        if !l.is_finite() {
            return Err(Error::Failed(format!("{}: loss is not finite", cfg.family)));
        }
        model.apply(&grad);
        model.polyak(cfg.tau);
        last = l;
        if checkpoints.contains(&(step + 1)) {
            on_checkpoint(step + 1, model, last);
        }
    }
    Ok(last)
}

/// Networks (`f32` MLPs), a target copy of each and one Adam each. The gradient is one matrix
/// per network, at its output rows of the last `forward`; Polyak averaging is
/// [`crate::nn::polyak`].
pub struct Nets {
    pub online: Vec<Mlp<f32>>,
    pub target: Vec<Mlp<f32>>,
    opts: Vec<Adam<f32>>,
}

impl Nets {
    /// The networks `online`, their targets (copies) and Adam at learning rate `lr` for each.
    pub fn new(online: Vec<Mlp<f32>>, lr: f64) -> Nets {
        let target = online.clone();
        let opts = online.iter().map(|n| Adam::for_mlp(n, lr)).collect();
        Nets {
            online,
            target,
            opts,
        }
    }
}

impl TdModel for Nets {
    type Grad = Vec<Mat<f32>>;
    fn set_lr(&mut self, lr: f64) {
        for o in &mut self.opts {
            o.lr = lr;
        }
    }
    fn apply(&mut self, grad: &Vec<Mat<f32>>) {
        for ((net, opt), g) in self.online.iter_mut().zip(&mut self.opts).zip(grad) {
            net.zero_grad();
            net.backward_params(g.as_ref());
            opt.step(net);
        }
    }
    fn polyak(&mut self, tau: f64) {
        for (t, o) in self.target.iter_mut().zip(&self.online) {
            polyak(t, o, tau);
        }
    }
}

/// One `f64` parameter table of [`Tables`]: a matrix (packed column by column) or a vector.
#[derive(Clone, Debug)]
pub enum Table {
    Mat(Mat<f64>),
    Vec(Vec<f64>),
}

impl Table {
    fn len(&self) -> usize {
        match self {
            Table::Mat(m) => m.nrows() * m.ncols(),
            Table::Vec(v) => v.len(),
        }
    }
    /// The matrix (panics on a vector: a family's own layout error).
    pub fn mat(&self) -> &Mat<f64> {
        match self {
            Table::Mat(m) => m,
            Table::Vec(_) => panic!("Table::mat on a vector table"),
        }
    }
    /// The vector (panics on a matrix: a family's own layout error).
    pub fn vec(&self) -> &[f64] {
        match self {
            Table::Vec(v) => v,
            Table::Mat(_) => panic!("Table::vec on a matrix table"),
        }
    }
    /// Writes the entries into `out` (column by column for a matrix).
    fn gather(&self, out: &mut [f64]) {
        match self {
            Table::Mat(m) => {
                let mut o = 0;
                for c in 0..m.ncols() {
                    for r in 0..m.nrows() {
                        out[o] = m[(r, c)];
                        o += 1;
                    }
                }
            }
            Table::Vec(v) => out.copy_from_slice(v),
        }
    }
    /// `f(entry, packed value)` for every entry, in the order of [`Table::gather`].
    fn update(&mut self, src: &[f64], mut f: impl FnMut(&mut f64, f64)) {
        match self {
            Table::Mat(m) => {
                let mut o = 0;
                for c in 0..m.ncols() {
                    for r in 0..m.nrows() {
                        f(&mut m[(r, c)], src[o]);
                        o += 1;
                    }
                }
            }
            Table::Vec(v) => {
                for (x, &s) in v.iter_mut().zip(src) {
                    f(x, s);
                }
            }
        }
    }
}

/// `f64` tables, a target copy of each and one Adam over all of them (the tables packed in
/// order into one parameter vector). The gradient is one table per table; Polyak averaging is
/// `thetabar <- thetabar + tau (theta - thetabar)`.
pub struct Tables {
    pub online: Vec<Table>,
    pub target: Vec<Table>,
    opt: Adam<f64>,
    params: Vec<f64>,
    grads: Vec<f64>,
}

impl Tables {
    /// The tables `online`, their targets (copies) and Adam at learning rate `lr`.
    pub fn new(online: Vec<Table>, lr: f64) -> Tables {
        let total = online.iter().map(Table::len).sum();
        Tables {
            target: online.clone(),
            online,
            opt: Adam::new(total, lr),
            params: vec![0.0; total],
            grads: vec![0.0; total],
        }
    }
    /// The offsets of each table in the packed vector.
    fn spans(&self) -> Vec<std::ops::Range<usize>> {
        let mut o = 0;
        self.online
            .iter()
            .map(|t| {
                let r = o..o + t.len();
                o = r.end;
                r
            })
            .collect()
    }
}

impl TdModel for Tables {
    type Grad = Vec<Table>;
    fn set_lr(&mut self, lr: f64) {
        self.opt.lr = lr;
    }
    fn apply(&mut self, grad: &Vec<Table>) {
        let spans = self.spans();
        for ((t, g), r) in self.online.iter().zip(grad).zip(&spans) {
            t.gather(&mut self.params[r.clone()]);
            g.gather(&mut self.grads[r.clone()]);
        }
        self.opt.step_slices(&mut self.params, &self.grads);
        for (t, r) in self.online.iter_mut().zip(&spans) {
            t.update(&self.params[r.clone()], |x, p| *x = p);
        }
    }
    fn polyak(&mut self, tau: f64) {
        let spans = self.spans();
        for ((t, o), r) in self.target.iter_mut().zip(&self.online).zip(&spans) {
            o.gather(&mut self.params[r.clone()]);
            t.update(&self.params[r.clone()], |x, p| *x += tau * (p - *x));
        }
    }
}

/// The learning rate at `step` of `steps`: constant, or a cosine decay from `lr` to `lr_final`.
pub fn scheduled_lr(lr: f64, lr_final: Option<f64>, step: usize, steps: usize) -> f64 {
    match lr_final {
        None => lr,
        Some(f) => {
            let x = step as f64 / steps.max(1) as f64;
            f + 0.5 * (lr - f) * (1.0 + (std::f64::consts::PI * x).cos())
        }
    }
}

/// The steps at which TD learners keep a snapshot for learning curves: ten, evenly spaced.
pub fn curve_steps(steps: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (1..=10)
        .map(|k| k * steps / 10)
        .filter(|&s| s > 0)
        .collect();
    v.dedup();
    v
}

/// Where a step's rows come from.
pub enum Batches {
    /// Dataset transitions: every one in order when the phase asks for at least the whole
    /// dataset under the full-batch regime, else `batch` (or the `[data] batch = "minibatch"`
    /// size) drawn with replacement ([`Dataset::batch_indices`]).
    Transitions { batch: usize },
    /// State-major sweeps over the full-coverage table: `latents` latents per step, each over
    /// every free state and every action.
    Sweep { table: StateTable, latents: usize },
}

/// One batch of dataset transitions: their indices, sources, actions and successors, and
/// whether it is the whole dataset in order (`full`).
pub struct TransitionBatch {
    pub idx: Vec<usize>,
    pub s: Vec<usize>,
    pub a: Vec<usize>,
    pub next: Vec<usize>,
    pub full: bool,
}

impl Batches {
    /// Sweeps of `sweep_latents` latents when that is positive, the regime is full batch and
    /// the dataset is state-complete ([`Dataset::is_state_complete`]); else transitions.
    pub fn new(data: &Dataset, batch: usize, sweep_latents: usize) -> Batches {
        let table = if sweep_latents > 0 && data.minibatch.is_none() {
            StateTable::try_new(data)
        } else {
            None
        };
        match table {
            Some(table) => Batches::Sweep {
                table,
                latents: sweep_latents,
            },
            None => Batches::Transitions { batch },
        }
    }
    /// A batch of `batch` dataset transitions ([`Batches::Transitions`]).
    pub fn transitions(data: &Dataset, batch: usize, rng: &mut StdRng) -> TransitionBatch {
        let full = data.minibatch.is_none() && batch >= data.len();
        let idx = data.batch_indices(rng, batch);
        let tr: Vec<_> = idx.iter().map(|&i| data.transitions[i]).collect();
        TransitionBatch {
            s: tr.iter().map(|t| t.s).collect(),
            a: tr.iter().map(|t| t.a).collect(),
            next: tr.iter().map(|t| t.next).collect(),
            idx,
            full,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`Tables`] is one Adam over the tables packed in order (a matrix column by column) and
    /// `thetabar + tau (theta - thetabar)`: checked against a hand-packed [`Adam::step_slices`].
    #[test]
    fn tables_step_is_one_packed_adam_and_polyak() {
        let phi = Mat::from_fn(3, 2, |i, j| (i as f64 + 1.0) * (j as f64 - 0.5));
        let b = vec![0.3, -0.2];
        let mut model = Tables::new(vec![Table::Mat(phi.clone()), Table::Vec(b.clone())], 0.1);
        let grad = |k: usize| {
            vec![
                Table::Mat(Mat::from_fn(3, 2, |i, j| (i * 2 + j + k) as f64 - 2.0)),
                Table::Vec(vec![1.0 + k as f64, -0.5]),
            ]
        };
        let mut opt = Adam::<f64>::new(8, 0.1);
        let mut theta: Vec<f64> = (0..2)
            .flat_map(|j| (0..3).map(move |i| (i, j)))
            .map(|(i, j)| phi[(i, j)])
            .chain(b.iter().copied())
            .collect();
        let mut bar = theta.clone();
        let mut k = 0;
        let cfg = TdConfig {
            family: "test",
            steps: 3,
            lr: 0.1,
            lr_final: None,
            tau: 0.25,
        };
        train(
            &cfg,
            &mut model,
            &[],
            |_| {
                k += 1;
                Ok((1.0, grad(k)))
            },
            |_, _, _| {},
        )
        .unwrap();
        for k in 1..=3 {
            let mut g = vec![0.0; 8];
            let gr = grad(k);
            gr[0].gather(&mut g[..6]);
            gr[1].gather(&mut g[6..]);
            opt.step_slices(&mut theta, &g);
            for (t, &o) in bar.iter_mut().zip(&theta) {
                *t += 0.25 * (o - *t);
            }
        }
        let (mut got, mut got_bar) = (vec![0.0; 8], vec![0.0; 8]);
        model.online[0].gather(&mut got[..6]);
        model.online[1].gather(&mut got[6..]);
        model.target[0].gather(&mut got_bar[..6]);
        model.target[1].gather(&mut got_bar[6..]);
        assert_eq!(got, theta);
        assert_eq!(got_bar, bar);
        assert_ne!(got, got_bar);
    }

    /// A non-finite loss stops training with the family's name; checkpoints see their steps.
    #[test]
    fn train_checks_the_loss_and_calls_checkpoints() {
        let mut model = Tables::new(vec![Table::Vec(vec![0.0])], 0.1);
        let cfg = TdConfig {
            family: "fam",
            steps: 4,
            lr: 0.1,
            lr_final: None,
            tau: 0.5,
        };
        let mut seen = Vec::new();
        let last = train(
            &cfg,
            &mut model,
            &[2, 4],
            |m| Ok((m.online[0].vec()[0], vec![Table::Vec(vec![1.0])])),
            |s, _, l| seen.push((s, l)),
        )
        .unwrap();
        assert_eq!(seen.len(), 2);
        assert_eq!((seen[0].0, seen[1].0), (2, 4));
        assert_eq!(last, seen[1].1);
        assert!(last < 0.0);
        let err = train(
            &cfg,
            &mut model,
            &[],
            |_| Ok((f64::NAN, vec![Table::Vec(vec![1.0])])),
            |_, _, _| {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("fam: loss is not finite"), "{err}");
    }
}
