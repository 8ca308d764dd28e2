//! 1-step (exact): one policy-improvement step over the behaviour policy, computed exactly.
//! The dataset's behaviour is uniform, so the policy is greedy on the exact
//! `Q^unif = M^unif r`, `M^unif = P (I - gamma P_unif)^{-1}` (the measure of the [measure convention](crate::exact#measure-convention)), with the
//! lowest-index tie-break. 0 trainable parameters; it predicts `M^unif`, not the measure of the
//! greedy policy, so no SM error is reported.
//!
//! Not a family of the paper: it is the reference every URL family on this benchmark is read
//! against. On the four-room suites one improvement step from the uniform walk is already
//! close to optimal (the walk diffuses at `gamma = 0.99`, so `Q^unif(s, a, g)` decreases with
//! the distance to `g`), and a learned successor measure of the behaviour policy (PSM's centre,
//! PVF with one LSPI step, one-step FB) can at best reach it.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation};
use crate::error::Result;
use crate::exact;
use crate::policy;
use crate::tasks::Task;
use faer::Mat;

/// No hyper-parameters.
#[derive(Clone, Debug, Default)]
pub struct OneStepExactLearner;

impl crate::profile::FromParams for OneStepExactLearner {
    type Params = crate::profile::NoParams;
    fn from_checked(_: crate::profile::NoParams) -> Self {
        OneStepExactLearner
    }
}

/// The exact successor measure of the uniform policy.
pub struct UniformMeasure {
    measure: Mat<f64>,
}

impl Learner for OneStepExactLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let measure = exact::successor_measure(ctx.env, &policy::uniform(ctx.env), ctx.gamma)?;
        Ok(Box::new(UniformMeasure { measure }))
    }
}

capabilities!(UniformMeasure: native);

impl Prepared for UniformMeasure {
    fn infer(&self, task: &Task, _ctx: &Context) -> Result<Inferred> {
        let q = exact::q_from_measure(&self.measure, &task.reward);
        Ok(Inferred::new(policy::greedy(&q), 0))
    }
}
