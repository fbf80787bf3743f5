//! The triangular solve with the block-row R (paper eq. 9).
//!
//! Back-substitution Rθ = d runs block row by block row from the bottom:
//! θ_K = R_KK⁻¹ (d_K - Σ_{J>K} R_KJ θ_J).

use super::SqrtInformation;
use std::ops::Range;

/// How many rows ahead a back-substitution of consecutive rows prefetches
/// ([`SqrtInformation::prefetch_row`]). Victoria Park's final R (2.5 MB with its index), each
/// solve after a 64 MB buffer was written (R in DRAM), one process alternating the settings, best
/// of 290 solves: 421-474 µs prefetching the next row, 326 µs 4 rows ahead, 274-297 µs 8 ahead.
/// With R in the L3 or hot, every setting took the same time (140 and 166 µs). The whole run with
/// a process streaming through 64 MB on the other core: solve phase 0.476 → 0.450 s.
const PREFETCH_ROWS_AHEAD: usize = 8;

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

/// A raw view of θ for the back-substitution kernels (reads through R's θ index, writes of the
/// row being solved).
#[derive(Clone, Copy)]
pub(super) struct ThetaView {
    ptr: *mut f64,
    len: usize,
}

impl ThetaView {
    pub(super) fn new(theta: &mut [f64]) -> ThetaView {
        ThetaView { ptr: theta.as_mut_ptr(), len: theta.len() }
    }
    /// A view that is only read through (the products with R).
    fn reading(v: &[f64]) -> ThetaView {
        ThetaView { ptr: v.as_ptr() as *mut f64, len: v.len() }
    }
    #[inline(always)]
    pub(super) unsafe fn get(&self, i: usize) -> f64 {
        // Checked in release too: R's rows are public data, a malformed one must not read out of bounds.
        assert!(i < self.len, "θ index {i} out of bounds ({})", self.len);
        *self.ptr.add(i)
    }
    /// θ[start..start + len].
    ///
    /// # Safety
    /// No write to those entries while the slice lives.
    #[inline(always)]
    pub(super) unsafe fn slice(&self, start: usize, len: usize) -> &[f64] {
        assert!(start + len <= self.len, "θ range {start}..{} out of bounds ({})", start + len, self.len);
        std::slice::from_raw_parts(self.ptr.add(start), len)
    }
    #[inline(always)]
    unsafe fn set(&self, i: usize, v: f64) {
        assert!(i < self.len, "θ index {i} out of bounds ({})", self.len);
        *self.ptr.add(i) = v;
    }
}

/// Relative size below which a pivot counts as zero.
pub(crate) const PIVOT_TOLERANCE: f64 = 1e-12;

impl SqrtInformation {
    /// Solve Rθ = d by back-substitution into `theta` (length n, scalar position order).
    /// Returns the first singular pivot met instead of dividing by it. Panics if `theta` does not
    /// have length n (as do the other back-substitutions).
    pub fn back_substitute(&self, theta: &mut [f64]) -> Result<(), SingularPivot> {
        self.back_substitute_checked(theta, None)
    }

    /// Back-substitution that also refuses pivots negligible against a scale: with
    /// `Some((scale_squared, tolerance))`, a pivot with r_ii² ≤ tolerance² · scale_squared[i] (e.g. the
    /// squared column norms of A) is reported as singular. The check is fused into the solve.
    pub(crate) fn back_substitute_checked(&self, theta: &mut [f64], scale: Option<(&[f64], f64)>) -> Result<(), SingularPivot> {
        self.back_substitute_from(theta, 0, scale)
    }

    /// Back-substitution of the block rows at positions `first..len()` only, in place: θ of the
    /// positions before `first` is neither read nor written. R is upper triangular, so these rows
    /// involve θ of their own positions and later ones only, and θ of the suffix is the solution of
    /// the suffix's own triangular system R_SS θ_S = d_S. Pivot checks as in
    /// [`SqrtInformation::back_substitute_checked`].
    pub(crate) fn back_substitute_from(&self, theta: &mut [f64], first: usize, scale: Option<(&[f64], f64)>) -> Result<(), SingularPivot> {
        // (checked in release too: the kernels read θ through R's index without bounds checks)
        assert_eq!(theta.len(), self.dim(), "θ must have one entry per scalar column of R");
        let view = ThetaView::new(theta);
        // SAFETY: one thread; θ has R's dimension.
        unsafe { self.solve_rows(first.min(self.len())..self.len(), view, scale, None) }
    }

    /// Solve the block rows `rows` from the last down ([`SqrtInformation::solve_row`] for each),
    /// with the AVX2 + FMA build of the kernel when the CPU has it (see `simd`). The pivots of
    /// every row are checked, or with `Some(unchecked)` only those of the rows flagged there (the
    /// others passed the check and have not changed since: see `ChangeTracking`).
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_row`], for every row in turn; `unchecked` has R's length.
    pub(super) unsafe fn solve_rows(&self, rows: Range<usize>, view: ThetaView, scale: Option<(&[f64], f64)>, unchecked: Option<&[bool]>) -> Result<(), SingularPivot> {
        #[cfg(target_arch = "x86_64")]
        if super::simd::has_avx2_fma() {
            return self.solve_rows_avx2(rows, view, scale, unchecked);
        }
        self.solve_rows_generic(rows, view, scale, unchecked)
    }

    /// Back-substitution of every row with the AVX2 build (`avx2`) or the portable one (tests).
    #[cfg(test)]
    pub(super) fn back_substitute_with(&self, theta: &mut [f64], avx2: bool) -> Result<(), SingularPivot> {
        assert_eq!(theta.len(), self.dim());
        let view = ThetaView::new(theta);
        let rows = 0..self.len();
        // SAFETY: one thread; the AVX2 build only when the CPU has it.
        unsafe {
            #[cfg(target_arch = "x86_64")]
            if avx2 && super::simd::has_avx2_fma() {
                return self.solve_rows_avx2(rows, view, None, None);
            }
            let _ = avx2;
            self.solve_rows_generic(rows, view, None, None)
        }
    }

    /// [`SqrtInformation::solve_rows`] compiled for AVX2 + FMA.
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_rows`], and the CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn solve_rows_avx2(&self, rows: Range<usize>, view: ThetaView, scale: Option<(&[f64], f64)>, unchecked: Option<&[bool]>) -> Result<(), SingularPivot> {
        self.solve_rows_generic(rows, view, scale, unchecked)
    }

    /// The portable build of [`SqrtInformation::solve_rows`].
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_rows`].
    #[inline(always)]
    unsafe fn solve_rows_generic(&self, rows: Range<usize>, view: ThetaView, scale: Option<(&[f64], f64)>, unchecked: Option<&[bool]>) -> Result<(), SingularPivot> {
        let mut gathered = Vec::new();
        let unchecked = unchecked.map(|flags| &flags[..self.len()]);
        // The rows live in separate allocations: ask for the panel, rhs and θ index of the row
        // PREFETCH_ROWS_AHEAD below while this one is solved (the first ones all at once).
        for k in rows.clone().rev().skip(1).take(PREFETCH_ROWS_AHEAD - 1) {
            self.prefetch_row(k);
        }
        for k in rows.clone().rev() {
            if k >= rows.start + PREFETCH_ROWS_AHEAD {
                self.prefetch_row(k - PREFETCH_ROWS_AHEAD);
            }
            let check = unchecked.is_none_or(|flags| flags[k]);
            self.solve_row(k, view, &mut gathered, scale, check)?;
        }
        Ok(())
    }


    /// y = R v with the back-substitution's kernels: per block row, the diagonal block's upper
    /// triangle, then the blocks to the right through R's θ index (the common dimensions 2, 3 and
    /// 6 in one pass over the row). Rows without a current index, or of other dimensions, return
    /// `false` in `done` and are left to the caller.
    pub(super) fn multiply_indexed(&self, v: &[f64], y: &mut [f64], done: &mut [bool]) {
        assert!(v.len() == self.dim() && y.len() == self.dim() && done.len() == self.len());
        #[cfg(target_arch = "x86_64")]
        if super::simd::has_avx2_fma() {
            // SAFETY: the CPU has AVX2 and FMA; the lengths are checked above.
            unsafe { self.multiply_indexed_avx2(v, y, done) };
            return;
        }
        // SAFETY: the lengths are checked above.
        unsafe { self.multiply_indexed_generic(v, y, done) }
    }

    /// [`SqrtInformation::multiply_indexed`] compiled for AVX2 + FMA.
    ///
    /// # Safety
    /// As [`SqrtInformation::multiply_indexed_generic`], and the CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn multiply_indexed_avx2(&self, v: &[f64], y: &mut [f64], done: &mut [bool]) {
        self.multiply_indexed_generic(v, y, done)
    }

    /// # Safety
    /// `v` and `y` have R's dimension and `done` one entry per block row (the θ index is checked
    /// against R's dimension when it is built).
    #[inline(always)]
    unsafe fn multiply_indexed_generic(&self, v: &[f64], y: &mut [f64], done: &mut [bool]) {
        let view = ThetaView::reading(v);
        let mut off = [0.0f64; 8];
        for k in 0..self.len() {
            let row = self.row(k);
            let d = row.dim();
            let w = if d == 0 { 0 } else { row.values.len() / d };
            match (d, self.theta_index(k)) {
                (2, Some(index)) => indexed_dot::<2>(&row.values, w, d, index, view, &mut off),
                (3, Some(index)) => indexed_dot::<3>(&row.values, w, d, index, view, &mut off),
                (6, Some(index)) => indexed_dot::<6>(&row.values, w, d, index, view, &mut off),
                _ => {
                    done[k] = false;
                    continue;
                }
            }
            let base = self.scalar_offset(k);
            for i in 0..d {
                let r = &row.values[i * w..i * w + d];
                let mut acc = off[i];
                for c in i..d {
                    acc += r[c] * v[base + c];
                }
                y[base + i] = acc;
            }
            done[k] = true;
        }
    }

    /// Solve block row `k` of Rθ = d given θ of every block to its right, checking its pivots
    /// ([`inverse_pivot`]) if `check`, else only dividing by them (a row whose pivots passed the
    /// check and which has not changed since: the fixed-dimension kernel then skips about a
    /// fifth of its instructions).
    ///
    /// # Safety
    /// θ of the blocks in row `k`'s pattern must be final.
    #[inline(always)]
    pub(super) unsafe fn solve_row(&self, k: usize, theta: ThetaView, gathered: &mut Vec<f64>, scale: Option<(&[f64], f64)>, check: bool) -> Result<(), SingularPivot> {
        let row = self.row(k);
        let base = self.scalar_offset(k);
        // The common dimensions with a current θ index: all d rows in one pass, θ read straight
        // through the index (no per-block loop, no gather buffer), then the diagonal block with
        // θ_K in registers (`solve_indexed`: a full back-substitution of Victoria Park's final R
        // 247 → 184 µs, Manhattan's 158 → 119 µs).
        if let Some(index) = self.theta_index(k) {
            match (row.dim(), check) {
                (2, true) => return solve_indexed::<2, true>(k, &row.values, index, &row.rhs, base, theta, scale),
                (3, true) => return solve_indexed::<3, true>(k, &row.values, index, &row.rhs, base, theta, scale),
                (6, true) => return solve_indexed::<6, true>(k, &row.values, index, &row.rhs, base, theta, scale),
                (2, false) => return solve_indexed::<2, false>(k, &row.values, index, &row.rhs, base, theta, scale),
                (3, false) => return solve_indexed::<3, false>(k, &row.values, index, &row.rhs, base, theta, scale),
                (6, false) => return solve_indexed::<6, false>(k, &row.values, index, &row.rhs, base, theta, scale),
                _ => {}
            }
        }
        self.solve_row_gathered(k, base, theta, gathered, scale, check)
    }

    /// [`SqrtInformation::solve_row`] for the other dimensions, or without a current θ index:
    /// the solved θ of the blocks to the right gathered into one contiguous vector, so that each
    /// scalar row is a single dense dot product.
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_row`]; `base` is row `k`'s scalar offset.
    #[inline(never)]
    unsafe fn solve_row_gathered(&self, k: usize, base: usize, theta: ThetaView, gathered: &mut Vec<f64>, scale: Option<(&[f64], f64)>, check: bool) -> Result<(), SingularPivot> {
        let row = self.row(k);
        let d = row.dim();
        let w = row.width();
        let mut off = [0.0f64; 8];
        gathered.clear();
        gathered.resize(w - d, 0.0);
        for (b, &p) in row.cols.iter().enumerate().skip(1) {
            let o = self.scalar_offset(p);
            let (g0, g1) = (row.offsets[b] - d, row.offsets[b + 1] - d);
            for (j, g) in gathered[g0..g1].iter_mut().enumerate() {
                *g = theta.get(o + j);
            }
        }
        for (i, o) in off.iter_mut().enumerate().take(d.min(8)) {
            *o = dot(&row.values[i * w + d..(i + 1) * w], gathered);
        }
        for i in (0..d).rev() {
            let r = &row.values[i * w..(i + 1) * w];
            let inverse = if check { inverse_pivot(k, i, r[i], scale.map(|(squares, tolerance)| (squares[base + i], tolerance)))? } else { 1.0 / r[i] };
            let off_i = if i < 8 { off[i] } else { dot(&r[d..], gathered) };
            let mut acc = row.rhs[i] - off_i;
            for j in (i + 1)..d {
                acc -= r[j] * theta.get(base + j);
            }
            theta.set(base + i, acc * inverse);
        }
        Ok(())
    }
}

/// 1 / `pivot`, the diagonal entry of scalar row `i` of block row `k`, unless it is zero, not
/// finite, or negligible against the scale: with `Some((scale_squared, tolerance))` (the entry of
/// the scale for this scalar row) when r_ii² ≤ tolerance² · scale_squared. Then that singular
/// pivot. The reciprocal does not depend on the solution, so it is off the back-substitution's
/// critical path.
#[inline(always)]
fn inverse_pivot(k: usize, i: usize, pivot: f64, scale: Option<(f64, f64)>) -> Result<f64, SingularPivot> {
    // One test for all three cases: |pivot| (or pivot², against the scale) must exceed the bound,
    // which a zero or NaN pivot does not, and the reciprocal of an infinite pivot is 0. (A
    // squared column norm is a sum of squares, never NaN; with one of +∞ every pivot is
    // negligible, as before.)
    let (value, bound) = match scale {
        Some((square, tolerance)) => (pivot * pivot, tolerance * tolerance * square),
        None => (pivot.abs(), 0.0),
    };
    let inverse = 1.0 / pivot;
    if !(value > bound) | (inverse == 0.0) {
        return Err(SingularPivot { position: k, row: i, pivot });
    }
    Ok(inverse)
}

/// Block row `k` of dimension `D` (panel `values`, θ index `index`, so of width `D +
/// index.len()`) solved for θ_K: off = Σ_J R_KJ θ_J over the blocks to its right
/// ([`indexed_dot`]), then θ_i = (d_i − off_i − Σ_{j>i} r_ij θ_j) / r_ii from the last scalar up,
/// the same operations in the same order as the general loop of
/// [`SqrtInformation::solve_row_gathered`], with θ_K kept in registers (not read back from θ,
/// whose store would delay the next scalar). Pivot checks as there. The bounds are checked once
/// per row (not per scalar), so that the row's bookkeeping stays small beside its products: a
/// Victoria Park block row has about ten scalars right of its diagonal block. Without `CHECK`,
/// 1/r_ii is taken unchecked (same bits for a pivot that passes).
///
/// # Safety
/// As [`indexed_dot`].
#[inline(always)]
unsafe fn solve_indexed<const D: usize, const CHECK: bool>(k: usize, values: &[f64], index: &[u32], rhs: &[f64], base: usize, theta: ThetaView, scale: Option<(&[f64], f64)>) -> Result<(), SingularPivot> {
    let w = D + index.len();
    assert!(D <= 8 && values.len() == D * w && rhs.len() == D && base + D <= theta.len, "block row {k} does not fit its dimension");
    // (one bounds check for the row's entries of the scale)
    let scale = if CHECK { scale.map(|(squares, tolerance)| (&squares[base..base + D], tolerance)) } else { None };
    let mut off = [0.0f64; 8];
    indexed_dot::<D>(values, w, D, index, theta, &mut off);
    let mut x = [0.0f64; D];
    let out = theta.ptr.add(base);
    for i in (0..D).rev() {
        let r = values.as_ptr().add(i * w);
        let inverse = if CHECK { inverse_pivot(k, i, *r.add(i), scale.map(|(squares, tolerance)| (squares[i], tolerance)))? } else { 1.0 / *r.add(i) };
        let mut acc = *rhs.get_unchecked(i) - off[i];
        for j in (i + 1)..D {
            acc -= *r.add(j) * x[j];
        }
        x[i] = acc * inverse;
        // SAFETY: base + D ≤ θ's length (asserted above).
        *out.add(i) = x[i];
    }
    Ok(())
}

/// out[i] = Σ_j panel(i, d + j) · θ[index[j]] for the D rows of a block row, two accumulators each.
///
/// # Safety
/// Every entry of `index` must be below θ's length: the θ index is built from R's own scalar
/// offsets by `fill_theta_index`, which checks that they lie below R's dimension, and the public
/// back-substitutions assert that θ has that length before calling in.
#[inline(always)]
unsafe fn indexed_dot<const D: usize>(values: &[f64], w: usize, d: usize, index: &[u32], theta: ThetaView, out: &mut [f64; 8]) {
    let wo = w - d;
    assert!(index.len() == wo && values.len() >= D * w, "θ index out of date");
    debug_assert!(index.iter().all(|&i| (i as usize) < theta.len));
    let base = values.as_ptr().add(d);
    let idx = index.as_ptr();
    let th = theta.ptr as *const f64;
    let mut acc = [[0.0f64; 2]; D];
    let pairs = wo / 2;
    for c in 0..pairs {
        let j = 2 * c;
        let t0 = *th.add(*idx.add(j) as usize);
        let t1 = *th.add(*idx.add(j + 1) as usize);
        for i in 0..D {
            let r = base.add(i * w + j);
            acc[i][0] += *r * t0;
            acc[i][1] += *r.add(1) * t1;
        }
    }
    for i in 0..D {
        let mut t = acc[i][0] + acc[i][1];
        if wo % 2 == 1 {
            t += *base.add(i * w + wo - 1) * *th.add(*idx.add(wo - 1) as usize);
        }
        out[i] = t;
    }
}

/// Copy a short slice element by element (blocks are 1 to 6 scalars; memcpy calls cost more).
#[inline(always)]
pub(crate) fn copy_small(dst: &mut [f64], src: &[f64]) {
    if dst.len() <= 8 {
        for (d, s) in dst.iter_mut().zip(src) {
            *d = *s;
        }
    } else {
        dst.copy_from_slice(src);
    }
}

/// Dot product with four independent accumulators (vectorizes; the hot loop of back-substitution).
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use nalgebra::{DMatrix, DVector};

    /// A random block upper-triangular R of the given block dimensions (each block (a, b) right of
    /// the diagonal that `allowed` allows present with probability 1/2, diagonals well away from
    /// zero) and a random d.
    fn random_system(rng: &mut Rng, dims: &[usize], allowed: impl Fn(usize, usize) -> bool) -> (DMatrix<f64>, DVector<f64>) {
        let offsets: Vec<usize> = std::iter::once(0).chain(dims.iter().scan(0, |o, &d| { *o += d; Some(*o) })).collect();
        let n = offsets[dims.len()];
        let mut r = DMatrix::zeros(n, n);
        for (a, &da) in dims.iter().enumerate() {
            for b in a..dims.len() {
                if b > a && !(allowed(a, b) && rng.chance(0.5)) {
                    continue;
                }
                for i in 0..da {
                    for j in 0..dims[b] {
                        let (row, col) = (offsets[a] + i, offsets[b] + j);
                        if row == col {
                            r[(row, col)] = rng.uniform(0.5, 2.0) * if rng.chance(0.5) { 1.0 } else { -1.0 };
                        } else if col > row {
                            r[(row, col)] = rng.uniform(-1.0, 1.0);
                        }
                    }
                }
            }
        }
        (r, DVector::from_fn(n, |_, _| rng.uniform(-1.0, 1.0)))
    }

    /// R of `dense` and `d` for both kernels: with its θ index (the fixed-dimension kernel for
    /// dimensions 2, 3 and 6) and without it (the general loop for every row).
    fn both_kernels(dense: &DMatrix<f64>, d: &DVector<f64>, dims: &[usize]) -> [SqrtInformation; 2] {
        let indexed = SqrtInformation::from_dense(dense, d, dims).unwrap();
        assert!(indexed.theta_index(0).is_some());
        let mut plain = indexed.clone();
        plain.theta_index.clear();
        [indexed, plain]
    }

    /// The oracle: scalar back-substitution of the dense triangular system.
    fn dense_solve(r: &DMatrix<f64>, d: &DVector<f64>) -> Vec<f64> {
        let n = d.len();
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|j| r[(i, j)] * x[j]).sum();
            x[i] = (d[i] - s) / r[(i, i)];
        }
        x
    }

    /// Every block dimension 1-6, through the fixed-dimension kernels (2, 3, 6 with a θ index),
    /// the general loop (the others, and every row without the index), portable and AVX2: the
    /// dense oracle's solution to round-off, and the two builds bit for bit.
    #[test]
    fn back_substitution_matches_the_dense_triangular_solve_for_every_block_dimension() {
        let mut rng = Rng::new(7);
        for trial in 0..40 {
            let dims: Vec<usize> = (0..8).map(|_| 1 + rng.below(6)).collect();
            let (dense, d) = random_system(&mut rng, &dims, |_, _| true);
            let expected = dense_solve(&dense, &d);
            for r in &both_kernels(&dense, &d, &dims) {
                let mut portable = vec![0.0; r.dim()];
                let mut avx2 = vec![0.0; r.dim()];
                r.back_substitute_with(&mut portable, false).unwrap();
                r.back_substitute_with(&mut avx2, true).unwrap();
                assert_eq!(portable, avx2, "trial {trial}: the two builds differ");
                let scale = expected.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                for (i, (got, want)) in portable.iter().zip(&expected).enumerate() {
                    assert!((got - want).abs() <= 1e-12 * scale, "trial {trial}, dims {dims:?}, θ[{i}] = {got}, expected {want}");
                }
            }
        }
    }

    /// Where the products with the blocks to the right sum in the same order in both kernels (at
    /// most 3 scalar columns right of the diagonal block: here only the next block, of dimension
    /// 1-3), the fixed-dimension kernel (`solve_indexed`) gives the general loop's bits.
    #[test]
    fn the_fixed_dimension_kernel_gives_the_general_loops_bits() {
        let mut rng = Rng::new(5);
        for trial in 0..40 {
            let dims: Vec<usize> = (0..10).map(|_| [1, 2, 3, 6][rng.below(4)]).collect();
            // only each row's next block, if it has at most 3 scalars
            let (dense, d) = random_system(&mut rng, &dims, |a, b| b == a + 1 && dims[b] <= 3);
            let [indexed, plain] = both_kernels(&dense, &d, &dims);
            let (mut fixed, mut general) = (vec![0.0; indexed.dim()], vec![0.0; indexed.dim()]);
            indexed.back_substitute(&mut fixed).unwrap();
            plain.back_substitute(&mut general).unwrap();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fixed), bits(&general), "trial {trial}, dims {dims:?}");
        }
    }

    /// A pivot negligible against its column's scale, or not finite, in a block of each dimension
    /// is reported where it is, by both kernels.
    #[test]
    fn a_negligible_or_non_finite_pivot_is_reported_by_both_kernels() {
        let mut rng = Rng::new(13);
        for dim in [2, 3, 6] {
            for (bad, row) in [1e-14, f64::NAN, f64::INFINITY].into_iter().flat_map(|bad| (0..dim).map(move |row| (bad, row))) {
                let dims = [2, dim, 3];
                let (dense, d) = random_system(&mut rng, &dims, |_, _| true);
                let scale = vec![1.0; dims.iter().sum()];
                let mut kernels = both_kernels(&dense, &d, &dims);
                for r in &mut kernels {
                    // (set here: from_dense refuses non-finite entries)
                    let w = r.rows[1].width();
                    r.rows[1].values[row * w + row] = bad;
                }
                for r in &kernels {
                    let mut theta = vec![0.0; r.dim()];
                    let pivot = r.back_substitute_checked(&mut theta, Some((&scale, 1e-12))).unwrap_err();
                    assert_eq!((pivot.position, pivot.row), (1, row), "dimension {dim}, pivot {bad}");
                    assert_eq!(pivot.pivot.to_bits(), bad.to_bits());
                }
            }
        }
    }

    /// A zero pivot in any scalar row of a block of each dimension is reported at its block row
    /// and scalar row, with and without the θ index.
    #[test]
    fn a_zero_pivot_is_reported_at_its_block_and_scalar_row() {
        let mut rng = Rng::new(11);
        for dim in 1..=6 {
            for zero in 0..dim {
                let dims = [3, dim, 2];
                let (mut dense, d) = random_system(&mut rng, &dims, |_, _| true);
                dense[(3 + zero, 3 + zero)] = 0.0;
                for r in &both_kernels(&dense, &d, &dims) {
                    let mut theta = vec![0.0; r.dim()];
                    let pivot = r.back_substitute(&mut theta).unwrap_err();
                    assert_eq!((pivot.position, pivot.row, pivot.pivot), (1, zero, 0.0), "dimension {dim}");
                }
            }
        }
    }
}
