//! Incremental QR update by Givens rotations (paper III-A/B, eqs. 10-11, Fig. 2 and 3).
//!
//! A new block of measurement rows [w | γ] is appended below [R | d]; Givens rotations
//! Φ = [[cos φ, sin φ], [-sin φ, cos φ]] (eq. 10) zero it out left to right. The rotation for the pair
//! (row k of R, new row i) uses α = r_kk, β = w_k and the numerically stable rule after eq. 10
//! ([`rotation`]); d gets the same rotations. The new rows acquire the sparsity pattern of every
//! block row of R they meet (fill-in, paper IV-A). When they are exhausted, what is left in their
//! right-hand side is the residual e of eq. 8.

use super::solve::copy_small;
use super::{BlockRow, SqrtInformation};

/// (cos φ, sin φ) that zero β against α, by the rule of the paper (after eq. 10):
/// (1, 0) if β = 0; (-α/(β√(1+(α/β)²)), 1/√(1+(α/β)²)) if |β| > |α|; else
/// (1/√(1+(β/α)²), -β/(α√(1+(β/α)²))).
/// Applied as `new_k = c·row_k − s·row_i`, `new_i = s·row_k + c·row_i`.
#[inline]
pub fn rotation(alpha: f64, beta: f64) -> (f64, f64) {
    if beta == 0.0 {
        (1.0, 0.0)
    } else if beta.abs() > alpha.abs() {
        let tau = alpha / beta;
        let s = 1.0 / (1.0 + tau * tau).sqrt();
        (-tau * s, s)
    } else {
        let tau = beta / alpha;
        let c = 1.0 / (1.0 + tau * tau).sqrt();
        (c, -tau * c)
    }
}

#[inline]
fn rotate(a: &mut [f64], b: &mut [f64], c: f64, s: f64) {
    for (x, y) in a.iter_mut().zip(b.iter_mut()) {
        let xa = *x;
        let yb = *y;
        *x = c * xa - s * yb;
        *y = s * xa + c * yb;
    }
}

/// New measurement rows: `rows` scalar rows over the blocks at `positions` (any order; each block is
/// row-major `rows x dim(position)`), with right-hand side `rhs`.
#[derive(Clone, Debug)]
pub struct NewRows<'a> {
    /// Number of scalar rows.
    pub rows: usize,
    /// (position, row-major block) pairs.
    pub blocks: Vec<(usize, &'a [f64])>,
    /// Right-hand side, one per row.
    pub rhs: &'a [f64],
}

/// Reusable buffers for [`SqrtInformation::add_rows`].
#[derive(Default, Debug, Clone)]
pub struct Workspace {
    work: Vec<f64>,
    pending_cols: Vec<usize>,
    pending_offsets: Vec<usize>,
    pending_values: Vec<f64>,
    pending_rhs: Vec<f64>,
    union_cols: Vec<usize>,
    union_offsets: Vec<usize>,
}

impl SqrtInformation {
    /// Eliminate new measurement rows into R and d by Givens rotations; returns the number of
    /// rotations applied (paper Fig. 4 counts these). Positions must exist (see
    /// [`SqrtInformation::push_variable`]).
    pub fn add_rows(&mut self, new: &NewRows<'_>, ws: &mut Workspace) -> usize {
        let r = new.rows;
        if r == 0 {
            return 0;
        }
        // Pending rows as a panel over their sorted blocks, plus the rhs.
        let mut order: Vec<usize> = (0..new.blocks.len()).collect();
        order.sort_by_key(|&i| new.blocks[i].0);
        ws.pending_cols.clear();
        ws.pending_offsets.clear();
        ws.pending_offsets.push(0);
        for &i in &order {
            let p = new.blocks[i].0;
            if ws.pending_cols.last() == Some(&p) {
                continue; // merged below
            }
            ws.pending_cols.push(p);
            let last = *ws.pending_offsets.last().unwrap();
            ws.pending_offsets.push(last + self.block_dim(p));
        }
        let mut width = *ws.pending_offsets.last().unwrap();
        ws.pending_values.clear();
        ws.pending_values.resize(r * width, 0.0);
        for &(p, block) in &new.blocks {
            let k = ws.pending_cols.binary_search(&p).unwrap();
            let off = ws.pending_offsets[k];
            let d = ws.pending_offsets[k + 1] - off;
            debug_assert_eq!(block.len(), r * d);
            for i in 0..r {
                for c in 0..d {
                    ws.pending_values[i * width + off + c] += block[i * d + c];
                }
            }
        }
        ws.pending_rhs.clear();
        ws.pending_rhs.extend_from_slice(new.rhs);

        let mut rotations = 0;
        let mut start = 0; // first pending block still to eliminate
        while start < ws.pending_cols.len() {
            let k_pos = ws.pending_cols[start];
            let row = &self.rows_mut()[k_pos];
            let dk = row.dim();
            // Union of R's row pattern and the pending pattern (from `start` on).
            ws.union_cols.clear();
            ws.union_offsets.clear();
            ws.union_offsets.push(0);
            {
                let (a, b) = (&row.cols, &ws.pending_cols[start..]);
                let (mut i, mut j) = (0, 0);
                while i < a.len() || j < b.len() {
                    let (p, d) = if j >= b.len() || (i < a.len() && a[i] < b[j]) {
                        let p = a[i];
                        i += 1;
                        (p, row.offsets[i] - row.offsets[i - 1])
                    } else if i >= a.len() || b[j] < a[i] {
                        let p = b[j];
                        j += 1;
                        (p, ws.pending_offsets[start + j] - ws.pending_offsets[start + j - 1])
                    } else {
                        let p = a[i];
                        i += 1;
                        j += 1;
                        (p, row.offsets[i] - row.offsets[i - 1])
                    };
                    ws.union_cols.push(p);
                    let last = *ws.union_offsets.last().unwrap();
                    ws.union_offsets.push(last + d);
                }
            }
            let uw = *ws.union_offsets.last().unwrap();
            let wcols = uw + 1; // + rhs column
            let nrows = dk + r;
            ws.work.clear();
            ws.work.resize(nrows * wcols, 0.0);
            // Scatter R's row.
            {
                let mut u = 0;
                let w = row.width();
                for (bi, &p) in row.cols.iter().enumerate() {
                    while ws.union_cols[u] != p {
                        u += 1;
                    }
                    let (src, dst, d) = (row.offsets[bi], ws.union_offsets[u], row.offsets[bi + 1] - row.offsets[bi]);
                    for i in 0..dk {
                        copy_small(&mut ws.work[i * wcols + dst..i * wcols + dst + d], &row.values[i * w + src..i * w + src + d]);
                    }
                }
                for i in 0..dk {
                    ws.work[i * wcols + uw] = row.rhs[i];
                }
            }
            // Scatter the pending rows.
            {
                let mut u = 0;
                for bi in start..ws.pending_cols.len() {
                    let p = ws.pending_cols[bi];
                    while ws.union_cols[u] != p {
                        u += 1;
                    }
                    let (src, dst) = (ws.pending_offsets[bi], ws.union_offsets[u]);
                    let d = ws.pending_offsets[bi + 1] - src;
                    for i in 0..r {
                        let to = (dk + i) * wcols + dst;
                        let from = i * width + src;
                        copy_small(&mut ws.work[to..to + d], &ws.pending_values[from..from + d]);
                    }
                }
                for i in 0..r {
                    ws.work[(dk + i) * wcols + uw] = ws.pending_rhs[i];
                }
            }
            // Givens: zero the pending rows' entries in the diagonal block's columns.
            for c in 0..dk {
                for i in 0..r {
                    let beta = ws.work[(dk + i) * wcols + c];
                    if beta == 0.0 {
                        continue;
                    }
                    let alpha = ws.work[c * wcols + c];
                    let (cs, sn) = rotation(alpha, beta);
                    let (top, bottom) = ws.work.split_at_mut((dk + i) * wcols);
                    rotate(&mut top[c * wcols + c..(c + 1) * wcols], &mut bottom[c..wcols], cs, sn);
                    bottom[c] = 0.0;
                    rotations += 1;
                }
            }
            // Write R's row back with the union pattern.
            let row = &mut self.rows_mut()[k_pos];
            row.cols.clear();
            row.cols.extend_from_slice(&ws.union_cols);
            row.offsets.clear();
            row.offsets.extend_from_slice(&ws.union_offsets);
            row.values.clear();
            row.values.reserve(dk * uw);
            for i in 0..dk {
                row.values.extend_from_slice(&ws.work[i * wcols..i * wcols + uw]);
                row.rhs[i] = ws.work[i * wcols + uw];
            }
            // The pending rows continue over the union pattern minus this block.
            let d0 = ws.union_offsets[1];
            ws.pending_cols.clear();
            ws.pending_cols.extend_from_slice(&ws.union_cols[1..]);
            ws.pending_offsets.clear();
            ws.pending_offsets.extend(ws.union_offsets[1..].iter().map(|o| o - d0));
            width = uw - d0;
            ws.pending_values.clear();
            for i in 0..r {
                let base = (dk + i) * wcols;
                ws.pending_values.extend_from_slice(&ws.work[base + d0..base + uw]);
                ws.pending_rhs[i] = ws.work[base + uw];
            }
            start = 0;
        }
        let r2: f64 = ws.pending_rhs.iter().map(|v| v * v).sum();
        self.add_residual(r2);
        rotations
    }
}

impl BlockRow {
    /// Entry (i, j) of the diagonal block.
    pub fn diag(&self, i: usize, j: usize) -> f64 {
        self.values[i * self.width() + j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_zeroes_beta_and_is_orthonormal() {
        for &(a, b) in &[(1.0, 2.0), (-3.0, 0.5), (0.0, 1.0), (2.0, 0.0), (1e-300, 1e300), (-1.0, -1.0)] {
            let (c, s) = rotation(a, b);
            assert!((c * c + s * s - 1.0).abs() < 1e-15);
            assert!((s * a + c * b).abs() <= 1e-15 * (a.abs() + b.abs()), "{a} {b}");
        }
    }
}
