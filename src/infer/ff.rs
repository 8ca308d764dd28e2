//! `ff`: fast finetuning of a latent (X+FF in the paper). Needs `Caps::LATENT`.
//!
//! Start from the representation's own latent `z0 = infer_z(task)` and run a cross-entropy
//! method on `z`: each round samples `population` perturbations `z' = mu + sigma * eps`
//! (`eps` standard normal), scores each by its **predicted** return ([`LatentPolicies::predicted_return`], through the task's [`LatentPolicies::return_scorer`])
//! `J_hat(z') = mean_{free s} sum_a pi_{z'}(s, a) (M_hat_{z'} r)(s, a)` (the representation's
//! own predicted measure, never the true one), keeps the `elite` best, and moves `mu` to their
//! mean and `sigma` to their standard deviation (floored at `min_sigma`). The best latent seen
//! (including `z0`) is returned. Latents outside the family's feasible set
//! ([`LatentPolicies::feasible`]: PSM's `phi w + b >= 0` and its ball) score `-inf`: their
//! predicted measures are not measures, so their `J_hat` is meaningless. Latents are rescaled to the norm of `z0` when it is non-zero
//! (FB lives on the sphere; PSM's `w` in the ball), so search happens over directions.
//! Trainable parameters: `dim z`. Predicted measure: `M_hat` of the returned latent.
//!
//! Guarantees (tested in `tests/sm_families.rs`): the search is scored only with `J_hat` (on a
//! family whose true return cannot change, ff still raises `J_hat`), and since `z0` is the
//! initial incumbent and only a strictly better `J_hat` replaces it, the returned latent never
//! has a lower predicted return than `z0`.
//!
//! Cost for learned PSM (default profile, `K = 512`): one inference program for `z0` (the
//! native LP by row generation) plus `rounds * population = 64` evaluations of `J_hat` (one
//! `phi w` product, a feasibility check over every program row and a `605 x 121` measure).
//! Its measured cost per task beside the native LP's is in `results/inference_cost.csv`
//! (`urlab bench`).

use super::{Inference, Prepared};
use crate::contract::Inferred;
use crate::contract::{Context, LatentPolicies, Representation};
use crate::error::Result;
use crate::params::{self as check, ParamError, ParamGuard};
use crate::rng::normal as gaussian;
use crate::rng::rng;
use crate::tasks::Task;

/// `ff` hyper-parameters. Defaults: `rounds = 4`, `population = 16`, `elite = 4`,
/// `sigma = 0.3` (relative to `||z0|| / sqrt(dim)`), `min_sigma = 0.02`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FfParams {
    pub rounds: usize,
    pub population: usize,
    pub elite: usize,
    pub sigma: f64,
    pub min_sigma: f64,
}

impl Default for FfParams {
    fn default() -> Self {
        FfParams {
            rounds: 4,
            population: 16,
            elite: 4,
            sigma: 0.3,
            min_sigma: 0.02,
        }
    }
}

impl ParamGuard for FfParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("elite", self.elite)?;
        // The elite is drawn from the population: a population below it is the fault.
        if self.population < self.elite {
            return Err(ParamError::invalid(
                "population",
                format!(
                    "is {1}, below the elite size {0} (the elite is drawn from it)",
                    self.elite, self.population
                ),
            ));
        }
        check::positive("sigma", self.sigma)?;
        check::non_negative("min_sigma", self.min_sigma)
    }
}

pub struct Ff {
    params: FfParams,
}

impl crate::profile::FromParams for Ff {
    type Params = FfParams;
    fn from_checked(params: FfParams) -> Self {
        Ff { params }
    }
}

struct Bound<'r> {
    latent: &'r dyn LatentPolicies,
    params: FfParams,
}

impl Inference for Ff {
    fn prepare<'r>(
        &self,
        rep: &'r dyn Representation,
        _ctx: &Context,
    ) -> Result<Box<dyn Prepared + 'r>> {
        let latent = rep.require_latent()?;
        Ok(Box::new(Bound {
            latent,
            params: self.params.clone(),
        }))
    }
}

impl Prepared for Bound<'_> {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let p = &self.params;
        let z0 = self.latent.infer_z(task, ctx)?;
        let dim = z0.len();
        let norm0 = z0.iter().map(|x| x * x).sum::<f64>().sqrt();
        let fix = |z: Vec<f64>| -> Vec<f64> {
            let n = z.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm0 > 0.0 && n > 0.0 {
                z.iter().map(|x| x * norm0 / n).collect()
            } else {
                z
            }
        };
        let free = &ctx.data.states;
        let unit = if norm0 > 0.0 {
            norm0 / (dim as f64).sqrt()
        } else {
            1.0
        };
        let mut rng = rng(ctx.seed, "ff");
        let score = self.latent.return_scorer(task, free);
        let mut best = (score(&z0), z0.clone());
        let mut mu = z0.clone();
        let mut sigma = vec![p.sigma * unit; dim];
        for _ in 0..p.rounds {
            let mut pop: Vec<(f64, Vec<f64>)> = (0..p.population)
                .map(|_| {
                    let z = fix((0..dim)
                        .map(|k| mu[k] + sigma[k] * gaussian(&mut rng))
                        .collect());
                    let j = if self.latent.feasible(&z) {
                        score(&z)
                    } else {
                        f64::NEG_INFINITY
                    };
                    (j, z)
                })
                .collect();
            pop.sort_by(|a, b| b.0.total_cmp(&a.0));
            if pop[0].0 > best.0 {
                best = pop[0].clone();
            }
            let el = &pop[..p.elite];
            for k in 0..dim {
                let m = el.iter().map(|e| e.1[k]).sum::<f64>() / p.elite as f64;
                let v = el.iter().map(|e| (e.1[k] - m).powi(2)).sum::<f64>() / p.elite as f64;
                mu[k] = m;
                sigma[k] = v.sqrt().max(p.min_sigma * unit);
            }
        }
        let (pi, m) = self.latent.policy_and_measure(&best.1, task);
        Ok(Inferred::new(pi, dim).with_measure_at(m, self.latent.measure_gamma()))
    }
}
