//! `native`: each family's own reward-based phase ([`crate::contract::NativeInference`]), e.g.
//! FB's `z = E[r B]`, PSM's LP, LSPI for PVF, double DQN for RL, value iteration for the
//! oracle. Needs the `native` capability.

use super::{Inference, Prepared};
use crate::contract::Inferred;
use crate::contract::{Context, NativeInference, Representation};
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::tasks::Task;

pub struct Native;

impl crate::profile::FromParams for Native {
    type Params = crate::profile::NoParams;
    fn from_checked(_: crate::profile::NoParams) -> Self {
        Native
    }
}

struct Bound<'r>(&'r dyn NativeInference);

impl Inference for Native {
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        _ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>> {
        let native = rep
            .native()
            .ok_or_else(|| Error::Unsupported("representation has no native inference".into()))?;
        Ok(Box::new(Bound(native)))
    }
}

impl Prepared for Bound<'_> {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        self.0.infer(task, ctx)
    }
    fn ceiling(&self, task: &Task, ctx: &Context, inferred: &Inferred) -> Option<Result<Policy>> {
        self.0.ceiling(task, ctx, inferred)
    }
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        self.0
            .checkpoints()
            .into_iter()
            .map(|(step, n)| (step, Box::new(Bound(n)) as Box<dyn Prepared>))
            .collect()
    }
}
