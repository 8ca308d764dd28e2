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
}

impl Inferred {
    pub fn new(policy: Policy, trainable_params: usize) -> Self {
        Inferred {
            policy,
            trainable_params,
            predicted_measure: None,
        }
    }
    pub fn with_measure(mut self, m: Mat<f64>) -> Self {
        self.predicted_measure = Some(m);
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
}
