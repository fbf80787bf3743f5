//! Batch factorization by QR of A with Givens rotations (paper II-C, eqs. 7-9): every factor's rows
//! are eliminated into an empty R in the new ordering by the incremental update of `givens` (whose
//! rotations of one column are done as one reflection), rows sorted by their first position so that
//! each row meets as little fill as possible. The alternative to [`super::cholesky`]; it never forms
//! AᵀA (no squared condition number) but costs more on the bundled datasets (see the crate docs).

use super::cholesky::PlacedRows;
use super::givens::{NewRows, Workspace};
use super::{LinearizedRows, SqrtInformation};

/// R and d of A = Q[R; 0], Q^T b = [d; e], by Givens rotations into an empty factor.
pub(crate) fn factor(dims: &[usize], factors: &[PlacedRows<'_>]) -> SqrtInformation {
    let mut r = SqrtInformation::with_dims(dims);
    let mut order: Vec<usize> = (0..factors.len()).collect();
    order.sort_by_key(|&f| factors[f].positions.iter().copied().min().unwrap_or(usize::MAX));
    let mut ws = Workspace::default();
    for f in order {
        let placed = &factors[f];
        let lin = placed.linearization;
        let rows = NewRows {
            rows: lin.rows,
            blocks: placed.positions.iter().zip(&lin.blocks).map(|(&p, b)| (p, b.as_slice())).collect(),
            rhs: &lin.rhs,
        };
        r.add_rows(&rows, &mut ws);
    }
    r
}

impl SqrtInformation {
    /// R and d of a whole linear system by Givens QR into an empty R (the solver's
    /// `--factorization qr`): arguments as [`SqrtInformation::cholesky`]. Never fails: a variable
    /// the factors do not determine leaves a zero pivot, which the back-substitution reports.
    ///
    /// # Panics
    /// As [`SqrtInformation::cholesky`].
    pub fn qr(dims: &[usize], system: &[(Vec<usize>, LinearizedRows)]) -> SqrtInformation {
        factor(dims, &super::cholesky::placed(dims, system))
    }
}
