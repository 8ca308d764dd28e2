//! FB: discrete forward-backward representations (Touati & Ollivier 2021; Touati, Rapin &
//! Ollivier 2023, `facebookresearch/controllable_agent`, `url_benchmark/agent/discrete_fb.py`).
//!
//! # Model
//!
//! * `F(s, z)`: an MLP over `[onehot(s), z / sqrt(d)]` (121 + d inputs; first block
//!   Linear -> LayerNorm -> tanh, the reference's "ntanh", then ReLU layers) with two heads,
//!   each `d x A` (`F_k(s, a, z) in R^d`). The output layer starts at zero.
//! * `B(s')`: an MLP over `onehot(s')`, output rescaled to norm `sqrt(d)`:
//!   `B = sqrt(d) y / ||y||`.
//! * Policies `pi_z(s) = argmax_a min_k F_k(s, a, z)^T z`.
//!
//! # Loss (per batch of `n` transitions `(s_i, a_i, s'_i)` with latents `z_i`)
//!
//! `M_k[i, j] = F_k(s_i, a_i, z_i)^T B(s'_j)`,
//! `T[i, j] = Fbar_{k*_i}(s'_i, a*_i, z_i)^T Bbar(s'_j)`, with
//! `(a*_i, k*_i) = argmax_a min_k Fbar_k(s'_i, a, z_i)^T z_i` (target networks, greedy; `k*_i`
//! the head attaining the min there),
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
//! # Successor-measure convention (derivation)
//!
//! Write `m(s,a,s+) = F(s,a,z)^T B(s+)`, `rho` the dataset's next-state marginal and `D` its
//! (state, action) marginal. In expectation `L_fb` is
//! `0.5 E_{(s,a)~D, s+~rho} (m - gamma T)^2 - (1-gamma) E_{(s,a,s')~D} m(s,a,s')`; setting its
//! derivative in `m(s,a,s+)` to zero gives
//! `D(s,a) rho(s+) (m - gamma T) = (1-gamma) D(s,a) P(s+|s,a)`, i.e. with
//! `T = sum_{s'} P(s'|s,a) m(s', pi(s'), s+)` (the Bellman target),
//! `m rho = (1-gamma) P + gamma P_pi (m rho)`, so `m(s,a,s+) rho(s+) = (1-gamma) M^pi(s,a,s+)`
//! with `M^pi = P (I - gamma P_pi)^{-1}`: the README's (Conventions) measure (counts `s_{t+1}` from `t = 0`,
//! rows summing to `1/(1-gamma)`). The predicted measure is therefore
//! `M_hat(s,a,s+) = rho(s+) mean_k F_k(s,a,z)^T B(s+) / (1 - gamma)`, row `s*5 + a`, column
//! `s+` (all 121 cells). On the full-coverage four-room dataset `rho = 1/68` on free cells.
//!
//! # Inference
//!
//! Native: `z = sum_{s'} rho(s') r(s') B(s')` (the dataset mean of `r(s') B(s')`), rescaled to
//! norm `sqrt(d)`; 0 trainable parameters. (`Q = M r = F^T z / (1-gamma)` up to a positive
//! factor, so the greedy policy is `pi_z`.) FB exposes `B` as state features (walls' rows are
//! `B` of the wall's one-hot, never trained on) and the latent policy family.
//!
//! # Deviations from the reference
//!
//! * The cross term is weighted by `1 - gamma` (the reference uses 1, so its `F^T B rho`
//!   estimates `M` itself, entries up to `~68/(1-gamma)`); this only rescales the fixed point
//!   by `1 - gamma` (undone above), keeps network outputs `O(1)` and makes `L_ortho`'s weight
//!   relative to `L_fb` correspondingly larger.
//! * The target uses the head attaining the min of `Fbar^T z` at `a*`, not the per-entry
//!   minimum `min_k Fbar_k^T Bbar(s'_j)` of the reference, whose downward bias accumulates over
//!   the `1/(1-gamma)` horizon (with our small budgets it drove `M_hat` negative).
//! * `z` enters `F` scaled to unit norm; the output layer is zero-initialised (a random
//!   `2 A d`-wide output collapsed the network to its mean); one input block instead of the
//!   reference's separate `(s)` and `(s, z)` embeddings.
//! * Full batch over the 340 dataset transitions when `batch >= |D|` (all-pairs estimator,
//!   above); far fewer steps than the reference's ~1M and smaller networks (see the profile).
//! * The TD phase trains at `train_gamma = 0.95` (the paper gives no discount; scoring stays
//!   at the lab's 0.99). The policies optimal at 0.95 are optimal at 0.99 on every goal task and
//!   on 99.97% of the RNI (task, state) pairs (`tests/fb_sf.rs`), and the horizon is five times
//!   shorter, so the policies converge within our budget; the predicted measure is the measure
//!   at 0.95 and `sm_error` compares it with the exact measure at 0.95.
//! * State-major sweeps (`sweep_latents = K`): each step draws `K` latents and, for each,
//!   evaluates `F` on every free state and supervises all five action heads, with the loss
//!   [`sweep_loss`] over the `(s, a)` rows of the full-coverage table (the population form
//!   of the all-pairs estimator: a cell `s+` weighted by `rho(s+)`) and the orthonormality loss
//!   [`ortho_loss`] over the free cells. A synchronous backup of all 340 pairs per latent, at
//!   the cost of one full batch for `K = 5`; legal because the dataset covers every transition.
//!   Transition batches (`sweep_latents = 0`) remain available.
//! * Even at 0.95 the measure's *values* converge much more slowly than the greedy policy (the
//!   policy needs about 20 backups on this map, the values `ln(1/eps)/(1 - gamma)`), so
//!   `sm_error` stays high (1.22 on the default tables, at 0.95) while the greedy policies are
//!   already good (0.853 / 0.792); `tests/fb_sf.rs` checks the
//!   measure itself at `gamma = 0.5`, where the budget reaches the fixed point.
//! * Greedy target (the reference's Boltzmann option never takes effect; `url_benchmark/agent/discrete_fb.py`).
//! * `mix_ratio = 0.05` instead of 0.5 and `ortho_coef = 0.01` instead of 1 (measured, see
//!   [`FbParams`]).
//!
//! # Unseen pairs and the training regime
//!
//! State-major sweeps need a state-complete dataset
//! ([`crate::data::Dataset::is_state_complete`]) and the full-batch regime; otherwise FB
//! trains on transition batches (the dataset's minibatch size under `[data] batch =
//! "minibatch"`). Only seen pairs enter the TD loss; the greedy target and the acting policy
//! range over every action, so `F` extrapolated at an unseen action can be overestimated (a
//! finding; `learn::cfb` penalises it).
//!
//! # Ceiling
//!
//! X+SF's with `phi = B`: the optimal policy of the projected reward `B z` at the training
//! discount (`train_gamma`), `z` the least squares of `r(s')` on `B(s')` over the dataset
//! ([`crate::ceiling`]); an exact-learning limit, scored at the lab's discount. Training snapshots at
//! ten evenly spaced steps feed the learning curves (`results/figures/curves_fb.svg`).

use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{
    Context, LatentPolicies, Learner, NativeInference, Representation, StateFeatures,
};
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
    fn new(params: FbParams) -> Result<Self> {
        params.validate()?;
        Ok(FbLearner {
            core: FbCore {
                params,
                penalty: None,
            },
        })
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
        let z: Vec<f64> = (0..self.d)
            .map(|t| {
                (0..r.len())
                    .map(|s| self.rho[s] * r[s] * self.b[(s, t)])
                    .sum()
            })
            .collect();
        to_sphere(&z)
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
}

impl FbRep {
    /// `M_hat = rho(s+) F^T B(s+) / (1 - gamma)` from the mean of the heads, `(S*A) x d`.
    fn measure_of(&self, f: &Mat<f64>) -> Mat<f64> {
        let m = f * self.b.transpose();
        let c = 1.0 / (1.0 - self.gamma);
        Mat::from_fn(m.nrows(), m.ncols(), |i, j| c * m[(i, j)] * self.rho[j])
    }
}

impl NativeInference for FbRep {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let z = self.infer_z(task, ctx)?;
        let (pi, m) = self.policy_and_measure(&z, task);
        Ok(Inferred::new(pi, 0).with_measure_at(m, self.measure_gamma()))
    }
    fn checkpoints(&self) -> Vec<(usize, &dyn NativeInference)> {
        self.checkpoints
            .iter()
            .map(|(s, r)| (*s, r as &dyn NativeInference))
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
