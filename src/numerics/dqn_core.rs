//! The one offline double-DQN trainer (van Hasselt et al. 2016) shared by every value-based
//! row: RL (`dqn`), WM (`wm`, on model transitions), GCRL (`gcrl`, goal-conditioned) and X+RL
//! (`rl`, a head on frozen features). Callers differ only in the *input encoding* (one-hot
//! states, one-hot state ++ one-hot goal, frozen features) and the *transition source* (the
//! dataset, transitions sampled from a world model, goal-relabelled transitions).
//!
//! # Loss
//!
//! A batch is a [`Block`]: an input table `X` (`n x d`, one row per distinct input, e.g. one
//! row per state) and transitions `(i, a, r, j)` whose `i` and `j` index rows of `X` (the
//! encodings of `s` and `s'`). With `Q = Q_theta(X)` (online), `Q' = Q_target(X)`:
//!
//! ```text
//! a*_t = argmax_b Q[j_t, b]                    (online network selects)
//! y_t  = c r_t + gamma Q'[j_t, a*_t]           (target network evaluates; no gradient)
//!        (y_t = c r_t when the transition is marked `done`: r_t is then the whole return)
//! L    = mean_t l(Q[i_t, a_t] - y_t)           l = Huber(delta) or squared error
//! ```
//!
//! With [`DdqnParams::clip_targets`], `y_t` is clipped to `c [min_t R_t, max_t R_t]`, the
//! range any discounted return of the block's rewards can take (`R_t = r_t / (1 - gamma)`, or
//! `r_t` for `done` transitions); the fixed point lies inside it, so clipping only removes
//! transient over-estimation (it matters for GCRL's many goals sharing one network).
//!
//! `c` = [`DdqnParams::reward_scale`] rescales rewards (policy-invariant: `Q` scales by `c`);
//! with `c = 1 - gamma` action values lie in `[min r, max r]` instead of reaching
//! `1/(1 - gamma)`, which keeps Adam's fixed step size meaningful. Q-values handed back to
//! callers are divided by `c` (task units). After every Adam step the target moves by Polyak
//! averaging `theta' <- (1 - tau) theta' + tau theta`. Episodes never end (the paper's goal
//! tasks do not terminate), so there is no `done` mask.
//!
//! When every step sees the same dense `X` (the full-batch `rl` head on frozen features), the
//! target's first layer is not recomputed: it is Linear, so its output on `X` follows the
//! Polyak update exactly, `Z'_k = (1 - tau) Z'_{k-1} + tau Z_k` with `Z_k = X W_k + 1 b_k^T`
//! the online first-layer output of step `k` (equal to `X W'_k + 1 b'_k^T` up to rounding; the
//! recursion damps rounding by `1 - tau` a step). This saves one of the three `n x d_in x h`
//! products of a step, the largest ones when `d_in` is wide.
//!
//! When the rows of `X` are one-hot (RL, WM: `one-hot(s)`) or two-hot (GCRL: `one-hot(s) ++
//! one-hot(g)`), the first layer sums weight rows instead of multiplying ([`Hot`]), and input
//! columns that no block ever sets (walls, cells never seen) are left out of the fit: their
//! weights get zero gradient at every step, so Adam never moves them and no pass reads them
//! (the fit is bit for bit that of the whole network; [`train`]).
//!
//! Because every `s'` of a transition is also a row of `X`, one training forward pass over `X`
//! gives both `Q[i_t, .]` (with gradient) and `Q[j_t, .]` (for the argmax, detached), and the
//! gradient `dL/dQ` is scattered into the `(i_t, a_t)` entries. With the dataset's 340
//! transitions and 68 states a *full-batch* step costs one forward/backward over 68 rows.
//!
//! # Successor-measure convention
//!
//! Rewards are state rewards on arrival, `r_t = r(s'_t)`, so the fixed point is
//! `Q*(s, a) = sum_s' P(s'|s,a)(r(s') + gamma V*(s'))`, i.e. `Q = M r` with `M` as in the [measure convention](crate::exact#measure-convention)
//! (counts `s_{t+1}`, rows sum to `1/(1-gamma)`). No measure is predicted.
//!
//! # Deviations from van Hasselt et al. (2016)
//! * Offline, full-batch (or fixed blocks of) transitions instead of a replay buffer filled
//!   online; no exploration.
//! * Polyak target averaging every step instead of a periodic hard copy (both are "double
//!   DQN"; `tau = 1` would be a hard copy each step).
//! * Adam instead of RMSProp; rewards scaled by `reward_scale` (see above).
//! * Targets clipped to the return range (see above).
//!
//! # Unseen pairs and the training regime
//!
//! The heads bootstrap as usual: `max_b Q(s', b)` ranges over every action, seen or not, so
//! an unseen action's extrapolated value can be overestimated and picked (measured as a
//! finding, `coverage::unseen_overestimation`, never corrected here). Under the dataset's
//! minibatch regime ([`crate::data::DataParams`]) each step uses `b` transitions of its block
//! drawn with replacement ([`train`]).
//!
//! # API
//! [`Trainer`] holds one fit (online/target nets, Adam) and takes one [`Trainer::step`] per
//! batch; [`train`] runs `steps` of them over a [`Source`]; [`fit_state_q`] is the common
//! state-input case used by `dqn`, `wm` and `rl`; `gcrl` builds goal [`Block`]s itself.

use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::{Adam, Layer, Mlp, MlpBuilder, Scalar, TdLoss, polyak};
use crate::params::{self as check, ParamError, ParamGuard};
use faer::{Mat, MatRef};
use faer::{unzip, zip};
use rand::RngExt;
use rand::rngs::StdRng;

/// Hyper-parameters of one double-DQN fit.
///
/// Defaults ([`DdqnParams::default`]): hidden `[128, 128]`, 1500 steps, Adam lr `1e-3`,
/// `tau = 0.05`, Huber `delta = 1`, `reward_scale = 0.01` (`= 1 - gamma` for gamma 0.99),
/// biases on, gradient clip norm 10, target clipping on. The profiles override sizes/steps.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DdqnParams {
    /// Hidden widths of the Q-network (input and output widths come from the task).
    pub hidden: Vec<usize>,
    /// Adam steps (one batch each).
    pub steps: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Polyak rate of the target network, in `(0, 1]`.
    pub tau: f64,
    /// Element loss of the TD error.
    pub loss: TdLoss,
    /// Rewards are multiplied by this before training (policy-invariant), `> 0`.
    pub reward_scale: f64,
    /// Whether the Linear layers have biases (counted in the trainable parameters).
    pub bias: bool,
    /// Maximum global gradient norm (Adam clipping); `None` = no clipping.
    #[serde(with = "crate::profile::opt")]
    pub clip_norm: Option<f64>,
    /// Clip targets to the range every return can take, `[min_t R_t, max_t R_t]` with
    /// `R_t = r_t / (1 - gamma)` (or `r_t` for `done` transitions).
    pub clip_targets: bool,
}

impl Default for DdqnParams {
    fn default() -> Self {
        DdqnParams {
            hidden: vec![128, 128],
            steps: 1500,
            lr: 1e-3,
            tau: 0.05,
            loss: TdLoss::SMOOTH_L1,
            reward_scale: 0.01,
            bias: true,
            clip_norm: Some(10.0),
            clip_targets: true,
        }
    }
}

/// The Q-network's table of a family (`[dqn.q]`, `[wm.q]`, ...): the family reports a fault
/// under its key with [`ParamError::within`].
impl ParamGuard for DdqnParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::widths("hidden", &self.hidden)?;
        check::count("steps", self.steps)?;
        check::positive("lr", self.lr)?;
        check::step("tau", self.tau)?;
        if let TdLoss::Huber { delta } = self.loss {
            check::positive("loss", delta)
                .map_err(|e| ParamError::invalid("loss", format!("Huber delta {}", e.kind)))?;
        }
        check::positive("reward_scale", self.reward_scale)?;
        if let Some(c) = self.clip_norm {
            check::positive("clip_norm", c)?;
        }
        Ok(())
    }
}

impl DdqnParams {
    /// Layer sizes `[d_in, hidden.., n_out]`.
    pub fn sizes(&self, d_in: usize, n_out: usize) -> Vec<usize> {
        let mut s = vec![d_in];
        s.extend(&self.hidden);
        s.push(n_out);
        s
    }

    /// The Q-network this fit trains (same seed, same initial parameters).
    pub fn network(&self, d_in: usize, seed: u64) -> Mlp<f32> {
        MlpBuilder::new(&self.sizes(d_in, N_ACTIONS))
            .bias(self.bias)
            .build(seed)
    }

    /// Trainable parameters of the Q-network (weights and, if on, biases).
    pub fn num_params(&self, d_in: usize) -> usize {
        let s = self.sizes(d_in, N_ACTIONS);
        s.windows(2)
            .map(|w| w[0] * w[1] + if self.bias { w[1] } else { 0 })
            .sum()
    }
}

/// One transition between rows of a [`Block`]'s input table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tr {
    /// Row of `s`.
    pub i: u32,
    pub a: u8,
    /// Reward `r(s')` in task units (scaled by `reward_scale` inside the trainer).
    pub r: f32,
    /// Row of `s'`.
    pub j: u32,
    /// `r` is the whole return from `s'` on: the target is `c r`, no bootstrap.
    pub done: bool,
}

/// A batch: an input table and transitions between its rows.
#[derive(Clone, Debug)]
pub struct Block {
    pub x: Mat<f32>,
    pub transitions: Vec<Tr>,
    /// When every row of `x` holds the same number (1 or 2) of ones and zeros elsewhere: their
    /// columns ([`hot_columns`]; the network then sums weight rows instead of multiplying).
    pub hot: Option<Hot>,
}

/// The ones of a block's input table: row `i` is 1 at the columns `cols[i * per_row..(i + 1)
/// * per_row]` and 0 elsewhere ([`crate::nn::Mlp::forward_multi_hot`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Hot {
    pub cols: Vec<usize>,
    pub per_row: usize,
}

impl Block {
    /// The block over the input columns `cols` only (column `i` standing for `cols[i]`): its
    /// table's columns and its hot columns renumbered. Every hot column must be in `cols`.
    fn on_columns(&self, cols: &[usize]) -> Block {
        let mut index = vec![usize::MAX; self.x.ncols()];
        for (i, &c) in cols.iter().enumerate() {
            index[c] = i;
        }
        Block {
            x: Mat::from_fn(self.x.nrows(), cols.len(), |r, i| self.x[(r, cols[i])]),
            transitions: self.transitions.clone(),
            hot: self.hot.as_ref().map(|h| Hot {
                cols: h.cols.iter().map(|&c| index[c]).collect(),
                per_row: h.per_row,
            }),
        }
    }

    /// A block over states: `encoding` has one row per state (`S x d`); `transitions` are
    /// `(s, a, s')` and `reward[s']` is the reward. The table holds only the states that occur.
    pub fn over_states(
        encoding: MatRef<'_, f64>,
        transitions: &[(usize, usize, usize)],
        reward: &[f64],
    ) -> Block {
        let n = encoding.nrows();
        let mut row_of = vec![u32::MAX; n];
        let mut states = Vec::new();
        let mut row = |s: usize, states: &mut Vec<usize>| -> u32 {
            if row_of[s] == u32::MAX {
                row_of[s] = states.len() as u32;
                states.push(s);
            }
            row_of[s]
        };
        let trs = transitions
            .iter()
            .map(|&(s, a, s2)| Tr {
                i: row(s, &mut states),
                a: a as u8,
                r: reward[s2] as f32,
                j: row(s2, &mut states),
                done: false,
            })
            .collect();
        let x = Mat::from_fn(states.len(), encoding.ncols(), |r, c| {
            encoding[(states[r], c)] as f32
        });
        Block {
            hot: hot_columns(&x),
            x,
            transitions: trs,
        }
    }
}

/// The columns of the ones of `x` ([`Hot`]) when every row holds the same number `k` of ones,
/// `k` 1 or 2, and zeros elsewhere (one-hot rows must moreover be distinct); `None` otherwise.
/// The forward pass is then bit for bit the dense one; so is the backward pass for distinct
/// one-hot rows, where every weight row receives one term. With two ones per row a weight row
/// sums the terms of several rows in row order (the product may group them differently:
/// equal up to rounding).
pub fn hot_columns(x: &Mat<f32>) -> Option<Hot> {
    let (n, m) = (x.nrows(), x.ncols());
    let mut per_row: Vec<Vec<usize>> = vec![Vec::new(); n];
    for j in 0..m {
        for (i, cols) in per_row.iter_mut().enumerate() {
            match x[(i, j)] {
                0.0 => {}
                1.0 => cols.push(j),
                _ => return None,
            }
        }
    }
    let k = per_row.first().map_or(0, Vec::len);
    if !(1..=2).contains(&k) || per_row.iter().any(|c| c.len() != k) {
        return None;
    }
    if k == 1 {
        let mut seen = vec![false; m];
        if per_row
            .iter()
            .any(|c| std::mem::replace(&mut seen[c[0]], true))
        {
            return None;
        }
    }
    Some(Hot {
        cols: per_row.concat(),
        per_row: k,
    })
}

/// Where batches come from.
pub enum Source<'a> {
    /// The same block every step (full batch).
    Full(&'a Block),
    /// A uniformly random block each step.
    Blocks(&'a [Block]),
}

/// The double-DQN loss of one block (see the module doc), given the online outputs `q = Q(X)`
/// and target outputs `qt = Q_target(X)`, both `n x A`, rewards already scaled by `scale`.
/// Returns `(L, dL/dq)`; the gradient is nonzero only at the `(i_t, a_t)` entries.
pub fn td_loss<T: Scalar>(
    q: MatRef<'_, T>,
    qt: MatRef<'_, T>,
    transitions: &[Tr],
    gamma: f64,
    scale: f64,
    kind: TdLoss,
    bounds: Option<(f64, f64)>,
) -> (T, Mat<T>) {
    let (lo, hi) = match bounds {
        Some((lo, hi)) => (T::from_f64(lo * scale), T::from_f64(hi * scale)),
        None => (T::from_f64(f64::NEG_INFINITY), T::from_f64(f64::INFINITY)),
    };
    let n_act = q.ncols();
    let inv = T::from_f64(1.0 / transitions.len().max(1) as f64);
    let (g, c) = (T::from_f64(gamma), T::from_f64(scale));
    let mut grad = Mat::<T>::zeros(q.nrows(), n_act);
    let mut total = T::from_f64(0.0);
    for t in transitions {
        let (i, j, a) = (t.i as usize, t.j as usize, t.a as usize);
        let mut best = 0;
        for b in 1..n_act {
            if q[(j, b)] > q[(j, best)] {
                best = b;
            }
        }
        let boot = if t.done {
            T::from_f64(0.0)
        } else {
            g * qt[(j, best)]
        };
        let y = (c * T::from_f64(t.r as f64) + boot).max(lo).min(hi);
        let (l, d) = kind.eval(q[(i, a)] - y);
        total += l;
        grad[(i, a)] += d * inv;
    }
    (total * inv, grad)
}

/// The range of returns `[min_t R_t, max_t R_t]`, `R_t = r_t / (1 - gamma)` (`r_t` if done).
pub fn return_bounds(transitions: &[Tr], gamma: f64) -> (f64, f64) {
    let ret = |t: &Tr| {
        if t.done {
            t.r as f64
        } else {
            t.r as f64 / (1.0 - gamma)
        }
    };
    transitions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(ret(t)), hi.max(ret(t)))
        })
}

/// Outcome of [`train`]: the online network and its last loss.
pub struct Fit {
    pub q: Mlp<f32>,
    /// Loss of the last step (scaled units).
    pub last_loss: f64,
}

/// A double-DQN fit in progress: online and target networks, Adam, target bounds.
pub struct Trainer {
    pub params: DdqnParams,
    pub gamma: f64,
    pub q: Mlp<f32>,
    pub target: Mlp<f32>,
    opt: Adam<f32>,
    bounds: Option<(f64, f64)>,
    /// The target's first-layer output on the fixed dense input, kept by linearity (module
    /// doc); `None` until the first step, or when the input is one-hot or changes.
    target_first: Option<Mat<f32>>,
    /// Every step sees the same dense input table ([`Source::Full`]): the target's first
    /// layer is then updated by linearity instead of recomputed.
    fixed_input: bool,
}

impl Trainer {
    /// A fresh network for inputs of width `d_in`; `bounds` = the return range to clip
    /// targets to (used only if `params.clip_targets`).
    pub fn new(
        params: &DdqnParams,
        gamma: f64,
        d_in: usize,
        seed: u64,
        bounds: (f64, f64),
    ) -> Self {
        Self::from_network(params, gamma, params.network(d_in, seed), bounds)
    }

    /// A fit starting from the network `q` (its target a copy of it).
    pub fn from_network(params: &DdqnParams, gamma: f64, q: Mlp<f32>, bounds: (f64, f64)) -> Self {
        let mut opt = Adam::for_mlp(&q, params.lr);
        if let Some(c) = params.clip_norm {
            opt = opt.with_clip_norm(c);
        }
        Trainer {
            params: params.clone(),
            gamma,
            target: q.clone(),
            q,
            opt,
            bounds: params.clip_targets.then_some(bounds),
            target_first: None,
            fixed_input: false,
        }
    }

    /// The target's output on `block`'s dense input when every step sees that same input
    /// (`fixed_input`): its first layer is Linear, so after the Polyak update
    /// `theta'_k = (1 - tau) theta'_{k-1} + tau theta_k` its output on the fixed `X` is
    /// `Z'_k = (1 - tau) Z'_{k-1} + tau Z_k`, with `Z_k` the online first-layer output of this
    /// step's forward pass (`Z'_0 = Z_0`: the target starts as a copy). The rest of the target
    /// runs from there. Call after the online forward pass of the step.
    fn target_on_fixed_input(&mut self) -> Mat<f32> {
        let z = self.q.cached_activation(1);
        let zt = match self.target_first.take() {
            None => z.to_owned(),
            Some(mut zt) => {
                let (keep, tau) = ((1.0 - self.params.tau) as f32, self.params.tau as f32);
                zip!(zt.as_mut(), z).for_each(|unzip!(t, o)| *t = keep * *t + tau * *o);
                zt
            }
        };
        let out = self.target.forward_from(1, zt.as_ref()).to_owned();
        self.target_first = Some(zt);
        out
    }

    /// One Adam step on `block` followed by the Polyak target update; returns the loss.
    pub fn step(&mut self, block: &Block) -> Result<f64> {
        self.step_on(block, &block.transitions)
    }

    /// One Adam step on the transitions `trs` between rows of `block` (a minibatch of its
    /// transitions), then the Polyak target update; returns the loss.
    pub fn step_on(&mut self, block: &Block, trs: &[Tr]) -> Result<f64> {
        let by_linearity = self.fixed_input
            && block.hot.is_none()
            && matches!(self.q.layers().first(), Some(Layer::Linear(_)));
        self.q.zero_grad();
        let qt = if by_linearity {
            self.q.forward_view(block.x.as_ref());
            self.target_on_fixed_input()
        } else {
            // The target's training pass reuses its buffers (the same arithmetic as `predict`).
            let qt = match &block.hot {
                Some(h) => self.target.forward_multi_hot(&h.cols, h.per_row).to_owned(),
                None => self.target.forward_view(block.x.as_ref()).to_owned(),
            };
            match &block.hot {
                Some(h) => self.q.forward_multi_hot(&h.cols, h.per_row),
                None => self.q.forward_view(block.x.as_ref()),
            };
            qt
        };
        let out = self.q.cached_activation(self.q.layers().len());
        let (loss, grad) = td_loss(
            out,
            qt.as_ref(),
            trs,
            self.gamma,
            self.params.reward_scale,
            self.params.loss,
            self.bounds,
        );
        self.q.backward_params(grad.as_ref());
        self.opt.step(&mut self.q);
        polyak(&mut self.target, &self.q, self.params.tau);
        let loss = loss as f64;
        if !loss.is_finite() {
            return Err(Error::Failed(
                "double DQN diverged (non-finite loss)".into(),
            ));
        }
        Ok(loss)
    }
}

/// Trains a double DQN for `params.steps` steps; `seed` initialises the network and `rng`
/// draws the blocks. With `minibatch = Some(b)` (the dataset's minibatch regime) each step
/// uses `b` transitions of its block drawn uniformly with replacement from `rng`, else the
/// whole block.
pub fn train(
    params: &DdqnParams,
    gamma: f64,
    source: Source<'_>,
    minibatch: Option<usize>,
    seed: u64,
    rng: &mut StdRng,
) -> Result<Fit> {
    let blocks: &[Block] = match &source {
        Source::Full(b) => std::slice::from_ref(*b),
        Source::Blocks(bs) => bs,
    };
    let first = blocks
        .first()
        .ok_or_else(|| Error::Failed("double DQN: no blocks".into()))?;
    let bounds = blocks
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |acc, b| {
            let (lo, hi) = return_bounds(&b.transitions, gamma);
            (acc.0.min(lo), acc.1.max(hi))
        });
    let full = params.network(first.x.ncols(), seed);
    // Input columns that no block ever sets get a zero first-layer gradient at every step, so
    // Adam never moves their weights and no pass reads them: the fit runs on the network
    // without them (`Mlp::with_input_rows`; the same arithmetic for every weight it keeps) and
    // writes the trained weights back.
    let used = used_hot_columns(blocks).filter(|u| u.len() < first.x.ncols());
    let compact: Vec<Block>;
    let (blocks, net, full) = match &used {
        Some(cols) => {
            compact = blocks.iter().map(|b| b.on_columns(cols)).collect();
            (compact.as_slice(), full.with_input_rows(cols), Some(full))
        }
        None => (blocks, full, None),
    };
    let first = &blocks[0];
    let mut t = Trainer::from_network(params, gamma, net, bounds);
    t.fixed_input = blocks.len() == 1;
    let mut last_loss = f64::NAN;
    for _ in 0..params.steps {
        let block = if blocks.len() == 1 {
            first
        } else {
            &blocks[rng.random_range(0..blocks.len())]
        };
        last_loss = match minibatch {
            None => t.step(block)?,
            Some(b) => {
                let n = block.transitions.len();
                let trs: Vec<Tr> = (0..b)
                    .map(|_| block.transitions[rng.random_range(0..n)])
                    .collect();
                t.step_on(block, &trs)?
            }
        };
    }
    let q = match (&used, full) {
        (Some(cols), Some(mut q)) => {
            q.set_from_input_rows(cols, &t.q);
            q
        }
        _ => t.q,
    };
    Ok(Fit { q, last_loss })
}

/// The input columns some block sets, in order of first appearance, when every block is hot.
fn used_hot_columns(blocks: &[Block]) -> Option<Vec<usize>> {
    let width = blocks.first()?.x.ncols();
    let mut seen = vec![false; width];
    let mut used = Vec::new();
    for b in blocks {
        for &c in &b.hot.as_ref()?.cols {
            if !std::mem::replace(&mut seen[c], true) {
                used.push(c);
            }
        }
    }
    Some(used)
}

/// `Q(X)` in task units (`S x A` when `x` has one row per state).
pub fn q_values(params: &DdqnParams, q: &Mlp<f32>, x: MatRef<'_, f32>) -> Mat<f64> {
    let out = q.predict(x);
    let inv = 1.0 / params.reward_scale;
    Mat::from_fn(out.nrows(), out.ncols(), |i, j| out[(i, j)] as f64 * inv)
}

/// The common case: a Q-function over states. Fits a double DQN on `(s, a, s')` transitions
/// with reward `r(s')`, inputs `encoding` (`S x d`, one row per state), and returns `Q` for
/// every state (`S x A`, task units) with the number of trainable parameters.
pub fn fit_state_q(
    params: &DdqnParams,
    gamma: f64,
    encoding: MatRef<'_, f64>,
    transitions: &[(usize, usize, usize)],
    reward: &[f64],
    minibatch: Option<usize>,
    seed: u64,
    rng: &mut StdRng,
) -> Result<(Mat<f64>, usize)> {
    let block = Block::over_states(encoding, transitions, reward);
    let fit = train(params, gamma, Source::Full(&block), minibatch, seed, rng)?;
    let x = Mat::from_fn(encoding.nrows(), encoding.ncols(), |r, c| {
        encoding[(r, c)] as f32
    });
    Ok((q_values(params, &fit.q, x.as_ref()), fit.q.num_params()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A fit on one-hot rows that leave input columns unused runs on the network without them
    /// ([`train`]): the trained network is bit for bit the one the full network's steps give,
    /// the unused columns' weights untouched.
    #[test]
    fn fit_without_unused_columns_equals_the_full_networks_fit() {
        let (cells, used) = (30, 24);
        let enc = Mat::<f64>::identity(cells, cells);
        let trs: Vec<(usize, usize, usize)> = (0..used)
            .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a, (s * 3 + a + 1) % used)))
            .collect();
        let reward: Vec<f64> = (0..cells).map(|s| if s == 5 { 1.0 } else { 0.0 }).collect();
        let block = Block::over_states(enc.as_ref(), &trs, &reward);
        assert_eq!(block.hot.as_ref().map(|h| h.cols.len()), Some(used));
        let params = DdqnParams {
            hidden: vec![16, 16],
            steps: 150,
            ..DdqnParams::default()
        };
        let mut rng = StdRng::seed_from_u64(0);
        let fit = train(&params, 0.9, Source::Full(&block), None, 11, &mut rng).unwrap();
        let bounds = return_bounds(&block.transitions, 0.9);
        let mut t = Trainer::new(&params, 0.9, cells, 11, bounds);
        t.fixed_input = true;
        for _ in 0..params.steps {
            t.step(&block).unwrap();
        }
        assert!(
            fit.q.params() == t.q.params(),
            "the compact fit's parameters differ"
        );
        let init = params.network(cells, 11);
        assert!(fit.q.params() != init.params(), "nothing was trained");
    }

    /// The target's output kept by linearity on a fixed dense input equals the target
    /// network's own forward pass at every step (up to f32 rounding).
    #[test]
    fn target_by_linearity_equals_the_target_networks_pass() {
        let (n, d) = (24, 40);
        let enc = Mat::from_fn(n, d, |i, k| ((i * 7 + k * 3) % 11) as f64 / 5.0 - 1.0);
        let trs: Vec<(usize, usize, usize)> = (0..n)
            .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a, (s + a + 1) % n)))
            .collect();
        let reward: Vec<f64> = (0..n).map(|s| if s == 3 { 1.0 } else { 0.0 }).collect();
        let block = Block::over_states(enc.as_ref(), &trs, &reward);
        assert!(block.hot.is_none());
        let params = DdqnParams {
            hidden: vec![32],
            lr: 3e-3,
            tau: 0.1,
            ..DdqnParams::default()
        };
        let bounds = return_bounds(&block.transitions, 0.9);
        let mut t = Trainer::new(&params, 0.9, d, 5, bounds);
        t.fixed_input = true;
        let mut worst = 0.0f32;
        for _ in 0..300 {
            let direct = t.target.predict(block.x.as_ref());
            let kept = t.target_first.clone();
            t.q.forward_view(block.x.as_ref());
            let got = t.target_on_fixed_input();
            t.target_first = kept;
            let scale = direct.norm_max().max(1e-3);
            worst = worst.max((&got - &direct).norm_max() / scale);
            t.step(&block).unwrap();
        }
        assert!(worst < 1e-4, "kept target differs from its pass by {worst}");
        // And the kept first layer did move the target: the outputs are not the online net's.
        let q = t.q.predict(block.x.as_ref());
        assert!((&q - &t.target.predict(block.x.as_ref())).norm_max() > 1e-4);
    }
}
