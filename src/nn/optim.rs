//! Optimiser and target-network updates.

use super::mlp::Mlp;
use super::{Scalar, c};

/// Adam (Kingma & Ba) with bias correction and optional clipping of the
/// gradient's global L2 norm:
///
/// `g ← g · min(1, clip / ‖g‖)`, `m ← β₁m + (1-β₁)g`, `v ← β₂v + (1-β₂)g²`,
/// `θ ← θ - lr · m̂ / (sqrt(v̂) + ε)` with `m̂ = m/(1-β₁ᵗ)`, `v̂ = v/(1-β₂ᵗ)`.
///
/// [`step`](Adam::step) does not zero the gradients.
#[derive(Clone, Debug)]
pub struct Adam<T: Scalar> {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Maximum global gradient norm, if clipping.
    pub clip_norm: Option<f64>,
    m: Vec<T>,
    v: Vec<T>,
    t: u64,
}

impl<T: Scalar> Adam<T> {
    /// Adam for `n` parameters with β₁ = 0.9, β₂ = 0.999, ε = 1e-8, no clipping.
    pub fn new(n: usize, lr: f64) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            clip_norm: None,
            m: vec![c(0.0); n],
            v: vec![c(0.0); n],
            t: 0,
        }
    }

    pub fn for_mlp(net: &Mlp<T>, lr: f64) -> Self {
        Self::new(net.num_params(), lr)
    }

    pub fn with_clip_norm(mut self, max_norm: f64) -> Self {
        self.clip_norm = Some(max_norm);
        self
    }

    pub fn with_betas(mut self, beta1: f64, beta2: f64) -> Self {
        self.beta1 = beta1;
        self.beta2 = beta2;
        self
    }

    /// Number of steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// One update of `net`'s parameters from its accumulated gradients.
    /// Returns the global gradient norm before clipping.
    pub fn step(&mut self, net: &mut Mlp<T>) -> f64 {
        let (p, g) = net.params_and_grads_mut();
        self.step_slices(p, g)
    }

    /// One update of `params` from `grads`; returns the pre-clip gradient norm (summed in 8
    /// lanes, so it may differ from a sequential sum in the last bits).
    pub fn step_slices(&mut self, params: &mut [T], grads: &[T]) -> f64 {
        assert_eq!(params.len(), self.m.len(), "Adam: parameter count");
        assert_eq!(grads.len(), self.m.len(), "Adam: gradient count");
        let norm = sum_of_squares_8_lanes(grads).sqrt();
        // The 8-lane sum differs from a sequential one by at most ~n eps relative, so it can
        // only decide "no clipping" wrongly within 1e-6 of the threshold; there (and whenever
        // clipping applies) the scale comes from the sequential sum, exactly as before.
        let scale = match self.clip_norm {
            Some(max) if norm > max * (1.0 - 1e-6) => {
                let exact = grads
                    .iter()
                    .map(|g| {
                        let g = g.to_f64();
                        g * g
                    })
                    .sum::<f64>()
                    .sqrt();
                if exact > max && exact > 0.0 {
                    max / exact
                } else {
                    1.0
                }
            }
            _ => 1.0,
        };
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        // θ -= lr/bc1 · m / (sqrt(v/bc2) + ε)
        let step: T = c(self.lr / bc1);
        let inv_bc2: T = c(1.0 / bc2);
        let (b1, b2): (T, T) = (c(self.beta1), c(self.beta2));
        let (one_b1, one_b2): (T, T) = (c(1.0 - self.beta1), c(1.0 - self.beta2));
        let eps: T = c(self.eps);
        let scale: T = c(scale);
        let k = AdamConsts {
            scale,
            b1,
            b2,
            one_b1,
            one_b2,
            step,
            inv_bc2,
            eps,
        };
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above).
            unsafe { adam_update_avx(params, grads, &mut self.m, &mut self.v, &k) };
            return norm;
        }
        adam_update(params, grads, &mut self.m, &mut self.v, &k);
        norm
    }
}

/// The per-step constants of the Adam update.
struct AdamConsts<T> {
    scale: T,
    b1: T,
    b2: T,
    one_b1: T,
    one_b2: T,
    step: T,
    inv_bc2: T,
    eps: T,
}

/// `m, v, theta` updates of one Adam step (each element independently, the same operations in
/// the same order whatever the vector width, so every instruction set gives the same bits).
#[inline(always)]
fn adam_update<T: Scalar>(
    params: &mut [T],
    grads: &[T],
    m: &mut [T],
    v: &mut [T],
    k: &AdamConsts<T>,
) {
    for (((p, &g), m), v) in params
        .iter_mut()
        .zip(grads)
        .zip(m.iter_mut())
        .zip(v.iter_mut())
    {
        let g = g * k.scale;
        *m = k.b1 * *m + k.one_b1 * g;
        *v = k.b2 * *v + k.one_b2 * g * g;
        *p -= k.step * *m / ((*v * k.inv_bc2).sqrt() + k.eps);
    }
}

/// [`adam_update`] compiled for AVX: eight `f32` lanes for the square root and division that
/// bound it (no fused multiply-add, so the results are bit for bit those of the SSE2 build).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn adam_update_avx<T: Scalar>(
    params: &mut [T],
    grads: &[T],
    m: &mut [T],
    v: &mut [T],
    k: &AdamConsts<T>,
) {
    adam_update(params, grads, m, v, k)
}

/// `sum_i g_i^2` in f64, accumulated in 8 interleaved lanes (fast; not bit-equal to a
/// sequential sum).
fn sum_of_squares_8_lanes<T: Scalar>(g: &[T]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let chunks = g.chunks_exact(8);
    let tail = chunks.remainder();
    for ch in chunks {
        for (l, &v) in lanes.iter_mut().zip(ch) {
            let v = v.to_f64();
            *l += v * v;
        }
    }
    let tail: f64 = tail.iter().map(|&v| v.to_f64() * v.to_f64()).sum();
    lanes.iter().sum::<f64>() + tail
}

/// Polyak averaging `θ_target ← (1-τ) θ_target + τ θ_online`.
pub fn polyak<T: Scalar>(target: &mut Mlp<T>, online: &Mlp<T>, tau: f64) {
    let (tau_t, keep): (T, T) = (c(tau), c(1.0 - tau));
    let src = online.params();
    let dst = target.params_mut();
    assert_eq!(src.len(), dst.len(), "polyak: parameter count");
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = keep * *d + tau_t * s;
    }
}

/// `θ_target ← θ_online`.
pub fn hard_copy<T: Scalar>(target: &mut Mlp<T>, online: &Mlp<T>) {
    target.set_params_flat(online.params());
}
