//! Exact temporal distances under each dynamics: the quantity HILP's representation embeds
//! (`||phi(s) - phi(g)||`, a symmetric metric by construction) against what the MDP defines.
//!
//! Over free states `s, g` (and `w` for the triangle inequality), four distances:
//!
//! * `support_path`: the shortest path in steps over transitions of positive probability: what
//!   an upper-expectile value (`tau -> 1`, HILP's `-V` in the limit) estimates when it treats
//!   every possible outcome as attainable.
//! * `hitting_time`: `min_pi E[T_g | s_0 = s]`, `T_g` the first step with `s_t = g` (value
//!   iteration of the stochastic shortest path, `T(g) = 0`).
//! * `discounted`: `log_gamma max_pi E[gamma^{T_g}]` (value iteration, `H(g) = 1`).
//! * `successor`: Myers et al.'s successor distance of the uniform policy,
//!   `log_gamma (M(s, g) / M(g, g))` with `M = (I - gamma P_unif)^{-1}` (counting `t = 0`).
//!
//! For each: the fraction of ordered triples `(s, w, g)` with
//! `d(s, g) > d(s, w) + d(w, g) + 1e-9 (1 + d(s, g))` and the largest excess; the asymmetry
//! `|d(s, g) - d(g, s)|` (mean and max over pairs); and, for `support_path`, its mean relative
//! shortfall against `hitting_time`, `(T - L) / T` over `s != g`.

use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use faer::Mat;
use faer::linalg::solvers::Solve;

/// The statistics of one distance under one dynamics.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DistanceStats {
    pub dynamics: String,
    pub distance: String,
    pub triangle_violation_frac: f64,
    pub triangle_max_excess: f64,
    pub asymmetry_mean: f64,
    pub asymmetry_max: f64,
    /// Mean of `d(s, g)` over `s != g` (the scale of the numbers above).
    pub mean_distance: f64,
    /// `support_path` only: mean `(hitting_time - support_path) / hitting_time` over `s != g`.
    pub optimism: Option<f64>,
}

/// `d[s_i][g_j]` over the free states (indices into `env.free_states()`).
type Dist = Vec<Vec<f64>>;

fn support_path(env: &GridWorld) -> Dist {
    let free = env.free_states();
    let idx = index(env);
    free.iter()
        .map(|&from| {
            let mut dist = vec![f64::INFINITY; free.len()];
            let mut queue = std::collections::VecDeque::from([from]);
            dist[idx[from]] = 0.0;
            while let Some(s) = queue.pop_front() {
                for a in 0..N_ACTIONS {
                    for &(t, _) in env.successors(s, a) {
                        if dist[idx[t]].is_infinite() {
                            dist[idx[t]] = dist[idx[s]] + 1.0;
                            queue.push_back(t);
                        }
                    }
                }
            }
            dist
        })
        .collect()
}

fn index(env: &GridWorld) -> Vec<usize> {
    let mut idx = vec![usize::MAX; env.n_states()];
    for (i, &s) in env.free_states().iter().enumerate() {
        idx[s] = i;
    }
    idx
}

/// Value iteration to a fixed point for every goal: `value(g) = at_goal`, elsewhere
/// `best_a (step + scale sum_s' p(s'|s,a) value(s'))` (`best` = min or max).
fn goal_values(env: &GridWorld, at_goal: f64, step: f64, scale: f64, minimise: bool) -> Dist {
    let free = env.free_states();
    let idx = index(env);
    let mut out = vec![vec![0.0; free.len()]; free.len()];
    for (gi, &g) in free.iter().enumerate() {
        let mut v = vec![if minimise { 0.0 } else { at_goal }; free.len()];
        v[gi] = at_goal;
        for _ in 0..100_000 {
            let mut delta: f64 = 0.0;
            for (si, &s) in free.iter().enumerate() {
                if s == g {
                    continue;
                }
                let q = (0..N_ACTIONS).map(|a| {
                    step + scale
                        * env
                            .successors(s, a)
                            .iter()
                            .map(|&(t, p)| p * v[idx[t]])
                            .sum::<f64>()
                });
                let best = if minimise {
                    q.fold(f64::INFINITY, f64::min)
                } else {
                    q.fold(f64::NEG_INFINITY, f64::max)
                };
                delta = delta.max((best - v[si]).abs());
                v[si] = best;
            }
            if delta < 1e-12 * (1.0 + v.iter().fold(0.0f64, |m, x| m.max(x.abs()))) {
                break;
            }
        }
        for (si, x) in v.into_iter().enumerate() {
            out[si][gi] = x;
        }
    }
    out
}

fn successor_distance(env: &GridWorld, gamma: f64) -> Result<Dist> {
    let free = env.free_states();
    let idx = index(env);
    let n = free.len();
    let uniform = crate::policy::uniform(env);
    let mut a = Mat::<f64>::identity(n, n);
    for (i, &s) in free.iter().enumerate() {
        for act in 0..N_ACTIONS {
            for &(t, p) in env.successors(s, act) {
                a[(i, idx[t])] -= gamma * uniform[(s, act)] * p;
            }
        }
    }
    let m = a.partial_piv_lu().solve(Mat::<f64>::identity(n, n));
    let lg = gamma.ln();
    Ok((0..n)
        .map(|i| (0..n).map(|j| (m[(i, j)] / m[(j, j)]).ln() / lg).collect())
        .collect())
}

fn stats(dynamics: &str, name: &str, d: &Dist, reference: Option<&Dist>) -> DistanceStats {
    let n = d.len();
    let (mut violations, mut excess, mut triples) = (0usize, 0.0f64, 0usize);
    for s in 0..n {
        for g in 0..n {
            let tol = 1e-9 * (1.0 + d[s][g]);
            for w in 0..n {
                triples += 1;
                let e = d[s][g] - d[s][w] - d[w][g];
                if e > tol {
                    violations += 1;
                    excess = excess.max(e);
                }
            }
        }
    }
    let (mut asym_sum, mut asym_max, mut dist_sum, mut opt_sum, mut pairs) =
        (0.0, 0.0f64, 0.0, 0.0, 0);
    for s in 0..n {
        for g in (0..n).filter(|&g| g != s) {
            let a = (d[s][g] - d[g][s]).abs();
            asym_sum += a;
            asym_max = asym_max.max(a);
            dist_sum += d[s][g];
            if let Some(r) = reference {
                opt_sum += (r[s][g] - d[s][g]) / r[s][g];
            }
            pairs += 1;
        }
    }
    let pairs = pairs.max(1) as f64;
    DistanceStats {
        dynamics: dynamics.into(),
        distance: name.into(),
        triangle_violation_frac: violations as f64 / triples.max(1) as f64,
        triangle_max_excess: excess,
        asymmetry_mean: asym_sum / pairs,
        asymmetry_max: asym_max,
        mean_distance: dist_sum / pairs,
        optimism: reference.map(|_| opt_sum / pairs),
    }
}

/// The four distances' statistics on `env` (its own dynamics), labelled `dynamics`.
pub fn distance_stats(env: &GridWorld, gamma: f64, dynamics: &str) -> Result<Vec<DistanceStats>> {
    crate::error::check_gamma(gamma)?;
    if env.free_states().len() > 400 {
        return Err(Error::Input(format!(
            "temporal distances: {} free states; the triple scan is limited to 400",
            env.free_states().len()
        )));
    }
    let hitting = goal_values(env, 0.0, 1.0, 1.0, true);
    let lg = gamma.ln();
    let discounted: Dist = goal_values(env, 1.0, 0.0, gamma, false)
        .into_iter()
        .map(|r| r.into_iter().map(|h| h.ln() / lg).collect())
        .collect();
    let support = support_path(env);
    Ok(vec![
        stats(dynamics, "support_path", &support, Some(&hitting)),
        stats(dynamics, "hitting_time", &hitting, None),
        stats(dynamics, "discounted", &discounted, None),
        stats(
            dynamics,
            "successor",
            &successor_distance(env, gamma)?,
            None,
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Slip;

    #[test]
    fn deterministic_distances_are_the_shortest_path_metric() {
        let env = GridWorld::four_room();
        let st = distance_stats(&env, 0.99, "none").unwrap();
        let by = |n: &str| st.iter().find(|s| s.distance == n).unwrap();
        // Deterministic, reversible moves: all three optimal distances equal BFS, symmetric.
        for n in ["support_path", "hitting_time", "discounted"] {
            let s = by(n);
            assert_eq!(s.triangle_violation_frac, 0.0, "{s:?}");
            assert!(s.asymmetry_max < 1e-6, "{s:?}");
        }
        assert!(by("support_path").optimism.unwrap().abs() < 1e-9);
        let bfs = env.bfs_distances(env.free_states()[0]);
        let d = goal_values(&env, 0.0, 1.0, 1.0, true);
        for (j, &g) in env.free_states().iter().enumerate() {
            assert!((d[0][j] - bfs[g] as f64).abs() < 1e-9);
        }
    }

    #[test]
    fn slip_makes_the_optimistic_target_shorter_than_the_true_distance() {
        let env = GridWorld::four_room().with_slip(Slip::Sps1999).unwrap();
        let st = distance_stats(&env, 0.99, "sps1999").unwrap();
        let by = |n: &str| st.iter().find(|s| s.distance == n).unwrap();
        // Expected hitting times obey the triangle inequality (go to w, then to g).
        assert_eq!(by("hitting_time").triangle_violation_frac, 0.0);
        assert_eq!(by("discounted").triangle_violation_frac, 0.0);
        // The support path ignores the slip: strictly shorter than the expected time.
        assert!(
            by("support_path").optimism.unwrap() > 0.05,
            "{:?}",
            by("support_path")
        );
    }
}
