//! Triangular solves with the block-row R (paper eq. 9, and eqs. 16-17 for covariances).
//!
//! Back-substitution Rθ = d runs block row by block row from the bottom:
//! θ_K = R_KK⁻¹ (d_K - Σ_{J>K} R_KJ θ_J). Forward substitution Rᵀy = b runs from the top, scattering
//! each solved block into the rows below it.

use super::SqrtInformation;

/// A pivot of R that is zero (or negligibly small against its row): the variable at `position` is
/// not determined by the measurements.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularPivot {
    /// Position of the block row.
    pub position: usize,
    /// Scalar row within the block.
    pub row: usize,
    /// The pivot's value.
    pub pivot: f64,
}

/// Relative size below which a pivot counts as zero.
pub const PIVOT_TOLERANCE: f64 = 1e-12;

impl SqrtInformation {
    /// The first (from the bottom) negligible pivot, if any: |r_ii| <= tol · max |R_i·|.
    pub fn find_singular_pivot(&self) -> Option<SingularPivot> {
        for (k, row) in self.rows().iter().enumerate().rev() {
            let d = row.dim();
            for i in 0..d {
                let r = row.row(i);
                let scale = r[i..].iter().fold(0.0f64, |a, v| a.max(v.abs()));
                if !(r[i].abs() > PIVOT_TOLERANCE * scale) || r[i] == 0.0 {
                    return Some(SingularPivot { position: k, row: i, pivot: r[i] });
                }
            }
        }
        None
    }

    /// Solve Rθ = d by back-substitution into `theta` (length n, scalar position order).
    /// Returns the first singular pivot met instead of dividing by it.
    pub fn back_substitute(&self, theta: &mut [f64]) -> Result<(), SingularPivot> {
        let n = self.dim();
        debug_assert_eq!(theta.len(), n);
        for k in (0..self.len()).rev() {
            let row = self.row(k);
            let d = row.dim();
            let w = row.width();
            let base = self.scalar_offset(k);
            for i in (0..d).rev() {
                let r = &row.values[i * w..(i + 1) * w];
                let mut acc = row.rhs[i];
                // diagonal block, right of the diagonal
                for j in (i + 1)..d {
                    acc -= r[j] * theta[base + j];
                }
                // off-diagonal blocks
                for (b, &p) in row.cols.iter().enumerate().skip(1) {
                    let (o0, o1) = (row.offsets[b], row.offsets[b + 1]);
                    let t = &theta[self.scalar_offset(p)..self.scalar_offset(p) + (o1 - o0)];
                    acc -= dot(&r[o0..o1], t);
                }
                let pivot = r[i];
                if pivot == 0.0 || !pivot.is_finite() {
                    return Err(SingularPivot { position: k, row: i, pivot });
                }
                theta[base + i] = acc / pivot;
            }
        }
        Ok(())
    }

    /// Solve Rᵀy = b by forward substitution, in place (`b` becomes y; length n, position order).
    pub fn forward_substitute_transposed(&self, b: &mut [f64]) -> Result<(), SingularPivot> {
        for k in 0..self.len() {
            let row = self.row(k);
            let d = row.dim();
            let w = row.width();
            let base = self.scalar_offset(k);
            // Diagonal block: R_KKᵀ y_K = b_K (lower-triangular solve).
            for i in 0..d {
                let mut acc = b[base + i];
                for j in 0..i {
                    acc -= row.values[j * w + i] * b[base + j];
                }
                let pivot = row.values[i * w + i];
                if pivot == 0.0 || !pivot.is_finite() {
                    return Err(SingularPivot { position: k, row: i, pivot });
                }
                b[base + i] = acc / pivot;
            }
            // Scatter: b_J -= R_KJᵀ y_K for the blocks to the right.
            for (bi, &p) in row.cols.iter().enumerate().skip(1) {
                let (o0, o1) = (row.offsets[bi], row.offsets[bi + 1]);
                let pb = self.scalar_offset(p);
                for i in 0..d {
                    let y = b[base + i];
                    if y == 0.0 {
                        continue;
                    }
                    let r = &row.values[i * w + o0..i * w + o1];
                    for (c, rv) in r.iter().enumerate() {
                        b[pb + c] -= rv * y;
                    }
                }
            }
        }
        Ok(())
    }

    /// R·x (length n), used by the dog-leg step and tests.
    pub fn multiply(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.dim()];
        for k in 0..self.len() {
            let row = self.row(k);
            let w = row.width();
            let base = self.scalar_offset(k);
            for i in 0..row.dim() {
                let r = &row.values[i * w..(i + 1) * w];
                let mut acc = 0.0;
                for (b, &p) in row.cols.iter().enumerate() {
                    let (o0, o1) = (row.offsets[b], row.offsets[b + 1]);
                    let ps = self.scalar_offset(p);
                    let lo = if b == 0 { i } else { 0 };
                    for c in lo..(o1 - o0) {
                        acc += r[o0 + c] * x[ps + c];
                    }
                }
                out[base + i] = acc;
            }
        }
        out
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
