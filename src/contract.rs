//! The contract between the layers: what a reward-free learner (`learn`) hands a reward-based
//! phase (`infer`), and what both read. It holds the phase [`Context`], the [`Learner`] trait,
//! the [`Representation`] with its small capability traits ([`StateFeatures`] with its
//! [`Cumulant`], [`LatentPolicies`], [`PolicySet`] with its [`SetMember`]s), the reward-based
//! contract [`Prepared`] (a phase bound to one representation; a family's own phase is one, its
//! `native` capability), the [`Inferred`] result of inference on one task, and the static
//! capability flags [`Caps`], declared once per representation with [`capabilities!`]. A phase
//! reaches a capability through the `require_*` methods of `dyn Representation`, the one place
//! that turns a missing capability into an error.
//!
//! Layer: above `env`, `exact`, `data`, `tasks` and the shared numerics; below `learn` and
//! `infer`, which both import it and never each other's modules.

use crate::data::Dataset;
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use crate::policy::Policy;
use crate::tasks::Task;
use faer::Mat;

/// Everything a phase may read: the MDP's observable parts (the env is needed for its shape,
/// its map and, only for `exact`/oracle code, its true dynamics), the dataset, the discount and
/// a seed. Hyper-parameters are not here: each learner and phase holds its own validated params.
pub struct Context<'a> {
    pub env: &'a GridWorld,
    pub data: &'a Dataset,
    pub gamma: f64,
    pub seed: u64,
}

impl Context<'_> {
    /// A context with another seed (for per-task or per-stage randomness).
    pub fn with_seed(&self, seed: u64) -> Context<'_> {
        Context {
            env: self.env,
            data: self.data,
            gamma: self.gamma,
            seed,
        }
    }
}

/// The output of inference on one task.
pub struct Inferred {
    /// `S x A` action probabilities.
    pub policy: Policy,
    /// Parameters trained during the reward-based phase (the paper's "Trainable Params").
    pub trainable_params: usize,
    /// The representation's predicted successor measure of the policy it acts with, in
    /// the [measure convention](crate::exact#measure-convention), if it predicts one; scored against the exact `M^pi`.
    pub predicted_measure: Option<Mat<f64>>,
    /// The discount of `predicted_measure` when it is not the lab's (a family trained at its
    /// own `train_gamma` predicts the measure at that discount and is scored against it).
    pub measure_gamma: Option<f64>,
    /// Named reference policies the lab scores beside the acting one (reported as
    /// `<name>_acc` diagnostics; e.g. PSM's greedy policy on its centre `b` alone).
    pub probe_policies: Vec<(&'static str, Policy)>,
    /// The learned `Q_hat` (`S x A`, task units) of a value head, for the lab's exact
    /// overestimation at unseen pairs (`coverage::unseen_overestimation`).
    pub q_values: Option<Mat<f64>>,
    /// Named per-task numbers the lab averages over a suite's tasks (reported as `<name>`
    /// diagnostics; e.g. GPI's share of states won by a member other than the inferred one).
    pub task_diagnostics: Vec<(&'static str, f64)>,
}

impl Inferred {
    pub fn new(policy: Policy, trainable_params: usize) -> Self {
        Inferred {
            policy,
            trainable_params,
            predicted_measure: None,
            measure_gamma: None,
            probe_policies: Vec::new(),
            q_values: None,
            task_diagnostics: Vec::new(),
        }
    }
    /// The value head's learned `Q_hat`.
    pub fn with_q(mut self, q: Mat<f64>) -> Self {
        self.q_values = Some(q);
        self
    }
    pub fn with_measure(mut self, m: Mat<f64>) -> Self {
        self.predicted_measure = Some(m);
        self
    }
    /// A predicted measure at discount `gamma` (`None`: the lab's).
    pub fn with_measure_at(mut self, m: Mat<f64>, gamma: Option<f64>) -> Self {
        self.predicted_measure = Some(m);
        self.measure_gamma = gamma;
        self
    }
}

/// A reward-free learner: one required method.
pub trait Learner: Send + Sync {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>>;
}

/// Capabilities a representation may declare. Accessors return `None` unless overridden.
pub trait Representation: Send + Sync {
    /// The family's own reward-based phase, already bound to this representation.
    fn native(&self) -> Option<&dyn Prepared> {
        None
    }
    /// State features `phi` (S x d).
    fn features(&self) -> Option<&dyn StateFeatures> {
        None
    }
    /// A latent-indexed policy family with a predicted successor measure.
    fn latent(&self) -> Option<&dyn LatentPolicies> {
        None
    }
    /// A finite or sampled policy set with predicted successor measures (for GPI).
    fn policy_set(&self) -> Option<&dyn PolicySet> {
        None
    }
    /// Reward-free diagnostics reported with the results (name, value).
    fn diagnostics(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
}

/// A capability a reward-based phase may need (the flags of [`Caps`], by name).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Capability {
    Native,
    Features,
    Latent,
    PolicySet,
}

impl Capability {
    /// What a representation without it lacks, for the error of [`Representation::require`].
    fn missing(self) -> &'static str {
        match self {
            Capability::Native => "native inference",
            Capability::Features => "state features",
            Capability::Latent => "latent policies",
            Capability::PolicySet => "policy set",
        }
    }
}

impl dyn Representation + '_ {
    /// The family's own phase ([`Representation::native`]), or the missing-capability error.
    pub fn require_native(&self) -> Result<&dyn Prepared> {
        present(self.native(), Capability::Native)
    }
    /// [`Representation::features`], or the missing-capability error.
    pub fn require_features(&self) -> Result<&dyn StateFeatures> {
        present(self.features(), Capability::Features)
    }
    /// [`Representation::latent`], or the missing-capability error.
    pub fn require_latent(&self) -> Result<&dyn LatentPolicies> {
        present(self.latent(), Capability::Latent)
    }
    /// [`Representation::policy_set`], or the missing-capability error.
    pub fn require_policy_set(&self) -> Result<&dyn PolicySet> {
        present(self.policy_set(), Capability::PolicySet)
    }
}

/// The one place a missing capability becomes an error (a phase asked of a representation
/// that does not expose what it needs; the registry's capability check makes it unreachable
/// from the lab's rows).
fn present<T: ?Sized>(cap: Option<&T>, which: Capability) -> Result<&T> {
    cap.ok_or_else(|| Error::Unsupported(format!("representation has no {}", which.missing())))
}

/// A reward-based phase bound to one representation: maps a task to a policy and its cost.
/// A generic phase returns one from its preparation; a family's own phase is one directly
/// ([`Representation::native`]).
pub trait Prepared: Send + Sync {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred>;
    /// The exact ceiling's policy for `task` ([`crate::ceiling`]): what this row acts with when
    /// its assumption is kept and its learning is exact, on the true dynamics (`ctx.env`);
    /// `inferred` is this phase's own result on the task. `None`: no ceiling below the
    /// optimum (value-based heads, whose tabular limit is 1).
    fn ceiling(
        &self,
        _task: &Task,
        _ctx: &Context,
        _inferred: &Inferred,
    ) -> Option<Result<Policy>> {
        None
    }
    /// Snapshots of this phase (or of the representation behind it) during training, as
    /// `(step, phase)`, for learning curves; empty when nothing was trained by steps.
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        Vec::new()
    }
}

/// A borrowed phase is a phase (a representation's own phase handed out by reference).
impl<T: Prepared + ?Sized> Prepared for &T {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        (**self).infer(task, ctx)
    }
    fn ceiling(&self, task: &Task, ctx: &Context, inferred: &Inferred) -> Option<Result<Policy>> {
        (**self).ceiling(task, ctx, inferred)
    }
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        (**self).checkpoints()
    }
}

/// State features over all cells: `phi` has one row per state (walls included).
pub trait StateFeatures: Send + Sync {
    fn phi(&self) -> &Mat<f64>;
    /// The successor-feature cumulant the family's own paper pairs with `phi` (used by the
    /// generic `sf` phase). Default: [`Cumulant::Next`].
    fn cumulant(&self) -> Cumulant {
        Cumulant::Next
    }
}

/// The cumulant of successor features over state features `phi`, for a transition `(s, s')`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cumulant {
    /// `phi(s')` (FB, HILP's default).
    #[default]
    Next,
    /// `phi(s') - phi(s)` (CSF, METRA; one of HILP's options).
    Difference,
}

/// A task's scorer of latents ([`LatentPolicies::return_scorer`]): `z -> J_hat(z)`.
pub type ReturnScorer<'a> = Box<dyn Fn(&[f64]) -> f64 + 'a>;

/// A family of policies `pi_z` indexed by a latent `z` in `R^dim`, with a predicted successor
/// measure in the [measure convention](crate::exact#measure-convention) (`(S*A) x S`, rows summing to about `1/(1-gamma)`).
pub trait LatentPolicies: Send + Sync {
    fn dim(&self) -> usize;
    /// The family's own latent for a task (e.g. FB's `z = E[r(s') B(s')]`, PSM's LP solution).
    fn infer_z(&self, task: &Task, ctx: &Context) -> Result<Vec<f64>>;
    /// The policy of latent `z` on `task` (most families ignore the task; PSM acts greedily on
    /// `M_z r`).
    fn policy(&self, z: &[f64], task: &Task) -> Policy;
    /// Predicted `M^{pi_z}`.
    fn predicted_measure(&self, z: &[f64]) -> Mat<f64>;
    /// [`LatentPolicies::policy`] and [`LatentPolicies::predicted_measure`] of one latent
    /// together (the same values; families whose two share a network pass override it, which
    /// halves the cost of `ff`'s candidate evaluations).
    fn policy_and_measure(&self, z: &[f64], task: &Task) -> (Policy, Mat<f64>) {
        (self.policy(z, task), self.predicted_measure(z))
    }
    /// The predicted return of `pi_z` on the task from the states `free`,
    /// `J_hat(z) = mean_{s in free} sum_a pi_z(s, a) Q_hat_z(s, a)`, `Q_hat = M_hat_z r`: what
    /// `ff` scores its candidates by. Default: from [`LatentPolicies::policy_and_measure`]; a
    /// family whose measure factorises overrides it (contracting with `r` before forming the
    /// `(S A) x S` measure, over the rows of `free` only: the same value up to rounding).
    fn predicted_return(&self, z: &[f64], task: &Task, free: &[usize]) -> f64 {
        let (pi, m) = self.policy_and_measure(z, task);
        let q = crate::exact::q_from_measure(&m, &task.reward);
        free.iter()
            .map(|&s| (0..N_ACTIONS).map(|a| pi[(s, a)] * q[(s, a)]).sum::<f64>())
            .sum::<f64>()
            / free.len() as f64
    }
    /// [`LatentPolicies::predicted_return`] of many latents of one task (`ff` scores its whole
    /// population with it): a scorer prepared once per task. Default: each call computes
    /// `predicted_return`; a family whose `Q_hat_z` is affine in `z` overrides it, contracting
    /// the reward once per task (the same value up to rounding).
    fn return_scorer<'a>(&'a self, task: &'a Task, free: &'a [usize]) -> ReturnScorer<'a> {
        Box::new(move |z| self.predicted_return(z, task, free))
    }
    /// The discount of [`LatentPolicies::predicted_measure`] when the family trained at its own
    /// `train_gamma` (`None`: the lab's).
    fn measure_gamma(&self) -> Option<f64> {
        None
    }
    /// Whether `z` lies in the family's own feasible set (PSM: `phi w + b >= 0`, the constraint
    /// of its program); searches over latents (`ff`) only consider feasible ones. Default: all.
    fn feasible(&self, _z: &[f64]) -> bool {
        true
    }
    /// A latent drawn from the family's prior (default: uniform on the sphere of radius
    /// `sqrt(dim)`, FB's and PSM's prior). Used for figures and fast finetuning.
    fn sample_latent(&self, rng: &mut rand::rngs::StdRng) -> Vec<f64> {
        crate::rng::sphere(rng, self.dim(), (self.dim() as f64).sqrt())
    }
    /// The `n` members a policy set adds beside the inferred latent (`infer::gpi`): by default
    /// `n` latents from [`LatentPolicies::sample_latent`] with their policies and predicted
    /// measures. A family whose prior latents do not predict the measures of their own policies
    /// overrides it (PSM: its codebook's policies with their fitted measures).
    fn prior_members(&self, task: &Task, rng: &mut rand::rngs::StdRng, n: usize) -> Vec<SetMember> {
        let sampled: Vec<Vec<f64>> = (0..n).map(|_| self.sample_latent(rng)).collect();
        sampled
            .iter()
            .map(|z| {
                let (policy, measure) = self.policy_and_measure(z, task);
                SetMember { policy, measure }
            })
            .collect()
    }
}

/// A finite or sampled set of policies, each with its predicted successor measure (the
/// [measure convention](crate::exact#measure-convention)), for generalised policy improvement (`infer::gpi`).
pub trait PolicySet: Send + Sync {
    /// The set on `task`. A finite family returns its whole set (and ignores
    /// `sampled_latents`); a latent family its inferred latent plus `sampled_latents` latents
    /// from its prior, drawn from `rng(ctx.seed, "gpi/latents")` (the gpi phase passes its own
    /// `GpiParams::sampled_latents` and one seed for every task, so the sampled latents are one
    /// fixed set).
    fn members(&self, task: &Task, ctx: &Context, sampled_latents: usize)
    -> Result<Vec<SetMember>>;
}

/// One policy of a [`PolicySet`] and its predicted `M^pi` (`(S*A) x S`).
pub struct SetMember {
    pub policy: Policy,
    pub measure: Mat<f64>,
}

/// Every latent family is a sampled policy set: its inferred latent (first) plus a fixed seeded
/// sample ([`LatentPolicies::prior_members`]).
impl<T: LatentPolicies> PolicySet for T {
    fn members(
        &self,
        task: &Task,
        ctx: &Context,
        sampled_latents: usize,
    ) -> Result<Vec<SetMember>> {
        let mut rng = crate::rng::rng(ctx.seed, "gpi/latents");
        let prior = self.prior_members(task, &mut rng, sampled_latents);
        let (policy, measure) = self.policy_and_measure(&self.infer_z(task, ctx)?, task);
        Ok(std::iter::once(SetMember { policy, measure })
            .chain(prior)
            .collect())
    }
}

/// Capability flags, known statically so that valid (learner, inference) pairs are known
/// before anything trains. Each representation declares its flags once, with
/// [`capabilities!`], as an associated `CAPS` constant that its registry line reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Caps {
    pub native: bool,
    pub features: bool,
    pub latent: bool,
    pub policy_set: bool,
}

impl Caps {
    pub const NONE: Caps = Caps {
        native: false,
        features: false,
        latent: false,
        policy_set: false,
    };
    pub const NATIVE: Caps = Caps {
        native: true,
        ..Caps::NONE
    };
    pub const FEATURES: Caps = Caps {
        features: true,
        ..Caps::NONE
    };
    pub const LATENT: Caps = Caps {
        latent: true,
        ..Caps::NONE
    };
    pub const POLICY_SET: Caps = Caps {
        policy_set: true,
        ..Caps::NONE
    };

    pub const fn with(self, other: Caps) -> Caps {
        Caps {
            native: self.native || other.native,
            features: self.features || other.features,
            latent: self.latent || other.latent,
            policy_set: self.policy_set || other.policy_set,
        }
    }
    /// Whether `self` has every capability in `needed`.
    pub fn covers(self, needed: Caps) -> bool {
        (!needed.native || self.native)
            && (!needed.features || self.features)
            && (!needed.latent || self.latent)
            && (!needed.policy_set || self.policy_set)
    }
    /// The capabilities a trained representation actually exposes.
    pub fn of(rep: &dyn Representation) -> Caps {
        Caps {
            native: rep.native().is_some(),
            features: rep.features().is_some(),
            latent: rep.latent().is_some(),
            policy_set: rep.policy_set().is_some(),
        }
    }
    pub fn names(self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.native {
            v.push("native");
        }
        if self.features {
            v.push("features");
        }
        if self.latent {
            v.push("latent");
        }
        if self.policy_set {
            v.push("policy-set");
        }
        v
    }
}

/// Declares a representation's capabilities once. For a type `T` and a list drawn from
/// `native`, `features`, `latent`, `policy_set`,
///
/// ```ignore
/// capabilities! {
///     FbRep: native, features, latent, policy_set;
///     fn diagnostics(&self) -> Vec<(String, f64)> { .. } // optional: the rest of the impl
/// }
/// ```
///
/// writes `impl T { pub const CAPS: Caps }` (the flags of the list) and
/// `impl Representation for T`, whose accessor of each listed capability returns `Some(self)`
/// (so `T` must implement that capability's trait; `policy_set` comes for free with
/// `LatentPolicies`) and whose other accessors keep their `None` default. Whatever follows the
/// `;` goes into that impl unchanged (`diagnostics` stays overridable). The registry line of
/// the family reads `T::CAPS`, so declared and exposed capabilities cannot disagree
/// (`tests/contract.rs` still checks `Caps::of` against the registry).
macro_rules! capabilities {
    ($t:ty : $($cap:ident),+ $(; $($body:tt)*)?) => {
        impl $t {
            /// The capabilities this representation exposes (declared with
            /// `contract::capabilities!`; its registry line reads this).
            pub const CAPS: $crate::contract::Caps =
                $crate::contract::Caps::NONE $(.with($crate::contract::capabilities!(@flag $cap)))+;
        }
        impl $crate::contract::Representation for $t {
            $($crate::contract::capabilities!(@accessor $cap);)+
            $($($body)*)?
        }
    };
    (@flag native) => { $crate::contract::Caps::NATIVE };
    (@flag features) => { $crate::contract::Caps::FEATURES };
    (@flag latent) => { $crate::contract::Caps::LATENT };
    (@flag policy_set) => { $crate::contract::Caps::POLICY_SET };
    (@accessor native) => {
        fn native(&self) -> Option<&dyn $crate::contract::Prepared> {
            Some(self)
        }
    };
    (@accessor features) => {
        fn features(&self) -> Option<&dyn $crate::contract::StateFeatures> {
            Some(self)
        }
    };
    (@accessor latent) => {
        fn latent(&self) -> Option<&dyn $crate::contract::LatentPolicies> {
            Some(self)
        }
    };
    (@accessor policy_set) => {
        fn policy_set(&self) -> Option<&dyn $crate::contract::PolicySet> {
            Some(self)
        }
    };
}
pub(crate) use capabilities;
