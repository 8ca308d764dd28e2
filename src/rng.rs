//! Seeding. Every random stream is derived from a base seed and a stable tag (learner name,
//! row, task), so results do not depend on scheduling or thread count.

use rand::SeedableRng;
use rand::rngs::StdRng;

/// A seed derived from `base` and `tag` (FNV-1a over the tag, mixed with splitmix64).
pub fn derive_seed(base: u64, tag: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in tag.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    splitmix64(h ^ splitmix64(base))
}

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// A `StdRng` from a derived seed.
pub fn rng(base: u64, tag: &str) -> StdRng {
    StdRng::seed_from_u64(derive_seed(base, tag))
}

/// The Box-Muller transform `sqrt(-2 ln u1) cos(2 pi u2)` of `u1` in `(0, 1]`, `u2` in
/// `[0, 1)`: the one normal sampler, behind both streams below.
fn box_muller(u1: f64, u2: f64) -> f64 {
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A standard normal draw: Box-Muller on `u1 = 1 - U`, `u2 = U'` (the latent prior of
/// [`sphere`], fast finetuning's search).
pub fn normal(rng: &mut StdRng) -> f64 {
    use rand::RngExt;
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    box_muller(u1, u2)
}

/// A standard normal draw: Box-Muller on `u1 = max(U, 1e-300)`, `u2 = U'` (the training
/// streams of FB, CSF and the `sf` phase, through [`sphere_rejecting`]). Same distribution as
/// [`normal`], other values from the same uniforms; both are kept so that committed results
/// reproduce byte for byte.
pub fn normal_clamped(rng: &mut StdRng) -> f64 {
    use rand::RngExt;
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    box_muller(u1, u2)
}

/// A uniform draw on the sphere of the given radius in `R^dim`: [`normal`] draws, scaled by
/// `radius / norm` (the latent prior, `LatentPolicies::sample_latent`).
pub fn sphere(rng: &mut StdRng, dim: usize, radius: f64) -> Vec<f64> {
    let mut v: Vec<f64> = (0..dim).map(|_| normal(rng)).collect();
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
    v.iter_mut().for_each(|x| *x *= radius / norm);
    v
}

/// A uniform draw on the sphere of the given radius in `R^dim`: [`normal_clamped`] draws,
/// redrawn while their norm is at most `1e-9`, each coordinate mapped to `x * radius / norm`
/// (FB's and the `sf` phase's training latents at radius `sqrt(dim)`, CSF's skills at radius
/// 1). The same distribution as [`sphere`]; a separate stream (other normal draws, other
/// rounding) that the committed results pin.
pub fn sphere_rejecting(rng: &mut StdRng, dim: usize, radius: f64) -> Vec<f64> {
    loop {
        let v: Vec<f64> = (0..dim).map(|_| normal_clamped(rng)).collect();
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 1e-9 {
            return v.iter().map(|x| x * radius / n).collect();
        }
    }
}
