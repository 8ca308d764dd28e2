//! Losses as free functions returning `(loss, dL/d(output))`.
//!
//! All losses are means over the batch (rows); [`mse`] and [`huber`] average
//! over every element. Softmax is folded into the cross-entropy losses, which
//! take logits.

use super::{Scalar, c};
use faer::{Mat, MatRef};

/// Element loss of the Q-gather TD loss.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TdLoss {
    /// `(q - y)²`
    Mse,
    /// Huber / smooth-L1 with threshold `delta`: `½r²` if `|r| ≤ δ`,
    /// else `δ(|r| - ½δ)`.
    Huber { delta: f64 },
}

impl TdLoss {
    /// Smooth L1 (`Huber { delta: 1 }`), the usual DQN loss.
    pub const SMOOTH_L1: TdLoss = TdLoss::Huber { delta: 1.0 };

    /// Element loss and its derivative with respect to the residual `r`.
    #[inline]
    pub fn eval<T: Scalar>(self, r: T) -> (T, T) {
        match self {
            TdLoss::Mse => (r * r, c::<T>(2.0) * r),
            TdLoss::Huber { delta } => huber_elem(r, c(delta)),
        }
    }
}

#[inline]
fn huber_elem<T: Scalar>(r: T, delta: T) -> (T, T) {
    let half: T = c(0.5);
    if r.abs() <= delta {
        (half * r * r, r)
    } else {
        let s = if r > c(0.0) { delta } else { -delta };
        (delta * (r.abs() - half * delta), s)
    }
}

fn assert_same_shape<T>(a: MatRef<'_, T>, b: MatRef<'_, T>, what: &str) {
    assert!(
        a.nrows() == b.nrows() && a.ncols() == b.ncols(),
        "{what}: shape mismatch {}x{} vs {}x{}",
        a.nrows(),
        a.ncols(),
        b.nrows(),
        b.ncols()
    );
}

/// Elementwise loss averaged over all `n·m` entries.
fn elementwise<T: Scalar>(
    pred: MatRef<'_, T>,
    target: MatRef<'_, T>,
    kind: TdLoss,
    what: &str,
) -> (T, Mat<T>) {
    assert_same_shape(pred, target, what);
    let (n, m) = (pred.nrows(), pred.ncols());
    let inv: T = c(1.0 / (n * m).max(1) as f64);
    let mut total: T = c(0.0);
    let grad = Mat::from_fn(n, m, |i, j| {
        let (l, d) = kind.eval(pred[(i, j)] - target[(i, j)]);
        total += l;
        d * inv
    });
    (total * inv, grad)
}

/// Mean squared error `mean((p - t)²)` over all elements; grad `2(p - t)/(n·m)`.
pub fn mse<T: Scalar>(pred: MatRef<'_, T>, target: MatRef<'_, T>) -> (T, Mat<T>) {
    elementwise(pred, target, TdLoss::Mse, "mse")
}

/// Huber loss (smooth L1 for `delta = 1`) averaged over all elements;
/// grad `clamp(p - t, -δ, δ)/(n·m)`.
pub fn huber<T: Scalar>(pred: MatRef<'_, T>, target: MatRef<'_, T>, delta: f64) -> (T, Mat<T>) {
    elementwise(pred, target, TdLoss::Huber { delta }, "huber")
}

/// Row-wise `log Σ_j exp(x_ij)`, computed stably.
pub fn logsumexp_rows<T: Scalar>(x: MatRef<'_, T>) -> Vec<T> {
    (0..x.nrows())
        .map(|i| {
            let mut mx = x[(i, 0)];
            for j in 1..x.ncols() {
                mx = mx.max(x[(i, j)]);
            }
            let mut s: T = c(0.0);
            for j in 0..x.ncols() {
                s += (x[(i, j)] - mx).exp();
            }
            mx + s.ln()
        })
        .collect()
}

/// Row-wise log-softmax.
pub fn log_softmax_rows<T: Scalar>(x: MatRef<'_, T>) -> Mat<T> {
    let lse = logsumexp_rows(x);
    Mat::from_fn(x.nrows(), x.ncols(), |i, j| x[(i, j)] - lse[i])
}

/// Row-wise softmax.
pub fn softmax_rows<T: Scalar>(x: MatRef<'_, T>) -> Mat<T> {
    let lse = logsumexp_rows(x);
    Mat::from_fn(x.nrows(), x.ncols(), |i, j| (x[(i, j)] - lse[i]).exp())
}

/// Softmax cross-entropy with integer labels, `mean_i -log softmax(z_i)[y_i]`;
/// grad `(softmax(z) - onehot(y))/n`.
pub fn softmax_cross_entropy<T: Scalar>(logits: MatRef<'_, T>, labels: &[usize]) -> (T, Mat<T>) {
    let n = logits.nrows();
    assert_eq!(labels.len(), n, "softmax_cross_entropy: one label per row");
    assert!(
        labels.iter().all(|&y| y < logits.ncols()),
        "softmax_cross_entropy: label out of range"
    );
    let inv: T = c(1.0 / n.max(1) as f64);
    let mut grad = softmax_rows(logits);
    let lse = logsumexp_rows(logits);
    let mut total: T = c(0.0);
    for (i, &y) in labels.iter().enumerate() {
        total += lse[i] - logits[(i, y)];
        grad[(i, y)] -= c::<T>(1.0);
    }
    for j in 0..grad.ncols() {
        for i in 0..n {
            grad[(i, j)] *= inv;
        }
    }
    (total * inv, grad)
}

/// Cross-entropy against target distributions `p` (rows), from logits:
/// `mean_i -Σ_j p_ij log softmax(z_i)_j`; grad `(softmax(z_i)·Σ_j p_ij - p_i)/n`.
pub fn soft_cross_entropy<T: Scalar>(logits: MatRef<'_, T>, probs: MatRef<'_, T>) -> (T, Mat<T>) {
    assert_same_shape(logits, probs, "soft_cross_entropy");
    let n = logits.nrows();
    let inv: T = c(1.0 / n.max(1) as f64);
    let logp = log_softmax_rows(logits);
    let mut total: T = c(0.0);
    let mut mass = vec![c::<T>(0.0); n];
    for j in 0..logits.ncols() {
        for i in 0..n {
            total -= probs[(i, j)] * logp[(i, j)];
            mass[i] += probs[(i, j)];
        }
    }
    let grad = Mat::from_fn(n, logits.ncols(), |i, j| {
        (logp[(i, j)].exp() * mass[i] - probs[(i, j)]) * inv
    });
    (total * inv, grad)
}

/// `q[i, actions[i]]` for each row.
pub fn gather<T: Scalar>(q: MatRef<'_, T>, actions: &[usize]) -> Vec<T> {
    assert_eq!(actions.len(), q.nrows(), "gather: one action per row");
    actions
        .iter()
        .enumerate()
        .map(|(i, &a)| q[(i, a)])
        .collect()
}

/// Row-wise `(max, argmax)` (first index on ties).
pub fn max_rows<T: Scalar>(q: MatRef<'_, T>) -> (Vec<T>, Vec<usize>) {
    (0..q.nrows())
        .map(|i| {
            let mut best = (q[(i, 0)], 0);
            for j in 1..q.ncols() {
                if q[(i, j)] > best.0 {
                    best = (q[(i, j)], j);
                }
            }
            best
        })
        .unzip()
}

/// Q-learning loss on the chosen actions:
/// `mean_i ℓ(q[i, a_i] - y_i)` with `ℓ` from [`TdLoss`]. The gradient is zero
/// except in column `a_i` of row `i`, where it is `ℓ'(q[i, a_i] - y_i)/n`.
pub fn q_gather_loss<T: Scalar>(
    q: MatRef<'_, T>,
    actions: &[usize],
    targets: &[T],
    kind: TdLoss,
) -> (T, Mat<T>) {
    let n = q.nrows();
    assert_eq!(actions.len(), n, "q_gather_loss: one action per row");
    assert_eq!(targets.len(), n, "q_gather_loss: one target per row");
    assert!(
        actions.iter().all(|&a| a < q.ncols()),
        "q_gather_loss: action out of range"
    );
    let inv: T = c(1.0 / n.max(1) as f64);
    let mut grad = Mat::zeros(n, q.ncols());
    let mut total: T = c(0.0);
    for i in 0..n {
        let (l, d) = kind.eval(q[(i, actions[i])] - targets[i]);
        total += l;
        grad[(i, actions[i])] = d * inv;
    }
    (total * inv, grad)
}
