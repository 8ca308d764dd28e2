//! The reward-based phase: one module per inference phase. A phase declares the capability it
//! needs ([`crate::contract::Caps`]), may do a reward-free preparation once per representation
//! (e.g. training successor features over frozen features), and then maps each task to a
//! policy and its cost.

pub mod ff;
pub mod gpi;
pub mod native;
pub mod rl;
pub mod sf;

use crate::contract::{Context, Inferred, Representation};
use crate::error::Result;
use crate::policy::Policy;
use crate::tasks::Task;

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
