//! WM (`wm`): a reward-free single-step world model, then double DQN inside the model
//! (paper, Table 3 row "WM"; Appendix G: "a single-step world model then double Q on it").
//!
//! # Reward-free phase: the model
//!
//! An encoder `h(s) = relu(E(one-hot(s)))` (an MLP `121 -> hidden..`, ReLU after every layer)
//! and one linear head per action, `logits(s, a) = W_a h(s) + b_a` (121 logits each; all five
//! heads are one `Linear(h, 5 * 121)`), give
//!
//! ```text
//! p_hat(s' | s, a) = softmax(logits(s, a))[s']
//! L_model = mean_{(s,a,s') in D} -log p_hat(s' | s, a)       (cross-entropy, full batch)
//! ```
//!
//! The model never reads the true `P`: only the dataset's transitions.
//!
//! # Reward-based phase (native): double DQN on model transitions
//!
//! For a task `r`: for every dataset pair `(s, a)` draw `samples_per_pair` next states
//! `s' ~ p_hat(. | s, a)` (seeded by the task's context), and fit the shared double DQN
//! ([`crate::numerics::dqn_core`]) on those `(s, a, s')` with reward `r(s')` and one-hot inputs.
//! The dataset's own `s'` is never used here. Trainable parameters = the Q-network's weights
//! and biases (the paper's 588,800 counts the weights of 121-512-512-512-5).
//!
//! # Capabilities
//! * `native`: the above.
//! * The model itself, `p_hat(. | s, a)` for every cell ([`WorldModel::next_distribution`]),
//!   is the family's own: no generic phase plans on a learned model.
//! * `features` ([`StateFeatures`]): `phi(s) = h(s)`, the model's last hidden layer (after its
//!   ReLU) for input `one-hot(s)`, for all 121 cells (wall rows are whatever the untrained
//!   inputs give; no dataset state is a wall). Used by WM+SF and WM+RL.
//!
//! Successor-measure convention: no measure is predicted; `Q = M r` with `M` as in the [measure convention](crate::exact#measure-convention).
//!
//! # Unseen pairs
//!
//! The model is fitted on the seen pairs only (one cross-entropy term per transition, so
//! counts weight it) and predicts a distribution at every pair; the double DQN then trains on
//! model transitions sampled from the dataset's pairs only, so an unseen pair's value is the
//! network's extrapolation (`dqn_core`'s bootstrap).
//!
//! # Deviations from the paper
//! * The model conditions on the action through five output heads on a state encoder (so
//!   that `phi(s)` is a state feature), not through an `(s, a)` input.
//! * Model rollouts are single-step from every dataset pair (Dyna-style branching of
//!   length 1); with a deterministic, well-fit model these reproduce the dataset.
//! * Double-DQN deviations as in `dqn_core`; network sizes of `quick`/`default` are smaller.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation, StateFeatures};
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::{Adam, Init, Layer, Linear, Mlp, MlpBuilder, Relu, Scalar, loss};
use crate::numerics::dqn_core::{self, DdqnParams};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy;
use crate::rng;
use crate::tasks::Task;
use faer::{Mat, MatRef};
use rand::RngExt;

/// Params of WM. Defaults are set per profile in [`crate::profile`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmParams {
    /// Encoder widths (the last one is the feature dimension).
    pub hidden: Vec<usize>,
    /// Full-batch Adam steps of the model.
    pub steps: usize,
    /// Adam learning rate of the model.
    pub lr: f64,
    /// Next states drawn from the model per dataset pair, per task.
    pub samples_per_pair: usize,
    /// The double DQN run inside the model.
    pub q: DdqnParams,
}

/// The default profile's model: encoder `[128, 64]`, 500 steps at lr `3e-3`, one sample per
/// pair; the inner double DQN hidden `[64, 64]`, 800 steps (the budget cut of
/// `results/budget_frontier.md`, from 1000).
impl Default for WmParams {
    fn default() -> Self {
        WmParams {
            hidden: vec![128, 64],
            steps: 500,
            lr: 3e-3,
            samples_per_pair: 1,
            q: DdqnParams {
                hidden: vec![64, 64],
                steps: 800,
                ..DdqnParams::default()
            },
        }
    }
}

impl ParamGuard for WmParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        if self.hidden.is_empty() {
            return Err(ParamError::invalid("hidden", "needs at least one width"));
        }
        check::widths("hidden", &self.hidden)?;
        check::count("steps", self.steps)?;
        check::positive("lr", self.lr)?;
        check::count("samples_per_pair", self.samples_per_pair)?;
        self.q.validate().map_err(|e| e.within("q"))
    }
}

/// The `wm` learner.
pub struct WmLearner {
    params: WmParams,
}

impl crate::profile::FromParams for WmLearner {
    type Params = WmParams;
    fn from_checked(params: WmParams) -> Self {
        WmLearner { params }
    }
}

/// The model's two halves: the encoder `121 -> hidden` (ends linear) and the head
/// `relu -> Linear(h, A * S)`.
#[derive(Clone, Debug)]
pub struct WorldNet {
    pub encoder: Mlp<f32>,
    pub head: Mlp<f32>,
    pub n_states: usize,
}

impl WorldNet {
    pub fn new(n_states: usize, hidden: &[usize], seed: u64) -> Self {
        let mut sizes = vec![n_states];
        sizes.extend(hidden);
        let encoder = MlpBuilder::new(&sizes).build(seed);
        let h = *hidden.last().expect("validated: non-empty");
        let head = Mlp::from_layers(
            h,
            vec![
                Layer::Relu(Relu),
                Layer::Linear(Linear::new(h, N_ACTIONS * n_states, true, Init::HeUniform)),
            ],
            rng::derive_seed(seed, "head"),
        );
        WorldNet {
            encoder,
            head,
            n_states,
        }
    }

    pub fn num_params(&self) -> usize {
        self.encoder.num_params() + self.head.num_params()
    }

    /// Logits `n x (A * S)` for input rows `x`.
    pub fn logits(&self, x: MatRef<'_, f32>) -> Mat<f32> {
        self.head.predict(self.encoder.predict(x).as_ref())
    }

    /// `phi(s) = relu(encoder(x))`.
    pub fn features(&self, x: MatRef<'_, f32>) -> Mat<f32> {
        let e = self.encoder.predict(x);
        Mat::from_fn(e.nrows(), e.ncols(), |i, j| e[(i, j)].max(0.0))
    }
}

/// The model loss (module doc): `mean_t -log softmax(logits[i_t, a_t block])[s'_t]`, for
/// transitions `(i, a, s')` where `i` is a row of `logits` (`n x (A * S)`). Returns the loss
/// and `dL/dlogits`.
pub fn model_loss<T: Scalar>(
    logits: MatRef<'_, T>,
    transitions: &[(usize, usize, usize)],
    n_states: usize,
) -> (T, Mat<T>) {
    let inv = T::from_f64(1.0 / transitions.len().max(1) as f64);
    let mut grad = Mat::<T>::zeros(logits.nrows(), logits.ncols());
    let mut total = T::from_f64(0.0);
    // One exp per logit (exp dominates the cost of this loss).
    let mut e = vec![T::from_f64(0.0); n_states];
    for &(i, a, s2) in transitions {
        let off = a * n_states;
        let mut mx = logits[(i, off)];
        for k in 1..n_states {
            mx = mx.max(logits[(i, off + k)]);
        }
        let mut sum = T::from_f64(0.0);
        for (k, ek) in e.iter_mut().enumerate() {
            *ek = (logits[(i, off + k)] - mx).exp();
            sum += *ek;
        }
        total += mx + sum.ln() - logits[(i, off + s2)];
        let w = inv / sum;
        for (k, &ek) in e.iter().enumerate() {
            grad[(i, off + k)] += ek * w;
        }
        grad[(i, off + s2)] -= inv;
    }
    (total * inv, grad)
}

/// The trained world model.
pub struct WorldModel {
    params: WmParams,
    /// `p_hat(s' | s, a)` at row `s * A + a` (all cells).
    probs: Mat<f64>,
    phi: Mat<f64>,
    /// Smallest `p_hat(s'|s,a)` over dataset transitions, and the final model loss.
    min_p: f64,
    final_loss: f64,
}

impl WorldModel {
    /// The predicted distribution table, `(S * A) x S`, row `s * A + a`.
    pub fn probs(&self) -> &Mat<f64> {
        &self.probs
    }
    /// The predicted distribution `p_hat(. | s, a)` over all states.
    pub fn next_distribution(&self, s: usize, a: usize) -> Vec<f64> {
        let row = s * N_ACTIONS + a;
        (0..self.probs.ncols())
            .map(|k| self.probs[(row, k)])
            .collect()
    }
}

/// A model fit in progress: the net, its optimisers and the full batch.
pub struct ModelTrainer {
    pub net: WorldNet,
    opt_e: Adam<f32>,
    opt_h: Adam<f32>,
    x: Mat<f32>,
    transitions: Vec<(usize, usize, usize)>,
}

impl ModelTrainer {
    /// A fresh model over the dataset's states (inputs one-hot over all cells).
    pub fn new(params: &WmParams, ctx: &Context) -> Self {
        let n = ctx.data.n_states;
        let states = &ctx.data.states;
        let mut row_of = vec![usize::MAX; n];
        for (r, &s) in states.iter().enumerate() {
            row_of[s] = r;
        }
        let x = Mat::from_fn(
            states.len(),
            n,
            |r, c| if states[r] == c { 1.0f32 } else { 0.0 },
        );
        let transitions = ctx
            .data
            .transitions
            .iter()
            .map(|t| (row_of[t.s], t.a, t.next))
            .collect();
        let net = WorldNet::new(n, &params.hidden, rng::derive_seed(ctx.seed, "wm/model"));
        ModelTrainer {
            opt_e: Adam::for_mlp(&net.encoder, params.lr),
            opt_h: Adam::for_mlp(&net.head, params.lr),
            net,
            x,
            transitions,
        }
    }

    /// One full-batch Adam step on the model loss; returns the loss.
    pub fn step(&mut self) -> Result<f64> {
        let net = &mut self.net;
        net.encoder.zero_grad();
        net.head.zero_grad();
        let e = net.encoder.forward(self.x.as_ref());
        let logits = net.head.forward_view(e.as_ref());
        let (l, g) = model_loss(logits, &self.transitions, net.n_states);
        let de = net.head.backward(g.as_ref());
        net.encoder.backward_params(de.as_ref());
        self.opt_h.step(&mut net.head);
        self.opt_e.step(&mut net.encoder);
        let l = l as f64;
        if !l.is_finite() {
            return Err(Error::Failed("wm: model loss diverged".into()));
        }
        Ok(l)
    }
}

/// Trains the model on the dataset (full batch); returns the net and its last loss.
pub fn fit_model(params: &WmParams, ctx: &Context) -> Result<(WorldNet, f64)> {
    let mut t = ModelTrainer::new(params, ctx);
    let mut last = f64::NAN;
    for _ in 0..params.steps {
        last = t.step()?;
    }
    Ok((t.net, last))
}

impl Learner for WmLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(self.fit(ctx)?))
    }
}

impl WmLearner {
    /// The trained model itself ([`Learner::train`] boxes it).
    pub fn fit(&self, ctx: &Context) -> Result<WorldModel> {
        let (net, final_loss) = fit_model(&self.params, ctx)?;
        let n = ctx.data.n_states;
        let eye = Mat::<f32>::identity(n, n);
        let logits = net.logits(eye.as_ref());
        let mut probs = Mat::<f64>::zeros(n * N_ACTIONS, n);
        for s in 0..n {
            for a in 0..N_ACTIONS {
                let block = logits.as_ref().subcols(a * n, n).subrows(s, 1);
                let p = loss::softmax_rows(block);
                for k in 0..n {
                    probs[(s * N_ACTIONS + a, k)] = p[(0, k)] as f64;
                }
            }
        }
        let f = net.features(eye.as_ref());
        let phi = Mat::from_fn(f.nrows(), f.ncols(), |i, j| f[(i, j)] as f64);
        let min_p = ctx
            .data
            .transitions
            .iter()
            .map(|t| probs[(t.s * N_ACTIONS + t.a, t.next)])
            .fold(1.0, f64::min);
        Ok(WorldModel {
            params: self.params.clone(),
            probs,
            phi,
            min_p,
            final_loss,
        })
    }
}

capabilities! {
    WorldModel: native, features;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![
            ("model_loss".into(), self.final_loss),
            ("model_min_p_data".into(), self.min_p),
        ]
    }
}

impl StateFeatures for WorldModel {
    fn phi(&self) -> &Mat<f64> {
        &self.phi
    }
}

/// Draws `k` from the distribution in `row` of `probs` (inverse CDF).
fn sample_row(probs: &Mat<f64>, row: usize, u: f64) -> usize {
    let mut acc = 0.0;
    let n = probs.ncols();
    for k in 0..n {
        acc += probs[(row, k)];
        if u < acc {
            return k;
        }
    }
    // Round-off: the last cell with positive mass.
    (0..n)
        .rev()
        .find(|&k| probs[(row, k)] > 0.0)
        .unwrap_or(n - 1)
}

impl Prepared for WorldModel {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let mut r = rng::rng(ctx.seed, "wm/samples");
        let mut trs = Vec::with_capacity(ctx.data.len() * self.params.samples_per_pair);
        for t in &ctx.data.transitions {
            for _ in 0..self.params.samples_per_pair {
                let u: f64 = r.random();
                trs.push((t.s, t.a, sample_row(&self.probs, t.s * N_ACTIONS + t.a, u)));
            }
        }
        let n = ctx.data.n_states;
        let eye = Mat::<f64>::identity(n, n);
        let (q, params) = dqn_core::fit_state_q(
            &self.params.q,
            ctx.gamma,
            eye.as_ref(),
            &trs,
            &task.reward,
            ctx.data.minibatch,
            rng::derive_seed(ctx.seed, "wm/q-init"),
            &mut r,
        )?;
        Ok(Inferred::new(policy::greedy(&q), params).with_q(q))
    }
}
