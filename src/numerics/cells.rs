//! Network inputs and outputs over the grid's cells, shared by the neural families: one-hot
//! input rows ([`onehot`]; a network over every cell takes the indices [`all_cells`] through
//! [`crate::nn::Mlp::forward_one_hot`], which gathers weight rows) and the `f32 -> f64` copy
//! of a network's output ([`to_f64`]).

use faer::Mat;

/// One-hot input rows, one per entry of `states` (`|states| x n_states`, f32).
pub fn onehot(states: &[usize], n_states: usize) -> Mat<f32> {
    let mut x = Mat::zeros(states.len(), n_states);
    for (i, &s) in states.iter().enumerate() {
        x[(i, s)] = 1.0;
    }
    x
}

/// Every cell's index, `0..n` (the one-hot input of every cell, for
/// [`crate::nn::Mlp::forward_one_hot`]).
pub fn all_cells(n: usize) -> Vec<usize> {
    (0..n).collect()
}

/// `f32 -> f64` copy of a matrix.
pub fn to_f64(m: &Mat<f32>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)] as f64)
}
