//! A small, hand-written neural-network substrate on top of faer's matmul.
//!
//! # Conventions
//!
//! * Batches are `faer::Mat<T>` with **rows = samples**, columns = features
//!   (`batch x features`). All matrix products go through
//!   [`faer::linalg::matmul::matmul`] with [`faer::Par::Seq`].
//! * Everything is generic over a [`Scalar`] (`f32` for training, `f64` for
//!   finite-difference checks). Networks with the same seed get the same
//!   parameters in both precisions (initial values are drawn in `f64`).
//! * A network's parameters live in one flat slab (`Vec<T>`), with a gradient
//!   slab of the same length. Layers are stateless descriptions that read
//!   their slice of the slab; the [`Mlp`] keeps the activations needed by the
//!   backward pass. This makes Adam, Polyak averaging and hard copies plain
//!   loops over slices.
//! * `backward` **accumulates** into the gradient slab (like PyTorch); call
//!   [`Mlp::zero_grad`] before each step.
//!
//! # Layers (forward formula / gradient)
//!
//! With `X` the `n x d_in` input, `Y` the output and `G = dL/dY`:
//!
//! * [`Linear`]: `Y = X W + 1 bᵀ`, `W` is `d_in x d_out` (column-major in the
//!   slab, followed by `b` if present).
//!   `dL/dW = Xᵀ G`, `dL/db = Σ_rows G`, `dL/dX = G Wᵀ`.
//! * [`Relu`]: `Y = max(X, 0)`, `dL/dX = G ⊙ [X > 0]`.
//! * [`Tanh`]: `Y = tanh(X)`, `dL/dX = G ⊙ (1 - Y²)`.
//! * [`LayerNorm`]: per row, `μ = mean(x)`, `σ² = mean((x-μ)²)`,
//!   `r = 1/sqrt(σ² + ε)`, `x̂ = (x-μ) r`, `y = γ ⊙ x̂ + β`.
//!   `dL/dγ = Σ_rows G ⊙ X̂`, `dL/dβ = Σ_rows G`, and with `ĝ = g ⊙ γ`,
//!   `dL/dx = r (ĝ - mean(ĝ) - x̂ mean(ĝ ⊙ x̂))`.
//!
//! Softmax is not a layer: the losses in [`loss`] take logits.
//!
//! # A DQN step
//!
//! ```
//! use faer::Mat;
//! use urlab::nn::{Adam, Mlp, MlpBuilder, TdLoss, loss, polyak};
//! let mut q: Mlp<f32> = MlpBuilder::new(&[121, 256, 256, 5]).build(0);
//! let mut q_target = q.clone();
//! let mut opt = Adam::for_mlp(&q, 1e-3).with_clip_norm(10.0);
//! // A replay batch (s, a, r, s', done) of 32 transitions.
//! let (s, s2) = (Mat::<f32>::zeros(32, 121), Mat::<f32>::zeros(32, 121));
//! let (a, r, done) = (vec![0usize; 32], vec![1.0f32; 32], vec![false; 32]);
//! let (max_next, _) = loss::max_rows(q_target.predict(s2.as_ref()).as_ref());
//! let y: Vec<f32> = (0..32)
//!     .map(|i| r[i] + if done[i] { 0.0 } else { 0.99 * max_next[i] })
//!     .collect();
//! q.zero_grad();
//! let (td, g) = loss::q_gather_loss(q.forward_view(s.as_ref()), &a, &y, TdLoss::SMOOTH_L1);
//! q.backward_params(g.as_ref()); // or `q.backward(..)` to get dL/ds for an encoder
//! opt.step(&mut q);
//! polyak(&mut q_target, &q, 0.005);
//! assert!(td.is_finite());
//! ```
//!
//! # Modules
//!
//! * [`layers`]: the layer types and [`Layer`] enum.
//! * [`mlp`]: [`Mlp`] and its builder.
//! * [`optim`]: [`Adam`], [`polyak`], [`hard_copy`].
//! * [`loss`]: mse, huber, softmax cross-entropy, Q-gather TD loss, softmax helpers.
//! * [`gradcheck`]: f64 central-difference gradient checks.

pub mod gradcheck;
pub mod layers;
pub mod loss;
pub mod mlp;
pub mod optim;
#[cfg(test)]
mod tests;

pub use layers::{Init, Layer, LayerNorm, Linear, Relu, Tanh};
pub use loss::TdLoss;
pub use mlp::{Activation, Mlp, MlpBuilder};
pub use optim::{Adam, hard_copy, polyak};

use faer::traits::RealField;
use std::fmt::Debug;
use std::ops::Neg;

/// The floating-point types the networks can run in (`f32` and `f64`).
///
/// Arithmetic comes from faer's [`RealField`] (which includes `num_traits`
/// `NumAssign`); the few transcendental functions needed are added here.
pub trait Scalar: RealField + Copy + Debug + Send + Sync + Neg<Output = Self> + 'static {
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn exp(self) -> Self;
    fn ln(self) -> Self;
    fn sqrt(self) -> Self;
    fn tanh(self) -> Self;
    fn abs(self) -> Self;
    /// `max` that returns `self` if `other` is NaN.
    fn max(self, other: Self) -> Self;
    fn min(self, other: Self) -> Self;
}

macro_rules! impl_scalar {
    ($t:ty) => {
        impl Scalar for $t {
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
        }
    };
}
impl_scalar!(f32);
impl_scalar!(f64);

/// Shorthand for `T::from_f64(v)`.
#[inline(always)]
pub(crate) fn c<T: Scalar>(v: f64) -> T {
    T::from_f64(v)
}
