//! Metrics of a policy set `Pi` with value vectors `V` (Alegre et al.; Zintgraf et al. 2015):
//!
//! * expected utility `EU(Pi) = mean_{w in W} max_{v in V} v . w`;
//! * maximum utility loss `MUL(Pi) = max_{w in W} (max_{c in CCS} c . w - max_{v in V} v . w)`;
//! * hypervolume (`m = 2`): the area dominated by `V` and dominating the reference point `ref`.
//!
//! `W` is a fixed set of [`EU_WEIGHTS`] = 100 weights drawn uniformly on the simplex (flat
//! Dirichlet: normalised standard exponentials) from `rng(EU_SEED, "morl/eu-weights/<m>")`,
//! so every method and seed is scored on the same weights. (MORL-Baselines uses 100
//! equally spaced weights; the seed's definition is an expectation over the simplex, which the
//! uniform sample estimates without favouring the grid's corners.)
//!
//! Hypervolume reference points: `(0, -25)` on Deep Sea Treasure (MORL-Baselines' choice);
//! elsewhere the componentwise minimum over the exact CCS minus 1 ([`reference_point`]).

use super::{MoProblem, dot};
use rand::RngExt;

/// Size of the EU weight set.
pub const EU_WEIGHTS: usize = 100;
/// Seed of the EU weight set.
pub const EU_SEED: u64 = 20_230_601;

/// The fixed EU weight set for `m` objectives (module doc).
pub fn eu_weights(m: usize) -> Vec<Vec<f64>> {
    let mut rng = crate::rng::rng(EU_SEED, &format!("morl/eu-weights/{m}"));
    (0..EU_WEIGHTS)
        .map(|_| {
            let e: Vec<f64> = (0..m).map(|_| -(1.0 - rng.random::<f64>()).ln()).collect();
            let z: f64 = e.iter().sum();
            e.iter().map(|x| x / z).collect()
        })
        .collect()
}

/// `max_{v in V} v . w` (`-inf` for an empty set).
pub fn utility(values: &[Vec<f64>], w: &[f64]) -> f64 {
    values
        .iter()
        .map(|v| dot(v, w))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Expected utility over `weights`.
pub fn expected_utility(values: &[Vec<f64>], weights: &[Vec<f64>]) -> f64 {
    weights.iter().map(|w| utility(values, w)).sum::<f64>() / weights.len() as f64
}

/// Maximum utility loss against `ccs` over `weights`.
pub fn max_utility_loss(values: &[Vec<f64>], ccs: &[Vec<f64>], weights: &[Vec<f64>]) -> f64 {
    weights
        .iter()
        .map(|w| utility(ccs, w) - utility(values, w))
        .fold(f64::NEG_INFINITY, f64::max)
        .max(0.0)
}

/// Hypervolume of 2-objective `values` against `reference` (points not strictly dominating
/// the reference contribute nothing).
pub fn hypervolume_2d(values: &[Vec<f64>], reference: [f64; 2]) -> f64 {
    let mut pts: Vec<(f64, f64)> = values
        .iter()
        .filter(|v| v[0] > reference[0] && v[1] > reference[1])
        .map(|v| (v[0], v[1]))
        .collect();
    // Sweep in decreasing first objective, adding the strip each new best second objective adds.
    pts.sort_by(|a, b| b.0.total_cmp(&a.0).then(b.1.total_cmp(&a.1)));
    let mut area = 0.0;
    let mut best_y = reference[1];
    for (x, y) in pts {
        if y > best_y {
            area += (x - reference[0]) * (y - best_y);
            best_y = y;
        }
    }
    area
}

/// The hypervolume reference point of a 2-objective problem (module doc).
pub fn reference_point(problem: &MoProblem, ccs: &[Vec<f64>]) -> [f64; 2] {
    if problem.name.starts_with("dst") {
        return [0.0, -25.0];
    }
    let lo = |k: usize| ccs.iter().map(|v| v[k]).fold(f64::INFINITY, f64::min) - 1.0;
    [lo(0), lo(1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_lie_on_the_simplex_and_are_fixed() {
        let w = eu_weights(3);
        assert_eq!(w.len(), EU_WEIGHTS);
        assert!(
            w.iter()
                .all(|w| (w.iter().sum::<f64>() - 1.0).abs() < 1e-12 && w.iter().all(|x| *x >= 0.0))
        );
        assert_eq!(w, eu_weights(3));
        assert_ne!(eu_weights(2)[0], eu_weights(3)[0][..2].to_vec());
    }

    #[test]
    fn metrics_on_a_hand_example() {
        let ccs = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let ws = vec![vec![1.0, 0.0], vec![0.5, 0.5], vec![0.0, 1.0]];
        assert!((expected_utility(&ccs, &ws) - 2.5 / 3.0).abs() < 1e-12);
        let half = vec![vec![1.0, 0.0]];
        assert!((max_utility_loss(&half, &ccs, &ws) - 1.0).abs() < 1e-12);
        assert_eq!(max_utility_loss(&ccs, &ccs, &ws), 0.0);
        // Two boxes of 1x2 and 2x1 overlapping in 1x1 against (0, 0): area 3.
        let hv = hypervolume_2d(
            &[vec![1.0, 2.0], vec![2.0, 1.0], vec![0.5, 0.5]],
            [0.0, 0.0],
        );
        assert!((hv - 3.0).abs() < 1e-12, "{hv}");
    }
}
