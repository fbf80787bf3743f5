//! One block column of the covariance by a forward and a back-substitution (paper eqs. 14-17).
//!
//! For the variable at position p of dimension d_p, B = [0; I; 0] holds its d_p unit columns
//! (eq. 14, with the variable last: B = [0; I]). RᵀR X = B (eq. 15) is solved as RᵀY = B, RX = Y
//! (eq. 16). Since Rᵀ is lower triangular, Y is zero above position p and Y_p = U_pp⁻ᵀ; when p is
//! the last position nothing else remains, Y = [0, …, 0, U_pp⁻ᵀ]ᵀ (eq. 17). The forward
//! substitution therefore starts at p and skips the rows Y does not reach; the back-substitution
//! runs over all of R once, for the d_p right-hand sides together.

use crate::sparse::SqrtInformation;
use nalgebra::DMatrix;

/// The block column X = Σ_{·,p} (n x d_p) of the covariance for the variable at position p.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockColumn {
    position: usize,
    dim: usize,
    /// X, row-major n x dim (scalar rows in position order).
    x: Vec<f64>,
}

impl BlockColumn {
    /// Solve eqs. 15-16 for the variable at `position` of `r`. R must have nonzero pivots
    /// ([`super::Covariances::new`] checks; here a zero pivot gives non-finite values).
    pub fn solve(r: &SqrtInformation, position: usize) -> BlockColumn {
        let n = r.dim();
        let dp = r.block_dim(position);
        let mut y = vec![0.0; n * dp];
        // RᵀY = B from position p on (eq. 17): Y_p = U_ppᵀ⁻¹ solves the block of B, then scatter.
        let p0 = r.scalar_offset(position);
        for c in 0..dp {
            y[(p0 + c) * dp + c] = 1.0;
        }
        for k in position..r.len() {
            let row = r.row(k);
            let d = row.dim();
            let w = row.width();
            let base = r.scalar_offset(k);
            let yk = &mut y[base * dp..(base + d) * dp];
            if yk.iter().all(|&v| v == 0.0) {
                continue;
            }
            // U_kkᵀ y_k = b_k (lower-triangular).
            solve_diagonal_transposed(&row.values, d, w, yk, dp);
            let yk: Vec<f64> = yk.to_vec();
            // b_J -= U_kJᵀ y_k.
            for (bi, &pj) in row.cols.iter().enumerate().skip(1) {
                let (o0, o1) = (row.offsets[bi], row.offsets[bi + 1]);
                let pb = r.scalar_offset(pj);
                for i in 0..d {
                    let rv = &row.values[i * w + o0..i * w + o1];
                    let yi = &yk[i * dp..(i + 1) * dp];
                    for (cc, &u) in rv.iter().enumerate() {
                        if u == 0.0 {
                            continue;
                        }
                        let dst = &mut y[(pb + cc) * dp..(pb + cc + 1) * dp];
                        for (dv, yv) in dst.iter_mut().zip(yi) {
                            *dv -= u * yv;
                        }
                    }
                }
            }
        }
        // RX = Y by back-substitution, all d_p columns at once (y becomes x).
        let mut acc = vec![0.0; dp];
        for k in (0..r.len()).rev() {
            let row = r.row(k);
            let d = row.dim();
            let w = row.width();
            let base = r.scalar_offset(k);
            for i in (0..d).rev() {
                let rv = &row.values[i * w..(i + 1) * w];
                acc.copy_from_slice(&y[(base + i) * dp..(base + i + 1) * dp]);
                // Within the diagonal block.
                for j in (i + 1)..d {
                    let u = rv[j];
                    let xs = &y[(base + j) * dp..(base + j + 1) * dp];
                    for (a, xv) in acc.iter_mut().zip(xs) {
                        *a -= u * xv;
                    }
                }
                // Blocks to the right.
                for (bi, &pj) in row.cols.iter().enumerate().skip(1) {
                    let (o0, o1) = (row.offsets[bi], row.offsets[bi + 1]);
                    let pb = r.scalar_offset(pj);
                    for (cc, &u) in rv[o0..o1].iter().enumerate() {
                        let xs = &y[(pb + cc) * dp..(pb + cc + 1) * dp];
                        for (a, xv) in acc.iter_mut().zip(xs) {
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
        BlockColumn { position, dim: dp, x: y }
    }

    /// The position p of the column's variable.
    pub fn position(&self) -> usize {
        self.position
    }

    /// d_p, the number of scalar columns.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// X = Σ_{·,p} as an n x d_p matrix (scalar rows in position order).
    pub fn matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.x.len() / self.dim.max(1), self.dim, &self.x)
    }

    /// X as a row-major slice (n x d_p).
    pub fn as_slice(&self) -> &[f64] {
        &self.x
    }

    /// Σ_{j,p} (d_j x d_p) for the variable at position `j` of `r` (the R this column was solved
    /// from).
    pub fn block(&self, r: &SqrtInformation, j: usize) -> DMatrix<f64> {
        let o = r.scalar_offset(j);
        let dj = r.block_dim(j);
        DMatrix::from_row_slice(dj, self.dim, &self.x[o * self.dim..(o + dj) * self.dim])
    }

    /// Σ_pp, the variable's own marginal covariance (d_p x d_p).
    pub fn marginal(&self, r: &SqrtInformation) -> DMatrix<f64> {
        let m = self.block(r, self.position);
        (&m + m.transpose()) * 0.5
    }
}

/// Σ_{S,S} for the variables at `positions` (in that order) by multi-column solves restricted to
/// their ancestor rows A (see [`super::Covariances::joint_marginal_by_columns`]).
pub(crate) fn joint_by_columns(r: &SqrtInformation, positions: &[usize]) -> DMatrix<f64> {
    let nb = r.len();
    if positions.is_empty() {
        return DMatrix::zeros(0, 0);
    }
    // Ancestor closure A, and compact scalar offsets over it.
    let mut in_a = vec![false; nb];
    for &p in positions {
        in_a[p] = true;
    }
    let start = *positions.iter().min().unwrap();
    let mut local = vec![usize::MAX; nb];
    let mut rows_a: Vec<usize> = Vec::new();
    let mut t = 0usize;
    for p in start..nb {
        if in_a[p] {
            for &c in &r.row(p).cols {
                in_a[c] = true;
            }
            local[p] = t;
            t += r.block_dim(p);
            rows_a.push(p);
        }
    }
    // Unit columns of the keys.
    let dims: Vec<usize> = positions.iter().map(|&p| r.block_dim(p)).collect();
    let c: usize = dims.iter().sum();
    let mut w = vec![0.0; t * c];
    let mut col = 0usize;
    for (k, &p) in positions.iter().enumerate() {
        for i in 0..dims[k] {
            w[(local[p] + i) * c + col + i] = 1.0;
        }
        col += dims[k];
    }
    let mut tmp = vec![0.0; c];
    // Forward: R_AAᵀ W = E.
    for &q in &rows_a {
        let row = r.row(q);
        let d = row.dim();
        let wd = row.width();
        let base = local[q];
        for i in 0..d {
            tmp.copy_from_slice(&w[(base + i) * c..(base + i + 1) * c]);
            for j in 0..i {
                let u = row.values[j * wd + i];
                let src = &w[(base + j) * c..(base + j + 1) * c];
                for (a, s) in tmp.iter_mut().zip(src) {
                    *a -= u * s;
                }
            }
            let inv = 1.0 / row.values[i * wd + i];
            let dst = &mut w[(base + i) * c..(base + i + 1) * c];
            for (dv, a) in dst.iter_mut().zip(&tmp) {
                *dv = a * inv;
            }
        }
        for (bi, &pj) in row.cols.iter().enumerate().skip(1) {
            let (o0, o1) = (row.offsets[bi], row.offsets[bi + 1]);
            let lj = local[pj];
            for i in 0..d {
                let (head, tail) = w.split_at_mut(lj * c);
                let _ = &tail;
                // rows of block q come before block pj (q < pj), so they live in `head`.
                let src = &head[(base + i) * c..(base + i + 1) * c];
                for (cc, &u) in row.values[i * wd + o0..i * wd + o1].iter().enumerate() {
                    if u == 0.0 {
                        continue;
                    }
                    let dst = &mut tail[cc * c..(cc + 1) * c];
                    for (dv, s) in dst.iter_mut().zip(src) {
                        *dv -= u * s;
                    }
                }
            }
        }
    }
    // Back: R_AA X = W.
    for &q in rows_a.iter().rev() {
        let row = r.row(q);
        let d = row.dim();
        let wd = row.width();
        let base = local[q];
        for i in (0..d).rev() {
            let (head, tail) = w.split_at_mut((base + i + 1) * c);
            let acc = &mut head[(base + i) * c..];
            let rv = &row.values[i * wd..(i + 1) * wd];
            for j in (i + 1)..d {
                let u = rv[j];
                let src = &tail[(j - i - 1) * c..(j - i) * c];
                for (a, s) in acc.iter_mut().zip(src) {
                    *a -= u * s;
                }
            }
            for (bi, &pj) in row.cols.iter().enumerate().skip(1) {
                let (o0, o1) = (row.offsets[bi], row.offsets[bi + 1]);
                let off = (local[pj] - (base + i + 1)) * c;
                for (cc, &u) in rv[o0..o1].iter().enumerate() {
                    if u == 0.0 {
                        continue;
                    }
                    let src = &tail[off + cc * c..off + (cc + 1) * c];
                    for (a, s) in acc.iter_mut().zip(src) {
                        *a -= u * s;
                    }
                }
            }
            let inv = 1.0 / rv[i];
            for a in acc.iter_mut() {
                *a *= inv;
            }
        }
    }
    // Rows of the keys, symmetrized.
    let mut out = DMatrix::zeros(c, c);
    let mut ro = 0usize;
    for (k, &p) in positions.iter().enumerate() {
        for i in 0..dims[k] {
            let src = &w[(local[p] + i) * c..(local[p] + i + 1) * c];
            for (j, &v) in src.iter().enumerate() {
                out[(ro + i, j)] = v;
            }
        }
        ro += dims[k];
    }
    (&out + out.transpose()) * 0.5
}

/// U_kkᵀ y = b in place for the d x d upper-triangular diagonal block of a row-major panel of
/// width `w` (a lower-triangular solve), with `dp` right-hand sides interleaved in `y` (d x dp).
pub(super) fn solve_diagonal_transposed(values: &[f64], d: usize, w: usize, y: &mut [f64], dp: usize) {
    for i in 0..d {
        let pivot = values[i * w + i];
        for c in 0..dp {
            let mut acc = y[i * dp + c];
            for j in 0..i {
                acc -= values[j * w + i] * y[j * dp + c];
            }
            y[i * dp + c] = acc / pivot;
        }
    }
}
