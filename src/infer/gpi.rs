//! `gpi`: generalised policy improvement over a representation's policy set (Barreto et al.
//! 2017; as used by GPI-LS, Alegre et al. 2022). Needs `Caps::POLICY_SET`.
//!
//! For a task `r` and the set `{pi_i}` with predicted measures `M_hat_i` (FB: the inferred
//! latent plus a fixed seeded sample of `sampled_latents` prior latents; PSM: the inferred
//! latent plus `sampled_latents` policies of its codebook with their fitted measures, members
//! whose measure is fitted to their own policy, unlike its prior sphere whose latents fall
//! outside its feasible set; DIAYN: its skills), `Q_hat_i = M_hat_i r` and the GPI policy is
//! greedy in their upper envelope:
//!
//! `pi_GPI(s) = argmax_a max_i Q_hat_i(s, a)` (lowest action index on ties).
//!
//! GPI theorem: with exact measures, `Q^{pi_GPI} >= max_i Q^{pi_i}` everywhere, so
//! `V^{pi_GPI}(s) >= max_i V^{pi_i}(s)` at every state (tested in `tests/gpi.rs` on random tasks
//! and random policy sets). With predicted measures the guarantee degrades by the prediction
//! error (Barreto et al., Theorem 2). Trainable parameters: 0 (the set is reward-free; only the
//! envelope is computed). Predicted measure: none (the GPI policy is not a member of the set).
//! Diagnostic `gpi_other_wins`: the share of free states where a member other than the first
//! (the inferred latent; DIAYN's first skill) wins the envelope ([`other_member_wins`]).
//!
//! Deviation: only predicted successor *measures* are used (every family with the capability
//! predicts one); GPI over successor features `psi_i . w` is the same envelope with
//! `Q_hat_i = psi_i w` and is what `morl::gpi_ls` does.

use super::{Inference, Prepared};
use crate::contract::Inferred;
use crate::contract::{Context, PolicySet, Representation};
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::exact;
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy::{self, Policy};
use crate::rng::derive_seed;
use crate::tasks::Task;
use faer::Mat;

/// `gpi` hyper-parameters. Default: `sampled_latents = 16` (latent families only).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpiParams {
    /// Latents drawn from the family's prior besides the inferred one.
    pub sampled_latents: usize,
}

impl Default for GpiParams {
    fn default() -> Self {
        GpiParams {
            sampled_latents: 16,
        }
    }
}

impl ParamGuard for GpiParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::size("sampled_latents", self.sampled_latents, 0, 4096)
    }
}

pub struct Gpi {
    /// [`GpiParams::sampled_latents`], passed to [`PolicySet::members`].
    sampled_latents: usize,
}

impl crate::profile::FromParams for Gpi {
    type Params = GpiParams;
    fn from_checked(params: GpiParams) -> Self {
        Gpi {
            sampled_latents: params.sampled_latents,
        }
    }
}

struct Bound<'r> {
    set: &'r dyn PolicySet,
    /// One seed for every task, so that sampled latents form one fixed set.
    seed: u64,
    sampled_latents: usize,
}

impl Inference for Gpi {
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>> {
        let set = rep.require_policy_set()?;
        Ok(Box::new(Bound {
            set,
            seed: derive_seed(ctx.seed, "gpi"),
            sampled_latents: self.sampled_latents,
        }))
    }
}

/// The GPI policy of a set of action-value tables (`S x A` each): greedy in `max_i Q_i`.
pub fn gpi_policy(qs: &[Mat<f64>]) -> Result<Policy> {
    let first = qs
        .first()
        .ok_or_else(|| Error::Failed("gpi: the policy set is empty".into()))?;
    let envelope = Mat::from_fn(first.nrows(), N_ACTIONS, |s, a| {
        qs.iter()
            .map(|q| q[(s, a)])
            .fold(f64::NEG_INFINITY, f64::max)
    });
    Ok(policy::greedy(&envelope))
}

/// The share of `states` at which a member other than the first (the inferred one, for a latent
/// family) wins the envelope: at the GPI policy's action, the first member's `Q` is below the
/// envelope by more than the lab's optimality tolerance (`exact::optimality_tol`).
pub fn other_member_wins(qs: &[Mat<f64>], pi: &Policy, states: &[usize]) -> f64 {
    if qs.len() < 2 || states.is_empty() {
        return 0.0;
    }
    let won = states
        .iter()
        .filter(|&&s| {
            let a = policy::argmax((0..N_ACTIONS).map(|a| pi[(s, a)]));
            let top = qs
                .iter()
                .map(|q| q[(s, a)])
                .fold(f64::NEG_INFINITY, f64::max);
            qs[0][(s, a)] < top - exact::optimality_tol(top)
        })
        .count();
    won as f64 / states.len() as f64
}

impl Prepared for Bound<'_> {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let members = self
            .set
            .members(task, &ctx.with_seed(self.seed), self.sampled_latents)?;
        let qs: Vec<Mat<f64>> = members
            .iter()
            .map(|m| exact::q_from_measure(&m.measure, &task.reward))
            .collect();
        let pi = gpi_policy(&qs)?;
        let wins = other_member_wins(&qs, &pi, ctx.env.free_states());
        let mut out = Inferred::new(pi, 0);
        out.task_diagnostics.push(("gpi_other_wins", wins));
        Ok(out)
    }
}
