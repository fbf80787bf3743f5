//! Full inversion baselines ("ML exact, full" of paper Table I).
//!
//! - [`dense_covariance`]: (RᵀR)⁻¹ (eq. 19) as a dense matrix through nalgebra's Cholesky
//!   factorization; O(n³), for small problems and tests.
//! - [`full_inversion_marginals`]: the sparse full inversion: every block column of Σ is solved
//!   from R by eqs. 15-16 (RᵀY = B, RX = Y), so all n² entries of Σ are computed as in the paper's
//!   baseline, but only the diagonal blocks are kept (n² doubles would not fit in memory for the
//!   bundled datasets). O(n · nnz(R)).

use super::column::BlockColumn;
use crate::error::{Error, Result};
use crate::sparse::SqrtInformation;
use nalgebra::DMatrix;

/// The dense covariance (RᵀR)⁻¹ in position order (n x n).
pub fn dense_covariance(r: &SqrtInformation) -> Result<DMatrix<f64>> {
    let information = r.information_dense();
    let chol = nalgebra::Cholesky::new(information)
        .ok_or_else(|| Error::Numerical("RᵀR is not positive definite: the covariance does not exist".into()))?;
    Ok(chol.inverse())
}

/// The marginal covariance of every position, from the full inversion of Σ column block by
/// column block (all n² entries computed). Returned by position.
pub fn full_inversion_marginals(r: &SqrtInformation) -> Vec<DMatrix<f64>> {
    (0..r.len()).map(|p| BlockColumn::solve(r, p).marginal(r)).collect()
}
