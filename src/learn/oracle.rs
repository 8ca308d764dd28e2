//! Oracle: the exact optimum by certified policy iteration on the true MDP (`exact::optimal_q`),
//! greedy with the lowest-index tie-break. 0 trainable parameters.
//!
//! Deviation from the paper: the paper's oracle is tabular Q-learning; value iteration is its
//! exact limit, so the oracle row scores 1.0 by construction and checks the scorer end to end.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation};
use crate::error::Result;
use crate::exact;
use crate::policy;
use crate::tasks::Task;

/// Oracle has no hyper-parameters.
#[derive(Clone, Debug, Default)]
pub struct OracleLearner;

impl crate::profile::FromParams for OracleLearner {
    type Params = crate::profile::NoParams;
    fn from_checked(_: crate::profile::NoParams) -> Self {
        OracleLearner
    }
}

/// The exact model: native inference is value iteration on the true dynamics.
pub struct ExactModel;

impl Learner for OracleLearner {
    fn train(&self, _ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(ExactModel))
    }
}

capabilities!(ExactModel: native);

impl Prepared for ExactModel {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let q = exact::optimal_q(ctx.env, &task.reward, ctx.gamma)?;
        let pi = policy::greedy(&q);
        let m = exact::successor_measure(ctx.env, &pi, ctx.gamma)?;
        Ok(Inferred::new(pi, 0).with_measure(m))
    }
}
