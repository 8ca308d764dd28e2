//! CSF (Zheng, Eysenbach et al. 2025, "Can a MISL Fly? ... Contrastive Successor Features",
//! `jens321/csf`): a contrastive state representation `phi` for skill discovery, the paper's
//! MISL+SF row (`csf` + `sf`). The generic `sf` phase then learns successor features over `phi`
//! and infers `z` by least squares.
//!
//! # Loss
//!
//! For a transition `(s, s')` paired with a unit skill vector `z` (rule below), with
//! `Delta = phi(s') - phi(s)` and `M` fresh samples `z'_1..z'_M` uniform on the unit sphere
//! (drawn anew at every step, shared by the batch), maximise
//!
//! `J(phi) = mean_i [ Delta_i^T z_i - lambda * log sum_j exp(Delta_i^T z'_j) ]`, `lambda = 5`,
//!
//! i.e. minimise `L = -J` by Adam. The positive term pulls each step along its skill; the
//! contrastive term bounds how far a step may move in any direction (it plays the role of
//! METRA's `||phi(s') - phi(s)|| <= 1` constraint). Gradient, with `p_ij = softmax_j(Delta_i^T
//! z'_j)`: `dL/dDelta_i = -(z_i - lambda sum_j p_ij z'_j) / n`.
//!
//! # Offline pairing rule (hindsight segment skills)
//!
//! Online, `z` is the skill whose policy produced the transition. Offline there is no skill, and
//! a `z` drawn independently of the transition makes the positive term vanish in expectation
//! (then nothing but the contrastive term acts and `phi` shrinks). We cut the dataset's
//! trajectories ([`crate::data::Dataset::trajectories`]: its own episodes when it has them,
//! else random walks stitched from its seen pairs, ending early at a state without seen
//! actions) into segments `s_{t0}, ..., s_{t0+k}` (`k` uniform in `1..=min(k_max, len)`), label the whole segment with the direction it travelled in `phi`-space,
//! `z = (phi(s_{t0+k}) - phi(s_{t0})) / ||phi(s_{t0+k}) - phi(s_{t0})||` (no gradient through
//! `z`; a fresh sphere sample when that displacement is numerically zero), and train on one
//! transition `(s_t, s_{t+1})`, `t` uniform in `t0..t0+k`, of the segment. Averaged over `t` the
//! positive term telescopes to `||phi(s_{t0+k}) - phi(s_{t0})|| / k`, so the objective is
//! "spread `k`-step displacements apart while the contrastive term keeps single steps short",
//! METRA's and CSF's shape. (Pairing `z` with the first transition of the segment only would
//! reward a hash-like `phi`: `(a - c)^T (b - c) > 0` for random `a, b, c`.)
//!
//! # Successor-measure convention
//!
//! This family learns state features only; it predicts no successor measure itself. The
//! generic `sf`/`rl` phases built on `phi` use the [measure convention](crate::exact#measure-convention) (rows sum to
//! `1/(1-gamma)`, counting `s_{t+1}`).
//!
//! # Features and the SF cumulant
//!
//! `phi(s)` over all 121 cells (`S x d`). CSF's own successor features use the cumulant
//! `phi(s') - phi(s)`, declared by `StateFeatures::cumulant` (`Cumulant::Difference`), which `sf` honours. Since
//! the skills' intrinsic reward is `(phi(s') - phi(s))^T z`, the two cumulants differ by a
//! potential-based shaping term `phi(s)`, which does not change the optimal policy for a fixed
//! `z` but does change the least-squares `z` fitted to a task reward.
//!
//! # Implementation note
//!
//! States are one-hot: each step runs the network once on the dataset's cells
//! ([`crate::numerics::cells::CellRows`]) and gathers rows.
//!
//! # Deviations from the paper
//!
//! * Offline with hindsight segment skills (above) instead of online skill rollouts; no skill policy
//!   is trained here (the `sf` phase provides policies).
//! * Negatives are fresh sphere samples, as specified, rather than the other skills in the batch.
//! * Sizes are ours (see the params).

use crate::contract::capabilities;
use crate::contract::{Context, Learner, Representation, StateFeatures};
use crate::error::{Error, Result};
use crate::nn::{Adam, Mlp, MlpBuilder, Scalar};
use crate::numerics::cells::{CellRows, all_cells, to_f64};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::rng::{derive_seed, rng, sphere_rejecting};
use faer::{Mat, MatRef};
use rand::RngExt;

/// CSF hyper-parameters. Defaults: `d = 16`, hidden `[256, 256]`, `lambda = 5`, 64 negatives,
/// `k_max = 20`, 400 walks of 100 steps, 2000 steps of batch 512 (the budget cut of
/// `results/budget_frontier.md`, from 3000), lr 1e-3.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsfParams {
    pub dim: usize,
    pub hidden: Vec<usize>,
    pub lambda: f64,
    pub negatives: usize,
    pub k_max: usize,
    pub walks: usize,
    pub walk_len: usize,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
}

impl Default for CsfParams {
    fn default() -> Self {
        CsfParams {
            dim: 16,
            hidden: vec![256, 256],
            lambda: 5.0,
            negatives: 64,
            k_max: 20,
            walks: 400,
            walk_len: 100,
            steps: 2000,
            batch: 512,
            lr: 1e-3,
        }
    }
}

impl ParamGuard for CsfParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::at_least("dim", self.dim, 2)?;
        check::widths("hidden", &self.hidden)?;
        check::positive("lambda", self.lambda)?;
        check::count("negatives", self.negatives)?;
        check::walks(self.k_max, self.walks, self.walk_len)?;
        check::minibatch(self.steps, self.batch, self.lr)
    }
}

pub struct Csf {
    params: CsfParams,
}

impl crate::profile::FromParams for Csf {
    type Params = CsfParams;
    fn from_checked(params: CsfParams) -> Self {
        Csf { params }
    }
}

pub struct CsfModel {
    phi: Mat<f64>,
}

/// `L = -mean_i [Delta_i^T z_i - lambda lse_j(Delta_i^T z'_j)]`, `Delta_i = phi(t_i) - phi(s_i)`;
/// `z` is `n x d` (one skill per row), `zneg` is `M x d`. Returns `(L, dL/dphi)`.
pub fn contrastive_loss<T: Scalar>(
    phi: MatRef<'_, T>,
    s: &[usize],
    t: &[usize],
    z: MatRef<'_, T>,
    zneg: MatRef<'_, T>,
    lambda: f64,
) -> (T, Mat<T>) {
    let (n, d, m) = (s.len(), phi.ncols(), zneg.nrows());
    let lam = T::from_f64(lambda);
    let inv = T::from_f64(1.0 / n.max(1) as f64);
    let mut grad = Mat::<T>::zeros(phi.nrows(), d);
    let mut total = T::from_f64(0.0);
    let mut delta = vec![T::from_f64(0.0); d];
    let mut logits = vec![T::from_f64(0.0); m];
    for i in 0..n {
        for (j, dj) in delta.iter_mut().enumerate() {
            *dj = phi[(t[i], j)] - phi[(s[i], j)];
        }
        let mut pos = T::from_f64(0.0);
        for j in 0..d {
            pos += delta[j] * z[(i, j)];
        }
        let mut mx = T::from_f64(f64::MIN);
        for (k, lk) in logits.iter_mut().enumerate() {
            let mut v = T::from_f64(0.0);
            for j in 0..d {
                v += delta[j] * zneg[(k, j)];
            }
            *lk = v;
            mx = mx.max(v);
        }
        let mut sum = T::from_f64(0.0);
        for lk in logits.iter_mut() {
            *lk = (*lk - mx).exp();
            sum += *lk;
        }
        let lse = mx + sum.ln();
        total += -(pos - lam * lse);
        for j in 0..d {
            let mut soft = T::from_f64(0.0);
            for k in 0..m {
                soft += logits[k] / sum * zneg[(k, j)];
            }
            let gd = -(z[(i, j)] - lam * soft) * inv;
            grad[(t[i], j)] += gd;
            grad[(s[i], j)] -= gd;
        }
    }
    (total * inv, grad)
}

impl Learner for Csf {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let p = &self.params;
        let data = ctx.data;
        let s_n = data.n_states;
        let d = p.dim;
        let mut sizes = vec![s_n];
        sizes.extend(&p.hidden);
        sizes.push(d);
        let mut net: Mlp<f32> = MlpBuilder::new(&sizes).build(derive_seed(ctx.seed, "csf/phi"));
        let mut opt = Adam::for_mlp(&net, p.lr);
        let mut r = rng(ctx.seed, "csf/walks");
        let walks: Vec<_> = data
            .trajectories(&mut r, p.walks, p.walk_len)
            .into_iter()
            .filter(|w| !w.is_empty())
            .collect();
        if walks.is_empty() {
            return Err(Error::Failed(
                "csf: the dataset gives no trajectory of one step or more".into(),
            ));
        }
        // The loss reads only the dataset's cells (walks stay among them): the encoder runs on
        // those rows (`CellRows`: the same values and gradients as a pass over every cell).
        let rows = CellRows::of_dataset(data);
        let (mut s, mut t) = (vec![0; p.batch], vec![0; p.batch]);
        let (mut start, mut far) = (vec![0; p.batch], vec![0; p.batch]);
        for _ in 0..p.steps {
            for i in 0..p.batch {
                let w = &walks[r.random_range(0..walks.len())];
                let k = r.random_range(1..=p.k_max.min(w.len()));
                let t0 = r.random_range(0..=w.len() - k);
                let tt = t0 + r.random_range(0..k);
                s[i] = w.states[tt];
                t[i] = w.states[tt + 1];
                start[i] = w.states[t0];
                far[i] = w.states[t0 + k];
            }
            net.zero_grad();
            let phi = rows.scatter(net.forward_one_hot(&rows.cells));
            let mut z = Mat::<f32>::zeros(p.batch, d);
            for i in 0..p.batch {
                let disp: Vec<f64> = (0..d)
                    .map(|j| (phi[(far[i], j)] - phi[(start[i], j)]) as f64)
                    .collect();
                let nrm = disp.iter().map(|v| v * v).sum::<f64>().sqrt();
                let zi = if nrm > 1e-6 {
                    disp.iter().map(|v| v / nrm).collect()
                } else {
                    sphere_rejecting(&mut r, d, 1.0)
                };
                for j in 0..d {
                    z[(i, j)] = zi[j] as f32;
                }
            }
            let zneg = {
                let rows: Vec<Vec<f64>> = (0..p.negatives)
                    .map(|_| sphere_rejecting(&mut r, d, 1.0))
                    .collect();
                Mat::<f32>::from_fn(p.negatives, d, |k, j| rows[k][j] as f32)
            };
            let (l, g) =
                contrastive_loss(phi.as_ref(), &s, &t, z.as_ref(), zneg.as_ref(), p.lambda);
            if !l.is_finite() {
                return Err(Error::Failed("csf: contrastive loss diverged".into()));
            }
            net.backward_params(rows.gather(g.as_ref()).as_ref());
            opt.step(&mut net);
        }
        Ok(Box::new(CsfModel {
            phi: to_f64(&net.predict_one_hot(&all_cells(s_n))),
        }))
    }
}

capabilities!(CsfModel: features);

impl StateFeatures for CsfModel {
    fn phi(&self) -> &Mat<f64> {
        &self.phi
    }
    fn cumulant(&self) -> crate::contract::Cumulant {
        crate::contract::Cumulant::Difference
    }
}
