//! RL (`dqn`): plain offline double DQN, one network per task (paper, Table 3 row "RL").
//!
//! The reward-free phase learns nothing; the native inference fits a double DQN
//! ([`crate::numerics::dqn_core`]) on the dataset's transitions `(s, a, s')` with the task's
//! reward `r(s')`, input `one-hot(s)` over all 121 cells, and acts greedily on its Q-values.
//!
//! Loss (see [`crate::numerics::dqn_core`]): `mean_t l(Q(s_t, a_t) - c r(s'_t) - gamma
//! Q_target(s'_t, argmax_b Q(s'_t, b)))`, full batch over all dataset transitions, Polyak target.
//! `Q = M r` in the [measure convention](crate::exact#measure-convention) (rows sum to `1/(1-gamma)`).
//!
//! Trainable parameters = every weight *and bias* of the Q-network
//! (`DdqnParams::num_params`). The paper's 588,800 counts the weights of 121-512-512-512-5
//! only; the `paper` profile builds that network, which with biases has 590,341 scalars.
//!
//! Unseen pairs and the minibatch regime: those of `dqn_core` (bootstrap over every action).
//! Deviations from the paper: those of `dqn_core` (full-batch offline steps, Polyak target,
//! Adam, reward scaling); network sizes of the `quick`/`default` profiles are smaller than the
//! paper's to fit one network per task into the time budget.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation};
use crate::error::Result;
use crate::numerics::dqn_core::{self, DdqnParams};
use crate::params::{ParamError, ParamGuard};
use crate::policy;
use crate::rng;
use crate::tasks::Task;
use faer::Mat;

/// Params of RL: the per-task double DQN.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DqnParams {
    pub q: DdqnParams,
}

/// The default profile's network: hidden `[64, 64]`, 700 steps at lr `2e-3`, the other
/// double-DQN defaults (the budget cut of `results/budget_frontier.md`, from 1000 steps at
/// `1e-3`).
impl Default for DqnParams {
    fn default() -> Self {
        DqnParams {
            q: DdqnParams {
                hidden: vec![64, 64],
                steps: 700,
                lr: 2e-3,
                ..DdqnParams::default()
            },
        }
    }
}

impl ParamGuard for DqnParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        self.q.validate().map_err(|e| e.within("q"))
    }
}

/// The `dqn` learner.
pub struct DqnLearner {
    params: DqnParams,
}

impl crate::profile::FromParams for DqnLearner {
    type Params = DqnParams;
    fn from_checked(params: DqnParams) -> Self {
        DqnLearner { params }
    }
}

/// RL's "representation": nothing learned reward-free, only the recipe for the per-task fit.
pub struct DqnRecipe {
    params: DqnParams,
}

impl Learner for DqnLearner {
    fn train(&self, _ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(DqnRecipe {
            params: self.params.clone(),
        }))
    }
}

capabilities!(DqnRecipe: native);

/// The dataset's transitions as `(s, a, s')`.
pub fn dataset_triples(ctx: &Context) -> Vec<(usize, usize, usize)> {
    ctx.data
        .transitions
        .iter()
        .map(|t| (t.s, t.a, t.next))
        .collect()
}

impl Prepared for DqnRecipe {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let n = ctx.data.n_states;
        let eye = Mat::<f64>::identity(n, n);
        let mut r = rng::rng(ctx.seed, "dqn/batches");
        let (q, params) = dqn_core::fit_state_q(
            &self.params.q,
            ctx.gamma,
            eye.as_ref(),
            &dataset_triples(ctx),
            &task.reward,
            ctx.data.minibatch,
            rng::derive_seed(ctx.seed, "dqn/init"),
            &mut r,
        )?;
        Ok(Inferred::new(policy::greedy(&q), params).with_q(q))
    }
}
