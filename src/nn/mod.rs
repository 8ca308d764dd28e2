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
//!   `dL/dW = Xᵀ G`, `dL/db = Σ_rows G`, `dL/dX = G Wᵀ`. For inputs whose rows are
//!   `[e_{h_i}, t_i]` (a one-hot block, then a dense tail, possibly empty),
//!   [`Mlp::forward_hot`] gathers row `h_i` of `W` and multiplies only the tail:
//!   `Y_i = W[h_i, :] + t_i W_tail + b`, `dW[h_i, :] += G_i`, `dW_tail += Tᵀ G`.
//!   Rows with several ones ([`Mlp::forward_multi_hot`], GCRL's `one-hot(s) ++ one-hot(g)`)
//!   sum their weight rows; rows in groups sharing one tail ([`Mlp::forward_hot_tied`], a
//!   sweep's latent over every state) form `t W_tail` once per group; a network can drop the
//!   input rows of `W` an input never sets ([`Mlp::with_input_rows`]).
//! * [`Relu`]: `Y = max(X, 0)`, `dL/dX = G ⊙ [X > 0]`.
//! * [`Tanh`]: `Y = tanh(X)`, `dL/dX = G ⊙ (1 - Y²)` (in `f32` the rational approximation
//!   [`tanh_f32`]).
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

pub use layers::{Init, Layer, LayerNorm, Linear, Relu, Tanh, padded_zeros};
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
    ($t:ty, $tanh:path) => {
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
                $tanh(self)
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
impl_scalar!(f32, tanh_f32);
impl_scalar!(f64, f64::tanh);

/// `tanh` in `f32` as a branch-free rational function (odd degree-13 numerator over even
/// degree-6 denominator, the minimax fit Eigen uses), on `x` clamped to `[-7.905, 7.905]`
/// where `tanh` rounds to `+-1`; `x` itself below `4e-4` in magnitude. It vectorises, unlike
/// libm's `tanhf` (which spends its time in `expm1f`; measured in `results/README.md`, "Cost
/// of the main job"); its error is below 4 units in the last place
/// (`nn::tests::nn_tanh_f32_is_accurate`).
/// The `f64` networks (gradient checks) keep the exact `tanh`.
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A: [f32; 7] = [
        4.893_524_6e-3,
        6.372_619_3e-4,
        1.485_722_4e-5,
        5.122_297e-8,
        -8.604_671_5e-11,
        2.000_187_9e-13,
        -2.760_768_5e-16,
    ];
    const B: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347e-4, 1.198_258_4e-6];
    let t = x.clamp(-CLAMP, CLAMP);
    let t2 = t * t;
    let p = A[6] * t2 + A[5];
    let p = p * t2 + A[4];
    let p = p * t2 + A[3];
    let p = p * t2 + A[2];
    let p = p * t2 + A[1];
    let p = p * t2 + A[0];
    let q = B[3] * t2 + B[2];
    let q = q * t2 + B[1];
    let q = q * t2 + B[0];
    let y = t * p / q;
    if x.abs() < 4e-4 { x } else { y }
}

/// Shorthand for `T::from_f64(v)`.
#[inline(always)]
pub(crate) fn c<T: Scalar>(v: f64) -> T {
    T::from_f64(v)
}
