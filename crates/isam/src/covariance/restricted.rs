//! One block column of the covariance (paper eqs. 14-17) on the rows a query needs only.
//!
//! Data association needs of the new pose's block column X = Σ_{·,p} only the pose block Σ_pp and
//! the cross blocks Σ_jp of the candidate landmarks j (eq. 13). The back-substitution R X = Y
//! (eq. 16) gives block row k of X as X_k = U_kk⁻¹ (Y_k − Σ_{j∈row(k), j>k} U_kj X_j): row k only
//! depends on the rows its row of R reaches, its ancestors in the elimination tree. The rows of X
//! at the targets are therefore exact when the substitution runs over the closure A of the targets
//! (and of p, whose ancestors carry the forward substitution's Y, eq. 17) under "reaches", and
//! nothing else: 2 · d_p · nnz(R_AA) instead of 2 · d_p · nnz(R). [`super::BlockColumn`] is the
//! same solve over all of R.

use crate::sparse::SqrtInformation;
use nalgebra::DMatrix;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// The rows of the block column Σ_{·,p} at a set of target positions and their ancestors.
#[derive(Clone, Debug, PartialEq)]
pub struct RestrictedColumn {
    position: usize,
    dim: usize,
    /// Scalar offset in `x` of each position's block; `usize::MAX` for the rows not solved.
    local: Vec<usize>,
    /// The block rows solved.
    rows_solved: usize,
    /// The solved rows of X, row-major (local scalar rows x dim).
    x: Vec<f64>,
}

impl RestrictedColumn {
    /// Solve eqs. 15-16 for the variable at `position` of `r` on the ancestor closure of
    /// `targets` and `position`. R must have nonzero pivots (a zero pivot gives non-finite
    /// values, as for [`super::BlockColumn::solve`]); targets at or beyond `r.len()` are ignored.
    pub fn solve(r: &SqrtInformation, position: usize, targets: &[usize]) -> RestrictedColumn {
        let nb = r.len();
        let dp = if position < nb { r.block_dim(position) } else { 0 };
        // the closure A, visited in ascending order (every row reaches only larger positions)
        let mut heap: BinaryHeap<Reverse<usize>> = targets.iter().copied().chain([position]).filter(|&p| p < nb).map(Reverse).collect();
        let mut local = vec![usize::MAX; nb];
        let mut rows_a = Vec::new();
        let mut t = 0usize;
        while let Some(Reverse(q)) = heap.pop() {
            if local[q] != usize::MAX {
                continue;
            }
            local[q] = t;
            t += r.block_dim(q);
            rows_a.push(q);
            for &c in r.row(q).cols.iter().skip(1) {
                if local[c] == usize::MAX {
                    heap.push(Reverse(c));
                }
            }
        }
        let rows_solved = rows_a.len();
        let mut y = vec![0.0; t * dp];
        if dp == 0 {
            return RestrictedColumn { position, dim: dp, local, rows_solved, x: y };
        }
        let p0 = local[position];
        for c in 0..dp {
            y[(p0 + c) * dp + c] = 1.0;
        }
        // Forward: RᵀY = B from p on (eq. 17); Y stays on p's ancestors, all in A.
        let mut yk = vec![0.0; 0];
        for &k in rows_a.iter().filter(|&&k| k >= position) {
            let row = r.row(k);
            let (d, w, base) = (row.dim(), row.width(), local[k]);
            yk.clear();
            yk.extend_from_slice(&y[base * dp..(base + d) * dp]);
            if yk.iter().all(|&v| v == 0.0) {
                continue;
            }
            super::column::solve_diagonal_transposed(&row.values, d, w, &mut yk, dp);
            y[base * dp..(base + d) * dp].copy_from_slice(&yk);
            for (bi, &pj) in row.cols.iter().enumerate().skip(1) {
                let (o0, o1) = (row.offsets[bi], row.offsets[bi + 1]);
                let pb = local[pj];
                for i in 0..d {
                    let yi = &yk[i * dp..(i + 1) * dp];
                    for (cc, &u) in row.values[i * w + o0..i * w + o1].iter().enumerate() {
                        if u == 0.0 {
                            continue;
                        }
                        for (dv, yv) in y[(pb + cc) * dp..(pb + cc + 1) * dp].iter_mut().zip(yi) {
                            *dv -= u * yv;
                        }
                    }
                }
            }
        }
        // Back: R_AA X = Y, all d_p columns at once (y becomes x).
        let mut acc = vec![0.0; dp];
        for &k in rows_a.iter().rev() {
            let row = r.row(k);
            let (d, w, base) = (row.dim(), row.width(), local[k]);
            for i in (0..d).rev() {
                let rv = &row.values[i * w..(i + 1) * w];
                acc.copy_from_slice(&y[(base + i) * dp..(base + i + 1) * dp]);
                for j in (i + 1)..d {
                    let u = rv[j];
                    for (a, xv) in acc.iter_mut().zip(&y[(base + j) * dp..(base + j + 1) * dp]) {
                        *a -= u * xv;
                    }
                }
                for (bi, &pj) in row.cols.iter().enumerate().skip(1) {
                    let (o0, o1) = (row.offsets[bi], row.offsets[bi + 1]);
                    let pb = local[pj];
                    for (cc, &u) in rv[o0..o1].iter().enumerate() {
                        for (a, xv) in acc.iter_mut().zip(&y[(pb + cc) * dp..(pb + cc + 1) * dp]) {
                            *a -= u * xv;
                        }
                    }
                }
                let inv = 1.0 / rv[i];
                for (c, a) in acc.iter().enumerate() {
                    y[(base + i) * dp + c] = a * inv;
                }
            }
        }
        RestrictedColumn { position, dim: dp, local, rows_solved, x: y }
    }

    /// The position p of the column's variable.
    pub fn position(&self) -> usize {
        self.position
    }

    /// The number of block rows solved (the closure A).
    pub fn rows_solved(&self) -> usize {
        self.rows_solved
    }

    /// Σ_{j,p} (d_j x d_p) for the variable at position `j` of `r` (the R this column was solved
    /// from); `None` when `j` is not among the rows solved.
    pub fn block(&self, r: &SqrtInformation, j: usize) -> Option<DMatrix<f64>> {
        let o = *self.local.get(j).filter(|&&o| o != usize::MAX)?;
        let dj = r.block_dim(j);
        Some(DMatrix::from_row_slice(dj, self.dim, &self.x[o * self.dim..(o + dj) * self.dim]))
    }

    /// Σ_pp, the variable's own marginal covariance (d_p x d_p), symmetrized.
    pub fn marginal(&self, r: &SqrtInformation) -> Option<DMatrix<f64>> {
        let m = self.block(r, self.position)?;
        Some((&m + m.transpose()) * 0.5)
    }
}
