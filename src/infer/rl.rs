//! `rl` (X+RL): offline double DQN on a representation's frozen state features (paper,
//! Table 3 row CR = ACRO + RL, Table 4's "+RL" rows). Needs the `features` capability.
//!
//! Preparation (reward-free, once per representation): the features `phi` (`S x d`) are
//! standardised column-wise with the mean and standard deviation over the dataset's states,
//! `phi~(s)_k = (phi(s)_k - mu_k) / sigma_k` (a column that is constant on the dataset becomes
//! 0). The encoder is frozen: nothing flows back into `phi`.
//!
//! Per task: a small MLP head `Q(s, .) = head(phi~(s))` is fitted by the shared offline double
//! DQN ([`crate::numerics::dqn_core`]) on the dataset's transitions with reward `r(s')`:
//! `L = mean_t l(Q(s_t, a_t) - c r(s'_t) - gamma Q_target(s'_t, argmax_b Q(s'_t, b)))`. The
//! policy is greedy in `Q`. Trainable parameters = the head's weights and biases (the paper's
//! 26,112 for CR is "a small MLP head"; its exact shape is not given).
//!
//! Successor-measure convention: no measure is predicted; `Q = M r` (`M` as in the [measure convention](crate::exact#measure-convention)).
//!
//! Deviations from the paper: feature standardisation (the paper is silent on it); the
//! double-DQN deviations listed in `dqn_core`.

use super::{Inference, Prepared};
use crate::contract::Inferred;
use crate::contract::{Context, Representation};
use crate::error::{Error, Result};
use crate::numerics::dqn_core::{self, DdqnParams};
use crate::params::{ParamError, ParamGuard};
use crate::policy;
use crate::rng;
use crate::tasks::Task;
use faer::Mat;

/// Params of the `rl` phase: the head's double DQN.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RlParams {
    pub q: DdqnParams,
}

/// The default profile's head: one hidden layer of 128, 1000 steps.
impl Default for RlParams {
    fn default() -> Self {
        RlParams {
            q: DdqnParams {
                hidden: vec![128],
                steps: 1000,
                ..DdqnParams::default()
            },
        }
    }
}

impl ParamGuard for RlParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        self.q.validate().map_err(|e| e.within("q"))
    }
}

/// The `rl` inference phase.
pub struct RlHead {
    params: RlParams,
}

impl crate::profile::FromParams for RlHead {
    type Params = RlParams;
    fn from_checked(params: RlParams) -> Self {
        RlHead { params }
    }
}

/// Column-wise standardisation of `phi` over the rows in `states`.
pub fn standardise(phi: &Mat<f64>, states: &[usize]) -> Mat<f64> {
    let n = states.len().max(1) as f64;
    let (rows, cols) = (phi.nrows(), phi.ncols());
    let mut out = Mat::<f64>::zeros(rows, cols);
    for k in 0..cols {
        let mu = states.iter().map(|&s| phi[(s, k)]).sum::<f64>() / n;
        let var = states
            .iter()
            .map(|&s| (phi[(s, k)] - mu).powi(2))
            .sum::<f64>()
            / n;
        let sd = var.sqrt();
        if sd > 1e-8 * (1.0 + mu.abs()) {
            for s in 0..rows {
                out[(s, k)] = (phi[(s, k)] - mu) / sd;
            }
        }
    }
    out
}

struct Bound {
    params: RlParams,
    encoding: Mat<f64>,
}

impl Inference for RlHead {
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>> {
        let f = rep.require_features()?;
        let phi = f.phi();
        if phi.nrows() != ctx.data.n_states || phi.ncols() == 0 {
            return Err(Error::Failed(format!(
                "rl: phi is {}x{}, expected {} rows and at least one column",
                phi.nrows(),
                phi.ncols(),
                ctx.data.n_states
            )));
        }
        if (0..phi.nrows()).any(|i| (0..phi.ncols()).any(|j| !phi[(i, j)].is_finite())) {
            return Err(Error::Failed("rl: phi has non-finite entries".into()));
        }
        Ok(Box::new(Bound {
            params: self.params.clone(),
            encoding: standardise(phi, &ctx.data.states),
        }))
    }
}

impl Prepared for Bound {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let triples: Vec<(usize, usize, usize)> = ctx
            .data
            .transitions
            .iter()
            .map(|t| (t.s, t.a, t.next))
            .collect();
        let mut r = rng::rng(ctx.seed, "rl/batches");
        let (q, params) = dqn_core::fit_state_q(
            &self.params.q,
            ctx.gamma,
            self.encoding.as_ref(),
            &triples,
            &task.reward,
            ctx.data.minibatch,
            rng::derive_seed(ctx.seed, "rl/init"),
            &mut r,
        )?;
        Ok(Inferred::new(policy::greedy(&q), params).with_q(q))
    }
}
