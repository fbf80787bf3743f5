//! The triangular solve with the block-row R (paper eq. 9).
//!
//! Back-substitution Rθ = d runs block row by block row from the bottom:
//! θ_K = R_KK⁻¹ (d_K - Σ_{J>K} R_KJ θ_J).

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
        // SAFETY: one thread, rows in descending order; θ has R's dimension.
        unsafe { self.solve_rows((first.min(self.len())..self.len()).rev(), view, scale) }
    }

    /// Solve the given block rows in order ([`SqrtInformation::solve_row`] for each), with the
    /// AVX2 + FMA build of the kernel when the CPU has it (see `simd`).
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_row`], for every row in turn.
    pub(super) unsafe fn solve_rows(&self, rows: impl Iterator<Item = usize>, view: ThetaView, scale: Option<(&[f64], f64)>) -> Result<(), SingularPivot> {
        #[cfg(target_arch = "x86_64")]
        if super::simd::has_avx2_fma() {
            return self.solve_rows_avx2(rows, view, scale);
        }
        self.solve_rows_generic(rows, view, scale)
    }

    /// Back-substitution of every row with the AVX2 build (`avx2`) or the portable one (tests).
    #[cfg(test)]
    pub(super) fn back_substitute_with(&self, theta: &mut [f64], avx2: bool) -> Result<(), SingularPivot> {
        assert_eq!(theta.len(), self.dim());
        let view = ThetaView::new(theta);
        let rows = (0..self.len()).rev();
        // SAFETY: one thread, rows in descending order; the AVX2 build only when the CPU has it.
        unsafe {
            #[cfg(target_arch = "x86_64")]
            if avx2 && super::simd::has_avx2_fma() {
                return self.solve_rows_avx2(rows, view, None);
            }
            let _ = avx2;
            self.solve_rows_generic(rows, view, None)
        }
    }

    /// [`SqrtInformation::solve_rows`] compiled for AVX2 + FMA.
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_rows`], and the CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn solve_rows_avx2(&self, rows: impl Iterator<Item = usize>, view: ThetaView, scale: Option<(&[f64], f64)>) -> Result<(), SingularPivot> {
        self.solve_rows_generic(rows, view, scale)
    }

    /// The portable build of [`SqrtInformation::solve_rows`].
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_rows`].
    #[inline(always)]
    unsafe fn solve_rows_generic(&self, rows: impl Iterator<Item = usize>, view: ThetaView, scale: Option<(&[f64], f64)>) -> Result<(), SingularPivot> {
        let mut gathered = Vec::new();
        let mut rows = rows.peekable();
        while let Some(k) = rows.next() {
            // The rows live in separate allocations: ask for the next row's panel, rhs and θ index
            // while this one is solved (they are usually not in L1).
            if let Some(&next) = rows.peek() {
                self.prefetch_row(next);
            }
            self.solve_row(k, view, &mut gathered, scale)?;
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

    /// Solve block row `k` of Rθ = d given θ of every block to its right.
    ///
    /// # Safety
    /// θ of the blocks in row `k`'s pattern must be final.
    #[inline(always)]
    pub(super) unsafe fn solve_row(&self, k: usize, theta: ThetaView, gathered: &mut Vec<f64>, scale: Option<(&[f64], f64)>) -> Result<(), SingularPivot> {
        let row = self.row(k);
        let d = row.dim();
        // the width from the panel's length: `row.width()` would read `offsets`, one more
        // allocation to fetch per row
        let w = if d == 0 { 0 } else { row.values.len() / d };
        let base = self.scalar_offset(k);
        let mut off = [0.0f64; 8];
        match (d, self.theta_index(k)) {
            // The common dimensions with a current θ index: all d rows in one pass, θ read straight
            // through the index (no per-block loop, no gather buffer).
            (2, Some(index)) => indexed_dot::<2>(&row.values, w, d, index, theta, &mut off),
            (3, Some(index)) => indexed_dot::<3>(&row.values, w, d, index, theta, &mut off),
            (6, Some(index)) => indexed_dot::<6>(&row.values, w, d, index, theta, &mut off),
            _ => {
                // Gather the solved θ of the blocks to the right into one contiguous vector, so that
                // each scalar row is a single dense dot product.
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
            }
        }
        for i in (0..d).rev() {
            let r = &row.values[i * w..(i + 1) * w];
            let pivot = r[i];
            let negligible = match scale {
                Some((squares, tolerance)) => pivot * pivot <= tolerance * tolerance * squares[base + i],
                None => false,
            };
            if pivot == 0.0 || !pivot.is_finite() || negligible {
                return Err(SingularPivot { position: k, row: i, pivot });
            }
            // The reciprocal does not depend on the solution, so it is off the critical path.
            let inverse_pivot = 1.0 / pivot;
            let off_i = if i < 8 { off[i] } else { dot(&r[d..], gathered) };
            let mut acc = row.rhs[i] - off_i;
            for j in (i + 1)..d {
                acc -= r[j] * theta.get(base + j);
            }
            theta.set(base + i, acc * inverse_pivot);
        }
        Ok(())
    }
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
