//! Gaussian noise models in one canonical form: the upper-triangular square-root information matrix S.
//!
//! A measurement with covariance Σ contributes ||S e||² to the objective (paper eq. 5 and eq. 30:
//! ||e||²_Σ = e^T Σ^{-1} e = ||Σ^{-T/2} e||²), with S^T S = Σ^{-1}. S is kept upper triangular with a
//! positive diagonal, the same form as the rows of R, so whitening a Jacobian is one triangular product.

use crate::error::{Error, Result};
use nalgebra::DMatrix;

/// A Gaussian noise model stored as its upper-triangular square-root information matrix.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gaussian {
    dim: usize,
    /// Row-major upper-triangular square-root information (dim x dim, lower part zero).
    sqrt_information: Vec<f64>,
}

fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    if let Some(pos) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidInput(format!(
            "{what} has a non-finite entry ({}) at position {pos}",
            values[pos]
        )));
    }
    Ok(())
}

/// Upper-triangular U with U^T U = M, or an error naming the failing pivot.
fn upper_cholesky(what: &str, m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = m.nrows();
    let mut u = DMatrix::<f64>::zeros(n, n);
    let scale = m.diagonal().iter().fold(0.0f64, |a, v| a.max(v.abs())).max(f64::MIN_POSITIVE);
    for i in 0..n {
        for j in i..n {
            let mut s = m[(i, j)];
            for k in 0..i {
                s -= u[(k, i)] * u[(k, j)];
            }
            if i == j {
                if !(s > 1e-14 * scale) {
                    return Err(Error::InvalidInput(format!(
                        "{what} is not positive definite (pivot {i} is {s:e})"
                    )));
                }
                u[(i, i)] = s.sqrt();
            } else {
                u[(i, j)] = s / u[(i, i)];
            }
        }
    }
    Ok(u)
}

/// Upper-triangular R with a non-negative diagonal and R^T R = M^T M (the R of a QR factorization of M).
pub fn upper_triangular_qr(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.ncols();
    let mut r = m.clone();
    // Givens QR, the same rule as the incremental update (paper, after eq. 10).
    for col in 0..n {
        for row in (col + 1)..r.nrows() {
            let beta = r[(row, col)];
            if beta == 0.0 {
                continue;
            }
            let alpha = r[(col, col)];
            let (c, s) = crate::sparse::givens::rotation(alpha, beta);
            for k in col..n {
                let a = r[(col, k)];
                let b = r[(row, k)];
                r[(col, k)] = c * a - s * b;
                r[(row, k)] = s * a + c * b;
            }
        }
        if r[(col, col)] < 0.0 {
            for k in col..n {
                r[(col, k)] = -r[(col, k)];
            }
        }
    }
    let mut out = r.rows(0, n.min(r.nrows())).into_owned();
    for i in 0..out.nrows() {
        for j in 0..i.min(n) {
            out[(i, j)] = 0.0;
        }
    }
    out
}

impl Gaussian {
    /// The largest measurement dimension a noise model may have: its dense square root holds
    /// `dim²` numbers (8 MB at this size), and no measurement of SLAM comes near it. Larger
    /// dimensions are refused before anything is allocated.
    pub const MAX_DIM: usize = 1000;

    /// An error unless `0 < dim <= MAX_DIM`.
    fn check_dim(dim: usize) -> Result<()> {
        if dim == 0 || dim > Gaussian::MAX_DIM {
            return Err(Error::InvalidInput(format!(
                "a noise model of dimension {dim}: the dimension must be between 1 and {}",
                Gaussian::MAX_DIM
            )));
        }
        Ok(())
    }

    /// From an upper-triangular square-root information matrix S (entries below the diagonal must be
    /// zero; the diagonal must be positive).
    pub fn from_sqrt_information(s: &DMatrix<f64>) -> Result<Gaussian> {
        if s.nrows() != s.ncols() || s.nrows() == 0 {
            return Err(Error::InvalidInput(format!(
                "square-root information must be square and non-empty, got {}x{}",
                s.nrows(),
                s.ncols()
            )));
        }
        Gaussian::check_dim(s.nrows())?;
        check_finite("square-root information", s.as_slice())?;
        let n = s.nrows();
        for i in 0..n {
            for j in 0..i {
                if s[(i, j)] != 0.0 {
                    return Err(Error::InvalidInput(format!(
                        "square-root information must be upper triangular, entry ({i},{j}) is {}",
                        s[(i, j)]
                    )));
                }
            }
        }
        // A negative diagonal is a sign convention; a zero one is singular.
        let mut s = s.clone();
        for i in 0..n {
            if s[(i, i)] == 0.0 {
                return Err(Error::InvalidInput(format!(
                    "square-root information has a zero diagonal entry at ({i},{i}): the measurement would carry no information there"
                )));
            }
            if s[(i, i)] < 0.0 {
                for j in i..n {
                    s[(i, j)] = -s[(i, j)];
                }
            }
        }
        let mut sqrt_information = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                sqrt_information.push(s[(i, j)]);
            }
        }
        Ok(Gaussian { dim: n, sqrt_information })
    }

    /// From an arbitrary square root M of the information (M^T M = Λ): triangularized by QR.
    pub fn from_sqrt_information_any(m: &DMatrix<f64>) -> Result<Gaussian> {
        check_finite("square-root information", m.as_slice())?;
        Gaussian::from_sqrt_information(&upper_triangular_qr(m))
    }

    /// From the upper-triangular entries, row first (`s11 s12 ... s1n s22 ... snn`), as in the iSAM text
    /// format.
    pub fn from_sqrt_information_upper(dim: usize, upper: &[f64]) -> Result<Gaussian> {
        Gaussian::from_sqrt_information(&unpack_upper(dim, upper, false)?)
    }

    /// From an information matrix Λ (symmetric positive definite): S = chol(Λ), upper.
    pub fn from_information(information: &DMatrix<f64>) -> Result<Gaussian> {
        check_square_symmetric("information", information)?;
        Gaussian::from_sqrt_information(&upper_cholesky("information matrix", information)?)
    }

    /// From a covariance matrix Σ (symmetric positive definite): S^T S = Σ^{-1}.
    pub fn from_covariance(covariance: &DMatrix<f64>) -> Result<Gaussian> {
        check_square_symmetric("covariance", covariance)?;
        let u = upper_cholesky("covariance matrix", covariance)?; // Σ = U^T U
        let uinv = u
            .clone()
            .try_inverse()
            .ok_or_else(|| Error::InvalidInput("covariance matrix is singular".into()))?;
        // Σ^{-1} = U^{-1} U^{-T}; a square root M with M^T M = Σ^{-1} is M = U^{-T}.
        Gaussian::from_sqrt_information_any(&uinv.transpose())
    }

    /// From standard deviations (diagonal covariance).
    pub fn from_sigmas(sigmas: &[f64]) -> Result<Gaussian> {
        Gaussian::check_dim(sigmas.len())?;
        check_finite("sigmas", sigmas)?;
        if let Some(i) = sigmas.iter().position(|s| !(*s > 0.0)) {
            return Err(Error::InvalidInput(format!(
                "sigma {i} is {}, standard deviations must be positive",
                sigmas[i]
            )));
        }
        let n = sigmas.len();
        let mut s = DMatrix::zeros(n, n);
        for i in 0..n {
            s[(i, i)] = 1.0 / sigmas[i];
        }
        Gaussian::from_sqrt_information(&s)
    }

    /// Isotropic model with one standard deviation.
    pub fn isotropic(dim: usize, sigma: f64) -> Result<Gaussian> {
        Gaussian::check_dim(dim)?;
        Gaussian::from_sigmas(&vec![sigma; dim])
    }

    /// The unit model (S = I), checked: an error for a dimension of 0 or above [`Gaussian::MAX_DIM`].
    pub fn try_unit(dim: usize) -> Result<Gaussian> {
        Gaussian::check_dim(dim)?;
        Ok(Gaussian::unit(dim))
    }

    /// The unit model (S = I), for dimensions known to be valid (see [`Gaussian::try_unit`]).
    ///
    /// # Panics
    /// If `dim` is 0 or above [`Gaussian::MAX_DIM`].
    pub fn unit(dim: usize) -> Gaussian {
        assert!(dim > 0 && dim <= Gaussian::MAX_DIM, "Gaussian::unit({dim}): the dimension must be in 1..={}", Gaussian::MAX_DIM);
        let mut sqrt_information = vec![0.0; dim * dim];
        for i in 0..dim {
            sqrt_information[i * dim + i] = 1.0;
        }
        Gaussian { dim, sqrt_information }
    }

    /// Dimension of the measurement.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The square-root information S, row-major (dim x dim, upper triangular).
    pub fn sqrt_information_row_major(&self) -> &[f64] {
        &self.sqrt_information
    }

    /// The square-root information S as a matrix.
    pub fn sqrt_information(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.dim, self.dim, &self.sqrt_information)
    }

    /// The information matrix S^T S.
    pub fn information(&self) -> DMatrix<f64> {
        let s = self.sqrt_information();
        s.transpose() * s
    }

    /// The covariance (S^T S)^{-1}.
    pub fn covariance(&self) -> DMatrix<f64> {
        let s = self.sqrt_information();
        let sinv = s.try_inverse().expect("S has a positive diagonal, hence is invertible");
        &sinv * sinv.transpose()
    }

    /// Whiten a residual in place: e <- S e.
    #[inline]
    pub fn whiten_in_place(&self, e: &mut [f64]) {
        let n = self.dim;
        debug_assert_eq!(e.len(), n);
        for i in 0..n {
            let row = &self.sqrt_information[i * n..(i + 1) * n];
            let mut acc = 0.0;
            for j in i..n {
                acc += row[j] * e[j];
            }
            e[i] = acc;
        }
    }

    /// Whiten a row-major block with `dim` rows and `cols` columns in place: H <- S H.
    #[inline]
    pub fn whiten_rows_in_place(&self, block: &mut [f64], cols: usize) {
        let n = self.dim;
        debug_assert_eq!(block.len(), n * cols);
        for i in 0..n {
            for c in 0..cols {
                let mut acc = 0.0;
                for j in i..n {
                    acc += self.sqrt_information[i * n + j] * block[j * cols + c];
                }
                block[i * cols + c] = acc;
            }
        }
    }
}

fn check_square_symmetric(what: &str, m: &DMatrix<f64>) -> Result<()> {
    if m.nrows() != m.ncols() || m.nrows() == 0 {
        return Err(Error::InvalidInput(format!(
            "{what} matrix must be square and non-empty, got {}x{}",
            m.nrows(),
            m.ncols()
        )));
    }
    check_finite(what, m.as_slice())?;
    let scale = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..m.nrows() {
        for j in 0..i {
            if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                return Err(Error::InvalidInput(format!(
                    "{what} matrix is not symmetric: ({i},{j}) = {} but ({j},{i}) = {}",
                    m[(i, j)],
                    m[(j, i)]
                )));
            }
        }
    }
    Ok(())
}

/// Unpack `dim(dim+1)/2` upper-triangular entries, row first, into a matrix; `symmetric` mirrors them
/// below the diagonal (for information matrices).
pub fn unpack_upper(dim: usize, upper: &[f64], symmetric: bool) -> Result<DMatrix<f64>> {
    Gaussian::check_dim(dim)?;
    let want = dim * (dim + 1) / 2;
    if upper.len() != want {
        return Err(Error::InvalidInput(format!(
            "expected {want} upper-triangular entries for a {dim}x{dim} matrix, got {}",
            upper.len()
        )));
    }
    check_finite("matrix", upper)?;
    let mut m = DMatrix::zeros(dim, dim);
    let mut k = 0;
    for i in 0..dim {
        for j in i..dim {
            m[(i, j)] = upper[k];
            if symmetric {
                m[(j, i)] = upper[k];
            }
            k += 1;
        }
    }
    Ok(m)
}

/// Floor of [`nearest_positive_definite`], relative to the largest eigenvalue: the repaired
/// matrix's eigenvalues are at least `REPAIR_EIGENVALUE_FLOOR · λ_max` (condition number at most 10⁶).
pub const REPAIR_EIGENVALUE_FLOOR: f64 = 1e-6;

/// Whether a symmetric matrix is positive definite in the sense of [`Gaussian::from_information`]
/// (its Cholesky factorization succeeds).
pub fn is_positive_definite(m: &DMatrix<f64>) -> bool {
    check_square_symmetric("information", m).is_ok() && upper_cholesky("information matrix", m).is_ok()
}

/// The nearest symmetric matrix, in the Frobenius norm, whose eigenvalues are all at least
/// ε = [`REPAIR_EIGENVALUE_FLOOR`] · λ_max, λ_max the largest eigenvalue of `m`: with the symmetric
/// eigen-decomposition m = V Λ Vᵀ, the result is V max(Λ, ε) Vᵀ (each eigenvalue below ε raised to
/// ε; Higham 1988). A positive-definite `m` whose eigenvalues are all above ε is returned unchanged
/// up to rounding. `m` must be square, finite and symmetric (it is symmetrized as (m + mᵀ)/2 against
/// rounding); an error if it has no positive eigenvalue (it carries no information to keep).
pub fn nearest_positive_definite(m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    check_square_symmetric("information", m)?;
    Gaussian::check_dim(m.nrows())?;
    let sym = (m + m.transpose()) * 0.5;
    let eig = nalgebra::SymmetricEigen::new(sym);
    let largest = eig.eigenvalues.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !largest.is_finite() || largest <= 0.0 {
        return Err(Error::InvalidInput(format!(
            "the information matrix has no positive eigenvalue (the largest is {largest:e}): it carries no information to repair"
        )));
    }
    let floor = REPAIR_EIGENVALUE_FLOOR * largest;
    let clamped = eig.eigenvalues.map(|v| v.max(floor));
    let v = &eig.eigenvectors;
    let out = v * DMatrix::from_diagonal(&clamped) * v.transpose();
    Ok((&out + out.transpose()) * 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forms_agree() {
        let cov = DMatrix::from_row_slice(3, 3, &[0.04, 0.01, 0.0, 0.01, 0.09, 0.002, 0.0, 0.002, 0.01]);
        let a = Gaussian::from_covariance(&cov).unwrap();
        let b = Gaussian::from_information(&cov.clone().try_inverse().unwrap()).unwrap();
        for (x, y) in a.sqrt_information_row_major().iter().zip(b.sqrt_information_row_major()) {
            assert!((x - y).abs() < 1e-9 * (1.0 + x.abs()), "{x} vs {y}");
        }
        let back = a.covariance();
        assert!((back - cov).norm() < 1e-12);
        let s = Gaussian::from_sigmas(&[0.5, 2.0]).unwrap();
        assert_eq!(s.sqrt_information_row_major(), &[2.0, 0.0, 0.0, 0.5]);
    }

    #[test]
    fn bad_input_is_named() {
        let e = Gaussian::from_sigmas(&[1.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("sigma 1"), "{e}");
        let e = Gaussian::from_sigmas(&[f64::NAN]).unwrap_err().to_string();
        assert!(e.contains("non-finite"), "{e}");
        let e = Gaussian::from_sqrt_information_upper(2, &[1.0, 0.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("zero diagonal"), "{e}");
        let not_pd = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let e = Gaussian::from_information(&not_pd).unwrap_err().to_string();
        assert!(e.contains("not positive definite"), "{e}");
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        assert!(Gaussian::from_covariance(&asym).unwrap_err().to_string().contains("not symmetric"));
    }

    #[test]
    fn qr_gives_same_information() {
        let m = DMatrix::from_row_slice(3, 3, &[1.0, 2.0, 0.5, -0.3, 4.0, 1.0, 0.2, 0.1, 3.0]);
        let r = upper_triangular_qr(&m);
        let diff = r.transpose() * &r - m.transpose() * &m;
        assert!(diff.norm() < 1e-12);
        for i in 0..3 {
            assert!(r[(i, i)] >= 0.0);
        }
    }
}
