//! The square-root information matrix R and right-hand side d, stored by block rows (paper II-C, III).
//!
//! After QR factorization of the whitened measurement Jacobian, A = Q [R; 0] (eq. 7) and
//! ||Aθ - b||² = ||Rθ - d||² + ||e||² (eq. 8), so the least-squares solution solves Rθ = d (eq. 9).
//!
//! Storage: one block row per variable, in the current elimination order ("position"). A block row
//! is a dense row-major panel of `d x width` scalars: the variable's upper-triangular diagonal block
//! followed by the dense blocks to its right, in ascending position, so that each scalar row of R is
//! one contiguous slice (the Givens rotations and the back-substitution stream over it). Everything
//! here is in positions; the solver maps positions to variables. This module holds rows, columns and
//! numbers only: of the crate it imports only the error type (for `parallel`'s setting).
//!
//! Inside the crate (private modules):
//! - `givens`: new measurement rows eliminated by Givens rotations (eqs. 10-11, paper III-B), the
//!   rotations of one column done at once as the Householder reflection of that column.
//! - `cholesky`: batch factorization of AᵀA = RᵀR by block Cholesky (paper II-B, IV-A), the default.
//! - `qr`: batch factorization by Givens QR of A into an empty R (selectable, slower).
//! - `solve`: back-substitution Rθ = d.
//! - `changed`: back-substitution of the rows whose inputs changed since the last solve.
//! - `reconstruct`: dense R, RᵀR and Rᵀd, the test oracle, and R from dense matrices.
//! - `reorder`: the bottom of R reordered and refactored in place, without relinearizing (its
//!   Schur complement from the factors and the top rows).
//! - `simd`: the kernels above compiled for AVX2 + FMA as well, chosen at run time.
//! - `split`: the elimination tree cut into two subtrees and a top, so that the numeric Cholesky
//!   runs on two threads with the same result bit for bit.
//!
//! Public: [`parallel`], how many threads the numeric kernels may use.
//!
//! # Public surface
//! A user reads R through [`SqrtInformation`]'s accessors: sizes, the blocks
//! ([`SqrtInformation::blocks`], [`RBlock`]), the dense exports ([`SqrtInformation::to_dense`],
//! [`SqrtInformation::rhs_dense`], [`SqrtInformation::information_dense`],
//! [`SqrtInformation::information_vector_dense`]) and the solve [`SqrtInformation::back_substitute`].
//! [`SqrtInformation::from_dense`] builds an R to experiment with (the tests perturb R this way).
//! The block rows themselves, their panels and the kernels' argument types stay inside the crate, so
//! that their layout can change.
//!
//! The kernels stay benchmarkable from outside (`benches/kernels.rs`) through three entry points on
//! the input the solver itself exposes (`Isam::linear_system`, one [`LinearizedRows`] per factor
//! with its positions), rather than through their internal argument types:
//! [`SqrtInformation::cholesky`], [`SqrtInformation::qr`] and
//! [`SqrtInformation::add_linearized_rows`] (with its reusable, opaque [`Workspace`]). Each is a thin
//! wrapper that checks the input and calls the kernel the solver uses.

pub(crate) mod changed;
pub(crate) mod cholesky;
pub(crate) mod givens;
mod product;
pub(crate) mod qr;
mod reconstruct;
pub(crate) mod reorder;
mod runs;
mod simd;
mod split;
pub mod parallel;
pub(crate) mod solve;

pub(crate) use changed::{ChangeTracking, ChangedSolve};
pub use givens::Workspace;
pub use solve::SingularPivot;

/// Measurement rows linearized at a point, the input of the factorizations: a factor's whitened
/// Jacobian blocks and right-hand side (b = -S e). Re-exported as `factors::Linearization`. The
/// default is empty (no rows), a buffer for [`crate::factors::linearize_into`].
#[derive(Clone, Debug, Default)]
pub struct LinearizedRows {
    /// Number of rows.
    pub rows: usize,
    /// Per key, the whitened block S J_k, row-major `rows x d_k`.
    pub blocks: Vec<Vec<f64>>,
    /// The whitened negative error -S e(x⁰).
    pub rhs: Vec<f64>,
}

/// One block row of R: the variable at position `cols[0]` and its blocks to the right. Serialized
/// by the checkpoints under these field names.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct BlockRow {
    /// Positions of the blocks in this row, ascending; `cols[0]` is the row's own position.
    pub(crate) cols: Vec<usize>,
    /// Scalar column offset of each block inside the panel; `offsets[k+1] - offsets[k]` is the
    /// dimension of block `k`, and the last entry is the panel width.
    pub(crate) offsets: Vec<usize>,
    /// Row-major panel, `dim x width`; the first `dim x dim` block is upper triangular.
    pub(crate) values: Vec<f64>,
    /// The rows' part of d.
    pub(crate) rhs: Vec<f64>,
}

impl BlockRow {
    /// An empty row (all zeros) for a new variable at `position` of dimension `dim` (paper III-B).
    pub(crate) fn empty(position: usize, dim: usize) -> BlockRow {
        BlockRow { cols: vec![position], offsets: vec![0, dim], values: vec![0.0; dim * dim], rhs: vec![0.0; dim] }
    }
    /// The row's dimension (its variable's).
    pub(crate) fn dim(&self) -> usize {
        self.rhs.len()
    }
    /// Panel width in scalars.
    pub(crate) fn width(&self) -> usize {
        *self.offsets.last().unwrap_or(&0)
    }
    /// Scalar row `i` of the panel.
    pub(crate) fn row(&self, i: usize) -> &[f64] {
        let w = self.width();
        &self.values[i * w..(i + 1) * w]
    }
    /// Index of the block at `position` in `cols`, if present.
    pub(crate) fn find(&self, position: usize) -> Option<usize> {
        self.cols.binary_search(&position).ok()
    }
    /// Whether this row is well formed as block row `k` of an R whose positions have dimensions
    /// `dims`: `cols[0] == k`, ascending positions below `dims.len()`, offsets from 0 growing by
    /// each block's dimension, and `values` / `rhs` of the sizes these give.
    pub(crate) fn fits(&self, k: usize, dims: &[usize]) -> bool {
        self.cols.first() == Some(&k)
            && self.cols.windows(2).all(|w| w[0] < w[1])
            && self.cols.last().is_some_and(|&c| c < dims.len())
            && self.offsets.len() == self.cols.len() + 1
            && self.offsets[0] == 0
            && self.cols.iter().enumerate().all(|(b, &c)| self.offsets[b + 1].checked_sub(self.offsets[b]) == Some(dims[c]))
            && self.rhs.len() == dims[k]
            && self.offsets.last().and_then(|w| w.checked_mul(dims[k])) == Some(self.values.len())
    }
    /// Structural nonzeros of this row in R's upper triangle.
    pub(crate) fn nnz(&self) -> usize {
        let d = self.dim();
        // the width from the panel's length: `width()` reads `offsets`, one more allocation to
        // fetch per row in the back-substitutions
        let width = self.width_from_panel();
        d * (d + 1) / 2 + d * (width - d)
    }
    /// Panel width in scalars from the panel's length, without reading `offsets`: the division
    /// by a constant for the common dimensions (a multiplication), not by the dimension.
    #[inline(always)]
    pub(crate) fn width_from_panel(&self) -> usize {
        let len = self.values.len();
        match self.dim() {
            0 => 0,
            2 => len / 2,
            3 => len / 3,
            6 => len / 6,
            d => len / d,
        }
    }
}

/// The θ index of one row: the scalar position in θ of each off-diagonal panel column. Panics on a
/// row whose blocks do not fit R's dimensions (the back-substitution reads θ through this index
/// without bounds checks).
fn fill_theta_index(row: &BlockRow, scalar_offsets: &[usize], index: &mut Vec<u32>) {
    index.clear();
    extend_theta_index_from(row, 1, scalar_offsets, index);
}

/// Append to `index` the θ positions of row `row`'s panel columns in its blocks `first..` (the
/// part of [`fill_theta_index`] from that block on), with the same checks.
fn extend_theta_index_from(row: &BlockRow, first: usize, scalar_offsets: &[usize], index: &mut Vec<u32>) {
    let n = *scalar_offsets.last().unwrap_or(&0);
    // one allocation for the whole row (an index grown block by block reallocates several times)
    if let Some(&start) = row.offsets.get(first) {
        index.reserve(row.width().saturating_sub(start));
    }
    for (b, &p) in row.cols.iter().enumerate().skip(first) {
        let o = scalar_offsets[p];
        let dim = row.offsets[b + 1].checked_sub(row.offsets[b]);
        let end = dim.and_then(|dim| o.checked_add(dim));
        assert!(end.is_some_and(|e| e <= n) && n <= u32::MAX as usize, "block row pattern out of R's range");
        let dim = dim.unwrap_or(0);
        index.extend((0..dim).map(|c| (o + c) as u32));
    }
}

/// The parent of a root of the elimination tree in [`SqrtInformation`]'s parent array.
const NO_PARENT: u32 = u32::MAX;

/// A row's parent in the elimination tree: its first block right of the diagonal.
fn parent_of(row: &BlockRow) -> u32 {
    row.cols.get(1).map_or(NO_PARENT, |&p| p as u32)
}

/// The off-diagonal blocks a [`PatternHead`] holds.
pub(crate) const HEAD_BLOCKS: usize = 7;

/// The start of a block row's pattern: the number of its blocks right of the diagonal, then the
/// positions of the first [`HEAD_BLOCKS`] of them (the rest of the array unused). The pull search
/// of the changed-only back-substitution tests a row whose pattern fits here without reading the
/// row itself.
pub(crate) type PatternHead = [u32; HEAD_BLOCKS + 1];

/// Row `row`'s [`PatternHead`].
fn head_of(row: &BlockRow) -> PatternHead {
    let mut head = [0u32; HEAD_BLOCKS + 1];
    let off_diagonal = row.cols.len().saturating_sub(1);
    head[0] = off_diagonal as u32;
    for (h, &p) in head[1..].iter_mut().zip(row.cols.iter().skip(1)) {
        *h = p as u32;
    }
    head
}

/// The parent a [`PatternHead`] names ([`NO_PARENT`] for a root).
#[inline(always)]
fn head_parent(head: &PatternHead) -> u32 {
    if head[0] == 0 {
        NO_PARENT
    } else {
        head[1]
    }
}

/// Row `k`'s parent ([`NO_PARENT`] for a root): from the pattern heads `heads` when they are
/// current ([`SqrtInformation::pattern_heads`]), else from the row itself. Taking `heads` once
/// lets a walk over many rows make that choice once.
#[inline(always)]
fn parent_in(heads: Option<&[PatternHead]>, rows: &[BlockRow], k: usize) -> u32 {
    match heads {
        Some(heads) => head_parent(&heads[k]),
        None => parent_of(&rows[k]),
    }
}

/// Cache lines prefetched per scalar row by [`SqrtInformation::prefetch_row`].
const PREFETCH_LINES: usize = 2;

/// R and d in block-row form, over variables at positions `0..len()`.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SqrtInformation {
    rows: Vec<BlockRow>,
    /// Scalar offset of each position, and the total dimension at the end.
    scalar_offsets: Vec<usize>,
    /// Accumulated squared residual ||e||² of rows eliminated completely (eq. 8).
    residual_squared: f64,
    /// Derived from `rows`: per block row, the scalar index in θ of each off-diagonal panel column,
    /// so that back-substitution reads θ in one loop per row. Rebuilt whenever a row's pattern
    /// changes; empty (and then unused) after deserialization until [`SqrtInformation::from_rows`].
    #[serde(skip)]
    theta_index: Vec<Vec<u32>>,
    /// Derived from `rows`, built on demand ([`SqrtInformation::ensure_dependants`], by the
    /// incremental solver only: batch optimizations never read it) and then kept current: per
    /// block column J, the rows K < J whose pattern holds J (the transposed pattern; each row
    /// once, the lowest first). When θ_J moves these are the rows a changed-only
    /// back-substitution must recompute, found without reading any other row.
    #[serde(skip)]
    dependants: Vec<Vec<u32>>,
    /// Derived from `rows`, kept with `theta_index`: per block row, the start of its pattern
    /// ([`PatternHead`]), whose first block is the row's parent in the elimination tree. One
    /// contiguous array, so that walking the tree and testing a short row's pattern do not touch the
    /// rows' own allocations.
    #[serde(skip)]
    heads: Vec<PatternHead>,
    /// Derived from `rows`: the sum of their [`BlockRow::nnz`], kept current by every change of a
    /// pattern (so that the per-step statistics do not cost O(n)); `None` after deserialization.
    #[serde(skip)]
    nnz: Option<usize>,
}

impl PartialEq for SqrtInformation {
    fn eq(&self, other: &Self) -> bool {
        // the θ index is derived data
        self.rows == other.rows && self.scalar_offsets == other.scalar_offsets && self.residual_squared == other.residual_squared
    }
}

impl SqrtInformation {
    /// An empty factor.
    pub(crate) fn new() -> SqrtInformation {
        SqrtInformation { rows: Vec::new(), scalar_offsets: vec![0], residual_squared: 0.0, theta_index: Vec::new(), dependants: Vec::new(), heads: Vec::new(), nnz: Some(0) }
    }
    /// Empty rows for variables of the given dimensions, in position order.
    pub(crate) fn with_dims(dims: &[usize]) -> SqrtInformation {
        let mut r = SqrtInformation::new();
        for &d in dims {
            r.push_variable(d);
        }
        r
    }
    /// Build from complete block rows (position `k` must be `rows[k]`); the tests' way to build an R
    /// by hand.
    ///
    /// # Panics
    /// If a row is malformed ([`BlockRow::fits`], with each position's dimension that of its own
    /// row's `rhs`).
    #[cfg(test)]
    pub(crate) fn from_rows(rows: Vec<BlockRow>) -> SqrtInformation {
        let dims: Vec<usize> = rows.iter().map(|r| r.rhs.len()).collect();
        for (k, row) in rows.iter().enumerate() {
            assert!(row.fits(k, &dims), "block row {k} of R is malformed (pattern, offsets or sizes)");
        }
        SqrtInformation::from_checked_rows(rows)
    }

    /// [`SqrtInformation::from_rows`] for rows that fit by construction (the batch factorizations).
    pub(crate) fn from_checked_rows(rows: Vec<BlockRow>) -> SqrtInformation {
        let mut scalar_offsets = Vec::with_capacity(rows.len() + 1);
        scalar_offsets.push(0);
        for row in &rows {
            let last = *scalar_offsets.last().unwrap();
            scalar_offsets.push(last + row.dim());
        }
        let nnz = rows.iter().map(|r| r.nnz()).sum();
        let mut r = SqrtInformation { rows, scalar_offsets, residual_squared: 0.0, theta_index: Vec::new(), dependants: Vec::new(), heads: Vec::new(), nnz: Some(nnz) };
        r.theta_index = (0..r.rows.len()).map(|k| r.compute_theta_index(k)).collect();
        r.heads = r.rows.iter().map(head_of).collect();
        r
    }
    /// The block rows, giving up R (the inverse of [`SqrtInformation::from_rows`]).
    pub(crate) fn into_rows(self) -> Vec<BlockRow> {
        self.rows
    }
    /// Every value of R and d zero and the residual ‖e‖² 0, the patterns and the data derived
    /// from them kept: a factorization of the same patterns refills it (a batch optimization
    /// factors the same patterns in every iteration).
    pub(crate) fn zero_values(&mut self) {
        for row in &mut self.rows {
            row.values.iter_mut().for_each(|v| *v = 0.0);
            row.rhs.iter_mut().for_each(|v| *v = 0.0);
        }
        self.residual_squared = 0.0;
    }
    /// Extend R by an empty block row and column, d by zeros (paper III-B); returns the position.
    pub(crate) fn push_variable(&mut self, dim: usize) -> usize {
        let position = self.rows.len();
        self.rows.push(BlockRow::empty(position, dim));
        if let Some(nnz) = &mut self.nnz {
            *nnz += dim * (dim + 1) / 2;
        }
        let last = *self.scalar_offsets.last().unwrap();
        self.scalar_offsets.push(last + dim);
        if self.theta_index.len() + 1 == self.rows.len() {
            self.theta_index.push(Vec::new());
            self.heads.push(head_of(&self.rows[position]));
        }
        if self.dependants.len() + 1 == self.rows.len() {
            self.dependants.push(Vec::new());
        }
        position
    }

    /// The θ indices of row `k`'s off-diagonal panel columns.
    pub(super) fn compute_theta_index(&self, k: usize) -> Vec<u32> {
        let mut index = Vec::new();
        fill_theta_index(&self.rows[k], &self.scalar_offsets, &mut index);
        index
    }

    /// Rebuild the θ index of row `k` after its pattern changed (reusing its buffer).
    pub(crate) fn refresh_theta_index(&mut self, k: usize) {
        if self.theta_index.len() == self.rows.len() {
            fill_theta_index(&self.rows[k], &self.scalar_offsets, &mut self.theta_index[k]);
            self.heads[k] = head_of(&self.rows[k]);
        }
    }

    /// Row `k`'s pattern gained blocks right of its previous last one only, from its block
    /// `first_new` on: its θ index gains their scalars at the end (the rest is as it was), and its
    /// parent is recomputed (the first of them, if it had none).
    pub(crate) fn extend_theta_index(&mut self, k: usize, first_new: usize) {
        if self.theta_index.len() == self.rows.len() {
            extend_theta_index_from(&self.rows[k], first_new, &self.scalar_offsets, &mut self.theta_index[k]);
            self.heads[k] = head_of(&self.rows[k]);
        }
    }

    /// The parent of row `k` in the elimination tree (the first block right of its diagonal), if
    /// it has one.
    #[inline]
    pub(crate) fn parent(&self, k: usize) -> Option<usize> {
        let parent = parent_in(self.pattern_heads(), &self.rows, k);
        (parent != NO_PARENT).then_some(parent as usize)
    }

    /// Row `k`'s pattern gained the blocks `added` (fill-in): keep the transposed pattern current
    /// (the lowest dependant first).
    pub(crate) fn note_new_blocks(&mut self, k: usize, added: &[usize]) {
        if self.has_dependants() {
            for &j in added {
                let list = &mut self.dependants[j];
                list.push(k as u32);
                let last = list.len() - 1;
                if list[last] < list[0] {
                    list.swap(0, last);
                }
            }
        }
    }

    /// The first block row holding a block, right of its parent (its first block right of the
    /// diagonal), that its parent's row does not hold, if any. The rows of a factorization nest
    /// so (a row's pattern past its parent lies in its parent's), and the Givens updates keep it:
    /// the partial reordering relies on it (`parts_entering`), and a loaded R is checked for it.
    pub(crate) fn first_row_outside_its_parent(&self) -> Option<usize> {
        self.rows.iter().position(|row| row.cols.get(1).is_some_and(|&parent| !givens::is_subset(&row.cols[2..], &self.rows[parent].cols)))
    }

    /// Build the transposed pattern ([`SqrtInformation::dependants`]) unless it is current.
    pub(crate) fn ensure_dependants(&mut self) {
        if self.has_dependants() {
            return;
        }
        let mut dependants = vec![Vec::new(); self.rows.len()];
        for (k, row) in self.rows.iter().enumerate() {
            for &j in &row.cols[1..] {
                dependants[j].push(k as u32);
            }
        }
        self.dependants = dependants;
    }

    /// Whether the transposed pattern ([`SqrtInformation::dependants`]) is current.
    #[inline]
    pub(crate) fn has_dependants(&self) -> bool {
        self.dependants.len() == self.rows.len()
    }

    /// The rows whose pattern holds block column `j`, when the transposed pattern is current; the
    /// lowest comes first (the rest in no order).
    #[inline]
    pub(crate) fn dependants(&self, j: usize) -> Option<&[u32]> {
        if self.has_dependants() {
            Some(&self.dependants[j])
        } else {
            None
        }
    }

    /// The starts of all rows' patterns, when they are current (with the θ index).
    #[inline(always)]
    pub(crate) fn pattern_heads(&self) -> Option<&[PatternHead]> {
        (self.heads.len() == self.rows.len()).then_some(self.heads.as_slice())
    }

    /// The start of row `k`'s pattern, when it is current (with the θ index).
    #[inline(always)]
    pub(crate) fn pattern_head(&self, k: usize) -> Option<&PatternHead> {
        if self.heads.len() == self.rows.len() {
            Some(&self.heads[k])
        } else {
            None
        }
    }

    /// The θ index of row `k`, when it is current.
    #[inline]
    pub(crate) fn theta_index(&self, k: usize) -> Option<&[u32]> {
        if self.theta_index.len() == self.rows.len() {
            Some(&self.theta_index[k])
        } else {
            None
        }
    }
    /// Software prefetch of block row `k` into the cache: the start of each scalar row of its panel
    /// (up to [`PREFETCH_LINES`] cache lines; the hardware prefetcher follows longer rows), its part
    /// of d and the start of its θ index (each a separate allocation). The back-substitution asks
    /// for the row it will solve next while it solves the current one (a full back-substitution of
    /// the final R, ns per nonzero: Manhattan 0.87 to 0.70, Sphere2500 0.55 to 0.45; prefetching
    /// whole panels made Sphere2500's wide rows slower).
    #[inline(always)]
    pub(crate) fn prefetch_row(&self, k: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            /// The first `PREFETCH_LINES` cache lines from `start` that a span of `bytes` reaches.
            #[inline(always)]
            fn lines(start: *const i8, bytes: usize) {
                let mut offset = 0;
                while offset < bytes.min(PREFETCH_LINES * 64) {
                    // SAFETY: prefetching has no side effects; the address is inside the span.
                    unsafe { _mm_prefetch(start.wrapping_add(offset), _MM_HINT_T0) };
                    offset += 64;
                }
            }
            let row = &self.rows[k];
            let d = row.rhs.len();
            let index = self.theta_index(k);
            // (the width from the θ index when it is current, without a division; the scalar
            // rows' starts by arithmetic, no slice per row)
            let row_bytes = match index {
                Some(index) => (index.len() + d) * std::mem::size_of::<f64>(),
                None => row.width_from_panel() * std::mem::size_of::<f64>(),
            };
            let panel = row.values.as_ptr() as *const i8;
            for i in 0..d {
                lines(panel.wrapping_add(i * row_bytes), row_bytes);
            }
            lines(row.rhs.as_ptr() as *const i8, std::mem::size_of_val(row.rhs.as_slice()));
            if let Some(index) = index {
                lines(index.as_ptr() as *const i8, std::mem::size_of_val(index));
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = k;
    }
    /// Number of block rows (variables).
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// Whether there are no variables.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    /// Total scalar dimension n.
    pub fn dim(&self) -> usize {
        *self.scalar_offsets.last().unwrap()
    }
    /// Dimension of the block at `position`.
    pub fn block_dim(&self, position: usize) -> usize {
        self.rows[position].dim()
    }
    /// Scalar offset of the block at `position`.
    pub fn scalar_offset(&self, position: usize) -> usize {
        self.scalar_offsets[position]
    }
    /// The block row at `position`.
    pub(crate) fn row(&self, position: usize) -> &BlockRow {
        &self.rows[position]
    }
    /// All block rows.
    pub(crate) fn rows(&self) -> &[BlockRow] {
        &self.rows
    }
    /// Structural nonzeros of R's upper triangle (scalar).
    pub fn nnz(&self) -> usize {
        self.nnz.unwrap_or_else(|| self.rows.iter().map(|r| r.nnz()).sum())
    }
    /// The blocks of R, block row by block row (ascending position), each row's diagonal block first
    /// and then its blocks to the right in ascending position: R's structural nonzeros.
    pub fn blocks(&self) -> impl Iterator<Item = RBlock<'_>> + '_ {
        self.rows.iter().enumerate().flat_map(|(k, row)| {
            let (rows, width) = (row.dim(), row.width());
            row.cols.iter().enumerate().map(move |(b, &col_position)| RBlock {
                row_position: k,
                col_position,
                rows,
                cols: row.offsets[b + 1] - row.offsets[b],
                offset: row.offsets[b],
                width,
                panel: &row.values,
            })
        })
    }
    /// Row `k`'s panel grew by `columns` scalar columns (fill-in): keep the nonzero count current.
    pub(crate) fn note_fill(&mut self, k: usize, columns: usize) {
        let d = self.rows[k].dim();
        if let Some(nnz) = &mut self.nnz {
            *nnz += d * columns;
        }
    }
    /// ||e||² of eq. 8 accumulated over the rows eliminated since the last refactorization.
    pub fn residual_squared(&self) -> f64 {
        self.residual_squared
    }
    pub(crate) fn rows_mut(&mut self) -> &mut [BlockRow] {
        &mut self.rows
    }
    pub(crate) fn add_residual(&mut self, r2: f64) {
        self.residual_squared += r2;
    }
}

/// One block of R, from [`SqrtInformation::blocks`]: the `rows() x cols()` block of the rows of the
/// variable at position `row_position()` and the columns of the one at `col_position()` (at or right
/// of the diagonal). The diagonal block (`row_position() == col_position()`) is upper triangular.
#[derive(Clone, Copy, Debug)]
pub struct RBlock<'a> {
    row_position: usize,
    col_position: usize,
    rows: usize,
    cols: usize,
    /// The block's first column in its row's panel.
    offset: usize,
    /// The panel's width.
    width: usize,
    /// The block row's row-major panel.
    panel: &'a [f64],
}

impl<'a> RBlock<'a> {
    /// Position of the block's rows (its block row).
    pub fn row_position(&self) -> usize {
        self.row_position
    }
    /// Position of the block's columns; at least [`RBlock::row_position`].
    pub fn col_position(&self) -> usize {
        self.col_position
    }
    /// Number of scalar rows (the dimension at `row_position()`).
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Number of scalar columns (the dimension at `col_position()`).
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Scalar row `i` of the block, `cols()` values (row-major storage). In a diagonal block the
    /// entries left of the diagonal are not part of R: they are zero in every R the solver builds,
    /// and [`RBlock::get`] and the dense exports read them as zero.
    pub fn row(&self, i: usize) -> &'a [f64] {
        assert!(i < self.rows, "row {i} of a block with {} rows", self.rows);
        let start = i * self.width + self.offset;
        &self.panel[start..start + self.cols]
    }
    /// Entry `(i, j)` of the block (zero below the diagonal of a diagonal block).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        if self.row_position == self.col_position && j < i {
            0.0
        } else {
            self.row(i)[j]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_rows() -> Vec<BlockRow> {
        vec![
            BlockRow { cols: vec![0, 1], offsets: vec![0, 2, 4], values: vec![1.0, 0.5, 0.2, 0.1, 0.0, 1.0, 0.3, 0.4], rhs: vec![1.0, 2.0] },
            BlockRow { cols: vec![1], offsets: vec![0, 2], values: vec![2.0, 0.1, 0.0, 3.0], rhs: vec![1.0, 1.0] },
        ]
    }

    #[test]
    fn from_rows_accepts_a_well_formed_r_and_counts_its_nonzeros() {
        let r = SqrtInformation::from_rows(two_rows());
        assert_eq!((r.len(), r.dim()), (2, 4));
        assert_eq!(r.nnz(), 3 + 4 + 3);
        let mut theta = vec![0.0; 4];
        r.back_substitute(&mut theta).unwrap();
        assert!(theta.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn blocks_and_the_dense_export_agree_and_from_dense_inverts_it() {
        let r = SqrtInformation::from_rows(two_rows());
        let dense = r.to_dense();
        let blocks: Vec<RBlock<'_>> = r.blocks().collect();
        let shape: Vec<_> = blocks.iter().map(|b| (b.row_position(), b.col_position(), b.rows(), b.cols())).collect();
        assert_eq!(shape, vec![(0, 0, 2, 2), (0, 1, 2, 2), (1, 1, 2, 2)]);
        let nnz: usize = blocks.iter().map(|b| if b.row_position() == b.col_position() { b.rows() * (b.rows() + 1) / 2 } else { b.rows() * b.cols() }).sum();
        assert_eq!(nnz, r.nnz());
        for b in &blocks {
            let (o, c) = (r.scalar_offset(b.row_position()), r.scalar_offset(b.col_position()));
            for i in 0..b.rows() {
                for j in 0..b.cols() {
                    assert_eq!(b.get(i, j), dense[(o + i, c + j)]);
                }
            }
        }
        assert_eq!(blocks[1].row(1), &[0.3, 0.4]);
        let back = SqrtInformation::from_dense(&dense, &r.rhs_dense(), &[2, 2]).unwrap();
        assert_eq!(back, r);
        let mut lower = dense.clone();
        lower[(1, 0)] = 1.0;
        assert!(SqrtInformation::from_dense(&lower, &r.rhs_dense(), &[2, 2]).is_err());
        assert!(SqrtInformation::from_dense(&dense, &r.rhs_dense(), &[2, 1]).is_err());
    }

    /// Rows whose patterns nest (every row's blocks past its parent in its parent's row) pass;
    /// a row with a block its parent's row lacks is found.
    #[test]
    fn a_row_with_a_block_outside_its_parents_row_is_found() {
        let row = |cols: Vec<usize>| {
            let offsets: Vec<usize> = (0..=cols.len()).collect();
            let width = cols.len();
            BlockRow { cols, offsets, values: vec![1.0; width], rhs: vec![1.0] }
        };
        let nested = SqrtInformation::from_rows(vec![row(vec![0, 1, 3]), row(vec![1, 2, 3]), row(vec![2, 3]), row(vec![3])]);
        assert_eq!(nested.first_row_outside_its_parent(), None);
        let parent_only = SqrtInformation::from_rows(vec![row(vec![0, 1]), row(vec![1, 2, 3]), row(vec![2, 3]), row(vec![3]), row(vec![4])]);
        assert_eq!(parent_only.first_row_outside_its_parent(), None);
        let broken = SqrtInformation::from_rows(vec![row(vec![0, 1, 4]), row(vec![1, 2, 3]), row(vec![2, 3]), row(vec![3]), row(vec![4])]);
        assert_eq!(broken.first_row_outside_its_parent(), Some(0));
    }

    #[test]
    #[should_panic(expected = "block row 0 of R is malformed")]
    fn from_rows_refuses_a_block_left_of_the_diagonal() {
        let mut rows = two_rows();
        rows[0].cols = vec![1, 0];
        SqrtInformation::from_rows(rows);
    }

    #[test]
    #[should_panic(expected = "block row 1 of R is malformed")]
    fn from_rows_refuses_offsets_that_do_not_match_the_dimensions() {
        let mut rows = two_rows();
        rows[1].offsets = vec![0, 3];
        SqrtInformation::from_rows(rows);
    }

    #[test]
    #[should_panic(expected = "one entry per scalar column")]
    fn back_substitution_refuses_a_short_theta() {
        let r = SqrtInformation::from_rows(two_rows());
        let mut theta = vec![0.0; 3];
        let _ = r.back_substitute(&mut theta);
    }
}
