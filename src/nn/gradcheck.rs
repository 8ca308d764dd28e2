//! Finite-difference gradient checks, in f64.
//!
//! For each coordinate `k`, the numeric derivative is the central difference
//! `g_fd = (f(x + ε e_k) - f(x - ε e_k)) / 2ε` and the error is
//!
//! `err_k = |g_a - g_fd| / max(1, |g_a|, |g_fd|)`
//!
//! (relative for large gradients, absolute below 1). The check passes when
//! `max_k err_k ≤ tol`. With `ε = 1e-5` the truncation error is `O(ε²)` and
//! round-off `O(1e-16/ε)`, so `tol = 1e-6` separates correct from wrong
//! gradients by many orders of magnitude. Networks are checked in f64
//! ([`Mlp::cast`] turns an f32 net into an identical f64 one).

use super::mlp::Mlp;
use faer::{Mat, MatRef};
use std::fmt;

/// Default central-difference step.
pub const EPS: f64 = 1e-5;
/// Default tolerance on the maximum error.
pub const TOL: f64 = 1e-6;

/// Outcome of a gradient check.
#[derive(Clone, Debug, PartialEq)]
pub struct GradCheck {
    /// `max_k |g_a - g_fd| / max(1, |g_a|, |g_fd|)`.
    pub max_err: f64,
    /// Coordinate attaining `max_err`.
    pub worst_index: usize,
    /// Analytic and numeric derivatives at `worst_index`.
    pub analytic: f64,
    pub numeric: f64,
    /// Number of coordinates checked.
    pub checked: usize,
    pub tol: f64,
}

impl GradCheck {
    pub fn passed(&self) -> bool {
        self.max_err.is_finite() && self.max_err <= self.tol
    }
}

impl fmt::Display for GradCheck {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: max err {:.3e} (tol {:.1e}) at #{} of {}: analytic {:.6e} vs numeric {:.6e}",
            if self.passed() { "PASS" } else { "FAIL" },
            self.max_err,
            self.tol,
            self.worst_index,
            self.checked,
            self.analytic,
            self.numeric
        )
    }
}

/// Compare `analytic` with central differences of `f` at `x`.
pub fn check_gradient(
    mut f: impl FnMut(&[f64]) -> f64,
    x: &[f64],
    analytic: &[f64],
    eps: f64,
    tol: f64,
) -> GradCheck {
    assert_eq!(x.len(), analytic.len(), "check_gradient: lengths");
    let mut xs = x.to_vec();
    let mut report = GradCheck {
        max_err: 0.0,
        worst_index: 0,
        analytic: analytic.first().copied().unwrap_or(0.0),
        numeric: 0.0,
        checked: x.len(),
        tol,
    };
    for k in 0..x.len() {
        xs[k] = x[k] + eps;
        let fp = f(&xs);
        xs[k] = x[k] - eps;
        let fm = f(&xs);
        xs[k] = x[k];
        let num = (fp - fm) / (2.0 * eps);
        let ga = analytic[k];
        let err = (ga - num).abs() / 1f64.max(ga.abs()).max(num.abs());
        // A NaN error (NaN gradient or loss) sticks and fails the check.
        if !report.max_err.is_nan() && (err.is_nan() || err > report.max_err) {
            report.max_err = err;
            report.worst_index = k;
            report.analytic = ga;
            report.numeric = num;
        }
    }
    report
}

/// Column-major flattening of a matrix.
pub fn to_flat(x: MatRef<'_, f64>) -> Vec<f64> {
    (0..x.ncols())
        .flat_map(|j| (0..x.nrows()).map(move |i| x[(i, j)]))
        .collect()
}

/// Inverse of [`to_flat`].
pub fn from_flat(v: &[f64], nrows: usize, ncols: usize) -> Mat<f64> {
    assert_eq!(v.len(), nrows * ncols, "from_flat: length");
    Mat::from_fn(nrows, ncols, |i, j| v[i + j * nrows])
}

/// Check a loss `(loss, dL/dpred) = loss(pred)` against finite differences in `pred`.
pub fn check_loss(
    loss: impl Fn(MatRef<'_, f64>) -> (f64, Mat<f64>),
    pred: MatRef<'_, f64>,
    eps: f64,
    tol: f64,
) -> GradCheck {
    let (_, grad) = loss(pred);
    let (n, m) = (pred.nrows(), pred.ncols());
    check_gradient(
        |v| loss(from_flat(v, n, m).as_ref()).0,
        &to_flat(pred),
        &to_flat(grad.as_ref()),
        eps,
        tol,
    )
}

/// Check an [`Mlp`]'s backward pass for the scalar `loss(net(x))`.
/// Returns the reports for the parameter gradient and the input gradient.
pub fn check_mlp(
    net: &Mlp<f64>,
    x: MatRef<'_, f64>,
    loss: impl Fn(MatRef<'_, f64>) -> (f64, Mat<f64>),
    eps: f64,
    tol: f64,
) -> (GradCheck, GradCheck) {
    let mut work = net.clone();
    work.zero_grad();
    let out = work.forward(x);
    let (_, g_out) = loss(out.as_ref());
    let g_in = work.backward(g_out.as_ref());
    let g_params = work.grads().to_vec();

    let mut probe = net.clone();
    let params = check_gradient(
        |p| {
            probe.set_params_flat(p);
            loss(probe.predict(x).as_ref()).0
        },
        net.params(),
        &g_params,
        eps,
        tol,
    );
    let (n, m) = (x.nrows(), x.ncols());
    let input = check_gradient(
        |v| loss(net.predict(from_flat(v, n, m).as_ref()).as_ref()).0,
        &to_flat(x),
        &to_flat(g_in.as_ref()),
        eps,
        tol,
    );
    (params, input)
}
