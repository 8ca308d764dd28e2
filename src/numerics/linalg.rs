//! Shared dense numerics below the families and the inference phases (one implementation
//! each): the minimum-norm least-squares solve, and columns of column-major matrices as slices.

use crate::error::{Error, Result};
use faer::{Mat, MatMut, MatRef};

/// Column `j` of a matrix with contiguous columns (an owned `Mat` or a view of whole
/// columns of one) as a slice; panics otherwise.
pub fn col_slice<T>(m: MatRef<'_, T>, j: usize) -> &[T] {
    m.col(j)
        .try_as_col_major()
        .expect("a column-major matrix's columns are contiguous")
        .as_slice()
}

/// [`col_slice`], mutable.
pub fn col_slice_mut<T>(m: MatMut<'_, T>, j: usize) -> &mut [T] {
    m.col_mut(j)
        .try_as_col_major_mut()
        .expect("a column-major matrix's columns are contiguous")
        .as_slice_mut()
}

/// `x = A^+ b` by a thin SVD, dropping singular values below `rcond * sigma_max`.
pub fn pinv_solve(a: &Mat<f64>, b: &Mat<f64>, rcond: f64) -> Result<Mat<f64>> {
    Ok(Pinv::new(a, rcond)?.solve(b))
}

/// The pseudo-inverse of `A` as its thin SVD, for solving one system against many right-hand
/// sides ([`Pinv::solve`] gives bit for bit what [`pinv_solve`] gives for each).
pub struct Pinv {
    u: Mat<f64>,
    v: Mat<f64>,
    /// `sigma_i` where it is kept (`sigma_i > rcond * sigma_max`, dividing), `None` where it
    /// is dropped.
    kept: Vec<Option<f64>>,
}

impl Pinv {
    pub fn new(a: &Mat<f64>, rcond: f64) -> Result<Pinv> {
        let svd = a
            .thin_svd()
            .map_err(|e| Error::Failed(format!("svd: {e:?}")))?;
        let s = svd.S().column_vector();
        let smax = (0..s.nrows()).map(|i| s[i]).fold(0.0, f64::max);
        let kept = (0..s.nrows())
            .map(|i| (s[i] > rcond * smax && s[i] > 0.0).then_some(s[i]))
            .collect();
        Ok(Pinv {
            u: svd.U().to_owned(),
            v: svd.V().to_owned(),
            kept,
        })
    }

    /// `x = A^+ b`.
    pub fn solve(&self, b: &Mat<f64>) -> Mat<f64> {
        let utb = self.u.transpose() * b;
        let scaled = Mat::from_fn(utb.nrows(), utb.ncols(), |i, j| match self.kept[i] {
            Some(s) => utb[(i, j)] / s,
            None => 0.0,
        });
        &self.v * scaled
    }
}
