//! The PSM inference program, shared by exact and learned PSM:
//!
//! `max_w c^T w   subject to   G w + h >= 0   and   w in W`,
//!
//! where the rows of `G w + h` are the entries of a predicted measure `Phi w + b` (one per
//! `(s, a, s+)` triple or `(s0, s, a)` pair) and `W` bounds `w`, either a box
//! `lo <= w_k <= hi` (a linear program) or a Euclidean ball `||w|| <= radius` (one second-order
//! cone, so strictly a conic program; clarabel solves both). Without the bound the program can
//! be unbounded along directions that keep `Phi w + b >= 0`.
//!
//! Two solvers that must reach the same optimum (tested):
//! * [`solve_full`]: every row at once;
//! * [`solve_rowgen`]: row generation (cutting planes). Start from the `initial` rows with the
//!   smallest residual at the maximiser of `c^T w` over the bound alone (the most violated
//!   there), solve, evaluate all rows at the solution, add the `batch` most violated ones
//!   (violation > `tol`), repeat. Each round's feasible set contains the full one, so its
//!   optimum is an upper bound that decreases to the full optimum; it stops when no row is
//!   violated by more than `tol`. Needs a bounded `w` (`Box` or `Ball`).
//!
//! Cost: clarabel's time per interior-point iteration grows with the number of rows (the
//! columns of `G` are dense), and clarabel has no warm start, so row generation pays one full
//! solve per round; it wins only when the working set stays a small fraction of all rows.
//! Optional constraint dropping (`drop_rounds`, `drop_above`) keeps it small: for learned PSM
//! it turns a 1.1-1.5x gain into 1.8-2.8x (see `learn::psm`).

use crate::error::{Error, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT,
};
use faer::Mat;

/// The bound on `w`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WBound {
    /// `lo <= w_k <= hi` for every k.
    Box { lo: f64, hi: f64 },
    /// `||w||_2 <= radius`.
    Ball { radius: f64 },
    /// No bound (only for programs whose rows already bound `w`; row generation rejects it).
    Free,
}

/// An instance: `max c^T w` s.t. `G w + h >= 0`, `w in bound`.
pub struct Program<'a> {
    pub c: &'a [f64],
    /// `rows x d`.
    pub g: &'a Mat<f64>,
    pub h: &'a [f64],
    pub bound: WBound,
}

/// A solution.
#[derive(Clone, Debug)]
pub struct Solution {
    pub w: Vec<f64>,
    /// `c^T w`.
    pub value: f64,
    /// Solver calls (1 for the full program).
    pub rounds: usize,
    /// Rows in the last solved program.
    pub rows_used: usize,
    /// Interior-point iterations summed over rounds.
    pub iterations: usize,
    /// `max(0, -min_i (G w + h)_i)` over all rows.
    pub max_violation: f64,
}

/// Row-generation settings.
#[derive(Clone, Copy, Debug)]
pub struct RowGen {
    /// Rows in the first round (smallest residual at the bound's maximiser of `c^T w`).
    pub initial: usize,
    /// Rows added per round.
    pub batch: usize,
    /// Violation tolerance.
    pub tol: f64,
    /// Maximum rounds before giving up with an error.
    pub max_rounds: usize,
    /// In the first `drop_rounds` rounds, rows whose residual at the round's solution exceeds
    /// `drop_above` are removed from the working set before the violated rows are added
    /// (constraint dropping: the working set stays small; after these rounds rows are only
    /// added, so the method still terminates at the full optimum). 0 = never drop.
    pub drop_rounds: usize,
    pub drop_above: f64,
}

impl Default for RowGen {
    fn default() -> Self {
        RowGen {
            initial: 256,
            batch: 256,
            tol: 1e-7,
            max_rounds: 200,
            drop_rounds: 0,
            drop_above: f64::INFINITY,
        }
    }
}

fn residuals(p: &Program, w: &[f64]) -> Vec<f64> {
    let wv = faer::Col::from_fn(w.len(), |k| w[k]);
    let gw = p.g * &wv;
    (0..p.g.nrows()).map(|i| p.h[i] + gw[i]).collect()
}

/// Solves the program restricted to `rows`.
fn solve_rows(p: &Program, rows: &[usize]) -> Result<(Vec<f64>, usize)> {
    let d = p.c.len();
    if p.g.ncols() != d || p.h.len() != p.g.nrows() {
        return Err(Error::Failed(format!(
            "lp: shapes c {d}, G {}x{}, h {}",
            p.g.nrows(),
            p.g.ncols(),
            p.h.len()
        )));
    }
    let m = rows.len();
    // Constraint rows: [-G_rows] x + s = h_rows, s >= 0; then the bound.
    let (n_bound, bound_b): (usize, Vec<f64>) = match p.bound {
        WBound::Box { lo, hi } => (2 * d, {
            let mut v = vec![hi; d];
            v.extend(std::iter::repeat_n(-lo, d));
            v
        }),
        WBound::Ball { radius } => (d + 1, {
            let mut v = vec![radius];
            v.extend(std::iter::repeat_n(0.0, d));
            v
        }),
        WBound::Free => (0, Vec::new()),
    };
    let mut colptr = Vec::with_capacity(d + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for k in 0..d {
        for (r, &i) in rows.iter().enumerate() {
            let v = p.g[(i, k)];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(-v);
            }
        }
        match p.bound {
            WBound::Box { .. } => {
                rowval.push(m + k);
                nzval.push(1.0);
                rowval.push(m + d + k);
                nzval.push(-1.0);
            }
            WBound::Ball { .. } => {
                rowval.push(m + 1 + k);
                nzval.push(-1.0);
            }
            WBound::Free => {}
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m + n_bound, d, colptr, rowval, nzval);
    let mut b: Vec<f64> = rows.iter().map(|&i| p.h[i]).collect();
    b.extend(bound_b);
    let q: Vec<f64> = p.c.iter().map(|v| -v).collect();
    let pm = CscMatrix::<f64>::zeros((d, d));
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if m > 0 {
        cones.push(NonnegativeConeT(m));
    }
    match p.bound {
        WBound::Box { .. } => cones.push(NonnegativeConeT(2 * d)),
        WBound::Ball { .. } => cones.push(SecondOrderConeT(d + 1)),
        WBound::Free => {}
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-9)
        .tol_gap_rel(1e-9)
        .tol_feas(1e-9)
        .build()
        .map_err(|e| Error::Failed(format!("clarabel settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings)
        .map_err(|e| Error::Failed(format!("clarabel setup: {e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok((
            solver.solution.x.clone(),
            solver.solution.iterations as usize,
        )),
        other => Err(Error::Failed(format!("psm lp: solver status {other:?}"))),
    }
}

fn finish(
    p: &Program,
    w: Vec<f64>,
    rounds: usize,
    rows_used: usize,
    iterations: usize,
) -> Solution {
    let res = residuals(p, &w);
    let max_violation = res.iter().fold(0.0f64, |m, &r| m.max(-r));
    let value = p.c.iter().zip(&w).map(|(a, b)| a * b).sum();
    Solution {
        w,
        value,
        rounds,
        rows_used,
        iterations,
        max_violation,
    }
}

/// Solves with every row.
pub fn solve_full(p: &Program) -> Result<Solution> {
    let rows: Vec<usize> = (0..p.g.nrows()).collect();
    let (w, it) = solve_rows(p, &rows)?;
    Ok(finish(p, w, 1, rows.len(), it))
}

/// Indices of the `k` smallest residuals below `-tol`, most violated first.
fn most_violated(res: &[f64], active: &[bool], k: usize, tol: f64) -> Vec<usize> {
    let mut v: Vec<usize> = (0..res.len())
        .filter(|&i| !active[i] && res[i] < -tol)
        .collect();
    v.sort_by(|&a, &b| res[a].total_cmp(&res[b]).then(a.cmp(&b)));
    v.truncate(k);
    v
}

/// Solves by row generation (module doc).
pub fn solve_rowgen(p: &Program, rg: &RowGen) -> Result<Solution> {
    let n = p.g.nrows();
    let mut active = vec![false; n];
    let d = p.c.len();
    // First round: the rows with the smallest residual at the maximiser of c^T w over the
    // bound alone (the most violated rows there come first).
    let w0: Vec<f64> = match p.bound {
        WBound::Ball { radius } => {
            let n = p.c.iter().map(|v| v * v).sum::<f64>().sqrt();
            if n > 0.0 {
                p.c.iter().map(|v| radius * v / n).collect()
            } else {
                vec![0.0; d]
            }
        }
        WBound::Box { lo, hi } => p.c.iter().map(|&v| if v > 0.0 { hi } else { lo }).collect(),
        WBound::Free => {
            return Err(Error::Failed(
                "lp: row generation needs a bounded w (Box or Ball)".into(),
            ));
        }
    };
    let res0 = residuals(p, &w0);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| res0[a].total_cmp(&res0[b]).then(a.cmp(&b)));
    let mut rows: Vec<usize> = order.into_iter().take(rg.initial.min(n)).collect();
    for &i in &rows {
        active[i] = true;
    }
    let mut iterations = 0;
    for round in 1..=rg.max_rounds {
        let (w, it) = solve_rows(p, &rows)?;
        iterations += it;
        let res = residuals(p, &w);
        let add = most_violated(&res, &active, rg.batch, rg.tol);
        if add.is_empty() {
            return Ok(finish(p, w, round, rows.len(), iterations));
        }
        if round <= rg.drop_rounds {
            rows.retain(|&i| {
                let keep = res[i] <= rg.drop_above;
                active[i] = keep;
                keep
            });
        }
        for i in add {
            active[i] = true;
            rows.push(i);
        }
    }
    Err(Error::Failed(format!(
        "psm lp: row generation did not converge in {} rounds",
        rg.max_rounds
    )))
}
