//! The reward-based phase: one module per inference phase. A phase declares the capability it
//! needs ([`crate::contract::Caps`]), may do a reward-free preparation once per representation
//! (e.g. training successor features over frozen features), and then maps each task to a
//! policy and its cost: a [`Prepared`] phase (the contract's).

pub mod ff;
pub mod gpi;
pub mod native;
pub mod rl;
pub mod sf;

pub use crate::contract::Prepared;
use crate::contract::{Context, Representation};
use crate::error::Result;

/// A reward-based phase.
pub trait Inference: Send + Sync {
    /// Reward-free preparation for one representation, run once before its tasks.
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>>;
}
