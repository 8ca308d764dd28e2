//! Aggregate statistics over (seed, task) scores, after Agarwal et al. 2021, "Deep RL at the
//! edge of the statistical precipice" (rliable).
//!
//! Scores are a matrix `x[run][task]` (runs = seeds). Definitions:
//!
//! * **Interquartile mean** (IQM): the mean of the middle half of all `R x T` scores, i.e. the
//!   25 % trimmed mean: sort the `n = R T` values, drop `floor(n / 4)` from each end, average
//!   the rest (rliable's `scipy.stats.trim_mean(x, 0.25)` over the flattened matrix).
//! * **Stratified bootstrap** confidence interval: `B` replicates, each drawing `R` runs with
//!   replacement *independently for every task* (the tasks are the strata) and taking the IQM of
//!   the resampled matrix; the interval is the `alpha / 2` and `1 - alpha / 2` percentiles of
//!   the replicates (percentile bootstrap, linear interpolation between order statistics).
//! * **Mean and standard error** over runs: each run's mean over tasks, then their mean and
//!   `sd / sqrt(R)` (`sd` with `R - 1`; 0 for one run), as in the lab's tables.
//!
//! The bootstrap stream is seeded from a caller-given tag, so the intervals are deterministic.

use rand::RngExt;

/// Replicates of the stratified bootstrap.
pub const BOOTSTRAP_REPLICATES: usize = 2000;

/// IQM with its stratified-bootstrap interval, beside the mean and standard error over runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub iqm: f64,
    pub lo: f64,
    pub hi: f64,
    pub mean: f64,
    pub se: f64,
    pub runs: usize,
    pub tasks: usize,
}

/// The 25 % trimmed mean of `values` (reordered in place). `None` when empty.
pub fn iqm(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let cut = values.len() / 4;
    let mid = &values[cut..values.len() - cut];
    Some(mid.iter().sum::<f64>() / mid.len() as f64)
}

/// The `q`-quantile (`0 <= q <= 1`) of sorted values, linear between order statistics.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// IQM, its `1 - alpha` stratified-bootstrap interval and the mean ± s.e. over runs of a
/// `runs x tasks` score matrix (every run must hold every task). `None` when there is no score
/// or the runs have different task counts.
pub fn summarise(scores: &[Vec<f64>], alpha: f64, seed_tag: &str) -> Option<Interval> {
    let runs = scores.len();
    let tasks = scores.first()?.len();
    if tasks == 0 || scores.iter().any(|r| r.len() != tasks) {
        return None;
    }
    let mut flat: Vec<f64> = scores.iter().flatten().copied().collect();
    let point = iqm(&mut flat)?;
    let mut rng = crate::rng::rng(0, &format!("bootstrap/{seed_tag}"));
    let mut replicate = vec![0.0; runs * tasks];
    let mut reps: Vec<f64> = (0..BOOTSTRAP_REPLICATES)
        .map(|_| {
            for t in 0..tasks {
                for r in 0..runs {
                    replicate[t * runs + r] = scores[rng.random_range(0..runs)][t];
                }
            }
            iqm(&mut replicate).unwrap_or(f64::NAN)
        })
        .collect();
    reps.sort_by(f64::total_cmp);
    let run_means: Vec<f64> = scores
        .iter()
        .map(|r| r.iter().sum::<f64>() / tasks as f64)
        .collect();
    let mean = run_means.iter().sum::<f64>() / runs as f64;
    let se = if runs > 1 {
        let var = run_means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (runs - 1) as f64;
        (var / runs as f64).sqrt()
    } else {
        0.0
    };
    Some(Interval {
        iqm: point,
        lo: quantile(&reps, alpha / 2.0),
        hi: quantile(&reps, 1.0 - alpha / 2.0),
        mean,
        se,
        runs,
        tasks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_is_the_25_percent_trimmed_mean() {
        // 8 values: drop 2 from each end, average 2, 3, 4, 5.
        let mut v = vec![100.0, 1.0, 6.0, 3.0, -50.0, 5.0, 4.0, 2.0];
        assert_eq!(iqm(&mut v), Some(3.5));
        // 3 values: nothing is trimmed.
        assert_eq!(iqm(&mut [1.0, 2.0, 6.0]), Some(3.0));
        assert_eq!(iqm(&mut []), None);
    }

    #[test]
    fn bootstrap_interval_brackets_the_point_and_shrinks_with_runs() {
        let noisy = |runs: usize| -> Vec<Vec<f64>> {
            let mut rng = crate::rng::rng(7, "stats-test");
            (0..runs)
                .map(|_| {
                    (0..20)
                        .map(|t| t as f64 / 20.0 + rng.random::<f64>() * 0.2)
                        .collect()
                })
                .collect()
        };
        let few = summarise(&noisy(3), 0.05, "a").unwrap();
        let many = summarise(&noisy(40), 0.05, "a").unwrap();
        for s in [few, many] {
            assert!(s.lo <= s.iqm && s.iqm <= s.hi, "{s:?}");
        }
        assert!(many.hi - many.lo < few.hi - few.lo, "{few:?} {many:?}");
        // Identical runs: every replicate is the point, the interval collapses.
        let same = vec![vec![0.1, 0.5, 0.9, 0.7]; 5];
        let s = summarise(&same, 0.05, "b").unwrap();
        assert_eq!((s.lo, s.hi, s.se), (s.iqm, s.iqm, 0.0));
        // Deterministic for its tag.
        assert_eq!(summarise(&noisy(3), 0.05, "a"), Some(few));
        assert_eq!(summarise(&[vec![1.0], vec![]], 0.05, "c"), None);
    }
}
