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
//! * FB's training choices otherwise: the profile's `[fb]` section (so VC-FB against FB is the
//!   penalty alone, on transition batches); `[cfb]` holds `alpha` only.
//!
//! # Code
//!
//! A TD family defined by its loss alone: FB's targets, loss and training loop
//! ([`crate::numerics::fb_core`] on the shared trainer [`crate::numerics::td`]) with one
//! [`FbPenalty`], the penalty term above and its gradient at `F`'s outputs.

use crate::contract::{Context, Learner, Representation};
use crate::env::N_ACTIONS;
use crate::error::Result;
use crate::numerics::fb_core::{FbCore, FbParams, FbPenalty};
use crate::numerics::forward::Heads;
use crate::numerics::measure_loss::value_conservative_penalty;
use crate::params::{self as check, ParamError, ParamGuard};
use faer::Mat;
use std::sync::Arc;

/// VC-FB's own hyper-parameter, the penalty weight `alpha`; FB's params are the profile's
/// `[fb]` section ([`Cfb::with_fb`], `sweep_latents` ignored).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CfbParams {
    pub alpha: f64,
}

impl Default for CfbParams {
    fn default() -> Self {
        CfbParams { alpha: 0.1 }
    }
}

/// The VC-FB learner.
#[derive(Clone, Debug)]
pub struct Cfb {
    core: FbCore,
}

impl Cfb {
    /// VC-FB with FB's params `fb` (transition batches: `sweep_latents` is ignored).
    /// A fault of either params is reported by field; the caller knows which section it read
    /// each from (the registry checks `fb` on its own first).
    pub fn with_fb(params: CfbParams, fb: FbParams) -> std::result::Result<Self, ParamError> {
        params.validate()?;
        fb.validate()?;
        Ok(Cfb {
            core: FbCore {
                params: FbParams {
                    sweep_latents: 0,
                    ..fb
                },
                penalty: Some(Arc::new(ValueConservative {
                    alpha: params.alpha,
                })),
            },
        })
    }
}

/// `alpha > 0` (`alpha = 0` is FB).
impl ParamGuard for CfbParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::positive("alpha", self.alpha)
    }
}

/// VC-FB's term of the loss: `alpha` times the value-conservative penalty (module doc).
#[derive(Debug)]
struct ValueConservative {
    alpha: f64,
}

impl FbPenalty for ValueConservative {
    /// `alpha P` with `Q_k(s_i, a, z_i) = F_k(s_i, a, z_i)^T z_i` read from every action
    /// column of both heads of `fo`; `alpha dP/dF` added into `gf`.
    fn add(
        &self,
        heads: Heads,
        fo: &Mat<f32>,
        zs: &[Vec<f64>],
        a: &[usize],
        gf: &mut Mat<f32>,
    ) -> f64 {
        let (n, d) = (zs.len(), heads.d);
        let q: Vec<Mat<f64>> = (0..2)
            .map(|k| {
                Mat::from_fn(n, N_ACTIONS, |i, act| {
                    let c = heads.col(k, act);
                    (0..d).map(|t| fo[(i, c + t)] as f64 * zs[i][t]).sum()
                })
            })
            .collect();
        let (pen, dq) = value_conservative_penalty(&q, a);
        for (k, g) in dq.iter().enumerate() {
            for i in 0..n {
                for act in 0..N_ACTIONS {
                    let c = heads.col(k, act);
                    let w = self.alpha * g[(i, act)];
                    for t in 0..d {
                        gf[(i, c + t)] += (w * zs[i][t]) as f32;
                    }
                }
            }
        }
        self.alpha * pen
    }
}

impl crate::profile::FromParams for Cfb {
    type Params = CfbParams;
    /// VC-FB on FB's default params.
    fn from_checked(params: CfbParams) -> Self {
        Cfb::with_fb(params, FbParams::default()).expect("checked params and FB's defaults")
    }
}

impl Learner for Cfb {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(self.core.fit_with_curve(ctx)?))
    }
}
