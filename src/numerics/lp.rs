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
//! Optional constraint dropping (`drop_rounds`, `drop_above`) keeps it small, grouping
//! duplicate rows ([`solve_rowgen_grouped`]) keeps batches distinct, and [`SubSolver::Dense`]
//! solves each round with [`solve_dense`] (measured for learned PSM in `learn::psm`).

use crate::error::{Error, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT,
};
use faer::Mat;
use faer::linalg::solvers::Solve;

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
    /// Which solver each round's program goes to.
    pub solver: SubSolver,
}

/// The solver of one row-generation round.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SubSolver {
    /// clarabel (sparse conic interior point).
    Clarabel,
    /// [`solve_dense`] (dense primal-dual interior point on the normal equations), falling back
    /// to clarabel for a round it does not solve within its iteration limit.
    Dense,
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
            solver: SubSolver::Clarabel,
        }
    }
}

/// `G w + h` over every row.
pub fn residuals(p: &Program, w: &[f64]) -> Vec<f64> {
    let wv = faer::Col::from_fn(w.len(), |k| w[k]);
    let gw = p.g * &wv;
    (0..p.g.nrows()).map(|i| p.h[i] + gw[i]).collect()
}

/// Seconds spent in clarabel's setup and solve by [`solve_subset_timed`].
#[derive(Clone, Copy, Debug, Default)]
pub struct SubsetTimes {
    pub build: f64,
    pub setup: f64,
    pub solve: f64,
}

/// Solves the program restricted to `rows`: `w` and clarabel's iterations.
pub fn solve_subset(p: &Program, rows: &[usize]) -> Result<(Vec<f64>, usize)> {
    solve_subset_timed(p, rows).map(|(w, it, _)| (w, it))
}

fn solve_rows(p: &Program, rows: &[usize]) -> Result<(Vec<f64>, usize)> {
    solve_subset(p, rows)
}

/// As [`solve_subset`], with the seconds spent building the matrices, in clarabel's setup and
/// in its solve.
pub fn solve_subset_timed(p: &Program, rows: &[usize]) -> Result<(Vec<f64>, usize, SubsetTimes)> {
    let t0 = std::time::Instant::now();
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
    let t1 = std::time::Instant::now();
    let mut solver = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings)
        .map_err(|e| Error::Failed(format!("clarabel setup: {e:?}")))?;
    let t2 = std::time::Instant::now();
    solver.solve();
    let times = SubsetTimes {
        build: (t1 - t0).as_secs_f64(),
        setup: (t2 - t1).as_secs_f64(),
        solve: t2.elapsed().as_secs_f64(),
    };
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok((
            solver.solution.x.clone(),
            solver.solution.iterations as usize,
            times,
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

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Iteration limit of [`solve_dense`].
pub const DENSE_MAX_ITERS: usize = 60;

/// Solves the program restricted to `rows` with a dense primal-dual interior-point method
/// (Mehrotra predictor-corrector) on the `d x d` normal equations
/// `(G^T Z S^-1 G + nu/R I + nu/(phi R^2) w w^T) dw = rhs`, the ball `||w|| <= R` entering as
/// the concave constraint `phi(w) = (R^2 - ||w||^2) / (2R) >= 0` (a box as `2d` extra rows).
/// Rows are scaled to unit norm and the objective to unit norm (neither changes `w*`).
/// Converged when the scaled primal and dual residuals and the complementarity gap are below
/// `1e-10` (relative); `None` if not within [`DENSE_MAX_ITERS`] iterations or on a numerical
/// failure (the caller falls back to clarabel). One iteration costs `rows * d^2` flops, against
/// clarabel's sparse factorisation of the dense `rows x d` block (measured ~3x slower on PSM's
/// rounds, `learn::psm`). With the ball active it converges slowly (no conic scaling) and
/// usually hits the limit.
pub fn solve_dense(p: &Program, rows: &[usize]) -> Option<(Vec<f64>, usize)> {
    let d = p.c.len();
    let mut gd: Vec<f64> = Vec::with_capacity(rows.len() * d);
    let mut hs: Vec<f64> = Vec::with_capacity(rows.len());
    for &i in rows {
        let n = (0..d).map(|k| p.g[(i, k)].powi(2)).sum::<f64>().sqrt();
        if n == 0.0 {
            if p.h[i] < 0.0 {
                return None;
            }
            continue;
        }
        gd.extend((0..d).map(|k| p.g[(i, k)] / n));
        hs.push(p.h[i] / n);
    }
    let ball = match p.bound {
        WBound::Box { lo, hi } => {
            for k in 0..d {
                gd.extend((0..d).map(|j| if j == k { 1.0 } else { 0.0 }));
                hs.push(-lo);
                gd.extend((0..d).map(|j| if j == k { -1.0 } else { 0.0 }));
                hs.push(hi);
            }
            None
        }
        WBound::Ball { radius } => Some(radius),
        WBound::Free => None,
    };
    let m = hs.len();
    let g = Mat::from_fn(m, d, |i, k| gd[i * d + k]);
    drop(gd);
    let qn = dot(p.c, p.c).sqrt();
    let qn = if qn > 0.0 { qn } else { 1.0 };
    let q: Vec<f64> = p.c.iter().map(|v| -v / qn).collect();
    let (nb, r) = match ball {
        Some(r) => (1.0, r),
        None => (0.0, 1.0),
    };
    let phi_of = |w: &[f64]| (r * r - dot(w, w)) / (2.0 * r);
    let hmax = hs.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let eps = 1e-10;
    let gmul = |v: &[f64]| -> Vec<f64> {
        let o = &g * faer::ColRef::from_slice(v);
        (0..m).map(|i| o[i]).collect()
    };
    let gtmul = |v: &[f64]| -> Vec<f64> {
        let o = g.transpose() * faer::ColRef::from_slice(v);
        (0..d).map(|k| o[k]).collect()
    };
    let mut w = vec![0.0; d];
    let mut s: Vec<f64> = hs.iter().map(|&h| h.max(0.0) + 1.0).collect();
    let mut z = vec![1.0; m];
    let mut nu = 1.0;
    let mut scaled = Mat::<f64>::zeros(m, d);
    for it in 0..DENSE_MAX_ITERS {
        let phi = phi_of(&w);
        let gw = gmul(&w);
        let rp: Vec<f64> = (0..m).map(|i| gw[i] + hs[i] - s[i]).collect();
        let gtz = gtmul(&z);
        let rd: Vec<f64> = (0..d).map(|k| q[k] - gtz[k] + nb * nu * w[k] / r).collect();
        let gap = dot(&s, &z) + nb * nu * phi;
        let mu = gap / (m as f64 + nb);
        let rpn = rp.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        let rdn = rd.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        if rpn <= eps * (1.0 + hmax) && rdn <= eps && gap <= eps * (1.0 + dot(&q, &w).abs()) {
            return Some((w, it));
        }
        for i in 0..m {
            let f = (z[i] / s[i]).sqrt();
            for k in 0..d {
                scaled[(i, k)] = g[(i, k)] * f;
            }
        }
        let mut mm = scaled.transpose() * &scaled;
        if ball.is_some() {
            for a in 0..d {
                mm[(a, a)] += nu / r;
                for b in 0..d {
                    mm[(a, b)] += nu / (phi * r * r) * w[a] * w[b];
                }
            }
        }
        let llt = mm.llt(faer::Side::Lower).ok()?;
        let newton = |rc: &[f64], rnu: f64| -> (Vec<f64>, Vec<f64>, Vec<f64>, f64) {
            let t: Vec<f64> = (0..m).map(|i| (z[i] * rp[i] - rc[i]) / s[i]).collect();
            let gt = gtmul(&t);
            let rhs = Mat::from_fn(d, 1, |k, _| -rd[k] - gt[k] - nb * w[k] * rnu / (phi * r));
            let sol = llt.solve(&rhs);
            let dw: Vec<f64> = (0..d).map(|k| sol[(k, 0)]).collect();
            let gdw = gmul(&dw);
            let ds: Vec<f64> = (0..m).map(|i| gdw[i] + rp[i]).collect();
            let dz: Vec<f64> = (0..m).map(|i| (rc[i] - z[i] * ds[i]) / s[i]).collect();
            let dnu = nb * (rnu + nu / r * dot(&w, &dw)) / phi;
            (dw, ds, dz, dnu)
        };
        // Largest step keeping s, z, nu and phi(w) positive.
        let step = |dw: &[f64], ds: &[f64], dz: &[f64], dnu: f64| -> f64 {
            let mut a = 1.0f64;
            for i in 0..m {
                if ds[i] < 0.0 {
                    a = a.min(-s[i] / ds[i]);
                }
                if dz[i] < 0.0 {
                    a = a.min(-z[i] / dz[i]);
                }
            }
            if ball.is_some() {
                if dnu < 0.0 {
                    a = a.min(-nu / dnu);
                }
                let qa = dot(dw, dw);
                if qa > 0.0 {
                    let qb = 2.0 * dot(&w, dw);
                    let qc = dot(&w, &w) - r * r;
                    a = a.min((-qb + (qb * qb - 4.0 * qa * qc).max(0.0).sqrt()) / (2.0 * qa));
                }
            }
            a
        };
        let rc0: Vec<f64> = (0..m).map(|i| -s[i] * z[i]).collect();
        let (dwa, dsa, dza, dnua) = newton(&rc0, -nu * phi);
        let aa = step(&dwa, &dsa, &dza, dnua);
        let wa: Vec<f64> = (0..d).map(|k| w[k] + aa * dwa[k]).collect();
        let mu_aff = ((0..m)
            .map(|i| (s[i] + aa * dsa[i]) * (z[i] + aa * dza[i]))
            .sum::<f64>()
            + nb * (nu + aa * dnua) * phi_of(&wa))
            / (m as f64 + nb);
        let sigma = (mu_aff / mu).powi(3).min(1.0);
        let rc: Vec<f64> = (0..m)
            .map(|i| sigma * mu - s[i] * z[i] - dsa[i] * dza[i])
            .collect();
        let dphia = -dot(&w, &dwa) / r;
        let (dw, ds, dz, dnu) = newton(&rc, sigma * mu - nu * phi - dnua * dphia);
        let a = (0.99 * step(&dw, &ds, &dz, dnu)).min(1.0);
        for k in 0..d {
            w[k] += a * dw[k];
        }
        for i in 0..m {
            s[i] += a * ds[i];
            z[i] += a * dz[i];
        }
        nu += nb * a * dnu;
        if !(w.iter().all(|v| v.is_finite()) && nu.is_finite()) {
            return None;
        }
    }
    None
}

/// One round's program on `rows` with the configured solver.
fn solve_round(p: &Program, rows: &[usize], solver: SubSolver) -> Result<(Vec<f64>, usize)> {
    match solver {
        SubSolver::Dense => match solve_dense(p, rows) {
            Some(x) => Ok(x),
            None => solve_rows(p, rows),
        },
        SubSolver::Clarabel => solve_rows(p, rows),
    }
}

/// Indices of the `k` smallest residuals below `-tol`, most violated first; with `class`, at
/// most one row per class (`taken[class] == stamp` marks a class already chosen).
fn most_violated(
    res: &[f64],
    active: &[bool],
    k: usize,
    tol: f64,
    group: Option<(&[usize], &mut [usize], usize)>,
) -> Vec<usize> {
    let mut v: Vec<usize> = (0..res.len())
        .filter(|&i| !active[i] && res[i] < -tol)
        .collect();
    v.sort_by(|&a, &b| res[a].total_cmp(&res[b]).then(a.cmp(&b)));
    pick(v, k, group)
}

fn pick(v: Vec<usize>, k: usize, group: Option<(&[usize], &mut [usize], usize)>) -> Vec<usize> {
    match group {
        None => v.into_iter().take(k).collect(),
        Some((class, taken, stamp)) => {
            let mut out = Vec::with_capacity(k);
            for i in v {
                if out.len() >= k {
                    break;
                }
                if taken[class[i]] != stamp {
                    taken[class[i]] = stamp;
                    out.push(i);
                }
            }
            out
        }
    }
}

/// Solves by row generation (module doc).
pub fn solve_rowgen(p: &Program, rg: &RowGen) -> Result<Solution> {
    solve_rowgen_grouped(p, rg, None)
}

/// As [`solve_rowgen`], with rows grouped into classes of (near-)duplicates (`class[i]`, dense
/// ids below the number of rows): the first round and each later round take at most one row
/// per class, so `initial` and `batch` count distinct constraints. A duplicate that is still
/// violated after its twin joined the working set is added in a later round, so the stopping
/// rule (no row of the full program violated by more than `tol`) and the optimum are unchanged.
pub fn solve_rowgen_grouped(p: &Program, rg: &RowGen, class: Option<&[usize]>) -> Result<Solution> {
    let n = p.g.nrows();
    if let Some(c) = class
        && (c.len() != n || c.iter().any(|&k| k >= n))
    {
        return Err(Error::Failed("lp: class ids must cover the rows".into()));
    }
    let mut taken = vec![usize::MAX; if class.is_some() { n } else { 0 }];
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
    let mut rows: Vec<usize> = pick(
        order,
        rg.initial.min(n),
        class.map(|c| (c, &mut taken[..], 0)),
    );
    for &i in &rows {
        active[i] = true;
    }
    let mut iterations = 0;
    for round in 1..=rg.max_rounds {
        let (w, it) = solve_round(p, &rows, rg.solver)?;
        iterations += it;
        let res = residuals(p, &w);
        let add = most_violated(
            &res,
            &active,
            rg.batch,
            rg.tol,
            class.map(|c| (c, &mut taken[..], round)),
        );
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
