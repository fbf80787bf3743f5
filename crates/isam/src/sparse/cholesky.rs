//! Batch factorization: R from the normal equations AᵀA = RᵀR by block Cholesky (paper II-B; used by
//! the batch steps of paper IV-A after reordering).
//!
//! The alternative, QR of A by Givens rotations into an empty R ([`super::qr`], `--factorization qr`),
//! gives the same R up to row signs without squaring the condition number; Cholesky is 8-20 times
//! faster on the bundled datasets (`cargo bench -p isam --bench kernels`: Manhattan 19.8 ms vs
//! 156 ms), so it is the default and incremental batch steps always use it.
//!
//! Symbolic phase: the block pattern of row K is {K} ∪ {J > K : (AᵀA)_KJ ≠ 0} ∪ the patterns of the
//! rows whose parent in the elimination tree is K. Numeric phase (right-looking): for K in order,
//! R_KK = chol(H_KK), [R_KJ | d_K] = R_KK⁻ᵀ [H_KJ | g_K], then H_IJ -= R_KIᵀ R_KJ and g_I -= R_KIᵀ d_K
//! for all pairs I ≤ J of the row's off-diagonal blocks. With g = Aᵀb this yields Rᵀd = Aᵀb.

use super::runs::runs;
use super::solve::{SingularPivot, PIVOT_TOLERANCE};
use super::split::{TreeSplit, TOP};
use super::{BlockRow, LinearizedRows, SqrtInformation};

/// One linearized factor placed in the ordering: the position of each of its blocks.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PlacedRows<'a> {
    /// Position of each Jacobian block of `linearization`.
    pub(crate) positions: &'a [usize],
    /// Whitened Jacobian blocks and rhs.
    pub(crate) linearization: &'a LinearizedRows,
}

/// Levenberg-Marquardt damping added to the normal equations: H_ii += λ · clamp(H_ii, min, max).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Damping {
    /// λ.
    pub(crate) lambda: f64,
    /// Lower clamp of the diagonal scaling.
    pub(crate) min_diagonal: f64,
    /// Upper clamp of the diagonal scaling.
    pub(crate) max_diagonal: f64,
}

/// Symbolic block patterns of R's rows for the given factor patterns (positions per factor).
///
/// Row K's pattern is K, the positions J > K that share a factor with K, and the patterns right
/// of K of the rows whose parent (first block right of the diagonal) is K. The neighbours are
/// kept in one array by position (counted, then filled), the rows' children as linked lists, and
/// a mark per position drops repeats, so that only the patterns themselves are allocated.
pub(crate) fn symbolic<'a>(num_positions: usize, patterns: impl Iterator<Item = &'a [usize]>) -> Vec<Vec<usize>> {
    const NONE: usize = usize::MAX;
    let factors: Vec<&[usize]> = patterns.collect();
    // neighbours right of each position, by position: start[a]..start[a + 1] in `upper`
    let mut start = vec![0usize; num_positions + 1];
    for pos in &factors {
        for &a in pos.iter() {
            start[a + 1] += pos.iter().filter(|&&b| b > a).count();
        }
    }
    for a in 0..num_positions {
        start[a + 1] += start[a];
    }
    let mut fill = start.clone();
    let mut upper = vec![0usize; start[num_positions]];
    for pos in &factors {
        for &a in pos.iter() {
            for &b in pos.iter().filter(|&&b| b > a) {
                upper[fill[a]] = b;
                fill[a] += 1;
            }
        }
    }
    let (mut first_child, mut next_sibling) = (vec![NONE; num_positions], vec![NONE; num_positions]);
    let mut mark = vec![NONE; num_positions];
    let mut patterns: Vec<Vec<usize>> = Vec::with_capacity(num_positions);
    let mut row = Vec::new();
    for k in 0..num_positions {
        row.clear();
        row.push(k);
        mark[k] = k;
        let mut add = |j: usize, row: &mut Vec<usize>| {
            if mark[j] != k {
                mark[j] = k;
                row.push(j);
            }
        };
        for &j in &upper[start[k]..start[k + 1]] {
            add(j, &mut row);
        }
        let mut c = first_child[k];
        while c != NONE {
            for &j in patterns[c].iter().filter(|&&j| j > k) {
                add(j, &mut row);
            }
            c = next_sibling[c];
        }
        row[1..].sort_unstable();
        if let Some(&parent) = row.get(1) {
            next_sibling[k] = first_child[parent];
            first_child[parent] = k;
        }
        patterns.push(row.clone());
    }
    patterns
}

/// Factor AᵀA (+ damping) into R with Rᵀd = Aᵀb. `dims[k]` is the dimension at position k.
pub(crate) fn factor(
    dims: &[usize],
    factors: &[PlacedRows<'_>],
    damping: Option<Damping>,
) -> Result<SqrtInformation, SingularPivot> {
    Symbolic::new(dims, factors.iter().map(|f| f.positions)).into_factor(factors, damping)
}

/// The symbolic phase, reusable while the ordering and the factor patterns stay the same (every
/// iteration of a batch optimization).
#[derive(Clone, Debug)]
pub(crate) struct Symbolic {
    dims: Vec<usize>,
    patterns: Vec<Vec<usize>>,
    /// How the numeric phase splits the elimination tree over two threads (`split`), if it pays.
    split: Option<TreeSplit>,
    /// An R of these patterns that is no longer needed ([`Symbolic::recycle`]): the next
    /// factorization zeroes and refills it ([`SqrtInformation::zero_values`]) instead of
    /// allocating its own rows and building the data derived from their patterns again.
    spare: std::cell::RefCell<Option<SqrtInformation>>,
    /// Factorizations by [`Symbolic::factor`] that ran the split on two threads. On one thread the
    /// split is not used: a single pass does the same operations without moving rows.
    two_thread_factorizations: std::cell::Cell<usize>,
}

impl Symbolic {
    /// Row patterns of R for factors with the given positions; `dims[k]` is the dimension at k.
    pub(crate) fn new<'a>(dims: &[usize], patterns: impl Iterator<Item = &'a [usize]>) -> Symbolic {
        let patterns = symbolic(dims.len(), patterns);
        let split = TreeSplit::plan(dims, &patterns);
        Symbolic { dims: dims.to_vec(), patterns, split, spare: Default::default(), two_thread_factorizations: Default::default() }
    }

    /// The numeric phase: R and d of the factors (whose positions must be those given to
    /// [`Symbolic::new`]), with optional damping.
    pub(crate) fn factor(&self, factors: &[PlacedRows<'_>], damping: Option<Damping>) -> Result<SqrtInformation, SingularPivot> {
        let mut r = match self.spare.take() {
            Some(mut r) if r.len() == self.patterns.len() && r.rows().iter().zip(&self.patterns).all(|(row, p)| &row.cols == p) => {
                r.zero_values();
                r
            }
            _ => SqrtInformation::from_checked_rows(empty_rows(&self.dims, self.patterns.clone())),
        };
        let threads = super::parallel::threads();
        let split = self.split.as_ref().filter(|_| threads > 1);
        if split.is_some() {
            self.two_thread_factorizations.set(self.two_thread_factorizations.get() + 1);
        }
        numeric(&mut r, factors, damping, split, threads)?;
        Ok(r)
    }

    /// [`Symbolic::factor`] for a single use: the patterns move into R instead of being copied.
    pub(crate) fn into_factor(self, factors: &[PlacedRows<'_>], damping: Option<Damping>) -> Result<SqrtInformation, SingularPivot> {
        let threads = super::parallel::threads();
        let Symbolic { dims, patterns, split, .. } = self;
        let mut r = SqrtInformation::from_checked_rows(empty_rows(&dims, patterns));
        numeric(&mut r, factors, damping, split.as_ref().filter(|_| threads > 1), threads)?;
        Ok(r)
    }

    /// How many of the factorizations of these patterns so far split their elimination tree over
    /// two threads (0 when the tree is too small to pay, or on one thread).
    pub(crate) fn two_thread_factorizations(&self) -> usize {
        self.two_thread_factorizations.get()
    }

    /// Give back an R factored from these patterns that is no longer needed (the previous
    /// iteration's): the next [`Symbolic::factor`] reuses its memory. An R of other patterns is
    /// dropped.
    pub(crate) fn recycle(&self, r: SqrtInformation) {
        self.spare.replace(Some(r));
    }
}

/// Zeroed block rows of R for the patterns (`dims[k]` the dimension at position k).
pub(super) fn empty_rows(dims: &[usize], patterns: Vec<Vec<usize>>) -> Vec<BlockRow> {
    patterns
        .into_iter()
        .enumerate()
        .map(|(k, cols)| {
            let mut offsets = Vec::with_capacity(cols.len() + 1);
            offsets.push(0);
            for &c in &cols {
                let last = *offsets.last().unwrap();
                offsets.push(last + dims[c]);
            }
            let w = *offsets.last().unwrap();
            BlockRow { cols, offsets, values: vec![0.0; dims[k] * w], rhs: vec![0.0; dims[k]] }
        })
        .collect()
}

impl SqrtInformation {
    /// R and d of a whole linear system by block Cholesky of AᵀA (the solver's batch
    /// factorization): one entry per factor, the positions of its blocks and its linearized rows;
    /// `dims[k]` is the dimension at position k. Rᵀd = Aᵀb.
    ///
    /// # Errors
    /// The first pivot that vanishes (a variable the factors do not determine).
    ///
    /// # Panics
    /// If a position is out of range or a block or rhs does not have the size its rows and position
    /// give.
    pub fn cholesky(dims: &[usize], system: &[(Vec<usize>, LinearizedRows)]) -> Result<SqrtInformation, SingularPivot> {
        factor(dims, &placed(dims, system), None)
    }
}

/// The system as the kernels take it, checked.
pub(crate) fn placed<'a>(dims: &[usize], system: &'a [(Vec<usize>, LinearizedRows)]) -> Vec<PlacedRows<'a>> {
    system
        .iter()
        .map(|(positions, rows)| {
            super::givens::check_system(dims.len(), |p| dims[p], positions, rows);
            PlacedRows { positions, linearization: rows }
        })
        .collect()
}

/// The numeric phase into `r`, whose rows have R's symbolic patterns, every value zero and
/// residual 0: R and d, and (undamped) the residual ‖e‖² = ‖b‖² − ‖d‖².
fn numeric(r: &mut SqrtInformation, factors: &[PlacedRows<'_>], damping: Option<Damping>, split: Option<&TreeSplit>, threads: usize) -> Result<(), SingularPivot> {
    #[cfg(target_arch = "x86_64")]
    if super::simd::has_avx2_fma() {
        // SAFETY: the CPU has the features.
        return unsafe { numeric_avx2(r, factors, damping, split, threads) };
    }
    numeric_generic(r, factors, damping, split, threads)
}

/// [`numeric`] compiled for AVX2 + FMA (see `simd`).
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn numeric_avx2(r: &mut SqrtInformation, factors: &[PlacedRows<'_>], damping: Option<Damping>, split: Option<&TreeSplit>, threads: usize) -> Result<(), SingularPivot> {
    numeric_generic(r, factors, damping, split, threads)
}

/// The portable build of [`numeric`].
#[inline(always)]
pub(super) fn numeric_generic(r: &mut SqrtInformation, factors: &[PlacedRows<'_>], damping: Option<Damping>, split: Option<&TreeSplit>, threads: usize) -> Result<(), SingularPivot> {
    let rows = r.rows_mut();
    let dims: Vec<usize> = rows.iter().map(|r| r.dim()).collect();
    // Scatter H = AᵀA (upper blocks) and g = Aᵀb.
    let mut b_squared = 0.0;
    for f in factors {
        let lin = f.linearization;
        let m = lin.rows;
        b_squared += lin.rhs.iter().map(|v| v * v).sum::<f64>();
        for (ia, &pa) in f.positions.iter().enumerate() {
            let ja = &lin.blocks[ia];
            let da = dims[pa];
            let row = &mut rows[pa];
            let w = row.width();
            for (ib, &pb) in f.positions.iter().enumerate() {
                if pb < pa {
                    continue;
                }
                let jb = &lin.blocks[ib];
                let db = dims[pb];
                let Some(bi) = row.find(pb) else { continue };
                let off = row.offsets[bi];
                scatter_product(&mut row.values, w, off, ja, da, jb, db, m);
            }
            for i in 0..da {
                let mut acc = 0.0;
                for r in 0..m {
                    acc += ja[r * da + i] * lin.rhs[r];
                }
                row.rhs[i] += acc;
            }
        }
    }
    if let Some(damp) = damping {
        for row in rows.iter_mut() {
            let w = row.width();
            for i in 0..row.dim() {
                let h = row.values[i * w + i];
                row.values[i * w + i] += damp.lambda * h.clamp(damp.min_diagonal, damp.max_diagonal);
            }
        }
    }
    // Numeric factorization, right-looking: in one pass, or the two subtrees of `split` on two
    // threads and then the top of the tree (the same operations in the same order, `split`).
    match split {
        Some(split) => eliminate_split(rows, split, threads)?,
        None => eliminate(rows, usize::MAX, Some, |_| true, |_| 1)?,
    }
    let mut d_squared = 0.0;
    for row in rows.iter() {
        for v in &row.rhs {
            d_squared += v * v;
        }
    }
    if damping.is_none() {
        r.add_residual((b_squared - d_squared).max(0.0));
    }
    Ok(())
}

/// Row `k` of the numeric phase on its own: R_KK = chol(H_KK) (upper, UᵀU = H_KK), U⁻ᵀ applied to
/// the rest of the panel and to the rhs, the lower triangle of the diagonal block zeroed.
#[inline(always)]
fn factor_row(row: &mut BlockRow, k: usize) -> Result<(), SingularPivot> {
    let d = row.dim();
    let w = row.width();
    for i in 0..d {
        let mut piv = row.values[i * w + i];
        for k2 in 0..i {
            let u = row.values[k2 * w + i];
            piv -= u * u;
        }
        let scale = row.values[i * w + i].abs().max(f64::MIN_POSITIVE);
        if !(piv > PIVOT_TOLERANCE * scale) {
            return Err(SingularPivot { position: k, row: i, pivot: piv });
        }
        let u_ii = piv.sqrt();
        row.values[i * w + i] = u_ii;
        // Row i of the panel right of the pivot: (H_i - Σ_{k2<i} u_{k2,i} U_{k2}) / u_ii, as axpys
        // over whole scalar rows (contiguous, vectorized).
        {
            let (done, rest) = row.values.split_at_mut(i * w);
            let target = &mut rest[i + 1..w];
            for k2 in 0..i {
                let u = done[k2 * w + i];
                let src = &done[k2 * w + i + 1..(k2 + 1) * w];
                for (t, x) in target.iter_mut().zip(src) {
                    *t -= u * x;
                }
            }
            let inverse = 1.0 / u_ii;
            for t in target.iter_mut() {
                *t *= inverse;
            }
        }
        let mut s = row.rhs[i];
        for k2 in 0..i {
            s -= row.values[k2 * w + i] * row.rhs[k2];
        }
        row.rhs[i] = s / u_ii;
    }
    for i in 0..d {
        for j in 0..i {
            row.values[i * w + j] = 0.0;
        }
    }
    Ok(())
}

/// The Schur complement update that the factored row `row` sends to the row of its block `a`
/// (`target`, at position `row.cols[a]`): H_IJ -= R_KIᵀ R_KJ for the blocks J = a.. of the row, and
/// g_I -= R_KIᵀ d_K.
#[inline(always)]
fn update_target(row: &BlockRow, a: usize, target: &mut BlockRow) {
    let d = row.dim();
    let w = row.width();
    let (oa0, oa1) = (row.offsets[a], row.offsets[a + 1]);
    let da = oa1 - oa0;
    match (d, da) {
        // all the target's scalar rows in one pass (each source entry read once)
        (2, 2) => update_rows::<2, 2>(row, a, target),
        (3, 3) => update_rows::<3, 3>(row, a, target),
        (3, 2) => update_rows::<3, 2>(row, a, target),
        (2, 3) => update_rows::<2, 3>(row, a, target),
        (6, 6) => update_rows::<6, 6>(row, a, target),
        (6, 3) => update_rows::<6, 3>(row, a, target),
        (6, 2) => update_rows::<6, 2>(row, a, target),
        _ => {
            let tw = target.width();
            for (s0, s1, toff) in runs(&row.cols, &row.offsets, a, &target.cols, &target.offsets) {
                for i in 0..da {
                    let dst = &mut target.values[i * tw + toff..i * tw + toff + (s1 - s0)];
                    schur_update(dst, &row.values, w, d, oa0 + i, s0, s1);
                }
            }
        }
    }
    for i in 0..da {
        let mut acc = 0.0;
        for r in 0..d {
            acc += row.values[r * w + oa0 + i] * row.rhs[r];
        }
        target.rhs[i] -= acc;
    }
}

/// The values part of [`update_target`] for a row of dimension `D` and a target block of `DA`:
/// the coefficients R_KI once, then [`schur_update_rows`] over each run of the row's blocks a.. in
/// the target's pattern (module `runs`).
#[inline(always)]
fn update_rows<const D: usize, const DA: usize>(row: &BlockRow, a: usize, target: &mut BlockRow) {
    let (w, tw, oa0) = (row.width(), target.width(), row.offsets[a]);
    let mut coef = [[0.0f64; DA]; D];
    for (r, c) in coef.iter_mut().enumerate() {
        c.copy_from_slice(&row.values[r * w + oa0..r * w + oa0 + DA]);
    }
    for (s0, s1, toff) in runs(&row.cols, &row.offsets, a, &target.cols, &target.offsets) {
        schur_update_rows::<D, DA>(&mut target.values, tw, toff, &row.values, w, &coef, s0, s1);
    }
}

/// The numeric factorization of rows assembled by the caller (H and g scattered into zeroed rows
/// of their symbolic patterns, positions local to `rows`): on two threads when the tree split
/// pays (`split`), with the AVX2 + FMA build when the CPU has it.
pub(super) fn eliminate_assembled(rows: &mut [BlockRow]) -> Result<(), SingularPivot> {
    let threads = super::parallel::threads();
    let split = if threads > 1 {
        let dims: Vec<usize> = rows.iter().map(|r| r.dim()).collect();
        // (the rows' patterns borrowed, not copied: this runs at every partial reordering)
        let patterns: Vec<&[usize]> = rows.iter().map(|r| r.cols.as_slice()).collect();
        TreeSplit::plan(&dims, &patterns)
    } else {
        None
    };
    #[cfg(target_arch = "x86_64")]
    if super::simd::has_avx2_fma() {
        // SAFETY: the CPU has the features.
        return unsafe { eliminate_assembled_avx2(rows, split.as_ref(), threads) };
    }
    eliminate_assembled_generic(rows, split.as_ref(), threads)
}

/// [`eliminate_assembled`] compiled for AVX2 + FMA.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn eliminate_assembled_avx2(rows: &mut [BlockRow], split: Option<&TreeSplit>, threads: usize) -> Result<(), SingularPivot> {
    eliminate_assembled_generic(rows, split, threads)
}

#[inline(always)]
fn eliminate_assembled_generic(rows: &mut [BlockRow], split: Option<&TreeSplit>, threads: usize) -> Result<(), SingularPivot> {
    match split {
        Some(split) => eliminate_split(rows, split, threads),
        None => eliminate(rows, usize::MAX, Some, |_| true, |_| 1),
    }
}

/// The right-looking elimination of `rows` (ascending positions, `local(p)` the index in `rows` of
/// position `p`, or `None` when `p` is not among them) with the updates each row sends: for every
/// row, [`factor_row`] when `factor(row)`, then the updates to its blocks from the first one
/// `first_target` gives, up to the first block that is not among `rows`. Stops before position
/// `stop` and at the first singular pivot.
#[inline(always)]
fn eliminate(
    rows: &mut [BlockRow],
    stop: usize,
    local: impl Fn(usize) -> Option<usize>,
    factor: impl Fn(&BlockRow) -> bool,
    first_target: impl Fn(&BlockRow) -> usize,
) -> Result<(), SingularPivot> {
    for i in 0..rows.len() {
        let (head, tail) = rows.split_at_mut(i + 1);
        let row = &mut head[i];
        let k = row.cols[0];
        if k >= stop {
            break;
        }
        if factor(row) {
            factor_row(row, k)?;
        }
        for a in first_target(row)..row.cols.len() {
            let Some(t) = local(row.cols[a]) else { break };
            update_target(row, a, &mut tail[t - i - 1]);
        }
    }
    Ok(())
}

/// One subtree of a [`TreeSplit`] (its rows moved out of R, ascending): each row factored and its
/// updates applied inside the subtree; the updates to the top part wait for [`eliminate_split`].
#[inline(always)]
fn eliminate_subtree(rows: &mut [BlockRow], split: &TreeSplit, bin: u8, local: &[u32]) -> Result<(), SingularPivot> {
    eliminate(rows, usize::MAX, |p| (split.owner(p) == bin).then(|| local[p] as usize), |_| true, |_| 1)
}

/// [`eliminate_subtree`] compiled for AVX2 + FMA (the second thread does not inherit the caller's
/// features).
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn eliminate_subtree_avx2(rows: &mut [BlockRow], split: &TreeSplit, bin: u8, local: &[u32]) -> Result<(), SingularPivot> {
    eliminate_subtree(rows, split, bin, local)
}

/// [`eliminate_subtree`] with the AVX2 build when the CPU has it.
fn eliminate_subtree_dispatch(rows: &mut [BlockRow], split: &TreeSplit, bin: u8, local: &[u32]) -> Result<(), SingularPivot> {
    #[cfg(target_arch = "x86_64")]
    if super::simd::has_avx2_fma() {
        // SAFETY: the CPU has the features.
        return unsafe { eliminate_subtree_avx2(rows, split, bin, local) };
    }
    eliminate_subtree(rows, split, bin, local)
}

/// The updates the subtree rows `below` (positions `0..start`, all factored) send to the top rows
/// `start + 2i + parity` (`targets[i]`), each row's in position order.
#[inline(always)]
fn updates_to_top(below: &[BlockRow], targets: &mut [&mut BlockRow], start: usize, parity: usize) {
    for row in below {
        let first = row.cols.partition_point(|&p| p < start);
        for a in first..row.cols.len() {
            let i = row.cols[a] - start;
            if i % 2 == parity {
                update_target(row, a, targets[i / 2]);
            }
        }
    }
}

/// [`updates_to_top`] compiled for AVX2 + FMA.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn updates_to_top_avx2(below: &[BlockRow], targets: &mut [&mut BlockRow], start: usize, parity: usize) {
    updates_to_top(below, targets, start, parity)
}

/// [`updates_to_top`] with the AVX2 build when the CPU has it.
fn updates_to_top_dispatch(below: &[BlockRow], targets: &mut [&mut BlockRow], start: usize, parity: usize) {
    #[cfg(target_arch = "x86_64")]
    if super::simd::has_avx2_fma() {
        // SAFETY: the CPU has the features.
        return unsafe { updates_to_top_avx2(below, targets, start, parity) };
    }
    updates_to_top(below, targets, start, parity)
}

/// The numeric phase by a [`TreeSplit`] (module `split`): the two subtrees on two threads (one when
/// `threads` is 1), then the top. When the top is the last positions, the
/// subtrees' updates to it come first, on two threads by halves of the top's rows, and the top is
/// eliminated after; otherwise the top's rows are factored and every row's updates to the top
/// applied in one pass in position order. Either way each top row receives its updates in position
/// order, as in a single pass over R, so R is the same bit for bit; a singular pivot is the one a
/// single pass meets first. Inlined into the AVX2 build of [`numeric`] (the top's elimination runs
/// on this thread).
#[inline(always)]
fn eliminate_split(rows: &mut [BlockRow], split: &TreeSplit, threads: usize) -> Result<(), SingularPivot> {
    assert_eq!(rows.len(), split.len(), "the split is for another R");
    let mut local = vec![u32::MAX; rows.len()];
    let mut parts: [Vec<BlockRow>; 2] = [1u8, 2].map(|bin| {
        let members = split.members(bin);
        for (i, &p) in members.iter().enumerate() {
            local[p] = i as u32;
        }
        members.iter().map(|&p| std::mem::take(&mut rows[p])).collect()
    });
    let [first, second] = &mut parts;
    let (done_first, done_second) = super::parallel::both(threads, || eliminate_subtree_dispatch(first, split, 1, &local), || eliminate_subtree_dispatch(second, split, 2, &local));
    for (bin, part) in [1u8, 2].into_iter().zip(parts) {
        for (&p, row) in split.members(bin).iter().zip(part) {
            rows[p] = row;
        }
    }
    // A subtree stopped at its first singular pivot: the rows before it are complete everywhere.
    let failed = [&done_first, &done_second].into_iter().filter_map(|r| r.as_ref().err()).min_by_key(|e| e.position).copied();
    let stop = failed.map_or(usize::MAX, |e| e.position);
    let first_top = |row: &BlockRow| {
        if split.owner(row.cols[0]) == TOP {
            1
        } else {
            row.cols.iter().position(|&p| split.owner(p) == TOP).unwrap_or(row.cols.len())
        }
    };
    match (failed, split.top_start()) {
        (None, Some(start)) => {
            // The top is the last rows: every subtree row comes before it, so each top row gets
            // all its updates from the subtrees first, in position order, and then those from the
            // top. The first part runs on two threads, each for half of the top's rows.
            let (below, top) = rows.split_at_mut(start);
            let below: &[BlockRow] = below;
            let (mut even, mut odd): (Vec<&mut BlockRow>, Vec<&mut BlockRow>) = (Vec::new(), Vec::new());
            for (i, row) in top.iter_mut().enumerate() {
                if i % 2 == 0 { even.push(row) } else { odd.push(row) }
            }
            super::parallel::both(threads, || updates_to_top_dispatch(below, &mut even, start, 0), || updates_to_top_dispatch(below, &mut odd, start, 1));
            eliminate(top, usize::MAX, |p| Some(p - start), |_| true, |_| 1)?;
        }
        _ => eliminate(rows, stop, Some, |row| split.owner(row.cols[0]) == TOP, first_top)?,
    }
    match failed {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// H_AB += J_Aᵀ J_B into a row-major panel of width `w` at column `off`: `ja` is m x da, `jb`
/// m x db, both row-major. The common block sizes accumulate the da x db block in registers and
/// add it once; the others go scalar row by scalar row.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn scatter_product(values: &mut [f64], w: usize, off: usize, ja: &[f64], da: usize, jb: &[f64], db: usize, m: usize) {
    #[inline(always)]
    fn fixed<const DA: usize, const DB: usize>(values: &mut [f64], w: usize, off: usize, ja: &[f64], jb: &[f64], m: usize) {
        let (ja, jb) = (&ja[..m * DA], &jb[..m * DB]);
        let mut acc = [[0.0f64; DB]; DA];
        for r in 0..m {
            let a: &[f64; DA] = ja[r * DA..(r + 1) * DA].try_into().unwrap();
            let b: &[f64; DB] = jb[r * DB..(r + 1) * DB].try_into().unwrap();
            for i in 0..DA {
                for j in 0..DB {
                    acc[i][j] += a[i] * b[j];
                }
            }
        }
        for (i, acc_i) in acc.iter().enumerate() {
            let target = &mut values[i * w + off..i * w + off + DB];
            for (t, x) in target.iter_mut().zip(acc_i) {
                *t += x;
            }
        }
    }
    match (da, db) {
        (3, 3) => fixed::<3, 3>(values, w, off, ja, jb, m),
        (3, 2) => fixed::<3, 2>(values, w, off, ja, jb, m),
        (2, 3) => fixed::<2, 3>(values, w, off, ja, jb, m),
        (2, 2) => fixed::<2, 2>(values, w, off, ja, jb, m),
        (6, 6) => fixed::<6, 6>(values, w, off, ja, jb, m),
        (6, 3) => fixed::<6, 3>(values, w, off, ja, jb, m),
        (3, 6) => fixed::<3, 6>(values, w, off, ja, jb, m),
        _ => {
            for r in 0..m {
                let jb_r = &jb[r * db..(r + 1) * db];
                for i in 0..da {
                    let x = ja[r * da + i];
                    let target = &mut values[i * w + off..i * w + off + db];
                    for (t, y) in target.iter_mut().zip(jb_r) {
                        *t += x * y;
                    }
                }
            }
        }
    }
}

/// [`schur_update`] for all `DA` scalar rows of a target block at once (rows `i` of the target's
/// panel of width `tw`, columns `toff..`, with the coefficients `coef[r][i]`), for the common block
/// dimensions: four columns at a time, each source entry read once for all DA rows, with the DA
/// rows' accumulators in registers. Per entry the same sum in the same order as [`schur_update`],
/// so the same bits. Against one scalar row at a time, sphere2500's batch (6 x 6 blocks) 3490M →
/// 2422M instructions, `optimizer_seconds` 0.233 → 0.188 s (median of 9 alternating runs).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn schur_update_rows<const D: usize, const DA: usize>(target: &mut [f64], tw: usize, toff: usize, panel: &[f64], w: usize, coef: &[[f64; DA]; D], s0: usize, s1: usize) {
    const LANES: usize = 4;
    let n = s1 - s0;
    // (loops, not `array::from_fn`, whose closures are not always inlined into the AVX2 build)
    let mut src: [&[f64]; D] = [&[]; D];
    for (r, span) in src.iter_mut().enumerate() {
        // every slice exactly n long
        *span = &panel[r * w + s0..][..n];
    }
    let mut dst: [&mut [f64]; DA] = std::array::from_fn(|_| Default::default());
    let mut rows = 0;
    for (d, row) in dst.iter_mut().zip(target.chunks_exact_mut(tw)) {
        *d = &mut row[toff..toff + n];
        rows += 1;
    }
    assert_eq!(rows, DA, "the target block has {DA} rows");
    let whole = n / LANES * LANES;
    let mut j = 0;
    while j < whole {
        let mut v = [[0.0f64; LANES]; DA];
        for i in 0..DA {
            // SAFETY: j + LANES ≤ n, the length of every target span (asserted above).
            v[i].copy_from_slice(unsafe { dst[i].get_unchecked(j..j + LANES) });
        }
        let mut sum = [[0.0f64; LANES]; DA];
        for r in 0..D {
            // SAFETY: j + LANES ≤ n, the length of every source span.
            let x = unsafe { src[r].get_unchecked(j..j + LANES) };
            for i in 0..DA {
                for l in 0..LANES {
                    sum[i][l] += coef[r][i] * x[l];
                }
            }
        }
        for i in 0..DA {
            for l in 0..LANES {
                v[i][l] -= sum[i][l];
            }
            // SAFETY: as above.
            unsafe { dst[i].get_unchecked_mut(j..j + LANES) }.copy_from_slice(&v[i]);
        }
        j += LANES;
    }
    for j in whole..n {
        for i in 0..DA {
            let mut s = 0.0;
            for r in 0..D {
                s += coef[r][i] * src[r][j];
            }
            dst[i][j] -= s;
        }
    }
}

/// dst -= Σ_r panel(r, column) · panel(r, s0..s1) over the `d` scalar rows of a row-major panel of
/// width `w`: one row of the Schur complement update H_IJ -= R_KIᵀ R_KJ, fused over r so that dst is
/// traversed once (vectorized for the common dimensions).
#[inline(always)]
fn schur_update(dst: &mut [f64], panel: &[f64], w: usize, d: usize, column: usize, s0: usize, s1: usize) {
    #[inline(always)]
    fn fused<const D: usize>(dst: &mut [f64], panel: &[f64], w: usize, column: usize, s0: usize, s1: usize) {
        let n = dst.len();
        debug_assert_eq!(n, s1 - s0);
        let coef: [f64; D] = std::array::from_fn(|r| panel[r * w + column]);
        // every source slice exactly as long as dst, so that the loop runs without bounds checks
        let src: [&[f64]; D] = std::array::from_fn(|r| &panel[r * w + s0..][..n]);
        for j in 0..n {
            let mut s = 0.0;
            for r in 0..D {
                s += coef[r] * src[r][j];
            }
            dst[j] -= s;
        }
    }
    match d {
        1 => fused::<1>(dst, panel, w, column, s0, s1),
        2 => fused::<2>(dst, panel, w, column, s0, s1),
        3 => fused::<3>(dst, panel, w, column, s0, s1),
        6 => fused::<6>(dst, panel, w, column, s0, s1),
        _ => {
            for r in 0..d {
                let x = panel[r * w + column];
                for (t, y) in dst.iter_mut().zip(&panel[r * w + s0..r * w + s1]) {
                    *t -= x * y;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    /// A problem whose natural order has a bushy elimination tree: two chains with loops (positions
    /// `0..half` and `half..2 half`), tied to a separator of `top` positions at the end. Dimensions
    /// 2, 3 and 6 mixed; the positions `unconstrained` get no factors.
    fn two_chains(half: usize, top: usize, rng: &mut Rng, unconstrained: &[usize]) -> (Vec<usize>, Vec<(Vec<usize>, LinearizedRows)>) {
        let n = 2 * half + top;
        let dims: Vec<usize> = (0..n).map(|k| [2, 3, 6][k % 3]).collect();
        let mut system = Vec::new();
        let mut add = |positions: Vec<usize>, rng: &mut Rng| {
            if positions.iter().any(|p| unconstrained.contains(p)) {
                return;
            }
            let rows = positions.iter().map(|&p| dims[p]).max().unwrap();
            let blocks = positions.iter().map(|&p| (0..rows * dims[p]).map(|_| rng.uniform(-1.0, 1.0)).collect()).collect();
            let rhs = (0..rows).map(|_| rng.uniform(-1.0, 1.0)).collect();
            system.push((positions, LinearizedRows { rows, blocks, rhs }));
        };
        for chain in 0..2 {
            let base = chain * half;
            add(vec![base], rng);
            for k in 1..half {
                add(vec![base + k - 1, base + k], rng);
                if k > 3 && rng.uniform(0.0, 1.0) < 0.3 {
                    let j = base + (rng.uniform(0.0, 1.0) * (k - 2) as f64) as usize;
                    add(vec![j, base + k], rng);
                }
            }
            for s in 0..top {
                add(vec![base + half - 1 - s, 2 * half + s], rng);
            }
        }
        for s in 1..top {
            add(vec![2 * half + s - 1, 2 * half + s], rng);
        }
        (dims, system)
    }

    /// The symbolic patterns are those of a dense symbolic elimination of the same AᵀA: row K
    /// holds J ≥ K when H_KJ is nonzero after the rows before K were eliminated (each joining the
    /// patterns of its entries pairwise). Random factors of one to four positions, repeats in a
    /// factor included, and positions that no factor touches.
    #[test]
    fn the_symbolic_patterns_are_those_of_a_dense_symbolic_elimination() {
        let mut rng = Rng::new(23);
        for trial in 0..60 {
            let n = 1 + rng.below(40);
            let factors: Vec<Vec<usize>> = (0..rng.below(3 * n + 1)).map(|_| (0..1 + rng.below(4)).map(|_| rng.below(n)).collect()).collect();
            let mut h = vec![vec![false; n]; n];
            for f in &factors {
                for &a in f {
                    for &b in f {
                        h[a][b] = true;
                    }
                }
            }
            let mut expected = Vec::new();
            for k in 0..n {
                let row: Vec<usize> = std::iter::once(k).chain((k + 1..n).filter(|&j| h[k][j])).collect();
                for &i in &row[1..] {
                    for &j in &row[1..] {
                        h[i][j] = true;
                    }
                }
                expected.push(row);
            }
            assert_eq!(symbolic(n, factors.iter().map(|f| f.as_slice())), expected, "trial {trial}, factors {factors:?}");
        }
    }

    /// R by one pass, or by a split of its tree (module `split`, whatever its size) on the threads
    /// `threads`.
    fn factor_with(dims: &[usize], system: &[(Vec<usize>, LinearizedRows)], split: bool, threads: usize) -> Result<SqrtInformation, SingularPivot> {
        let patterns = symbolic(dims.len(), system.iter().map(|f| f.0.as_slice()));
        let plan = split.then(|| TreeSplit::plan_above(dims, &patterns, 0.0).expect("the test tree splits"));
        factor_by(dims, system, plan, threads)
    }

    /// R by the split `plan` (or one pass) on `threads` threads.
    fn factor_by(dims: &[usize], system: &[(Vec<usize>, LinearizedRows)], plan: Option<TreeSplit>, threads: usize) -> Result<SqrtInformation, SingularPivot> {
        let placed = placed(dims, system);
        let patterns = symbolic(dims.len(), placed.iter().map(|f| f.positions));
        let mut r = SqrtInformation::from_checked_rows(empty_rows(dims, patterns));
        numeric(&mut r, &placed, None, plan.as_ref(), threads)?;
        Ok(r)
    }

    /// [`schur_update_rows`] for all DA rows at once, `LANES` columns at a time, against
    /// [`schur_update`] row by row: the same bits, for every pair of dimensions it serves and for
    /// spans that are and are not whole multiples of the lanes.
    #[test]
    fn the_update_of_all_target_rows_at_once_equals_row_by_row_bit_for_bit() {
        fn check<const D: usize, const DA: usize>(rng: &mut Rng) {
            for n in 1..=11 {
                // a source panel: D rows, the target block's columns (DA) then a span of n
                let (oa0, s0) = (1, 1 + DA + 2);
                let w = s0 + n + 1;
                let panel: Vec<f64> = (0..D * w).map(|_| rng.uniform(-2.0, 2.0)).collect();
                let (tw, toff) = (n + 5, 3);
                let target: Vec<f64> = (0..DA * tw).map(|_| rng.uniform(-2.0, 2.0)).collect();
                let mut coef = [[0.0; DA]; D];
                for (r, c) in coef.iter_mut().enumerate() {
                    c.copy_from_slice(&panel[r * w + oa0..r * w + oa0 + DA]);
                }
                let mut at_once = target.clone();
                schur_update_rows::<D, DA>(&mut at_once, tw, toff, &panel, w, &coef, s0, s0 + n);
                let mut by_row = target.clone();
                for i in 0..DA {
                    schur_update(&mut by_row[i * tw + toff..i * tw + toff + n], &panel, w, D, oa0 + i, s0, s0 + n);
                }
                assert!(at_once.iter().zip(&by_row).all(|(a, b)| a.to_bits() == b.to_bits()), "D = {D}, DA = {DA}, n = {n}");
                assert!(at_once.iter().zip(&target).filter(|(a, b)| a != b).count() == DA * n, "only the span changes");
            }
        }
        let mut rng = Rng::new(17);
        check::<2, 2>(&mut rng);
        check::<2, 3>(&mut rng);
        check::<3, 2>(&mut rng);
        check::<3, 3>(&mut rng);
        check::<6, 2>(&mut rng);
        check::<6, 3>(&mut rng);
        check::<6, 6>(&mut rng);
    }

    fn same_bits(a: &SqrtInformation, b: &SqrtInformation) -> bool {
        a.residual_squared().to_bits() == b.residual_squared().to_bits()
            && a.rows().iter().zip(b.rows()).all(|(x, y)| {
                x.cols == y.cols && x.values.iter().zip(&y.values).all(|(p, q)| p.to_bits() == q.to_bits()) && x.rhs.iter().zip(&y.rhs).all(|(p, q)| p.to_bits() == q.to_bits())
            })
    }

    /// A factorization into the recycled R of the previous one (its rows zeroed, the θ index and
    /// pattern heads kept) equals a fresh factorization of the same system bit for bit, with the
    /// derived data a fresh build gives, also after a damped one and on a new system's values.
    #[test]
    fn a_factorization_into_a_recycled_r_equals_a_fresh_one() {
        let mut rng = Rng::new(21);
        let (dims, system) = two_chains(40, 3, &mut rng, &[]);
        let symbolic = Symbolic::new(&dims, system.iter().map(|f| f.0.as_slice()));
        let damping = Damping { lambda: 0.1, min_diagonal: 1e-6, max_diagonal: 1e6 };
        let mut shifted = system.clone();
        shifted.iter_mut().flat_map(|(_, l)| l.blocks.iter_mut().flatten()).for_each(|v| *v *= 1.5);
        for (values, damped) in [(&system, None), (&system, Some(damping)), (&shifted, None), (&system, None)] {
            let fresh = Symbolic::new(&dims, values.iter().map(|f| f.0.as_slice())).into_factor(&placed(&dims, values), damped).unwrap();
            let recycled = symbolic.factor(&placed(&dims, values), damped).unwrap();
            assert!(same_bits(&fresh, &recycled));
            let rebuilt = SqrtInformation::from_checked_rows(recycled.rows().to_vec());
            for k in 0..recycled.len() {
                assert_eq!(recycled.theta_index(k), rebuilt.theta_index(k), "θ index of row {k}");
                assert_eq!(recycled.pattern_head(k), rebuilt.pattern_head(k), "pattern head of row {k}");
            }
            assert_eq!(recycled.nnz(), rebuilt.nnz());
            symbolic.recycle(recycled);
        }
    }

    /// An R of another pattern given back is not refilled: the next factorization is a fresh
    /// one's, bit for bit, with the derived data of its own patterns.
    #[test]
    fn an_r_of_another_pattern_is_not_refilled() {
        let mut rng = Rng::new(3);
        let (dims, system) = two_chains(10, 2, &mut rng, &[]);
        let (other_dims, other_system) = two_chains(10, 2, &mut Rng::new(4), &[]);
        assert_eq!(dims, other_dims);
        let fresh = factor_with(&dims, &system, false, 1).unwrap();
        let other = factor_with(&dims, &other_system, false, 1).unwrap();
        assert!(fresh.rows().iter().zip(other.rows()).any(|(a, b)| a.cols != b.cols), "the two patterns differ");
        let symbolic = Symbolic::new(&dims, system.iter().map(|f| f.0.as_slice()));
        symbolic.recycle(other);
        let r = symbolic.factor(&placed(&dims, &system), None).unwrap();
        assert!(same_bits(&fresh, &r));
        let rebuilt = SqrtInformation::from_checked_rows(r.rows().to_vec());
        assert!((0..r.len()).all(|k| r.theta_index(k) == rebuilt.theta_index(k) && r.pattern_head(k) == rebuilt.pattern_head(k)));
    }

    #[test]
    fn a_split_factorization_equals_one_pass_bit_for_bit_on_one_thread_or_two() {
        for seed in 1..4 {
            let mut rng = Rng::new(seed);
            let (dims, system) = two_chains(60, 4, &mut rng, &[]);
            let one_pass = factor_with(&dims, &system, false, 1).unwrap();
            let patterns: Vec<Vec<usize>> = one_pass.rows().iter().map(|r| r.cols.clone()).collect();
            let split = TreeSplit::plan_above(&dims, &patterns, 0.0).unwrap();
            assert!(split.top_start().is_some() && !split.members(1).is_empty() && !split.members(2).is_empty());
            for threads in [1, 2] {
                let by_split = factor_with(&dims, &system, true, threads).unwrap();
                assert!(same_bits(&one_pass, &by_split), "seed {seed}, {threads} threads");
            }
        }
    }

    #[test]
    fn a_split_factorization_reports_the_singular_pivot_one_pass_meets_first() {
        // one subtree, the other, the top, and both subtrees at once (the earlier failure wins)
        for unconstrained in [&[5][..], &[70], &[121], &[70, 5], &[7, 64]] {
            let mut rng = Rng::new(9);
            let (dims, system) = two_chains(60, 4, &mut rng, unconstrained);
            let one_pass = factor_with(&dims, &system, false, 1).unwrap_err();
            for threads in [1, 2] {
                let by_split = factor_with(&dims, &system, true, threads).unwrap_err();
                assert_eq!(one_pass, by_split, "variables {unconstrained:?}, {threads} threads");
            }
        }
    }

    #[test]
    fn a_top_row_before_the_subtrees_is_factored_in_position_order() {
        // Position 59 (no factors: a root of its own) on top although it comes before the second
        // chain; 70 in that chain is unconstrained too. One pass meets 59 first; so must the split,
        // whose second subtree stops at 70.
        let mut rng = Rng::new(3);
        let (dims, system) = two_chains(60, 4, &mut rng, &[59, 70]);
        let owner: Vec<u8> = (0..dims.len()).map(|k| if k == 59 || k >= 120 { TOP } else if k < 60 { 1 } else { 2 }).collect();
        let one_pass = factor_with(&dims, &system, false, 1).unwrap_err();
        assert_eq!(one_pass.position, 59);
        for threads in [1, 2] {
            assert_eq!(factor_by(&dims, &system, Some(TreeSplit::from_owner(owner.clone())), threads).unwrap_err(), one_pass);
        }
        // and without the failures, the same bits as one pass with that top
        // (59 with a prior of its own, so that the factorization succeeds, and a factor to 120, so
        // that row 120 gets updates from 59 before those from the second chain)
        let (dims, mut system) = two_chains(60, 4, &mut rng, &[59]);
        let d = dims[59];
        system.push((vec![59], LinearizedRows { rows: d, blocks: vec![(0..d * d).map(|i| if i % (d + 1) == 0 { 2.0 } else { 0.0 }).collect()], rhs: vec![1.0; d] }));
        let rows = d.max(dims[120]);
        let blocks = [59, 120].map(|p| (0..rows * dims[p]).map(|_| rng.uniform(-1.0, 1.0)).collect()).to_vec();
        system.push((vec![59, 120], LinearizedRows { rows, blocks, rhs: (0..rows).map(|_| rng.uniform(-1.0, 1.0)).collect() }));
        let one_pass = factor_with(&dims, &system, false, 1).unwrap();
        for threads in [1, 2] {
            let by_split = factor_by(&dims, &system, Some(TreeSplit::from_owner(owner.clone())), threads).unwrap();
            assert!(same_bits(&one_pass, &by_split), "{threads} threads");
        }
    }
}
