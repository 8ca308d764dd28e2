//! GCRL (`gcrl`): reward-free goal-conditioned double DQN (paper, Table 3 row "GCRL").
//!
//! # Reward-free phase
//!
//! One network `Q(s, a, g)` with input `one-hot(s) ++ one-hot(g)` (`2 * 121` wide), trained
//! with the shared double DQN ([`crate::numerics::dqn_core`]) on goal-relabelled transitions:
//! every dataset transition `(s, a, s')` is paired with every goal `g` among the dataset's
//! states (full coverage makes this the complete relabelling), with reward `1[s' = g]`:
//!
//! ```text
//! a* = argmax_b Q(s', b, g)
//! L  = mean_{(s,a,s') in D, g in G} l(Q(s, a, g) - c 1[s' = g] - gamma Q_target(s', a*, g))
//! ```
//!
//! Goals are split into fixed blocks of `goals_per_block` (a seeded shuffle); each Adam step
//! uses all transitions of one random block (`|D| * goals_per_block` relabelled samples).
//! Episodes do not end at the goal (as in the paper's goal tasks), so `Q(., ., g)` is the
//! optimal Q-function of the goal task `r = 1[s' = g]`: `Q = M r` with `M` as in the [measure convention](crate::exact#measure-convention).
//!
//! # Reward-based phase (native)
//!
//! For a goal task, `pi(s) = argmax_a Q(s, a, task.goal)`: nothing is trained (0 trainable
//! parameters). RNI tasks have no goal and are outside GCRL's task class:
//! `Err(Error::OutsideTaskClass(..))`.
//!
//! # Features (for GCRL+RL)
//!
//! `phi(s) = mean_{g in G} h(s, g)`, the Q-network's last hidden layer (after its ReLU)
//! averaged over the training goals: a goal-independent summary of how `s` relates to every
//! goal. Dimension = the last hidden width.
//!
//! # Discount and termination (exact for goal reaching)
//!
//! When staying at `g` is a dataset transition (checked per goal; always true with full
//! coverage, where action 0 stays), once `s' = g` the best return is known in closed form, `1/(1-gamma)` (reward 1 forever); those transitions are marked `done` with
//! that return instead of bootstrapping from `Q(g, ., g)`. The fixed point is unchanged and
//! values no longer have to build up geometrically at the goal. With deterministic dynamics
//! the fixed point is `Q(s, a, g) = gamma^{d(s', g)} / (1 - gamma)`, so the optimal actions
//! (those minimising the shortest-path distance `d(s', g)`) are the same for *every*
//! discount; [`GcrlParams::gamma`] lets GCRL learn its goal-reaching values with its own
//! discount (the profiles use 0.9, whose per-step value gaps of 10% are far easier to fit
//! than 1% at 0.99). Set it to `None` to train with the context's gamma.
//!
//! # Discount and termination (exact for goal reaching)
//!
//! When staying at `g` is a dataset transition (checked per goal; always true with full
//! coverage, where action 0 stays), once `s' = g` the best return is known in closed form, `1/(1-gamma)` (reward 1 forever); those transitions are marked `done` with
//! that return instead of bootstrapping from `Q(g, ., g)`. The fixed point is unchanged and
//! values no longer have to build up geometrically at the goal. With deterministic dynamics
//! the fixed point is `Q(s, a, g) = gamma^{d(s', g)} / (1 - gamma)`, so the optimal actions
//! (those minimising the shortest-path distance `d(s', g)`) are the same for *every*
//! discount; [`GcrlParams::gamma`] lets GCRL learn its goal-reaching values with its own
//! discount (the profiles use 0.9, whose per-step value gaps of 10% are far easier to fit
//! than 1% at 0.99). Set it to `None` to train with the context's gamma. The profiles set
//! `q.reward_scale = 1 - gamma` so that scaled values lie in `[0, 1]`.
//!
//! # Unseen pairs
//!
//! Goals are relabelled over the dataset's states and the rows are the dataset's transitions,
//! so only seen pairs are fitted; unseen actions bootstrap as in `dqn_core` (possible
//! overestimation). The closed-form goal return needs a stay at the goal that every sample
//! shows ([`crate::data::Dataset::sole_next`]).
//!
//! # Deviations from the paper
//! * The paper does not give GCRL's network; `quick`/`default` use small MLPs.
//! * Goal-reaching discount 0.9 in the profiles (see above: same optimal actions here) and
//!   `done` at the goal with the closed-form return.
//! * Goal-reaching discount 0.9 in the profiles (see above: same optimal actions here) and
//!   `done` at the goal with the closed-form return.
//! * Offline relabelling with every dataset state as a goal (no hindsight sampling from
//!   trajectories), blocks of goals per step; double-DQN deviations as in `dqn_core`.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation, StateFeatures};
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::nn::Mlp;
use crate::numerics::dqn_core::{self, Block, DdqnParams, Source, Tr};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy;
use crate::rng;
use crate::tasks::Task;
use faer::Mat;
use rand::RngExt;

/// Params of GCRL. Defaults are set per profile in [`crate::profile`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GcrlParams {
    /// The goal-conditioned double DQN (`steps` = Adam steps, one goal block each).
    pub q: DdqnParams,
    /// Goals per training block.
    pub goals_per_block: usize,
    /// Discount of the reward-free goal-reaching value; `None` = the context's gamma.
    #[serde(with = "crate::profile::opt")]
    pub gamma: Option<f64>,
}

/// The default profile's: hidden `[128, 128]`, 3500 steps (cut from 4000 on the tuning protocol, `results/budget_frontier.md`), reward scale 0.1, 8 goals per
/// block, goal-reaching discount 0.9.
impl Default for GcrlParams {
    fn default() -> Self {
        GcrlParams {
            q: DdqnParams {
                hidden: vec![128, 128],
                steps: 3500,
                reward_scale: 0.1,
                ..DdqnParams::default()
            },
            goals_per_block: 8,
            gamma: Some(0.9),
        }
    }
}

impl ParamGuard for GcrlParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("goals_per_block", self.goals_per_block)?;
        if let Some(g) = self.gamma {
            check::discount("gamma", g)?;
        }
        self.q.validate().map_err(|e| e.within("q"))
    }
}

/// The `gcrl` learner.
pub struct GcrlLearner {
    params: GcrlParams,
}

impl crate::profile::FromParams for GcrlLearner {
    type Params = GcrlParams;
    fn from_checked(params: GcrlParams) -> Self {
        GcrlLearner { params }
    }
}

/// The trained goal-conditioned Q-function.
pub struct GoalQ {
    params: GcrlParams,
    q: Mlp<f32>,
    n_states: usize,
    phi: Mat<f64>,
    last_loss: f64,
}

/// Input rows `one-hot(s) ++ one-hot(g)` for the given `(s, g)` pairs.
pub fn goal_inputs(n_states: usize, pairs: &[(usize, usize)]) -> Mat<f32> {
    let mut x = Mat::<f32>::zeros(pairs.len(), 2 * n_states);
    for (r, &(s, g)) in pairs.iter().enumerate() {
        x[(r, s)] = 1.0;
        x[(r, n_states + g)] = 1.0;
    }
    x
}

/// The relabelled block of a set of goals: rows `(s, g)` for every dataset state `s` (and
/// every `s'`) and `g` in `goals`; transitions `(s, a, s')` x `goals` with reward `1[s' = g]`.
pub fn goal_block(ctx: &Context, goals: &[usize], gamma: f64) -> Block {
    let n = ctx.data.n_states;
    // Arriving at g and staying there forever (a dataset transition): 1 / (1 - gamma).
    let goal_return = (1.0 / (1.0 - gamma)) as f32;
    let mut states: Vec<usize> = ctx.data.states.clone();
    for t in &ctx.data.transitions {
        if !states.contains(&t.next) {
            states.push(t.next);
        }
    }
    let mut idx = vec![usize::MAX; n];
    for (k, &s) in states.iter().enumerate() {
        idx[s] = k;
    }
    let ns = states.len();
    let pairs: Vec<(usize, usize)> = goals
        .iter()
        .flat_map(|&g| states.iter().map(move |&s| (s, g)))
        .collect();
    let mut transitions = Vec::with_capacity(ctx.data.len() * goals.len());
    for (gk, &g) in goals.iter().enumerate() {
        // The closed-form return needs a way to stay at g that the dataset shows.
        let absorbing = (0..N_ACTIONS).any(|a| ctx.data.sole_next(g, a) == Some(g));
        for t in &ctx.data.transitions {
            let reached = t.next == g;
            transitions.push(Tr {
                i: (gk * ns + idx[t.s]) as u32,
                a: t.a as u8,
                r: match (reached, absorbing) {
                    (true, true) => goal_return,
                    (true, false) => 1.0,
                    (false, _) => 0.0,
                },
                j: (gk * ns + idx[t.next]) as u32,
                done: reached && absorbing,
            });
        }
    }
    let x = goal_inputs(n, &pairs);
    Block {
        hot: dqn_core::hot_columns(&x),
        x,
        transitions,
    }
}

/// The prefix of `q` up to (and including) its last hidden activation.
fn hidden_prefix(q: &Mlp<f32>) -> Mlp<f32> {
    let layers = q.layers();
    let prefix = layers[..layers.len() - 1].to_vec();
    let mut net = Mlp::from_layers(q.input_dim(), prefix, 0);
    let k = net.num_params();
    net.set_params_flat(&q.params()[..k]);
    net
}

impl Learner for GcrlLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let n = ctx.data.n_states;
        let gamma = self.params.gamma.unwrap_or(ctx.gamma);
        let mut r = rng::rng(ctx.seed, "gcrl/blocks");
        let mut goals = ctx.data.states.clone();
        // Seeded Fisher-Yates shuffle, then fixed blocks.
        for i in (1..goals.len()).rev() {
            let j = r.random_range(0..=i);
            goals.swap(i, j);
        }
        let blocks: Vec<Block> = goals
            .chunks(self.params.goals_per_block)
            .map(|gs| goal_block(ctx, gs, gamma))
            .collect();
        let fit = dqn_core::train(
            &self.params.q,
            gamma,
            Source::Blocks(&blocks),
            ctx.data.minibatch,
            rng::derive_seed(ctx.seed, "gcrl/init"),
            &mut r,
        )?;
        // phi(s) = mean over training goals of the last hidden layer at (s, g).
        let prefix = hidden_prefix(&fit.q);
        let pairs: Vec<(usize, usize)> = (0..n)
            .flat_map(|s| goals.iter().map(move |&g| (s, g)))
            .collect();
        let h = prefix.predict(goal_inputs(n, &pairs).as_ref());
        let ng = goals.len() as f64;
        let mut phi = Mat::<f64>::zeros(n, h.ncols());
        for (row, &(s, _)) in pairs.iter().enumerate() {
            for c in 0..h.ncols() {
                phi[(s, c)] += h[(row, c)] as f64 / ng;
            }
        }
        Ok(Box::new(GoalQ {
            params: self.params.clone(),
            q: fit.q,
            n_states: n,
            phi,
            last_loss: fit.last_loss,
        }))
    }
}

impl GoalQ {
    /// `Q(s, a, g)` for every state `s` (`S x A`, task units of the reward `1[s' = g]`).
    pub fn q_for_goal(&self, g: usize) -> Mat<f64> {
        let pairs: Vec<(usize, usize)> = (0..self.n_states).map(|s| (s, g)).collect();
        dqn_core::q_values(
            &self.params.q,
            &self.q,
            goal_inputs(self.n_states, &pairs).as_ref(),
        )
    }
}

capabilities! {
    GoalQ: native, features;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![("td_loss".into(), self.last_loss)]
    }
}

impl StateFeatures for GoalQ {
    fn phi(&self) -> &Mat<f64> {
        &self.phi
    }
}

impl Prepared for GoalQ {
    fn infer(&self, task: &Task, _ctx: &Context) -> Result<Inferred> {
        let g = task.goal.ok_or_else(|| {
            Error::OutsideTaskClass("RNI tasks are outside GCRL's task class".into())
        })?;
        if g >= self.n_states {
            return Err(Error::Input(format!("goal {g} is not a state")));
        }
        Ok(Inferred::new(policy::greedy(&self.q_for_goal(g)), 0))
    }
}
