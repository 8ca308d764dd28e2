//! The successor-measure TD losses shared by the forward-backward families (`learn::fb`,
//! `learn::one_step_fb`): the state-major sweep loss over a full-coverage table, the
//! `rho`-weighted orthonormality loss of `B`, and the `sqrt(d)` row normalisation of `B` with
//! its backward (and their use on FB's backward network: [`b_rows`], [`b_output_grad`]).
//! Gradients are hand-written and gradchecked in `tests/fb_sf.rs`.

use crate::nn::Mlp;
use crate::numerics::cells::to_f64;
use crate::numerics::linalg::{col_slice, col_slice_mut};
use faer::Mat;

/// `max(||y_i||, 1e-12)`, the norm [`normalise_rows`] divides row `i` by.
fn row_norm(y: &Mat<f64>, i: usize) -> f64 {
    (0..y.ncols())
        .map(|t| y[(i, t)] * y[(i, t)])
        .sum::<f64>()
        .sqrt()
        .max(1e-12)
}

/// `sqrt(d) y / ||y||` per row, and its backward `dL/dy` from `dL/db`.
pub fn normalise_rows(y: &Mat<f64>) -> Mat<f64> {
    let d = y.ncols();
    let mut b = y.clone();
    for i in 0..y.nrows() {
        let n = row_norm(y, i);
        for t in 0..d {
            b[(i, t)] = (d as f64).sqrt() * y[(i, t)] / n;
        }
    }
    b
}

/// Backward of [`normalise_rows`]: `dL/dy = sqrt(d)/||y|| (g - bhat (bhat^T g))`.
pub fn normalise_rows_backward(y: &Mat<f64>, g: &Mat<f64>) -> Mat<f64> {
    let d = y.ncols();
    let mut out = g.clone();
    for i in 0..y.nrows() {
        let n = row_norm(y, i);
        let dot: f64 = (0..d).map(|t| y[(i, t)] / n * g[(i, t)]).sum();
        for t in 0..d {
            out[(i, t)] = (d as f64).sqrt() / n * (g[(i, t)] - y[(i, t)] / n * dot);
        }
    }
    out
}

/// The normalised `B` rows of `cells`: [`normalise_rows`] of the network's output at their
/// one-hot inputs.
pub fn b_rows(net: &Mlp<f32>, cells: &[usize]) -> Mat<f64> {
    normalise_rows(&to_f64(&net.predict_one_hot(cells)))
}

/// The gradient at the backward network's raw outputs `by` from the gradient `db` at their
/// normalised rows ([`normalise_rows_backward`]), as the network's `f32`.
pub fn b_output_grad(by: &Mat<f64>, db: &Mat<f64>) -> Mat<f32> {
    let gy = normalise_rows_backward(by, db);
    Mat::from_fn(gy.nrows(), gy.ncols(), |i, t| gy[(i, t)] as f32)
}

/// The measure TD loss of one policy over every `(s, a)` row of a full-coverage table
/// (state-major sweep), for any number of `F` heads: with `M_k = F_k B^T` (`n x m`, columns
/// the free cells `s+`) and the target `T` (`n x m`, built by the caller from its target
/// networks and its policy),
/// `L = 0.5 sum_k (1/n) sum_{i, j} rho_j (M_k[i,j] - gamma T[i,j])^2
///      - diag_coef sum_k (1/n) sum_i M_k[i, next_i]`,
/// the population form of FB's all-pairs full-batch estimator (`learn::fb::fb_loss_weighted`; a cell
/// reached by `c` dataset transitions appears `c` times among the `s'_j` there; here it is
/// weighted by `rho_j = c / |D|`). Returns the loss and its gradients w.r.t. each head's
/// `F` rows and the `B` rows. FB uses two heads and its greedy target, one-step FB one head
/// and the behaviour's target.
pub fn sweep_loss(
    f: &[&Mat<f64>],
    b: &Mat<f64>,
    t: &Mat<f64>,
    rho: &[f64],
    next: &[usize],
    gamma: f64,
    diag_coef: f64,
) -> (f64, Vec<Mat<f64>>, Mat<f64>) {
    let (n, m) = (f[0].nrows(), b.nrows());
    let inv_n = 1.0 / n as f64;
    let mut loss = 0.0;
    let mut db = Mat::<f64>::zeros(m, b.ncols());
    let mut dfs = vec![Mat::<f64>::zeros(n, b.ncols()); f.len()];
    for k in 0..f.len() {
        let mk = f[k] * b.transpose();
        // Column by column (contiguous); the loss sums each column's squared residuals in
        // four interleaved lanes (its rounding differs from a row-by-row sum; the gradient
        // entries are the same).
        let mut g = Mat::<f64>::zeros(n, m);
        for j in 0..m {
            let (mc, tc) = (col_slice(mk.as_ref(), j), col_slice(t.as_ref(), j));
            let gc = col_slice_mut(g.as_mut(), j);
            let w = inv_n * rho[j];
            let mut lanes = [0.0f64; 4];
            for (i, ((g, &mv), &tv)) in gc.iter_mut().zip(mc).zip(tc).enumerate() {
                let r = mv - gamma * tv;
                lanes[i % 4] += r * r;
                *g = w * r;
            }
            loss += 0.5 * w * lanes.iter().sum::<f64>();
        }
        for i in 0..n {
            loss -= diag_coef * inv_n * mk[(i, next[i])];
            g[(i, next[i])] -= diag_coef * inv_n;
        }
        dfs[k] = &g * b;
        db += g.transpose() * f[k];
    }
    (loss, dfs, db)
}

/// The `rho`-weighted orthonormality loss of `B` over cells with marginal `rho`:
/// `coef (sum_{i,j} rho_i rho_j (B_i^T B_j)^2 - 2 sum_i rho_i B_i^T B_i)` (the population form
/// of `L_ortho`), and its gradient `4 coef ((rho rho^T o B B^T) B - diag(rho) B)`.
pub fn ortho_loss(b: &Mat<f64>, rho: &[f64], coef: f64) -> (f64, Mat<f64>) {
    let m = b.nrows();
    let c = b * b.transpose();
    let mut w = Mat::<f64>::zeros(m, m);
    let mut loss = 0.0;
    for i in 0..m {
        loss -= 2.0 * coef * rho[i] * c[(i, i)];
        for j in 0..m {
            let x = rho[i] * rho[j] * c[(i, j)];
            loss += coef * x * c[(i, j)];
            w[(i, j)] = 4.0 * coef * x;
        }
        w[(i, i)] -= 4.0 * coef * rho[i];
    }
    (loss, &w * b)
}

/// The value-conservative penalty of VC-FB over discrete actions: with `q[k]` (`n x A`) the
/// values `Q_k(s_i, a, z_i) = F_k(s_i, a, z_i)^T z_i` of head `k` at every action and `a[i]`
/// the dataset action of row `i`,
/// `P = sum_k (1/n) sum_i [log sum_a exp Q_k(s_i, a, z_i) - Q_k(s_i, a_i, z_i)]`,
/// and `dP/dQ_k[i, a] = (softmax_a Q_k(s_i, ., z_i) - 1[a = a_i]) / n`. Returns `P` and the
/// gradients. Gradchecked in `tests/cfb.rs`.
pub fn value_conservative_penalty(q: &[Mat<f64>], a: &[usize]) -> (f64, Vec<Mat<f64>>) {
    let mut pen = 0.0;
    let mut grads = Vec::with_capacity(q.len());
    for qk in q {
        let (n, na) = (qk.nrows(), qk.ncols());
        let inv = 1.0 / n as f64;
        let mut g = Mat::<f64>::zeros(n, na);
        for i in 0..n {
            let m = (0..na)
                .map(|b| qk[(i, b)])
                .fold(f64::NEG_INFINITY, f64::max);
            let z: f64 = (0..na).map(|b| (qk[(i, b)] - m).exp()).sum();
            pen += inv * (m + z.ln() - qk[(i, a[i])]);
            for b in 0..na {
                g[(i, b)] = inv * (qk[(i, b)] - m).exp() / z;
            }
            g[(i, a[i])] -= inv;
        }
        grads.push(g);
    }
    (pen, grads)
}
