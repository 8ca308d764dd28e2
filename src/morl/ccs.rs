//! Exact convex coverage sets (CCS) and Pareto fronts.
//!
//! * Corner weights of a set of value vectors `V` (Roijers 2016): the vertices `w` of the upper
//!   surface `u(w) = max_{v in V} v . w` over the simplex, i.e. the vertices of the polyhedron
//!   `{(w, u) : v . w <= u for v in V, w >= 0, sum w = 1}`. With `m <= 3` objectives they are
//!   found by brute force: every choice of `m` tight inequalities plus `sum w = 1` is an
//!   `(m+1) x (m+1)` system (solved with faer's LU); its solution is kept when it satisfies every
//!   constraint (tolerance `1e-9`), then deduplicated.
//! * [`exact_ccs`]: optimistic linear support (OLS) with an exact solver: start from the extrema
//!   weights; repeatedly solve (exact value iteration, [`MoProblem::solve`]) at a corner weight
//!   of the current partial CCS not yet checked; a value that improves on the partial CCS there by
//!   more than `1e-8 (1 + |u|)` joins it. When every corner weight is checked, the partial CCS
//!   equals `V*(w)` at every vertex of its upper surface, hence everywhere (both are convex
//!   and piecewise linear and the surface is linear between its vertices): it is the CCS.
//!   Vectors optimal at fewer than `m` corner weights (no full-dimensional region) are dropped.
//! * [`pareto_front_undiscounted`]: the exact Pareto front of an episodic map (terminal cells,
//!   a start cell) at `gamma = 1` over deterministic policies, by set-valued dynamic
//!   programming: `F_0(s) = {0}` on terminals and empty elsewhere,
//!   `F_k(s) = ND( union_a { R(s') + f : f in F_{k-1}(s') } )` with `s' = next(s, a)`, `ND` the
//!   non-dominated filter, iterated `S` times (longer paths than `S` steps revisit a cell and are
//!   dominated when every step costs something).

use super::{MoProblem, dot};
use crate::error::{Error, Result};
use crate::policy::Policy;
use faer::Mat;
use faer::prelude::Solve;

/// Feasibility tolerance of the corner-weight systems.
const CORNER_TOL: f64 = 1e-9;

/// One CCS vector, the weight where OLS found it optimal and the policy that attains it.
#[derive(Clone, Debug)]
pub struct CcsPoint {
    pub value: Vec<f64>,
    pub weight: Vec<f64>,
    pub policy: Policy,
}

/// Extrema weights `e_1, ..., e_m`.
pub fn extrema(m: usize) -> Vec<Vec<f64>> {
    (0..m)
        .map(|k| (0..m).map(|j| if j == k { 1.0 } else { 0.0 }).collect())
        .collect()
}

/// Corner weights of `values` (module doc); the extrema when `values` is empty. Sorted
/// lexicographically for determinism.
pub fn corner_weights(values: &[Vec<f64>], m: usize) -> Vec<Vec<f64>> {
    if values.is_empty() {
        return extrema(m);
    }
    let n = values.len();
    // Inequalities a . x <= b over x = (w, u): v . w - u <= 0, then -w_k <= 0.
    let rows: Vec<(Vec<f64>, f64)> = values
        .iter()
        .map(|v| {
            let mut a = v.clone();
            a.push(-1.0);
            (a, 0.0)
        })
        .chain((0..m).map(|k| {
            let mut a = vec![0.0; m + 1];
            a[k] = -1.0;
            (a, 0.0)
        }))
        .collect();
    let mut out: Vec<Vec<f64>> = Vec::new();
    for combo in combinations(n + m, m) {
        let sys = Mat::from_fn(m + 1, m + 1, |i, j| {
            if i < m {
                rows[combo[i]].0[j]
            } else if j < m {
                1.0
            } else {
                0.0
            }
        });
        let rhs = Mat::from_fn(m + 1, 1, |i, _| if i < m { rows[combo[i]].1 } else { 1.0 });
        let x = sys.full_piv_lu().solve(&rhs);
        let x: Vec<f64> = (0..=m).map(|i| x[(i, 0)]).collect();
        if x.iter().any(|v| !v.is_finite()) {
            continue;
        }
        // A singular system can return a finite non-solution: check the residual.
        let residual = (0..=m)
            .map(|i| {
                let lhs: f64 = (0..=m).map(|j| sys[(i, j)] * x[j]).sum();
                (lhs - rhs[(i, 0)]).abs()
            })
            .fold(0.0, f64::max);
        let scale = 1.0 + x[m].abs();
        if residual > CORNER_TOL * scale {
            continue;
        }
        let feasible = rows
            .iter()
            .all(|(a, b)| dot(a, &x) <= b + CORNER_TOL * scale);
        if !feasible {
            continue;
        }
        let w: Vec<f64> = x[..m].iter().map(|v| v.max(0.0)).collect();
        if !out.iter().any(|o| same_weight(o, &w)) {
            out.push(w);
        }
    }
    out.sort_by(|a, b| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

/// Whether two weights are equal within `1e-9`.
pub fn same_weight(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
}

/// Every `k`-subset of `0..n`, in lexicographic order.
fn combinations(n: usize, k: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut idx: Vec<usize> = (0..k).collect();
    if k > n {
        return out;
    }
    loop {
        out.push(idx.clone());
        let mut i = k;
        loop {
            if i == 0 {
                return out;
            }
            i -= 1;
            if idx[i] != i + n - k {
                break;
            }
            if i == 0 {
                return out;
            }
        }
        idx[i] += 1;
        for j in i + 1..k {
            idx[j] = idx[j - 1] + 1;
        }
    }
}

/// Tolerance for "improves on the partial CCS": `1e-8 (1 + |u|)`.
fn improves(value: f64, best: f64) -> bool {
    value > best + 1e-8 * (1.0 + best.abs())
}

/// Indices of the vectors that keep a full-dimensional optimality region: optimal (within
/// tolerance) at `m` or more corner weights of `values` (with one vector, every vector).
pub fn supported(values: &[Vec<f64>], m: usize) -> Vec<usize> {
    optimal_at_corners(values, m, m)
}

/// Indices of the vectors optimal (within tolerance) at `min_corners` or more corner weights.
pub fn optimal_at_corners(values: &[Vec<f64>], m: usize, min_corners: usize) -> Vec<usize> {
    if values.len() <= 1 {
        return (0..values.len()).collect();
    }
    let corners = corner_weights(values, m);
    (0..values.len())
        .filter(|&i| {
            corners
                .iter()
                .filter(|w| {
                    let best = values.iter().map(|v| dot(v, w)).fold(f64::MIN, f64::max);
                    !improves(best, dot(&values[i], w))
                })
                .count()
                >= min_corners
        })
        .collect()
}

/// The exact CCS by OLS (module doc), in the order found.
pub fn exact_ccs(problem: &MoProblem, gamma: f64) -> Result<Vec<CcsPoint>> {
    let m = problem.m();
    let mut ccs: Vec<CcsPoint> = Vec::new();
    let mut checked: Vec<Vec<f64>> = Vec::new();
    for _ in 0..10_000 {
        let values: Vec<Vec<f64>> = ccs.iter().map(|p| p.value.clone()).collect();
        let corners = corner_weights(&values, m);
        let Some(w) = corners
            .into_iter()
            .find(|w| !checked.iter().any(|c| same_weight(c, w)))
        else {
            return Ok(ccs);
        };
        let (policy, value) = problem.solve(&w, gamma)?;
        let best = values.iter().map(|v| dot(v, &w)).fold(f64::MIN, f64::max);
        if ccs.is_empty() || improves(dot(&value, &w), best) {
            ccs.push(CcsPoint {
                value,
                weight: w.clone(),
                policy,
            });
            let values: Vec<Vec<f64>> = ccs.iter().map(|p| p.value.clone()).collect();
            let keep = supported(&values, m);
            ccs = keep.into_iter().map(|i| ccs[i].clone()).collect();
        }
        checked.push(w);
    }
    Err(Error::Failed(format!(
        "{}: OLS did not terminate in 10000 solves",
        problem.name
    )))
}

/// `u` Pareto-dominates `v`: at least as good everywhere, better somewhere.
pub fn dominates(u: &[f64], v: &[f64]) -> bool {
    u.iter().zip(v).all(|(a, b)| a >= b) && u.iter().zip(v).any(|(a, b)| a > b)
}

/// The non-dominated subset, duplicates removed, sorted lexicographically.
pub fn non_dominated(points: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = Vec::new();
    for p in &points {
        if points.iter().any(|q| dominates(q, p)) || out.iter().any(|q| q == p) {
            continue;
        }
        out.push(p.clone());
    }
    out.sort_by(|a, b| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

/// The exact undiscounted Pareto front from the start cell (module doc).
pub fn pareto_front_undiscounted(problem: &MoProblem) -> Result<Vec<Vec<f64>>> {
    let env = &problem.env;
    if !env.is_deterministic() {
        return Err(Error::Unsupported(format!(
            "{}: the gamma = 1 Pareto front is not implemented for stochastic dynamics (slip {})",
            problem.name,
            env.slip()
        )));
    }
    let start = env.start().ok_or_else(|| {
        Error::Input(format!(
            "{}: the gamma = 1 front needs a start cell 'S' in the map",
            problem.name
        ))
    })?;
    if !(0..env.n_states()).any(|s| env.is_terminal(s)) {
        return Err(Error::Input(format!(
            "{}: the gamma = 1 front needs terminal cells 'T' (an episodic map)",
            problem.name
        )));
    }
    let m = problem.m();
    let n = env.n_states();
    let init = |s: usize| -> Vec<Vec<f64>> {
        if env.is_terminal(s) {
            vec![vec![0.0; m]]
        } else {
            Vec::new()
        }
    };
    let mut front: Vec<Vec<Vec<f64>>> = (0..n).map(init).collect();
    for _ in 0..n {
        let next: Vec<Vec<Vec<f64>>> = (0..n)
            .map(|s| {
                if env.is_terminal(s) || !env.is_free(s) {
                    return init(s);
                }
                let mut cand = Vec::new();
                for a in 0..env.n_actions() {
                    let t = env.next_state(s, a);
                    for f in &front[t] {
                        cand.push((0..m).map(|k| problem.rewards[t][k] + f[k]).collect());
                    }
                }
                non_dominated(cand)
            })
            .collect();
        if next == front {
            break;
        }
        front = next;
    }
    Ok(front[start].clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_weights_of_two_lines_are_the_extrema_and_their_crossing() {
        // v1 = (1, 0), v2 = (0, 1): u(w) = max(w1, w2), corner at (0.5, 0.5).
        let c = corner_weights(&[vec![1.0, 0.0], vec![0.0, 1.0]], 2);
        assert_eq!(c.len(), 3, "{c:?}");
        assert!(c.iter().any(|w| same_weight(w, &[0.5, 0.5])));
        // A dominated vector adds no corner.
        let c2 = corner_weights(&[vec![1.0, 0.0], vec![0.0, 1.0], vec![0.2, 0.2]], 2);
        assert_eq!(c, c2);
        assert_eq!(
            supported(&[vec![1.0, 0.0], vec![0.0, 1.0], vec![0.5, 0.5]], 2),
            vec![0, 1]
        );
    }

    #[test]
    fn corner_weights_in_three_objectives() {
        let vs = vec![
            vec![1.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ];
        let c = corner_weights(&vs, 3);
        // The 3 extrema, 3 edge midpoints and the centre.
        assert_eq!(c.len(), 7, "{c:?}");
        assert!(c.iter().any(|w| same_weight(w, &[1.0 / 3.0; 3])));
        assert_eq!(supported(&vs, 3), vec![0, 1, 2]);
    }

    #[test]
    fn combinations_are_all_subsets() {
        assert_eq!(combinations(4, 2).len(), 6);
        assert_eq!(combinations(5, 3).len(), 10);
        assert_eq!(combinations(3, 3), vec![vec![0, 1, 2]]);
    }
}
