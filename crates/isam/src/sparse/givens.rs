//! Incremental QR update by Givens rotations (paper III-A/B, eqs. 10-11, Fig. 2 and 3).
//!
//! A new block of measurement rows [w | γ] is appended below [R | d]; Givens rotations
//! Φ = [[cos φ, sin φ], [-sin φ, cos φ]] (eq. 10) zero it out left to right. The rotation for the pair
//! (row k of R, new row i) uses α = r_kk, β = w_k and the numerically stable rule after eq. 10
//! ([`rotation`]); d gets the same rotations. The new rows acquire the sparsity pattern of every
//! block row of R they meet (fill-in, paper IV-A). When they are exhausted, what is left in their
//! right-hand side is the residual e of eq. 8.
//!
//! Beyond the paper, the m rotations that zero one column of the new rows (one per new row with a
//! nonzero there) are done at once by the Householder reflection that maps the same column onto
//! R's diagonal ([`reflect_column`]): an orthogonal transformation like their product, so [R | d]
//! comes out the same up to rounding and the signs of its rows, at about half the multiplications
//! (sphere400's update phase 21% faster, Manhattan's 13%, `bench/results.md`). Entries too large
//! or too small to square take the paper's rotations. The count of rotations reported (Fig. 4) is
//! the count of entries zeroed, as the paper's rotations would zero them.
//!
//! Also beyond the paper, the factors of one step are eliminated together
//! ([`SqrtInformation::add_rows_stacked`]): the rows of a factor join the pending rows of another
//! when those reach the factor's first position, so the rows of R below it, on the shared part of
//! their paths to the root of the elimination tree, are rotated into once (city trees' update
//! phase 27% faster, `bench/results.md`, session 20). The order in which rows are eliminated does
//! not change RᵀR = AᵀA, only the rounding.

use super::runs::runs;
use super::solve::copy_small;
use super::{BlockRow, LinearizedRows, SqrtInformation};

/// (cos φ, sin φ) that zero β against α, by the rule of the paper (after eq. 10):
/// (1, 0) if β = 0; (-α/(β√(1+(α/β)²)), 1/√(1+(α/β)²)) if |β| > |α|; else
/// (1/√(1+(β/α)²), -β/(α√(1+(β/α)²))).
/// Applied as `new_k = c·row_k − s·row_i`, `new_i = s·row_k + c·row_i`.
#[inline]
pub(crate) fn rotation(alpha: f64, beta: f64) -> (f64, f64) {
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

/// Magnitudes whose squares (and sums of a few dozen squares) are normal doubles: the range in
/// which [`reflect_column`] may square the entries.
const SQUARE_SAFE: std::ops::RangeInclusive<f64> = 1e-140..=1e140;

/// The largest number of pending rows, 1 to this, one reflection takes with a kernel of fixed
/// size; more take the loop of any size, except 9 and 12 (several factors of 3 rows stacked).
const FIXED_REFLECTIONS: usize = 6;

/// Zero one column of the pending rows against R's diagonal entry at once (beyond the paper: a
/// block of new rows eliminated against a panel). `head` is R's scalar row from the pivot column
/// on, `head_rhs` its entry of d; the pending rows `active` (rows of `pending` with stride
/// `stride`, nonzero at column `at`, with their entries of `pending_rhs`) are taken from column
/// `at` on, over `head.len()` columns. The pivot column x = [α; β_1 … β_m] is reflected onto
/// [η; 0 … 0] by the Householder reflection H = I − τ v vᵀ, v = [1; β/(α − η)], τ = (η − α)/η,
/// η = −sign(α) ‖x‖ (the sign that keeps α − η from cancelling), and H is applied to the rest of
/// the columns and to d. H is orthogonal, as the paper's m Givens rotations of this column
/// (eq. 10) are, and [R | d] stays the same up to rounding and the sign of the row (QR is unique
/// up to the signs of R's rows): RᵀR and Rᵀd are those the rotations would give. Per entry of
/// the other columns it costs 2m + 1 multiplications (m rotations: 4m), and each pending entry is
/// read and written once instead of R's entry m times.
///
/// `v` is a buffer for v's entries after the first (one per active row).
///
/// Returns `false`, and changes nothing, when an entry of the pivot column is outside
/// [`SQUARE_SAFE`] or not finite: the caller then rotates by the paper's rule, which never squares
/// an entry.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn reflect_column(head: &mut [f64], head_rhs: &mut f64, pending: &mut [f64], pending_rhs: &mut [f64], active: &[usize], stride: usize, at: usize, v: &mut Vec<f64>) -> bool {
    let len = head.len();
    assert!(at + len <= stride, "a pending row of {len} entries from column {at} does not fit the stride {stride}");
    let alpha = head[0];
    let mut safe = alpha == 0.0 || SQUARE_SAFE.contains(&alpha.abs());
    let mut squares = alpha * alpha;
    for &i in active {
        assert!(i * stride + at + len <= pending.len() && i < pending_rhs.len(), "pending row {i} out of range");
        let beta = pending[i * stride + at];
        safe &= SQUARE_SAFE.contains(&beta.abs());
        squares += beta * beta;
    }
    if !safe {
        return false;
    }
    let norm = squares.sqrt();
    let eta = if alpha >= 0.0 { -norm } else { norm };
    let tau = (eta - alpha) / eta;
    let scale = 1.0 / (alpha - eta);
    head[0] = eta;
    v.clear();
    v.extend(active.iter().map(|&i| pending[i * stride + at] * scale));
    let base = pending.as_mut_ptr();
    // SAFETY: every active row's entries at..at + len lie inside `pending` (asserted above); the
    // rows are distinct (`active` ascends) and at + len ≤ stride (asserted), so their ranges do
    // not overlap each other, nor `head` (another slice).
    unsafe {
        match active.len() {
            1 => reflect_fixed::<1>(head, base, active, stride, at, v, tau),
            2 => reflect_fixed::<2>(head, base, active, stride, at, v, tau),
            3 => reflect_fixed::<3>(head, base, active, stride, at, v, tau),
            4 => reflect_fixed::<4>(head, base, active, stride, at, v, tau),
            5 => reflect_fixed::<5>(head, base, active, stride, at, v, tau),
            FIXED_REFLECTIONS => reflect_fixed::<FIXED_REFLECTIONS>(head, base, active, stride, at, v, tau),
            // two and four factors of three rows stacked (2D loop closures of one step)
            9 => reflect_fixed::<9>(head, base, active, stride, at, v, tau),
            12 => reflect_fixed::<12>(head, base, active, stride, at, v, tau),
            _ => reflect_any(head, base, active, stride, at, v, tau),
        }
    }
    // d's entries, as one more column
    let mut w = *head_rhs;
    for (&i, &vi) in active.iter().zip(v.iter()) {
        w += vi * pending_rhs[i];
    }
    let tw = tau * w;
    *head_rhs -= tw;
    for (&i, &vi) in active.iter().zip(v.iter()) {
        pending_rhs[i] -= vi * tw;
        pending[i * stride + at] = 0.0;
    }
    true
}

/// The columns 1.. of [`reflect_column`] for `M` pending rows, four columns at a time: each
/// entry of R's row and of the pending rows is loaded and stored once.
///
/// # Safety
/// As in [`reflect_column`]: `active` has `M` distinct rows whose entries `at..at + head.len()`
/// lie in the allocation `base` points into, and `v` an entry per row. The pivot column (`at`) is
/// not read or written.
#[inline(always)]
unsafe fn reflect_fixed<const M: usize>(head: &mut [f64], base: *mut f64, active: &[usize], stride: usize, at: usize, v: &[f64], tau: f64) {
    let len = head.len();
    let rows: [*mut f64; M] = std::array::from_fn(|m| base.add(active[m] * stride + at));
    let v: [f64; M] = std::array::from_fn(|m| v[m]);
    let tv: [f64; M] = std::array::from_fn(|m| tau * v[m]);
    let h = head.as_mut_ptr();
    let mut j = 1;
    while j + 4 <= len {
        let mut w = [*h.add(j), *h.add(j + 1), *h.add(j + 2), *h.add(j + 3)];
        for m in 0..M {
            for (l, w) in w.iter_mut().enumerate() {
                *w += v[m] * *rows[m].add(j + l);
            }
        }
        for (l, w) in w.iter().enumerate() {
            *h.add(j + l) -= tau * w;
        }
        for m in 0..M {
            for (l, w) in w.iter().enumerate() {
                *rows[m].add(j + l) -= tv[m] * w;
            }
        }
        j += 4;
    }
    while j < len {
        let mut w = *h.add(j);
        for m in 0..M {
            w += v[m] * *rows[m].add(j);
        }
        *h.add(j) -= tau * w;
        for m in 0..M {
            *rows[m].add(j) -= tv[m] * w;
        }
        j += 1;
    }
}

/// [`reflect_fixed`] for any number of pending rows (the stacked rows of several factors), four
/// columns at a time too, then a column at a time.
///
/// # Safety
/// As [`reflect_fixed`].
unsafe fn reflect_any(head: &mut [f64], base: *mut f64, active: &[usize], stride: usize, at: usize, v: &[f64], tau: f64) {
    let len = head.len();
    let h = head.as_mut_ptr();
    let mut j = 1;
    while j + 4 <= len {
        let mut w = [*h.add(j), *h.add(j + 1), *h.add(j + 2), *h.add(j + 3)];
        for (&i, &vi) in active.iter().zip(v) {
            let row = base.add(i * stride + at + j);
            for (l, w) in w.iter_mut().enumerate() {
                *w += vi * *row.add(l);
            }
        }
        for (l, w) in w.iter().enumerate() {
            *h.add(j + l) -= tau * w;
        }
        for (&i, &vi) in active.iter().zip(v) {
            let row = base.add(i * stride + at + j);
            let tv = tau * vi;
            for (l, w) in w.iter().enumerate() {
                *row.add(l) -= tv * w;
            }
        }
        j += 4;
    }
    for j in j..len {
        let mut w = head[j];
        for (&i, &vi) in active.iter().zip(v) {
            w += vi * *base.add(i * stride + at + j);
        }
        head[j] -= tau * w;
        for (&i, &vi) in active.iter().zip(v) {
            *base.add(i * stride + at + j) -= tau * vi * w;
        }
    }
}

#[inline(always)]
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
pub(crate) struct NewRows<'a> {
    /// Number of scalar rows.
    pub(crate) rows: usize,
    /// (position, row-major block) pairs.
    pub(crate) blocks: Vec<(usize, &'a [f64])>,
    /// Right-hand side, one per row.
    pub(crate) rhs: &'a [f64],
}

/// Reusable buffers of the Givens updates ([`SqrtInformation::add_linearized_rows`]): keep one per
/// R, so that the updates of successive factors do not allocate.
#[derive(Default, Debug, Clone)]
pub struct Workspace {
    /// Pending rows: row-major with stride `stride`, columns from `column_offset` on.
    pending: Vec<f64>,
    /// The buffer the pending rows are re-laid into when their pattern changes.
    spare: Vec<f64>,
    pending_rhs: Vec<f64>,
    pending_cols: Vec<usize>,
    /// Scalar offsets of `pending_cols` relative to the first pending column.
    pending_offsets: Vec<usize>,
    union_cols: Vec<usize>,
    union_offsets: Vec<usize>,
    relayout: Vec<f64>,
    /// The copy plan of the current re-layout ([`spans`]).
    spans: Vec<(usize, usize, usize)>,
    /// The block rows of R the last update changed (rotated into), in the order met: once per
    /// pass that met them (a stacked update's separate passes may meet a row twice).
    touched: Vec<usize>,
    /// The blocks a row's pattern gains in the current fill-in.
    added: Vec<usize>,
    /// The pending rows with a nonzero in the column being eliminated.
    active: Vec<usize>,
    /// The reflection of that column ([`reflect_column`]): v's entry per active row.
    reflector: Vec<f64>,
    /// The factors of a stacked update not started yet: (first position, index), ascending.
    unstarted: Vec<(usize, usize)>,
    /// The sorted block pattern of a factor being stacked onto the pending rows.
    stack_cols: Vec<usize>,
    /// The scalar offsets of `stack_cols` (from 0, the last entry the width).
    stack_offsets: Vec<usize>,
}

impl Workspace {
    /// The block rows of R (positions) that the last [`SqrtInformation::add_linearized_rows`]
    /// changed: the rows whose θ a changed-only back-substitution must recompute.
    pub(crate) fn touched(&self) -> &[usize] {
        &self.touched
    }
}

/// [`merge_patterns`] of a row of R (`row_cols`, `row_offsets`) and the pending rows' pattern,
/// with a shortcut for the common case: past the first row of a pass, the pending pattern is the
/// previous row's (its blocks after the first), which this row, its parent, holds, except for the
/// newest variables right of this row's last block (fill-in at the end of the ordering). When
/// every pending block up to the row's last one is the row's, the union is the row's pattern
/// followed by the pending blocks right of it, copied without a merge.
fn union_of_patterns(row_cols: &[usize], row_offsets: &[usize], pending_cols: &[usize], pending_offsets: &[usize], cols: &mut Vec<usize>, offsets: &mut Vec<usize>) {
    let last = row_cols.last().copied().unwrap_or(0);
    let inside = pending_cols.partition_point(|&p| p <= last);
    if !row_cols.is_empty() && is_subset(&pending_cols[..inside], row_cols) {
        cols.clear();
        cols.extend_from_slice(row_cols);
        cols.extend_from_slice(&pending_cols[inside..]);
        offsets.clear();
        offsets.extend_from_slice(row_offsets);
        let (width, base) = (row_offsets[row_offsets.len() - 1], pending_offsets[inside]);
        offsets.extend(pending_offsets[inside + 1..].iter().map(|&o| width + o - base));
    } else {
        merge_patterns(row_cols, row_offsets, pending_cols, pending_offsets, cols, offsets);
    }
}

/// Whether every block of the ascending pattern `part` is in the ascending pattern `whole`.
#[inline]
pub(super) fn is_subset(part: &[usize], whole: &[usize]) -> bool {
    let mut u = 0;
    for &p in part {
        while u < whole.len() && whole[u] < p {
            u += 1;
        }
        if u == whole.len() || whole[u] != p {
            return false;
        }
        u += 1;
    }
    true
}

/// Merge two ascending block patterns with their scalar offsets into `cols`/`offsets`.
fn merge_patterns(a_cols: &[usize], a_offsets: &[usize], b_cols: &[usize], b_offsets: &[usize], cols: &mut Vec<usize>, offsets: &mut Vec<usize>) {
    cols.clear();
    offsets.clear();
    offsets.push(0);
    let (mut i, mut j) = (0, 0);
    while i < a_cols.len() || j < b_cols.len() {
        let take_a = j >= b_cols.len() || (i < a_cols.len() && a_cols[i] <= b_cols[j]);
        let (p, d) = if take_a {
            let p = a_cols[i];
            let d = a_offsets[i + 1] - a_offsets[i];
            if j < b_cols.len() && b_cols[j] == p {
                j += 1;
            }
            i += 1;
            (p, d)
        } else {
            let p = b_cols[j];
            j += 1;
            (p, b_offsets[j] - b_offsets[j - 1])
        };
        cols.push(p);
        let last = *offsets.last().unwrap_or(&0);
        offsets.push(last + d);
    }
}

/// How to copy a row laid out by (`from_cols`, `from_offsets`) into the layout (`to_cols`,
/// `to_offsets`), whose pattern contains the source's: spans (source start, destination start,
/// length) of consecutive blocks that stay consecutive, found once per block row and then applied
/// to each of its scalar rows by [`copy_spans_zeroing`].
fn spans(from_cols: &[usize], from_offsets: &[usize], to_cols: &[usize], to_offsets: &[usize], out: &mut Vec<(usize, usize, usize)>) {
    out.clear();
    out.extend(runs(from_cols, from_offsets, 0, to_cols, to_offsets).map(|(s0, s1, d0)| (s0, d0, s1 - s0)));
}

/// Copy `src` into `dst` by [`spans`] (ascending, as [`spans`] gives them) and zero the other
/// entries of `dst`: every entry is written once, so `dst` need not be zeroed first.
#[inline]
fn copy_spans_zeroing(src: &[f64], dst: &mut [f64], spans: &[(usize, usize, usize)]) {
    let mut at = 0;
    for &(s, d, len) in spans {
        dst[at..d].iter_mut().for_each(|v| *v = 0.0);
        copy_small(&mut dst[d..d + len], &src[s..s + len]);
        at = d + len;
    }
    dst[at..].iter_mut().for_each(|v| *v = 0.0);
}

impl SqrtInformation {
    /// Eliminate new measurement rows into R and d by Givens rotations (module docs: a column's
    /// rotations done as one reflection); returns the number of rotations (paper Fig. 4 counts
    /// these: the entries zeroed). Positions must exist (see [`SqrtInformation::push_variable`]).
    ///
    /// For each block row K met (the smallest position left in the pending rows), R's row takes the
    /// union of its pattern and the pending pattern (fill-in), the pending rows are laid out on that
    /// pattern, and the columns of K's diagonal block are zeroed in place on R's panel and the
    /// pending rows.
    pub(crate) fn add_rows(&mut self, new: &NewRows<'_>, ws: &mut Workspace) -> usize {
        self.add_rows_stacked(std::slice::from_ref(new), ws)
    }

    /// [`SqrtInformation::add_rows`] for several factors at once (one step's), the same R up to
    /// rounding: the factors are taken in the order of their first position, and one whose first
    /// position the pending rows of another reach on their way down R is stacked onto them there
    /// (iSAM's updates eliminate rows in any order, eqs. 10-11), so that the rows of R on the
    /// shared part of their paths are rotated into once, by one reflection per column, instead of
    /// once per factor. A factor whose first position no pending rows reach starts its own pass.
    pub(crate) fn add_rows_stacked(&mut self, factors: &[NewRows<'_>], ws: &mut Workspace) -> usize {
        #[cfg(target_arch = "x86_64")]
        if super::simd::has_avx2_fma() {
            // SAFETY: the CPU has the features.
            return unsafe { self.add_rows_avx2(factors, ws) };
        }
        self.add_rows_generic(factors, ws)
    }

    /// Stack `new`'s rows onto the pending rows of `ws` (`rows` of them, laid out with `stride`
    /// from `column_offset`): the pending pattern becomes the union of both, and the pending rows
    /// are laid out on it from column 0.
    fn stack_pending(&self, new: &NewRows<'_>, ws: &mut Workspace, rows: &mut usize, stride: &mut usize, column_offset: &mut usize) {
        ws.stack_cols.clear();
        ws.stack_cols.extend(new.blocks.iter().map(|b| b.0));
        ws.stack_cols.sort_unstable();
        ws.stack_cols.dedup();
        ws.stack_offsets.clear();
        ws.stack_offsets.push(0);
        for &p in &ws.stack_cols {
            let last = *ws.stack_offsets.last().unwrap_or(&0);
            ws.stack_offsets.push(last + self.block_dim(p));
        }
        merge_patterns(&ws.pending_cols, &ws.pending_offsets, &ws.stack_cols, &ws.stack_offsets, &mut ws.union_cols, &mut ws.union_offsets);
        let uw = *ws.union_offsets.last().unwrap_or(&0);
        let total = *rows + new.rows;
        // (every entry is written below: the buffer is not zeroed first)
        ws.spare.resize(total * uw, 0.0);
        if *rows > 0 {
            spans(&ws.pending_cols, &ws.pending_offsets, &ws.union_cols, &ws.union_offsets, &mut ws.spans);
            let width = *ws.pending_offsets.last().unwrap_or(&0);
            for i in 0..*rows {
                let src = &ws.pending[i * *stride + *column_offset..i * *stride + *column_offset + width];
                copy_spans_zeroing(src, &mut ws.spare[i * uw..(i + 1) * uw], &ws.spans);
            }
        }
        // the new rows, added into zeros below
        ws.spare[*rows * uw..].iter_mut().for_each(|v| *v = 0.0);
        for &(p, block) in &new.blocks {
            let Ok(k) = ws.union_cols.binary_search(&p) else { continue };
            let off = ws.union_offsets[k];
            let d = ws.union_offsets[k + 1] - off;
            for i in 0..new.rows {
                for c in 0..d {
                    ws.spare[(*rows + i) * uw + off + c] += block[i * d + c];
                }
            }
        }
        std::mem::swap(&mut ws.pending, &mut ws.spare);
        std::mem::swap(&mut ws.pending_cols, &mut ws.union_cols);
        std::mem::swap(&mut ws.pending_offsets, &mut ws.union_offsets);
        ws.pending_rhs.extend_from_slice(new.rhs);
        *rows = total;
        *stride = uw;
        *column_offset = 0;
    }

    /// [`SqrtInformation::add_rows_stacked`] compiled for AVX2 + FMA (see `simd`).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn add_rows_avx2(&mut self, factors: &[NewRows<'_>], ws: &mut Workspace) -> usize {
        self.add_rows_generic(factors, ws)
    }

    /// The portable build of [`SqrtInformation::add_rows_stacked`].
    #[inline(always)]
    pub(super) fn add_rows_generic(&mut self, factors: &[NewRows<'_>], ws: &mut Workspace) -> usize {
        ws.touched.clear();
        // rows without blocks (a constant error) go straight to the residual (eq. 8)
        let constant: f64 = factors.iter().filter(|f| f.blocks.is_empty()).flat_map(|f| f.rhs.iter()).map(|v| v * v).sum();
        if constant != 0.0 {
            self.add_residual(constant);
        }
        ws.unstarted.clear();
        ws.unstarted.extend(factors.iter().enumerate().filter(|(_, f)| f.rows > 0).filter_map(|(i, f)| f.blocks.iter().map(|b| b.0).min().map(|p| (p, i))));
        ws.unstarted.sort_unstable();
        let mut rotations = 0;
        // One pass down R per group of stacked factors.
        while !ws.unstarted.is_empty() {
            let (_, first) = ws.unstarted.remove(0);
            ws.pending_cols.clear();
            ws.pending_offsets.clear();
            ws.pending_offsets.push(0);
            ws.pending_rhs.clear();
            let (mut r, mut stride, mut column_offset) = (0, 0, 0);
            self.stack_pending(&factors[first], ws, &mut r, &mut stride, &mut column_offset);
            debug_assert_eq!(column_offset, 0);
            rotations += self.eliminate_pending(factors, ws, r, stride);
        }
        rotations
    }

    /// The pass of [`SqrtInformation::add_rows_generic`] for the pending rows of `ws`, stacking
    /// the unstarted factors whose first position it reaches; returns the rotations.
    #[inline(always)]
    fn eliminate_pending(&mut self, factors: &[NewRows<'_>], ws: &mut Workspace, rows: usize, stride: usize) -> usize {
        let (mut r, mut stride, mut column_offset) = (rows, stride, 0);
        let mut rotations = 0;
        while !ws.pending_cols.is_empty() {
            let k_pos = ws.pending_cols[0];
            // the factors that start here join the pending rows (those that start above and were
            // not reached wait for a pass of their own)
            while let Some(i) = ws.unstarted.iter().position(|&(p, _)| p == k_pos) {
                let (_, f) = ws.unstarted.remove(i);
                self.stack_pending(&factors[f], ws, &mut r, &mut stride, &mut column_offset);
            }
            ws.touched.push(k_pos);
            let mut grown = 0;
            let row = &mut self.rows_mut()[k_pos];
            let dk = row.dim();
            union_of_patterns(&row.cols, &row.offsets, &ws.pending_cols, &ws.pending_offsets, &mut ws.union_cols, &mut ws.union_offsets);
            let uw = *ws.union_offsets.last().unwrap_or(&0);
            // Fill-in: R's row takes the union pattern (`appended_from`: the first new block, when
            // the fill only appends blocks).
            let mut appended_from = None;
            if ws.union_cols.len() != row.cols.len() {
                let w = row.width();
                let old_len = row.cols.len();
                // The common fill: blocks right of the row's last one only (the newest variables,
                // at the end of the ordering). The scalar rows then keep their columns and only
                // move apart, in place; otherwise they are re-laid by spans into a new panel.
                // (the union holds every old block: if the old last one keeps its place, all do)
                ws.added.clear();
                if ws.union_cols[old_len - 1] == row.cols[old_len - 1] {
                    appended_from = Some(old_len);
                    row.values.resize(dk * uw, 0.0);
                    for i in (0..dk).rev() {
                        row.values.copy_within(i * w..(i + 1) * w, i * uw);
                        row.values[i * uw + w..(i + 1) * uw].iter_mut().for_each(|v| *v = 0.0);
                    }
                    ws.added.extend_from_slice(&ws.union_cols[old_len..]);
                } else {
                    // (every entry is written below: the buffer is not zeroed first)
                    ws.relayout.resize(dk * uw, 0.0);
                    spans(&row.cols, &row.offsets, &ws.union_cols, &ws.union_offsets, &mut ws.spans);
                    for i in 0..dk {
                        copy_spans_zeroing(&row.values[i * w..(i + 1) * w], &mut ws.relayout[i * uw..(i + 1) * uw], &ws.spans);
                    }
                    std::mem::swap(&mut row.values, &mut ws.relayout);
                    let mut old = row.cols.iter().peekable();
                    for &c in &ws.union_cols {
                        if old.peek() == Some(&&c) {
                            old.next();
                        } else {
                            ws.added.push(c);
                        }
                    }
                }
                if appended_from.is_some() {
                    // the old blocks keep their positions and offsets: only the new ones are added
                    row.cols.extend_from_slice(&ws.union_cols[old_len..]);
                    row.offsets.extend_from_slice(&ws.union_offsets[old_len + 1..]);
                } else {
                    row.cols.clear();
                    row.cols.extend_from_slice(&ws.union_cols);
                    row.offsets.clear();
                    row.offsets.extend_from_slice(&ws.union_offsets);
                }
                grown = uw - w;
            }
            // Pending rows on the union pattern: in place when the patterns agree, else re-laid.
            if ws.pending_cols.len() != ws.union_cols.len() {
                // (every entry is written below: the buffer is not zeroed first)
                ws.spare.resize(r * uw, 0.0);
                spans(&ws.pending_cols, &ws.pending_offsets, &ws.union_cols, &ws.union_offsets, &mut ws.spans);
                for i in 0..r {
                    let src = &ws.pending[i * stride + column_offset..i * stride + column_offset + *ws.pending_offsets.last().unwrap_or(&0)];
                    copy_spans_zeroing(src, &mut ws.spare[i * uw..(i + 1) * uw], &ws.spans);
                }
                std::mem::swap(&mut ws.pending, &mut ws.spare);
                stride = uw;
                column_offset = 0;
            }
            // The pending rows are zeroed in the diagonal block's columns, column by column: by
            // one reflection per column ([`reflect_column`]) when the entries can be squared,
            // else by the paper's Givens rotations, one pending row after another.
            for c in 0..dk {
                let at = column_offset + c;
                ws.active.clear();
                ws.active.extend((0..r).filter(|&i| ws.pending[i * stride + at] != 0.0));
                if ws.active.is_empty() {
                    continue;
                }
                rotations += ws.active.len();
                let (head, head_rhs) = (&mut row.values[c * uw + c..(c + 1) * uw], &mut row.rhs[c]);
                if reflect_column(head, head_rhs, &mut ws.pending, &mut ws.pending_rhs, &ws.active, stride, at, &mut ws.reflector) {
                    continue;
                }
                for &i in &ws.active {
                    let beta = ws.pending[i * stride + at];
                    let alpha = row.values[c * uw + c];
                    let (cs, sn) = rotation(alpha, beta);
                    let pending_row = &mut ws.pending[i * stride + at..i * stride + column_offset + uw];
                    rotate(&mut row.values[c * uw + c..(c + 1) * uw], pending_row, cs, sn);
                    pending_row[0] = 0.0;
                    rotate(&mut row.rhs[c..=c], &mut ws.pending_rhs[i..=i], cs, sn);
                }
            }
            if grown > 0 {
                match appended_from {
                    Some(first_new) => self.extend_theta_index(k_pos, first_new),
                    None => self.refresh_theta_index(k_pos),
                }
                self.note_new_blocks(k_pos, &ws.added);
                self.note_fill(k_pos, grown);
            }
            // The pending rows continue over the union pattern minus this block.
            ws.pending_cols.clear();
            ws.pending_cols.extend_from_slice(&ws.union_cols[1..]);
            let d0 = ws.union_offsets[1];
            ws.pending_offsets.clear();
            ws.pending_offsets.extend(ws.union_offsets[1..].iter().map(|o| o - d0));
            column_offset += d0;
        }
        let r2: f64 = ws.pending_rhs.iter().map(|v| v * v).sum();
        self.add_residual(r2);
        rotations
    }
}

impl SqrtInformation {
    /// Eliminate one factor's linearized rows, whose blocks are at `positions` (one per block of
    /// `rows`, each below [`SqrtInformation::len`]), into R and d by Givens rotations (paper III-B):
    /// the solver's incremental update. Returns the number of rotations applied.
    ///
    /// # Panics
    /// If a position is out of range or a block or the rhs does not have the size `rows.rows` and the
    /// position's dimension give.
    pub fn add_linearized_rows(&mut self, positions: &[usize], rows: &LinearizedRows, ws: &mut Workspace) -> usize {
        check_system(self.len(), |p| self.block_dim(p), positions, rows);
        let new = NewRows { rows: rows.rows, blocks: positions.iter().zip(&rows.blocks).map(|(&p, b)| (p, b.as_slice())).collect(), rhs: &rows.rhs };
        self.add_rows(&new, ws)
    }
}

/// Panics unless `rows` has one block per position, each position below `len` and each block of
/// `rows.rows x dim(position)` scalars, and a rhs of `rows.rows`.
pub(crate) fn check_system(len: usize, dim: impl Fn(usize) -> usize, positions: &[usize], rows: &LinearizedRows) {
    assert_eq!(positions.len(), rows.blocks.len(), "one position per Jacobian block");
    assert_eq!(rows.rhs.len(), rows.rows, "one rhs entry per row");
    for (&p, block) in positions.iter().zip(&rows.blocks) {
        assert!(p < len, "position {p} out of range ({len} positions)");
        assert_eq!(block.len(), rows.rows * dim(p), "block at position {p} has the wrong size");
    }
}

impl BlockRow {
    /// Entry (i, j) of the diagonal block.
    pub(crate) fn diag(&self, i: usize, j: usize) -> f64 {
        self.values[i * self.width() + j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use nalgebra::{DMatrix, DVector};

    /// The θ index, parents, pattern heads and dependants `r` keeps equal those rebuilt from its
    /// rows, each list of dependants with its lowest row first.
    fn assert_derived_data_current(r: &SqrtInformation, context: &str) {
        let mut rebuilt = SqrtInformation::from_rows(r.rows().to_vec());
        rebuilt.ensure_dependants();
        for j in 0..r.len() {
            assert_eq!(r.theta_index(j), rebuilt.theta_index(j), "{context}: θ index of row {j}");
            assert_eq!(r.parent(j), rebuilt.parent(j), "{context}: parent of row {j}");
            assert_eq!(r.pattern_head(j), rebuilt.pattern_head(j), "{context}: pattern head of row {j}");
            let kept = r.dependants(j).expect("the dependants are kept");
            let mut sorted = kept.to_vec();
            sorted.sort_unstable();
            assert_eq!(Some(sorted.as_slice()), rebuilt.dependants(j), "{context}: dependants of column {j}");
            assert_eq!(kept.first(), sorted.first(), "{context}: the lowest dependant of column {j} first");
        }
    }

    /// The dense A and b of the rows added (`dims[p]` the dimension at position p), with R's
    /// scalar offsets, and the largest entry of |RᵀR − AᵀA| + |Rᵀd − Aᵀb|.
    fn dense_gap(r: &SqrtInformation, dims: &[usize], a_rows: &[(Vec<usize>, LinearizedRows)]) -> (DMatrix<f64>, DVector<f64>, f64) {
        let n = r.dim();
        let m: usize = a_rows.iter().map(|(_, l)| l.rows).sum();
        let (mut a, mut b) = (DMatrix::zeros(m, n), DVector::zeros(m));
        let mut at = 0;
        for (positions, l) in a_rows {
            for (&p, block) in positions.iter().zip(&l.blocks) {
                for i in 0..l.rows {
                    for c in 0..dims[p] {
                        a[(at + i, r.scalar_offset(p) + c)] += block[i * dims[p] + c];
                    }
                }
            }
            for i in 0..l.rows {
                b[at + i] = l.rhs[i];
            }
            at += l.rows;
        }
        let (dense_r, d) = (r.to_dense(), r.rhs_dense());
        let gap = (dense_r.transpose() * &dense_r - a.transpose() * &a).abs().max() + (dense_r.transpose() * &d - a.transpose() * &b).abs().max();
        (a, b, gap)
    }

    /// Rows without blocks (a constant error) add their squared rhs to the residual, stacked
    /// with others or alone.
    #[test]
    fn rows_without_blocks_go_to_the_residual() {
        let mut r = SqrtInformation::with_dims(&[1]);
        let mut ws = Workspace::default();
        r.add_linearized_rows(&[], &LinearizedRows { rows: 1, blocks: vec![], rhs: vec![5.0] }, &mut ws);
        assert_eq!(r.residual_squared(), 25.0);
        let constant = NewRows { rows: 1, blocks: vec![], rhs: &[2.0] };
        let prior = NewRows { rows: 1, blocks: vec![(0, &[1.0][..])], rhs: &[3.0] };
        r.add_rows_stacked(&[constant, prior], &mut ws);
        assert_eq!(r.residual_squared(), 29.0);
    }

    /// One step's factors stacked (`add_rows_stacked`) give the R of the same system as adding
    /// them one after another: RᵀR = AᵀA and Rᵀd = Aᵀb (dense), the same solution and residual, the
    /// θ index, parents and heads of the rows; and the stacked passes visit fewer rows of R.
    #[test]
    fn stacked_factors_give_the_system_of_one_at_a_time() {
        let (mut stacked_visits, mut sequential_visits, mut merged_steps) = (0, 0, 0);
        for seed in 1..5 {
            let mut rng = Rng::new(seed);
            let (mut stacked, mut sequential) = (SqrtInformation::new(), SqrtInformation::new());
            let (mut ws, mut ws_sequential) = (Workspace::default(), Workspace::default());
            let mut dims = Vec::new();
            let mut a_rows: Vec<(Vec<usize>, LinearizedRows)> = Vec::new();
            for k in 0..50 {
                let dim = 1 + (rng.uniform(0.0, 3.0) as usize).min(2);
                dims.push(dim);
                stacked.push_variable(dim);
                sequential.push_variable(dim);
                // odometry, up to three closures to the new variable, sometimes a factor between
                // two old variables (a pass of its own unless another reaches it)
                let mut factors = vec![if k == 0 { vec![0] } else { vec![k - 1, k] }];
                if k > 4 {
                    for _ in 0..(rng.uniform(0.0, 4.0) as usize) {
                        factors.push(vec![(rng.uniform(0.0, 1.0) * (k - 1) as f64) as usize, k]);
                    }
                    if rng.uniform(0.0, 1.0) < 0.3 {
                        let a = (rng.uniform(0.0, 1.0) * (k - 2) as f64) as usize;
                        factors.push(vec![a, a + 1]);
                    }
                }
                let lins: Vec<(Vec<usize>, LinearizedRows)> = factors
                    .into_iter()
                    .map(|positions| {
                        let rows = positions.iter().map(|&p| dims[p]).max().unwrap_or(1);
                        let blocks = positions.iter().map(|&p| (0..rows * dims[p]).map(|_| rng.uniform(-1.0, 1.0)).collect()).collect();
                        let rhs = (0..rows).map(|_| rng.uniform(-1.0, 1.0)).collect();
                        (positions, LinearizedRows { rows, blocks, rhs })
                    })
                    .collect();
                let new: Vec<NewRows> = lins.iter().map(|(positions, l)| NewRows { rows: l.rows, blocks: positions.iter().zip(&l.blocks).map(|(&p, b)| (p, b.as_slice())).collect(), rhs: &l.rhs }).collect();
                stacked.add_rows_stacked(&new, &mut ws);
                let visits = ws.touched().len();
                stacked_visits += visits;
                let mut one_at_a_time = 0;
                for rows in &new {
                    sequential.add_rows(rows, &mut ws_sequential);
                    one_at_a_time += ws_sequential.touched().len();
                }
                sequential_visits += one_at_a_time;
                merged_steps += usize::from(visits < one_at_a_time);
                a_rows.extend(lins);
            }
            assert_derived_data_current(&stacked, &format!("seed {seed}"));
            let n = stacked.dim();
            let (a, b, gap) = dense_gap(&stacked, &dims, &a_rows);
            assert!(gap < 1e-9, "seed {seed}: RᵀR, Rᵀd against AᵀA, Aᵀb: {gap}");
            let (mut theta, mut reference) = (vec![0.0; n], vec![0.0; n]);
            stacked.back_substitute(&mut theta).unwrap();
            sequential.back_substitute(&mut reference).unwrap();
            assert!(theta.iter().zip(&reference).all(|(x, y)| (x - y).abs() <= 1e-9 * (1.0 + y.abs())), "seed {seed}: the solutions differ");
            let least_squares = (a.transpose() * &a).lu().solve(&(a.transpose() * &b)).unwrap();
            assert!(theta.iter().zip(least_squares.iter()).all(|(x, y)| (x - y).abs() <= 1e-8 * (1.0 + y.abs())), "seed {seed}: not the least-squares solution");
            let (e1, e2) = (stacked.residual_squared(), sequential.residual_squared());
            assert!((e1 - e2).abs() <= 1e-9 * (1.0 + e2), "seed {seed}: residual {e1} against {e2}");
        }
        assert!(merged_steps > 20, "{merged_steps} steps shared passes");
        assert!(stacked_visits < sequential_visits, "{stacked_visits} rows visited stacked against {sequential_visits}");
    }

    /// Fill-in of both kinds: each step appends a variable tied to the previous one (its block
    /// lands right of every block of the rows it meets: the in-place widening) and sometimes ties
    /// it or an old variable to another old one (blocks land between others: re-laid by spans).
    /// After every factor the θ index, parents and pattern heads kept by the update equal those rebuilt from the
    /// rows, and RᵀR, Rᵀd equal the dense AᵀA, Aᵀb of every row added so far.
    #[test]
    fn both_kinds_of_fill_keep_r_and_its_index_exact() {
        for seed in 1..5 {
            let mut rng = Rng::new(seed);
            let mut r = SqrtInformation::new();
            let mut ws = Workspace::default();
            let mut dims = Vec::new();
            let mut a_rows: Vec<(Vec<usize>, LinearizedRows)> = Vec::new();
            let (mut appended, mut inserted) = (0, 0);
            for k in 0..40 {
                let dim = 1 + (rng.uniform(0.0, 3.0) as usize).min(2);
                dims.push(dim);
                r.push_variable(dim);
                let mut factors = vec![if k == 0 { vec![0] } else { vec![k - 1, k] }];
                if k > 4 && rng.uniform(0.0, 1.0) < 0.4 {
                    let a = (rng.uniform(0.0, 1.0) * (k - 2) as f64) as usize;
                    let b = if rng.uniform(0.0, 1.0) < 0.5 { k } else { a + 1 + (rng.uniform(0.0, 1.0) * (k - 1 - a) as f64) as usize };
                    factors.push(vec![a, b]);
                }
                for positions in factors {
                    let rows = positions.iter().map(|&p| dims[p]).max().unwrap_or(1) + 1;
                    let blocks = positions.iter().map(|&p| (0..rows * dims[p]).map(|_| rng.uniform(-1.0, 1.0)).collect()).collect();
                    let rhs = (0..rows).map(|_| rng.uniform(-1.0, 1.0)).collect();
                    let lin = LinearizedRows { rows, blocks, rhs };
                    let before: Vec<Vec<usize>> = r.rows().iter().map(|row| row.cols.clone()).collect();
                    r.add_linearized_rows(&positions, &lin, &mut ws);
                    for (old, row) in before.iter().zip(r.rows()) {
                        if row.cols.len() > old.len() {
                            if row.cols[..old.len()] == old[..] {
                                appended += 1;
                            } else {
                                inserted += 1;
                            }
                        }
                    }
                    a_rows.push((positions, lin));
                    assert_derived_data_current(&r, &format!("seed {seed}, step {k}"));
                    // the dense oracle
                    let (_, _, gap) = dense_gap(&r, &dims, &a_rows);
                    assert!(gap < 1e-9, "seed {seed}, step {k}: RᵀR, Rᵀd against AᵀA, Aᵀb: {gap}");
                }
            }
            assert!(appended > 20 && inserted > 3, "seed {seed}: both kinds of fill ({appended} appended, {inserted} inserted)");
        }
    }

    /// The union of two random ascending patterns, each block with its dimension, against a
    /// sorted set: every position once, ascending, the offsets growing by the blocks' dimensions.
    #[test]
    fn merged_patterns_are_the_union_with_its_offsets() {
        let mut rng = Rng::new(3);
        let dim_of = |p: usize| 1 + p % 3;
        let (mut cols, mut offsets) = (Vec::new(), Vec::new());
        for _ in 0..300 {
            let pattern = |rng: &mut Rng| -> (Vec<usize>, Vec<usize>) {
                let n = (rng.uniform(0.0, 12.0)) as usize;
                let set: std::collections::BTreeSet<usize> = (0..n).map(|_| rng.uniform(0.0, 30.0) as usize).collect();
                let cols: Vec<usize> = set.into_iter().collect();
                let mut offsets = vec![0];
                for &p in &cols {
                    offsets.push(offsets.last().unwrap() + dim_of(p));
                }
                (cols, offsets)
            };
            let ((a, ao), (b, bo)) = (pattern(&mut rng), pattern(&mut rng));
            merge_patterns(&a, &ao, &b, &bo, &mut cols, &mut offsets);
            let union: Vec<usize> = a.iter().chain(&b).copied().collect::<std::collections::BTreeSet<_>>().into_iter().collect();
            assert_eq!(cols, union, "{a:?} and {b:?}");
            assert_eq!(offsets.len(), cols.len() + 1);
            assert!(cols.iter().enumerate().all(|(k, &p)| offsets[k + 1] - offsets[k] == dim_of(p)), "{a:?} and {b:?}: offsets {offsets:?}");
            // the update's union (a row's pattern and the pending one): the merge's, whether or
            // not its shortcut applies (b as drawn, and b within a but for blocks right of a's last)
            let (merged, merged_offsets) = (cols.clone(), offsets.clone());
            let (mut shortcut, mut shortcut_offsets) = (Vec::new(), Vec::new());
            union_of_patterns(&a, &ao, &b, &bo, &mut shortcut, &mut shortcut_offsets);
            assert_eq!((&shortcut, &shortcut_offsets), (&merged, &merged_offsets), "{a:?} and {b:?}");
            let last = a.last().copied().unwrap_or(0);
            let mut within: Vec<usize> = a.iter().copied().filter(|_| rng.chance(0.6)).collect();
            within.extend((last + 1..last + 4).filter(|_| rng.chance(0.5)));
            let mut within_offsets = vec![0];
            for &p in &within {
                within_offsets.push(within_offsets.last().unwrap() + dim_of(p));
            }
            merge_patterns(&a, &ao, &within, &within_offsets, &mut cols, &mut offsets);
            union_of_patterns(&a, &ao, &within, &within_offsets, &mut shortcut, &mut shortcut_offsets);
            assert_eq!((&shortcut, &shortcut_offsets), (&cols, &offsets), "{a:?} and {within:?}");
        }
    }

    /// A copy by spans into a buffer of stale values writes every entry: the spans' values, and
    /// zeros between and after them.
    #[test]
    fn a_copy_by_spans_zeroes_the_rest_of_a_stale_buffer() {
        let mut rng = Rng::new(8);
        let mut spans_found = Vec::new();
        for _ in 0..200 {
            let dims: Vec<usize> = (0..1 + rng.below(6)).map(|_| 1 + rng.below(3)).collect();
            let from_cols: Vec<usize> = (0..dims.len()).map(|b| 3 * b + rng.below(2)).collect();
            let to_cols: Vec<usize> = (0..3 * dims.len() + 2).filter(|c| from_cols.contains(c) || rng.chance(0.4)).collect();
            let dim_of = |p: usize| from_cols.iter().position(|&c| c == p).map_or(1 + p % 2, |b| dims[b]);
            let offsets_of = |cols: &[usize]| cols.iter().fold(vec![0], |mut o, &p| {
                o.push(o.last().unwrap() + dim_of(p));
                o
            });
            let (from_offsets, to_offsets) = (offsets_of(&from_cols), offsets_of(&to_cols));
            let src: Vec<f64> = (0..*from_offsets.last().unwrap()).map(|_| rng.uniform(1.0, 2.0)).collect();
            spans(&from_cols, &from_offsets, &to_cols, &to_offsets, &mut spans_found);
            let mut expected = vec![0.0; *to_offsets.last().unwrap()];
            for &(s, d, len) in &spans_found {
                expected[d..d + len].copy_from_slice(&src[s..s + len]);
            }
            let mut stale: Vec<f64> = (0..expected.len()).map(|_| f64::NAN).collect();
            copy_spans_zeroing(&src, &mut stale, &spans_found);
            assert_eq!(stale, expected, "{from_cols:?} into {to_cols:?}");
        }
    }

    /// One column eliminated by [`reflect_column`] against the paper's rotations, one pending row
    /// after another: R's new row (with its entry of d) is the same up to its sign (it is
    /// ±xᵀ[R; P]/‖x‖ for either orthogonal transformation), the pivot column of the pending rows is
    /// zero, and the Gram matrix of [R | d; P | p] is kept. For 1 to 13 pending rows (the kernels of
    /// fixed size, 1-6, 9 and 12, and the loop), some with a zero pivot entry; entries beyond the
    /// range that may be squared are refused.
    #[test]
    fn a_reflection_eliminates_a_column_as_the_rotations_do() {
        let mut rng = Rng::new(5);
        for trial in 0..390 {
            let (m, len) = (1 + trial % 13, 1 + (rng.uniform(0.0, 14.0) as usize));
            let (stride, at) = (len + 3, 2);
            let mut head: Vec<f64> = (0..len).map(|_| rng.uniform(-2.0, 2.0)).collect();
            if trial % 7 == 0 {
                head[0] = 0.0; // a new variable's empty row
            }
            let mut head_rhs = rng.uniform(-1.0, 1.0);
            let mut pending: Vec<f64> = (0..m * stride).map(|_| rng.uniform(-2.0, 2.0)).collect();
            let mut pending_rhs: Vec<f64> = (0..m).map(|_| rng.uniform(-1.0, 1.0)).collect();
            if m > 2 {
                pending[stride + at] = 0.0;
            }
            let active: Vec<usize> = (0..m).filter(|&i| pending[i * stride + at] != 0.0).collect();
            // the paper's rotations, on copies
            let (mut g_head, mut g_rhs, mut g_pending, mut g_prhs) = (head.clone(), [head_rhs], pending.clone(), pending_rhs.clone());
            for &i in &active {
                let (c, s) = rotation(g_head[0], g_pending[i * stride + at]);
                rotate(&mut g_head, &mut g_pending[i * stride + at..i * stride + at + len], c, s);
                rotate(&mut g_rhs, &mut g_prhs[i..=i], c, s);
            }
            let gram = |h: &[f64], hr: f64, p: &[f64], pr: &[f64]| -> DMatrix<f64> {
                let mut x = DMatrix::zeros(1 + active.len(), len + 1);
                for j in 0..len {
                    x[(0, j)] = h[j];
                }
                x[(0, len)] = hr;
                for (a, &i) in active.iter().enumerate() {
                    for j in 0..len {
                        x[(1 + a, j)] = p[i * stride + at + j];
                    }
                    x[(1 + a, len)] = pr[i];
                }
                x.transpose() * x
            };
            let before = gram(&head, head_rhs, &pending, &pending_rhs);
            assert!(reflect_column(&mut head, &mut head_rhs, &mut pending, &mut pending_rhs, &active, stride, at, &mut Vec::new()));
            let sign = if head[0] * g_head[0] < 0.0 { -1.0 } else { 1.0 };
            for j in 0..len {
                assert!((head[j] - sign * g_head[j]).abs() < 1e-12, "trial {trial}: R's row at {j}: {} against {}", head[j], sign * g_head[j]);
            }
            assert!((head_rhs - sign * g_rhs[0]).abs() < 1e-12, "trial {trial}: d");
            assert!(active.iter().all(|&i| pending[i * stride + at] == 0.0), "trial {trial}: the pivot column is zeroed");
            let gap = (gram(&head, head_rhs, &pending, &pending_rhs) - before).abs().max();
            assert!(gap < 1e-12, "trial {trial}: Gram matrix off by {gap}");
        }
        // entries too large to square: refused, nothing changed
        let (mut head, mut rhs, mut pending, mut prhs) = (vec![1e200, 1.0], 0.0, vec![3e199, 1.0], vec![0.0]);
        assert!(!reflect_column(&mut head, &mut rhs, &mut pending, &mut prhs, &[0], 2, 0, &mut Vec::new()));
        assert_eq!((head, pending), (vec![1e200, 1.0], vec![3e199, 1.0]));
    }

    /// Rows of entries near 1e200 (beyond what a reflection may square) are eliminated by the
    /// paper's rotations: R stays exact (RᵀR against AᵀA, relative).
    #[test]
    fn huge_entries_take_the_rotations() {
        let mut r = SqrtInformation::new();
        let mut ws = Workspace::default();
        r.push_variable(2);
        r.push_variable(2);
        let big = 1e200;
        let rows = [
            (vec![0], LinearizedRows { rows: 2, blocks: vec![vec![big, 0.5 * big, 0.0, big]], rhs: vec![big, 0.0] }),
            (vec![0, 1], LinearizedRows { rows: 2, blocks: vec![vec![big, 0.0, 0.0, big], vec![-big, 0.0, 0.0, -big]], rhs: vec![0.0, big] }),
            (vec![1], LinearizedRows { rows: 2, blocks: vec![vec![2.0 * big, 0.0, 0.0, big]], rhs: vec![big, big] }),
        ];
        let mut a = DMatrix::zeros(6, 4);
        for (f, (positions, lin)) in rows.iter().enumerate() {
            r.add_linearized_rows(positions, lin, &mut ws);
            for (&p, block) in positions.iter().zip(&lin.blocks) {
                for i in 0..2 {
                    for c in 0..2 {
                        a[(2 * f + i, 2 * p + c)] = block[i * 2 + c] / big;
                    }
                }
            }
        }
        let dense = r.to_dense() / big;
        let gap = (dense.transpose() * &dense - a.transpose() * &a).abs().max();
        assert!(gap < 1e-12 && dense.iter().all(|v| v.is_finite()), "RᵀR against AᵀA (scaled by 1e-200): {gap}");
    }

    #[test]
    fn rotation_zeroes_beta_and_is_orthonormal() {
        for &(a, b) in &[(1.0, 2.0), (-3.0, 0.5), (0.0, 1.0), (2.0, 0.0), (1e-300, 1e300), (-1.0, -1.0)] {
            let (c, s) = rotation(a, b);
            assert!((c * c + s * s - 1.0).abs() < 1e-15);
            assert!((s * a + c * b).abs() <= 1e-15 * (a.abs() + b.abs()), "{a} {b}");
        }
    }
}
