//! `native`: each family's own reward-based phase, e.g. FB's `z = E[r B]`, PSM's LP, LSPI for
//! PVF, double DQN for RL, value iteration for the oracle. A representation with the `native`
//! capability is its own [`crate::contract::Prepared`] phase, so preparing it only looks the
//! capability up.

use super::{Inference, Prepared};
use crate::contract::{Context, Representation};
use crate::error::Result;

pub struct Native;

impl crate::profile::FromParams for Native {
    type Params = crate::profile::NoParams;
    fn from_checked(_: crate::profile::NoParams) -> Self {
        Native
    }
}

impl Inference for Native {
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        _ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>> {
        Ok(Box::new(rep.require_native()?))
    }
}
