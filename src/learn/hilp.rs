//! HILP (Park, Kreiman, Levine 2024, "Foundation Policies with Hilbert Representations",
//! `seohongpark/HILP`): a temporal-distance representation `phi` such that
//! `V(s, g) = -||phi(s) - phi(g)||` is a goal-conditioned value. It is the paper's GCRL+SF row
//! (`hilp` + `sf`): the generic `sf` phase builds successor features over `phi` and infers by
//! least squares.
//!
//! # Loss (IQL-style expectile value learning, two networks with Polyak targets)
//!
//! For a dataset transition `(s, s')` and a relabelled goal `g`: reward `r = 0` if `s = g`,
//! else `-1`, mask `m = 1[s != g]`. With online nets `phi_1, phi_2`, target nets
//! `phibar_1, phibar_2` and `V_k(s, g) = -sqrt(||phi_k(s) - phi_k(g)||^2 + eps)`:
//!
//! * `q_k = r + gamma m Vbar_k(s', g)`, `q = r + gamma m min_k Vbar_k(s', g)`,
//! * `adv = q - (Vbar_1(s, g) + Vbar_2(s, g)) / 2`,
//! * `L_k = mean_i |tau - 1[adv_i < 0]| (q_{k,i} - V_k(s_i, g_i))^2`,
//!
//! minimised by Adam on `L_1 + L_2`; targets `phibar <- (1 - tau_polyak) phibar + tau_polyak phi`.
//! `tau` is the expectile. `tau = 0.5` makes the loss a plain regression, so `V` estimates the
//! value of the behaviour (uniform random-walk) policy; as `tau -> 1` the upper expectile over
//! the dataset's actions approaches the max, i.e. `-V` approaches the (discounted) shortest-path
//! distance. We use `tau = 0.95` (HILP's own choice for its value function): on these
//! deterministic dynamics the optimal value is what makes `||phi(s) - phi(g)||` a temporal
//! distance, and 0.95 stays a well-conditioned loss (at 0.99 almost all weight sits on a few
//! samples). With `V(g, g) = -sqrt(eps) ~ 0` by construction the goal needs no special case.
//!
//! Goals: with probability `p_next_goal` the goal is `s'` (the one-step goal, which anchors
//! `V = -1`), otherwise a uniformly random dataset state (with full coverage every goal is
//! valid). HILP's trajectory-future goals are replaced by this.
//!
//! # Successor-measure convention
//!
//! This family learns state features only; it predicts no successor measure itself. The
//! generic `sf`/`rl` phases built on `phi` use the [measure convention](crate::exact#measure-convention) (rows sum to
//! `1/(1-gamma)`, counting `s_{t+1}`).
//!
//! # Features
//!
//! `phi = phi_1(s)` over all 121 cells (`S x d`), the first value network's embedding.
//!
//! # Implementation note
//!
//! States are one-hot, so each step evaluates the networks once on the dataset's cells (the
//! only ones the loss reads, [`crate::numerics::cells::CellRows`]) and gathers rows for the
//! batch; the scattered gradient is identical to a per-sample forward pass.
//!
//! # Unseen pairs
//!
//! The expectile fit samples dataset transitions and goals among dataset states only: the
//! temporal distance is learned from seen pairs; states never seen keep the network's
//! extrapolated features.
//!
//! # Deviations from the paper
//!
//! * Goals are uniform dataset states (plus `s'`) instead of HILP's mixture of trajectory
//!   futures and random states; there are no trajectories in a full-coverage dataset.
//! * `eps` inside the norm (1e-6) for a finite gradient at `phi(s) = phi(g)`.
//! * MLP sizes are ours (see the params); HILP uses 512x3 with LayerNorm.

use crate::contract::capabilities;
use crate::contract::{Context, Learner, Representation, StateFeatures};
use crate::error::{Error, Result};
use crate::nn::{Adam, Mlp, MlpBuilder, Scalar, polyak};
use crate::numerics::cells::{CellRows, all_cells, to_f64};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::rng::{derive_seed, rng};
use faer::{Mat, MatRef};
use rand::RngExt;

/// HILP hyper-parameters. Defaults: `d = 32`, hidden `[256, 256]`, expectile 0.95, 2000
/// steps of batch 1024 (the budget cut of `results/budget_frontier.md`, from 4000), lr 1e-3,
/// Polyak 0.005, `p_next_goal = 0.2`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HilpParams {
    pub dim: usize,
    pub hidden: Vec<usize>,
    /// Expectile `tau` in (0, 1).
    pub expectile: f64,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub polyak: f64,
    pub p_next_goal: f64,
}

impl Default for HilpParams {
    fn default() -> Self {
        HilpParams {
            dim: 32,
            hidden: vec![256, 256],
            expectile: 0.95,
            steps: 2000,
            batch: 1024,
            lr: 1e-3,
            polyak: 0.005,
            p_next_goal: 0.2,
        }
    }
}

impl ParamGuard for HilpParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("dim", self.dim)?;
        check::widths("hidden", &self.hidden)?;
        check::in_range("expectile", self.expectile, check::Range::OPEN_UNIT)?;
        check::minibatch(self.steps, self.batch, self.lr)?;
        check::step("polyak", self.polyak)?;
        check::unit_interval("p_next_goal", self.p_next_goal)
    }
}

pub struct Hilp {
    params: HilpParams,
}

impl crate::profile::FromParams for Hilp {
    type Params = HilpParams;
    fn from_checked(params: HilpParams) -> Self {
        Hilp { params }
    }
}

/// The trained embedding.
pub struct HilpModel {
    phi: Mat<f64>,
}

const NORM_EPS: f64 = 1e-6;

/// `V(s, g) = -sqrt(||phi(s) - phi(g)||^2 + eps)`.
pub fn value<T: Scalar>(phi: MatRef<'_, T>, s: usize, g: usize) -> T {
    let mut sq = T::from_f64(NORM_EPS);
    for j in 0..phi.ncols() {
        let d = phi[(s, j)] - phi[(g, j)];
        sq += d * d;
    }
    -sq.sqrt()
}

/// Weighted value regression `L = mean_i w_i (q_i - V(s_i, g_i))^2` and `dL/dphi` (`S x d`).
pub fn value_loss<T: Scalar>(
    phi: MatRef<'_, T>,
    s: &[usize],
    g: &[usize],
    q: &[T],
    w: &[T],
) -> (T, Mat<T>) {
    let n = s.len();
    let inv = T::from_f64(1.0 / n.max(1) as f64);
    let mut grad = Mat::<T>::zeros(phi.nrows(), phi.ncols());
    let mut total = T::from_f64(0.0);
    for i in 0..n {
        let v = value(phi, s[i], g[i]);
        let res = q[i] - v;
        total += w[i] * res * res;
        // dL/dV = -2 w res / n; dV/dphi(s) = -(phi(s) - phi(g)) / norm = (phi(s)-phi(g)) / V.
        let dv = -T::from_f64(2.0) * w[i] * res * inv;
        for j in 0..phi.ncols() {
            let d = (phi[(s[i], j)] - phi[(g[i], j)]) / v;
            grad[(s[i], j)] += dv * d;
            grad[(g[i], j)] -= dv * d;
        }
    }
    (total * inv, grad)
}

impl Learner for Hilp {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let p = &self.params;
        let data = ctx.data;
        let s_n = data.n_states;
        let mut sizes = vec![s_n];
        sizes.extend(&p.hidden);
        sizes.push(p.dim);
        let b = MlpBuilder::new(&sizes);
        let mut nets: Vec<Mlp<f32>> = (0..2)
            .map(|k| b.build(derive_seed(ctx.seed, &format!("hilp/phi{k}"))))
            .collect();
        let mut targets = nets.clone();
        let mut opts: Vec<Adam<f32>> = nets.iter().map(|n| Adam::for_mlp(n, p.lr)).collect();
        let mut r = rng(ctx.seed, "hilp/batches");
        // The loss reads only the dataset's cells: the networks run on those rows
        // (`CellRows`: the same values and gradients as a pass over every cell).
        let rows = CellRows::of_dataset(data);
        let cells = &rows.cells;
        let gamma = ctx.gamma as f32;
        let tau = p.expectile as f32;
        for _ in 0..p.steps {
            let idx = data.sample_indices(&mut r, p.batch);
            let s: Vec<usize> = idx.iter().map(|&i| data.transitions[i].s).collect();
            let s2: Vec<usize> = idx.iter().map(|&i| data.transitions[i].next).collect();
            let g: Vec<usize> = s2
                .iter()
                .map(|&n| {
                    if r.random::<f64>() < p.p_next_goal {
                        n
                    } else {
                        data.sample_state(&mut r)
                    }
                })
                .collect();
            let tphi: Vec<Mat<f32>> = targets
                .iter()
                .map(|t| rows.scatter(t.predict_one_hot(cells).as_ref()))
                .collect();
            let mut qk = vec![vec![0f32; p.batch]; 2];
            let mut w = vec![0f32; p.batch];
            for i in 0..p.batch {
                let (rew, mask) = if s[i] == g[i] {
                    (0.0, 0.0)
                } else {
                    (-1.0f32, 1.0f32)
                };
                let nv: Vec<f32> = tphi
                    .iter()
                    .map(|t| value(t.as_ref(), s2[i], g[i]))
                    .collect();
                qk[0][i] = rew + gamma * mask * nv[0];
                qk[1][i] = rew + gamma * mask * nv[1];
                let q = rew + gamma * mask * nv[0].min(nv[1]);
                let vt = 0.5
                    * (value(tphi[0].as_ref(), s[i], g[i]) + value(tphi[1].as_ref(), s[i], g[i]));
                let adv = q - vt;
                w[i] = if adv < 0.0 { 1.0 - tau } else { tau };
            }
            for k in 0..2 {
                nets[k].zero_grad();
                let phi = rows.scatter(nets[k].forward_one_hot(cells));
                let (l, gphi) = value_loss(phi.as_ref(), &s, &g, &qk[k], &w);
                let gphi = rows.gather(gphi.as_ref());
                if !l.is_finite() {
                    return Err(Error::Failed("hilp: value loss diverged".into()));
                }
                nets[k].backward_params(gphi.as_ref());
                opts[k].step(&mut nets[k]);
                polyak(&mut targets[k], &nets[k], p.polyak);
            }
        }
        Ok(Box::new(HilpModel {
            phi: to_f64(&nets[0].predict_one_hot(&all_cells(s_n))),
        }))
    }
}

capabilities!(HilpModel: features);

impl StateFeatures for HilpModel {
    fn phi(&self) -> &Mat<f64> {
        &self.phi
    }
}
