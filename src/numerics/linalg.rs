//! Shared dense numerics below the families and the inference phases (one implementation
//! each): the minimum-norm least-squares solve.

use crate::error::{Error, Result};
use faer::Mat;

/// `x = A^+ b` by a thin SVD, dropping singular values below `rcond * sigma_max`.
pub fn pinv_solve(a: &Mat<f64>, b: &Mat<f64>, rcond: f64) -> Result<Mat<f64>> {
    let svd = a
        .thin_svd()
        .map_err(|e| Error::Failed(format!("svd: {e:?}")))?;
    let (u, v) = (svd.U(), svd.V());
    let s = svd.S().column_vector();
    let smax = (0..s.nrows()).map(|i| s[i]).fold(0.0, f64::max);
    let utb = u.transpose() * b;
    let scaled = Mat::from_fn(utb.nrows(), utb.ncols(), |i, j| {
        if s[i] > rcond * smax && s[i] > 0.0 {
            utb[(i, j)] / s[i]
        } else {
            0.0
        }
    });
    Ok(v * scaled)
}
