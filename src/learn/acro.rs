//! ACRO (Islam et al. 2023, "Principled Offline RL with Agent-Centric Representations",
//! `manantomar/agent-centric-representations`): a multi-step inverse-dynamics encoder, the
//! paper's CR representative. Its Table 3 row is `acro` + `rl` (a small head trained with
//! double DQN on the frozen encoder, the generic `rl` phase); `acro` + `sf` gives CR+SF.
//!
//! # Loss
//!
//! On the dataset's trajectories ([`crate::data::Dataset::trajectories`]: its own episodes
//! when it has them, else random walks stitched from its seen pairs, which end early at a
//! state without seen actions), sample `(s_t, a_t, s_{t+k})` with `k` uniform in
//! `1..=min(k_max, len)` (`k_max = 14`, `len` the trajectory's length) and minimise the cross-entropy over the 5 actions
//!
//! `L(phi, f) = mean_i -log softmax(f([phi(s_t); phi(s_{t+k})]))[a_t]`,
//!
//! with `phi = tanh(LayerNorm(MLP(onehot(s))))` (the encoder ends in LayerNorm + tanh) and `f`
//! an MLP `2d -> h -> 5`. Stay and a bump into a wall produce the same `s_{t+1}`, so the loss
//! has a floor above 0 (and the inverse accuracy a ceiling below 1).
//!
//! # Successor-measure convention
//!
//! This family learns state features only; it predicts no successor measure itself. The
//! generic `sf`/`rl` phases built on `phi` use the [measure convention](crate::exact#measure-convention) (rows sum to
//! `1/(1-gamma)`, counting `s_{t+1}`).
//!
//! # Features
//!
//! `phi(s)` over all 121 cells (`S x d`, entries in (-1, 1)).
//!
//! # Implementation note
//!
//! States are one-hot: each step runs the encoder once on the dataset's cells
//! ([`crate::numerics::cells::CellRows`]), gathers the rows the
//! batch needs, and scatters the head's input gradient back (identical to a per-sample pass).
//!
//! # Deviations from the paper
//!
//! * The inverse model does not take `k` as an input (the brief's `p(a_t | phi(s_t),
//!   phi(s_{t+k}))`); ACRO's code also conditions on `k` in some variants.
//! * Trajectories are random walks stitched from the full-coverage dataset (the paper's
//!   datasets are logged trajectories).
//! * Sizes are ours (see the params).

use crate::contract::capabilities;
use crate::contract::{Context, Learner, Representation, StateFeatures};
use crate::data::Dataset;
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::{Adam, Mlp, MlpBuilder, Scalar, loss};
use crate::numerics::cells::{CellRows, all_cells, to_f64};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy;
use crate::rng::{derive_seed, rng};
use faer::{Mat, MatRef};
use rand::RngExt;

/// ACRO hyper-parameters. Defaults: `d = 32`, encoder hidden `[256, 256]`, head hidden 256,
/// `k_max = 14`, 400 walks of 100 steps, 2000 steps of batch 512 (the budget cut of
/// `results/budget_frontier.md`, from 3000), lr 1e-3.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcroParams {
    pub dim: usize,
    pub hidden: Vec<usize>,
    pub head_hidden: usize,
    pub k_max: usize,
    pub walks: usize,
    pub walk_len: usize,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
}

impl Default for AcroParams {
    fn default() -> Self {
        AcroParams {
            dim: 32,
            hidden: vec![256, 256],
            head_hidden: 256,
            k_max: 14,
            walks: 400,
            walk_len: 100,
            steps: 2000,
            batch: 512,
            lr: 1e-3,
        }
    }
}

impl ParamGuard for AcroParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("dim", self.dim)?;
        check::widths("hidden", &self.hidden)?;
        check::count("head_hidden", self.head_hidden)?;
        check::walks(self.k_max, self.walks, self.walk_len)?;
        check::minibatch(self.steps, self.batch, self.lr)
    }
}

pub struct Acro {
    params: AcroParams,
}

impl crate::profile::FromParams for Acro {
    type Params = AcroParams;
    fn from_checked(params: AcroParams) -> Self {
        Acro { params }
    }
}

/// The trained encoder and inverse head.
pub struct AcroModel {
    phi: Mat<f64>,
    head: Mlp<f32>,
    /// Inverse accuracy at `k = 1` on the dataset, and its ceiling.
    acc_k1: (f64, f64),
}

/// `[phi(s_i); phi(t_i)]` rows (`n x 2d`).
fn gather_pairs<T: Scalar>(phi: MatRef<'_, T>, s: &[usize], t: &[usize]) -> Mat<T> {
    let d = phi.ncols();
    Mat::from_fn(s.len(), 2 * d, |i, j| {
        if j < d {
            phi[(s[i], j)]
        } else {
            phi[(t[i], j - d)]
        }
    })
}

/// Inverse-model cross-entropy as a function of the encoder output `phi` (`S x d`):
/// returns `(L, dL/dphi)` and accumulates the head's parameter gradients.
pub fn inverse_loss<T: Scalar>(
    head: &mut Mlp<T>,
    phi: MatRef<'_, T>,
    s: &[usize],
    t: &[usize],
    a: &[usize],
) -> (T, Mat<T>) {
    let d = phi.ncols();
    let input = gather_pairs(phi, s, t);
    let logits = head.forward(input.as_ref());
    let (l, g) = loss::softmax_cross_entropy(logits.as_ref(), a);
    let gin = head.backward(g.as_ref());
    let mut gphi = Mat::<T>::zeros(phi.nrows(), d);
    for i in 0..s.len() {
        for j in 0..d {
            gphi[(s[i], j)] += gin[(i, j)];
            gphi[(t[i], j)] += gin[(i, j + d)];
        }
    }
    (l, gphi)
}

impl Learner for Acro {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let p = &self.params;
        let data = ctx.data;
        let s_n = data.n_states;
        let mut sizes = vec![s_n];
        sizes.extend(&p.hidden);
        sizes.push(p.dim);
        let mut enc: Mlp<f32> = MlpBuilder::new(&sizes)
            .layer_norm_tanh_output(true)
            .build(derive_seed(ctx.seed, "acro/enc"));
        let mut head: Mlp<f32> = MlpBuilder::new(&[2 * p.dim, p.head_hidden, N_ACTIONS])
            .build(derive_seed(ctx.seed, "acro/head"));
        let mut opt_e = Adam::for_mlp(&enc, p.lr);
        let mut opt_h = Adam::for_mlp(&head, p.lr);
        let mut r = rng(ctx.seed, "acro/walks");
        let walks: Vec<_> = data
            .trajectories(&mut r, p.walks, p.walk_len)
            .into_iter()
            .filter(|w| !w.is_empty())
            .collect();
        if walks.is_empty() {
            return Err(Error::Failed(
                "acro: the dataset gives no trajectory of one step or more".into(),
            ));
        }
        // The loss reads only the dataset's cells (walks stay among them): the encoder runs on
        // those rows (`CellRows`: the same values and gradients as a pass over every cell).
        let rows = CellRows::of_dataset(data);
        let (mut s, mut t, mut a) = (vec![0; p.batch], vec![0; p.batch], vec![0; p.batch]);
        for _ in 0..p.steps {
            for i in 0..p.batch {
                let w = &walks[r.random_range(0..walks.len())];
                let k = r.random_range(1..=p.k_max.min(w.len()));
                let t0 = r.random_range(0..=w.len() - k);
                s[i] = w.states[t0];
                a[i] = w.actions[t0];
                t[i] = w.states[t0 + k];
            }
            enc.zero_grad();
            head.zero_grad();
            let phi = rows.scatter(enc.forward_one_hot(&rows.cells));
            let (l, gphi) = inverse_loss(&mut head, phi.as_ref(), &s, &t, &a);
            if !l.is_finite() {
                return Err(Error::Failed("acro: inverse loss diverged".into()));
            }
            enc.backward_params(rows.gather(gphi.as_ref()).as_ref());
            opt_e.step(&mut enc);
            opt_h.step(&mut head);
        }
        let mut model = AcroModel {
            phi: to_f64(&enc.predict_one_hot(&all_cells(s_n))),
            head,
            acc_k1: (0.0, 0.0),
        };
        model.acc_k1 = (model.inverse_accuracy(data), inverse_ceiling(data));
        Ok(Box::new(model))
    }
}

impl AcroModel {
    /// Fraction of dataset transitions whose action the inverse model (at `k = 1`) ranks first.
    pub fn inverse_accuracy(&self, data: &Dataset) -> f64 {
        let s: Vec<usize> = data.transitions.iter().map(|t| t.s).collect();
        let t: Vec<usize> = data.transitions.iter().map(|t| t.next).collect();
        let phi = Mat::<f32>::from_fn(self.phi.nrows(), self.phi.ncols(), |i, j| {
            self.phi[(i, j)] as f32
        });
        let logits = self
            .head
            .predict(gather_pairs(phi.as_ref(), &s, &t).as_ref());
        let hits = data
            .transitions
            .iter()
            .enumerate()
            .filter(|(i, tr)| {
                policy::argmax((0..N_ACTIONS).map(|a| logits[(*i, a)] as f64)) == tr.a
            })
            .count();
        hits as f64 / data.len() as f64
    }
}

/// The best achievable `k = 1` inverse accuracy: transitions sharing `(s, s')` (stay and wall
/// bumps) cannot be told apart, so at most one per distinct pair is right.
pub fn inverse_ceiling(data: &Dataset) -> f64 {
    let mut pairs: Vec<(usize, usize)> = data.transitions.iter().map(|t| (t.s, t.next)).collect();
    pairs.sort();
    pairs.dedup();
    pairs.len() as f64 / data.len() as f64
}

capabilities! {
    AcroModel: features;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![
            ("inverse_accuracy_k1".into(), self.acc_k1.0),
            ("inverse_ceiling_k1".into(), self.acc_k1.1),
        ]
    }
}

impl StateFeatures for AcroModel {
    fn phi(&self) -> &Mat<f64> {
        &self.phi
    }
}
