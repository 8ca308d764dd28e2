//! Network inputs and outputs over the grid's cells, shared by the neural families: one-hot
//! input rows ([`onehot`]; a network over every cell takes the indices [`all_cells`] through
//! [`crate::nn::Mlp::forward_one_hot`], which gathers weight rows) and the `f32 -> f64` copy
//! of a network's output ([`to_f64`]), and the rows a loss reads ([`CellRows`]).

use crate::data::Dataset;
use faer::{Mat, MatRef};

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

/// The cells a loss reads (ascending: every source and successor of the dataset's
/// transitions) and the grid-wide view of a one-hot network's outputs on them. Evaluating the
/// network on these rows only gives the rows a pass over every cell gives (each row is its
/// own product) and, when the loss has zero gradient on every other cell, the same weight
/// gradients: the product over the rows adds the same nonzero terms in the same order, the
/// left-out rows adding exact zeros.
pub struct CellRows {
    pub cells: Vec<usize>,
    pub n_states: usize,
}

impl CellRows {
    /// The sources and successors of `data`'s transitions.
    pub fn of_dataset(data: &Dataset) -> Self {
        let mut seen = vec![false; data.n_states];
        for t in &data.transitions {
            seen[t.s] = true;
            seen[t.next] = true;
        }
        CellRows {
            cells: (0..data.n_states).filter(|&s| seen[s]).collect(),
            n_states: data.n_states,
        }
    }

    /// `rows` (one per cell of `cells`) as an `n_states x d` matrix, zero on the other cells.
    pub fn scatter<T: faer::traits::ComplexField + Copy>(&self, rows: MatRef<'_, T>) -> Mat<T> {
        let mut full = Mat::zeros(self.n_states, rows.ncols());
        for (i, &s) in self.cells.iter().enumerate() {
            for j in 0..rows.ncols() {
                full[(s, j)] = rows[(i, j)];
            }
        }
        full
    }

    /// The rows of `full` (`n_states x d`) at `cells`.
    pub fn gather<T: faer::traits::ComplexField + Copy>(&self, full: MatRef<'_, T>) -> Mat<T> {
        Mat::from_fn(self.cells.len(), full.ncols(), |i, j| {
            full[(self.cells[i], j)]
        })
    }
}
