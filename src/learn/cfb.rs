//! VC-FB: value-conservative forward-backward representations (Jeen, Bewley & Cullen 2024,
//! "Zero-Shot Reinforcement Learning from Low Quality Data", NeurIPS; reference
//! `enjeeneer/zero-shot-rl`, `agents/cfb`). FB (`learn::fb`, its objective, conventions and
//! inference unchanged) plus a CQL-style penalty that pushes down the values `F(s, a, z)^T z`
//! of every action below those of the dataset's action, for every latent: on a low-coverage
//! dataset FB's greedy step exploits the values it extrapolates at unseen actions, and the
//! penalty removes that optimism. Not a row of the paper (a Beyond row).
//!
//! # Loss
//!
//! Per batch of `n` dataset transitions `(s_i, a_i, s'_i)` with latents `z_i` (FB's batch),
//!
//! `L = L_fb + ortho_coef L_ortho
//!      + alpha sum_{k=1,2} (1/n) sum_i [log sum_a exp(F_k(s_i, a, z_i)^T z_i)
//!                                        - F_k(s_i, a_i, z_i)^T z_i]`,
//!
//! `L_fb` and `L_ortho` FB's (`learn::fb`), the penalty
//! [`crate::numerics::measure_loss::value_conservative_penalty`] (gradient hand-written and
//! gradchecked in `tests/cfb.rs`) through the online `F` only. On a dataset holding every
//! action of a state the penalty only lowers the soft maximum towards the behaviour's values;
//! at an unseen action it lowers the value directly.
//!
//! # Unseen pairs
//!
//! `F` at an unseen pair is trained by the penalty alone (pushed down through the
//! log-sum-exp), never by the TD term; the greedy policy then prefers seen actions.
//!
//! # Deviations from the reference
//!
//! * Discrete actions: the log-sum-exp runs over the five actions exactly, instead of uniform
//!   and actor samples of a continuous action space.
//! * `alpha` is fixed (the reference also offers Lagrange tuning towards a target penalty); its
//!   default 0.1 is not tuned.
//! * Always transition batches (`fb.sweep_latents` is ignored: the state-major sweep has no
//!   dataset action per row); no gradient clipping.
//! * FB's training choices otherwise (`[cfb.fb]`, FB's params with `sweep_latents = 0`).

use crate::contract::{Context, Learner, Representation};
use crate::error::{Error, Result};
use crate::numerics::fb_core::{FbCore, FbParams};
use crate::numerics::forward::curve_steps;

/// VC-FB hyper-parameters: the penalty weight `alpha` and FB's params (`[cfb.fb]`).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CfbParams {
    pub alpha: f64,
    pub fb: FbParams,
}

impl Default for CfbParams {
    fn default() -> Self {
        CfbParams {
            alpha: 0.1,
            fb: FbParams {
                sweep_latents: 0,
                ..FbParams::default()
            },
        }
    }
}

/// The VC-FB learner.
#[derive(Clone, Debug)]
pub struct Cfb {
    core: FbCore,
}

impl crate::profile::FromParams for Cfb {
    type Params = CfbParams;
    fn new(params: CfbParams) -> Result<Self> {
        if !(params.alpha > 0.0 && params.alpha.is_finite()) {
            return Err(Error::param("cfb", "alpha", "must be > 0 (alpha = 0 is FB)"));
        }
        params.fb.validate().map_err(|e| match e {
            Error::Param { field, msg, .. } => Error::param("cfb.fb", &field, msg),
            other => other,
        })?;
        Ok(Cfb {
            core: FbCore {
                params: params.fb,
                conservative: params.alpha,
            },
        })
    }
}

impl Learner for Cfb {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        let mut snapshots = Vec::new();
        let mut rep = self.core.fit(ctx, &curve_steps(self.core.params.steps), &mut |s, r| {
            snapshots.push((s, r.clone()))
        })?;
        rep.checkpoints = snapshots;
        Ok(Box::new(rep))
    }
}
