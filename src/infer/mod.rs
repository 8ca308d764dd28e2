//! The reward-based phase: one module per inference phase. A phase declares the capability it
//! needs ([`crate::learn::Caps`]), may do a reward-free preparation once per representation
//! (e.g. training successor features over frozen features), and then maps each task to a
//! policy and its cost.

pub mod dqn_core;
pub mod ff;
pub mod gpi;
pub mod lp;
pub mod native;
pub mod rl;
pub mod sf;

use crate::error::Result;
use crate::learn::{Context, Representation};
use crate::policy::Policy;
use crate::tasks::Task;
use faer::Mat;

/// The output of inference on one task.
pub struct Inferred {
    /// `S x A` action probabilities.
    pub policy: Policy,
    /// Parameters trained during the reward-based phase (the paper's "Trainable Params").
    pub trainable_params: usize,
    /// The representation's predicted successor measure of the policy it acts with, in
    /// DESIGN.md's convention, if it predicts one; scored against the exact `M^pi`.
    pub predicted_measure: Option<Mat<f64>>,
    /// The discount of `predicted_measure` when it is not the lab's (a family trained at its
    /// own `train_gamma` predicts the measure at that discount and is scored against it).
    pub measure_gamma: Option<f64>,
    /// Named reference policies the lab scores beside the acting one (reported as
    /// `<name>_acc` diagnostics; e.g. PSM's greedy policy on its centre `b` alone).
    pub probe_policies: Vec<(&'static str, Policy)>,
}

impl Inferred {
    pub fn new(policy: Policy, trainable_params: usize) -> Self {
        Inferred {
            policy,
            trainable_params,
            predicted_measure: None,
            measure_gamma: None,
            probe_policies: Vec::new(),
        }
    }
    pub fn with_measure(mut self, m: Mat<f64>) -> Self {
        self.predicted_measure = Some(m);
        self
    }
    /// A predicted measure at discount `gamma` (`None`: the lab's).
    pub fn with_measure_at(mut self, m: Mat<f64>, gamma: Option<f64>) -> Self {
        self.predicted_measure = Some(m);
        self.measure_gamma = gamma;
        self
    }
}

/// A reward-based phase.
pub trait Inference: Send + Sync {
    /// Reward-free preparation for one representation, run once before its tasks.
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>>;
}

/// A phase bound to one representation: maps a task to a policy.
pub trait Prepared: Send + Sync {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred>;
    /// The exact ceiling's policy for `task` ([`crate::ceiling`]): what this row acts with when
    /// its assumption is kept and its learning is exact, on the true dynamics (`ctx.env`);
    /// `inferred` is this phase's own result on the task. `None`: no ceiling below the
    /// optimum (value-based heads, whose tabular limit is 1).
    fn ceiling(
        &self,
        _task: &Task,
        _ctx: &Context,
        _inferred: &Inferred,
    ) -> Option<Result<Policy>> {
        None
    }
    /// Snapshots of this phase (or of the representation behind it) during TD training, as
    /// `(step, phase)`, for learning curves; empty when nothing was trained by steps.
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        Vec::new()
    }
}
