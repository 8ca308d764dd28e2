//! FB: discrete forward-backward representations (Touati & Ollivier 2021; Touati, Rapin &
//! Ollivier 2023, reference code `facebookresearch/controllable_agent`,
//! `url_benchmark/agent/discrete_fb.py`). Training lives in [`crate::numerics::fb_core`].
//!
//! # Model
//!
//! * `F(s, z)`: an MLP over `[onehot(s), z / sqrt(d)]` (first block Linear -> LayerNorm ->
//!   tanh, then ReLU layers) with two heads, each `d x A`; the output layer starts at zero.
//! * `B(s')`: an MLP over `onehot(s')`, rescaled to norm `sqrt(d)`: `B = sqrt(d) y / ||y||`.
//! * Policies `pi_z(s) = argmax_a min_k F_k(s, a, z)^T z`.
//!
//! # Loss (a batch of `n` transitions `(s_i, a_i, s'_i)` with latents `z_i`)
//!
//! `M_k[i, j] = F_k(s_i, a_i, z_i)^T B(s'_j)`, `T[i, j] = Fbar_{k*_i}(s'_i, a*_i, z_i)^T Bbar(s'_j)`
//! with `(a*_i, k*_i) = argmax_a min_k Fbar_k(s'_i, a, z_i)^T z_i` (target networks),
//!
//! `L_fb = 0.5 sum_k mean_{(i,j)} (M_k[i,j] - gamma T[i,j])^2 - (1 - gamma) sum_k mean_i M_k[i,i]`,
//! `L_ortho = w sum_{i != j} (B_i^T B_j)^2 - 2 mean_i B_i^T B_i` (weight `ortho_coef`, default
//! 0.01; with `||B_i||^2 = d` fixed, its diagonal part is a constant),
//! `L = L_fb + ortho_coef L_ortho`.
//!
//! `mean_{(i,j)}` is over `i != j` for a sampled batch (as the reference) and over all pairs
//! when the batch is the whole dataset (`batch >= |D|`: full batch, every transition once; the
//! `j != i` pairs would then see `s+ = s'_i` 4 times instead of 5 and overshoot `M` by 5/4);
//! `w` is the same pair weight, `1 / (n (n - 1))` for a sampled batch (`L_ortho`'s first term
//! a mean over `i != j`) and `1 / n^2` in full batch.
//! `z_i`: uniform on the sphere of radius `sqrt(d)`, except a fraction `mix_ratio` of the
//! batch uses `B(s)` of random dataset states (renormalised). Adam, Polyak targets (`tau`),
//! on the shared TD trainer ([`crate::numerics::td`]).
//! Hand-written gradients of `L_fb + L_ortho` and of the normalisation are gradchecked in
//! `tests/fb_sf.rs` (and `tests/sm_families.rs` for the unweighted reference form
//! [`fb_loss`]).
//!
//! With state-major sweeps (`sweep_latents = K`) each step draws `K` latents and supervises
//! every free state and action with [`sweep_loss`] (the population form of the all-pairs
//! estimator) and [`ortho_loss`]; this needs a state-complete dataset and the full-batch
//! regime, otherwise FB trains on transition batches. Only seen pairs enter the TD loss.
//!
//! # Successor-measure convention
//!
//! At the loss's fixed point `F(s,a,z)^T B(s+) rho(s+) = (1 - gamma) M^{pi_z}(s,a,s+)`, `rho`
//! the dataset's next-state marginal and `M` as in the [measure
//! convention](crate::exact#measure-convention). The predicted measure is
//! `M_hat(s,a,s+) = rho(s+) mean_k F_k(s,a,z)^T B(s+) / (1 - gamma)`, `(S*A) x S`, at the
//! training discount `train_gamma`.
//!
//! # Inference
//!
//! Native: `z = sum_{s'} rho(s') r(s') B(s')`, rescaled to norm `sqrt(d)`, then `pi_z`
//! (`Q = F^T z / (1-gamma)` up to a positive factor); 0 trainable parameters. FB also exposes
//! `B` as state features and the latent policy family.
//!
//! # Deviations from the reference
//!
//! * The cross term is weighted by `1 - gamma` (the reference: 1); this rescales the fixed
//!   point by `1 - gamma` (undone above) and keeps outputs `O(1)`.
//! * The target takes the head attaining the min of `Fbar^T z` at `a*`, not the per-entry
//!   minimum over heads (whose downward bias accumulates over the horizon); greedy target
//!   (the reference's Boltzmann option never takes effect).
//! * `z` enters `F` scaled to unit norm; the output layer is zero-initialised; one input block
//!   instead of separate `(s)` and `(s, z)` embeddings.
//! * Full batches or state-major sweeps instead of sampled minibatches; far fewer steps and
//!   smaller networks than the reference (the profile gives them).
//! * The TD phase trains at `train_gamma` (default 0.95; the paper gives no discount), scored
//!   at the lab's discount; `sm_error` compares with the exact measure at `train_gamma`.
//! * `mix_ratio = 0.05` (reference 0.5) and `ortho_coef = 0.01` (reference 1): see
//!   [`FbParams`] and `results/ablations.md`.
//!
//! # Ceiling
//!
//! X+SF's with `phi = B` ([`crate::ceiling`]): an exact-learning limit, scored at the lab's
//! discount. Ten evenly spaced training snapshots feed the learning curves.

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, LatentPolicies, Learner, Prepared, Representation, StateFeatures};
use crate::error::Result;
use crate::numerics::forward::to_sphere;
use crate::policy::Policy;
use crate::tasks::Task;
use faer::Mat;

/// The FB learner: FB's trainer without a penalty.
#[derive(Clone, Debug)]
pub struct FbLearner {
    core: FbCore,
}

impl crate::profile::FromParams for FbLearner {
    type Params = FbParams;
    fn from_checked(params: FbParams) -> Self {
        FbLearner {
            core: FbCore {
                params,
                penalty: None,
            },
        }
    }
}

pub use crate::numerics::fb_core::{
    FbCore, FbParams, FbRep, fb_loss, fb_loss_weighted, next_state_marginal,
};

impl Learner for FbLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(self.core.fit_with_curve(ctx)?))
    }
}

impl FbRep {
    /// `z = sum_s' rho(s') r(s') B(s')`, rescaled to norm `sqrt(d)`.
    pub fn z_of(&self, r: &[f64]) -> Vec<f64> {
        to_sphere(&self.reward_weights(r))
    }

    /// `w = sum_s' rho(s') r(s') B(s')` (`d`), before any rescaling: `M_hat r = F w / (1 - gamma)`.
    fn reward_weights(&self, r: &[f64]) -> Vec<f64> {
        (0..self.d)
            .map(|t| {
                (0..r.len())
                    .map(|s| self.rho[s] * r[s] * self.b[(s, t)])
                    .sum()
            })
            .collect()
    }
}

capabilities! {
    FbRep: native, features, latent, policy_set;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![("fb_loss".into(), self.final_loss)]
    }
}

impl StateFeatures for FbRep {
    fn phi(&self) -> &Mat<f64> {
        &self.b
    }
}

impl LatentPolicies for FbRep {
    fn dim(&self) -> usize {
        self.d
    }
    fn infer_z(&self, task: &Task, _ctx: &Context) -> Result<Vec<f64>> {
        Ok(self.z_of(&task.reward))
    }
    fn policy(&self, z: &[f64], _task: &Task) -> Policy {
        self.forward.policy(z)
    }
    fn measure_gamma(&self) -> Option<f64> {
        Some(self.gamma)
    }
    fn predicted_measure(&self, z: &[f64]) -> Mat<f64> {
        self.measure_of(&self.forward.mean_heads(z))
    }
    fn policy_and_measure(&self, z: &[f64], _task: &Task) -> (Policy, Mat<f64>) {
        let (pi, f) = self.forward.policy_and_mean_heads(z);
        (pi, self.measure_of(&f))
    }
    /// Over the rows of `free` only, with `r` contracted first: `Q_hat(s, a) = F(s, a)^T w /
    /// (1 - gamma)`, `w` = `FbRep::reward_weights` (`FbRep::measure_of` times `r`), `F`
    /// the mean of the heads, at the greedy action.
    fn predicted_return(&self, z: &[f64], task: &Task, free: &[usize]) -> f64 {
        let w = self.reward_weights(&task.reward);
        let zs = vec![z.to_vec(); free.len()];
        let out = self.forward.input(free, &zs).predict(&self.forward.net);
        let c = 1.0 / (1.0 - self.gamma);
        let total: f64 = (0..free.len())
            .map(|i| {
                let a = self.forward.greedy(out.as_ref(), i, z).0;
                let (c0, c1) = (self.forward.col(0, a), self.forward.col(1, a));
                let q: f64 = (0..self.d)
                    .map(|t| (0.5 * (out[(i, c0 + t)] + out[(i, c1 + t)]) as f64) * w[t])
                    .sum();
                c * q
            })
            .sum();
        total / free.len() as f64
    }
}

impl FbRep {
    /// `M_hat = rho(s+) F^T B(s+) / (1 - gamma)` from the mean of the heads, `(S*A) x d`.
    fn measure_of(&self, f: &Mat<f64>) -> Mat<f64> {
        let m = f * self.b.transpose();
        let c = 1.0 / (1.0 - self.gamma);
        Mat::from_fn(m.nrows(), m.ncols(), |i, j| c * m[(i, j)] * self.rho[j])
    }
}

impl Prepared for FbRep {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let z = self.infer_z(task, ctx)?;
        let (pi, m) = self.policy_and_measure(&z, task);
        Ok(Inferred::new(pi, 0).with_measure_at(m, self.measure_gamma()))
    }
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        self.checkpoints
            .iter()
            .map(|(s, r)| (*s, Box::new(r) as Box<dyn Prepared + '_>))
            .collect()
    }
    /// X+SF's ceiling with `phi = B` (cumulant `B(s')`): the optimal policy of `B z` at the
    /// training discount, `z` the least squares of `r(s')` on `B(s')` over the dataset's
    /// transitions (an exact-learning limit).
    fn ceiling(&self, task: &Task, ctx: &Context, _: &Inferred) -> Option<Result<Policy>> {
        let arrivals: Vec<usize> = ctx.data.transitions.iter().map(|t| t.next).collect();
        let design = Mat::from_fn(arrivals.len(), self.d, |i, t| self.b[(arrivals[i], t)]);
        Some(crate::ceiling::projected_reward_policy(
            ctx.env,
            &self.b,
            &design,
            &arrivals,
            &task.reward,
            self.gamma,
        ))
    }
}
