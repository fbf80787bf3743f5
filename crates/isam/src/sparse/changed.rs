//! Back-substitution of what changed (beyond the paper: its section VIII's outlook, iSAM2's
//! "wildfire").
//!
//! Row K of Rθ = d is solved by θ_K = R_KK⁻¹ (d_K − Σ_{J>K} R_KJ θ_J) (eq. 9). If neither row K of
//! [R | d] nor θ_J of any block J in its pattern changed since θ_K was last computed, θ_K is what it
//! was, bit for bit: the solve may skip the row. [`ChangeTracking`] records the block rows that the
//! Givens updates (eqs. 10-11) and new variables touched; [`SqrtInformation::back_substitute_changed`]
//! walks R from the bottom and recomputes a row only if it was touched or a block of its pattern
//! moved in this solve. It finds those rows one of two ways, with the same result: *push* marks the
//! dependants of each row that moved (R's transposed pattern, kept by
//! [`SqrtInformation::dependants`]), so a solve that recomputes few rows reads only those (and one
//! flag per row); *pull* checks each row's pattern against the moved blocks, cheaper when many
//! rows move. Pull stops at the smallest position that can still change: that of the first
//! touched row, or of the first row with a moved block in its pattern (the smallest dependant of
//! a moved row), whichever is smaller. When the last solve moved a large share of R's rows, the
//! next one is likely to move as many, and a plain sweep of every row (eq. 9 for all of R) costs
//! less than finding them: the solve then *sweeps*, which gives the exact solution of the current
//! R and d.
//!
//! With threshold 0 a block moves when any of its scalars changed at all, and the result equals a
//! full back-substitution exactly. A threshold τ > 0 lets a block move only when a scalar differs
//! by more than τ from the value its dependants last saw (`propagated`): smaller changes are kept in
//! the block itself but not passed on, so each θ_J a row was solved with is within τ of the current
//! one, and the solution is approximate.
//!
//! A pivot r_ii depends on R alone, not on θ: a row's pivots are checked (zero, not finite, or
//! negligible against the scale) at its first solve after it changed, and a row solved again
//! because its pattern moved divides by them unchecked (the same bits, about a fifth fewer
//! instructions for a Victoria Park row).

use super::solve::{copy_small, SingularPivot, ThetaView};
use super::SqrtInformation;

/// Which block rows of [R | d] changed since the last solve, and the solution values the rows
/// were last solved against: the state of [`SqrtInformation::back_substitute_changed`].
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct ChangeTracking {
    /// Per block row: touched since the last solve (its θ must be recomputed).
    touched: Vec<bool>,
    /// Per block row: R's row may have changed since its pivots were last checked, so its next
    /// solve checks them (the others passed and are divided by unchecked). Set with `touched`,
    /// but kept by [`ChangeTracking::settle_suffix`] (the rows before the suffix changed without
    /// being solved), cleared when a solve checks the row. Not saved: a loaded state checks every
    /// row once.
    #[serde(skip)]
    pivots_unchecked: Vec<bool>,
    /// Per scalar: θ as last passed on to the rows that depend on it.
    propagated: Vec<f64>,
    /// Block rows the last solve recomputed: chooses how the next one searches.
    #[serde(skip)]
    last_solved: usize,
    /// Block rows whose θ moved in the last changed-only solve (by more than its threshold; 0
    /// after [`ChangeTracking::settle`], a new R): chooses whether the next one sweeps all of R.
    /// Saved with the rest, so that a resumed run chooses as the uninterrupted one did (with a
    /// threshold a sweep's result differs from a changed-only one's).
    #[serde(default)]
    last_moved: usize,
    /// During one solve (push): one bit per block row, set when the row must be solved (touched,
    /// or a block of its pattern moved); the solve takes the highest set bit next.
    #[serde(skip)]
    candidates: Vec<u64>,
    /// During one solve (pull): per scalar, the block moved in this solve. (In a sweep: the
    /// scalar moved.)
    #[serde(skip)]
    moved: Vec<bool>,
    /// During one solve (pull): per block row, it moved in this solve (what `moved` says of its
    /// scalars, for the tests through the rows' pattern heads).
    #[serde(skip)]
    moved_block: Vec<bool>,
    /// During one solve (pull): per block row, a block on the path to the root of the elimination
    /// tree moved. A row's pattern lies on that path (the blocks right of its diagonal are its
    /// ancestors), so an untouched row without it is skipped without reading its pattern.
    #[serde(skip)]
    ancestor_moved: Vec<bool>,
    /// During one solve: the rows that moved, in the order solved.
    #[serde(skip)]
    moved_rows: Vec<u32>,
    /// During one solve: the rows solved and, in `journal`, their θ before, to undo a failed solve.
    /// A sweep solves into `journal` instead and, if it succeeds, swaps it with θ.
    #[serde(skip)]
    journal_rows: Vec<u32>,
    #[serde(skip)]
    journal: Vec<f64>,
    /// The last solve was a sweep of every row.
    #[serde(skip)]
    swept: bool,
}

impl PartialEq for ChangeTracking {
    fn eq(&self, other: &Self) -> bool {
        // the rest is scratch of one solve
        self.touched == other.touched && self.propagated == other.propagated && self.last_moved == other.last_moved
    }
}

/// What one solve has done so far.
#[derive(Clone, Copy, Debug)]
struct Progress {
    solved: usize,
    entries: usize,
    largest: f64,
    finite: bool,
}

/// The outcome of a [`SqrtInformation::back_substitute_changed`] without a singular pivot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum ChangedSolve {
    /// θ is solved: `rows` block rows were recomputed, and `largest` is the largest |θ_i| among them.
    Solved {
        /// Block rows recomputed.
        rows: usize,
        /// The largest magnitude of a recomputed entry.
        largest: f64,
        /// Structural nonzeros of R in the rows recomputed (the solve's work).
        entries: usize,
    },
    /// A recomputed entry was not finite: θ and the tracking are as they were before.
    NonFinite,
}

impl ChangeTracking {
    /// No rows, nothing touched.
    pub fn new() -> ChangeTracking {
        ChangeTracking::default()
    }

    /// Rows added at the end (new variables, paper III-B) are touched; `theta` is the solution
    /// after they were added (its new entries are what the new rows last saw).
    pub fn extend(&mut self, rows: usize, theta: &[f64]) {
        let old = self.propagated.len().min(theta.len());
        self.touched.resize(rows, true);
        self.pivots_unchecked.resize(rows, true);
        self.propagated.extend_from_slice(&theta[old..]);
    }

    /// Row `k` of [R | d] changed (a Givens rotation met it).
    pub fn touch(&mut self, k: usize) {
        if let Some(t) = self.touched.get_mut(k) {
            *t = true;
        }
        if let Some(t) = self.pivots_unchecked.get_mut(k) {
            *t = true;
        }
    }

    /// Every row changed, or what changed is not known: the next changed-only solve is a full one.
    pub fn touch_all(&mut self) {
        self.touched.iter_mut().for_each(|t| *t = true);
        self.pivots_unchecked.iter_mut().for_each(|t| *t = true);
    }

    /// `theta` is the full solution of the current R and d (rows `rows`), its pivots checked:
    /// nothing is touched, and every value counts as passed on.
    pub fn settle(&mut self, rows: usize, theta: &[f64]) {
        self.last_moved = 0;
        self.touched.clear();
        self.touched.resize(rows, false);
        self.pivots_unchecked.clear();
        self.pivots_unchecked.resize(rows, false);
        self.propagated.clear();
        self.propagated.extend_from_slice(theta);
    }

    /// `theta` was solved exactly (up to rounding) by other means at the positions from
    /// `first_scalar` on, and the rows before are taken as solved: nothing is touched (the rows
    /// whose pivots are unchecked stay so).
    pub fn settle_suffix(&mut self, first_scalar: usize, theta: &[f64]) {
        self.touched.iter_mut().for_each(|t| *t = false);
        self.propagated.resize(theta.len(), 0.0);
        self.propagated[first_scalar..].copy_from_slice(&theta[first_scalar..]);
    }

    /// The bottom of R was reordered ([`SqrtInformation::reorder_bottom`]): the values passed on
    /// move with their blocks, and the bottom's rows are touched (their θ is recomputed against
    /// the new rows). `moved[i]` is the (scalar offset, dimension) before the reordering of the
    /// block now at the `i`-th bottom position, whose scalars start at `first_scalar`, from block
    /// row `first_row` on.
    pub fn reorder_bottom(&mut self, first_row: usize, first_scalar: usize, moved: &[(usize, usize)]) {
        super::reorder::move_blocks(&mut self.propagated, first_scalar, moved);
        self.touched[first_row..].iter_mut().for_each(|t| *t = true);
        if let Some(unchecked) = self.pivots_unchecked.get_mut(first_row..) {
            unchecked.iter_mut().for_each(|t| *t = true);
        }
    }

    /// Whether the state fits an R of `rows` block rows and dimension `dim` (and every value passed
    /// on is finite: the check of a loaded checkpoint).
    pub fn fits(&self, rows: usize, dim: usize) -> bool {
        self.touched.len() == rows && self.propagated.len() == dim && self.propagated.iter().all(|v| v.is_finite())
    }

    /// Undo the solve in progress: θ of every row solved so far as it was before.
    fn undo(&self, theta: &mut [f64], scalar_offset: impl Fn(usize) -> usize) {
        let mut at = 0;
        for &k in &self.journal_rows {
            let (base, end) = (scalar_offset(k as usize), scalar_offset(k as usize + 1));
            theta[base..end].copy_from_slice(&self.journal[at..at + end - base]);
            at += end - base;
        }
    }
}

/// The push search is taken when the last solve recomputed at most 1 / this of R's rows.
const PULL_FRACTION: usize = 8;

/// The solve sweeps all of R when the last one moved at least `SWEEP_SHARE.0 / SWEEP_SHARE.1` of
/// its rows. On Victoria Park a pull search cost about 9 ns per row it visits and 80 ns per row it
/// solves, a plain sweep 37 ns per row (`bench/results.md`, session 20): the sweep is the cheaper
/// from about a third of the rows solved on, and the rows solved are 1.15-1.2 times those moved,
/// so from about 0.3 of the rows moved. The next solve is only predicted from the last one: over
/// the logged solves of Victoria Park and Manhattan, shares from 0.3 to 0.5 came out within 2% of
/// each other, and 2/5 among the best on both.
const SWEEP_SHARE: (usize, usize) = (2, 5);

/// The highest set bit of `words[..end]`, looking at the last two words only (a hint for a
/// prefetch, not a search).
#[inline(always)]
fn next_candidate(words: &[u64], end: usize) -> Option<usize> {
    (end.saturating_sub(2)..end).rev().find(|&w| words[w] != 0).map(|w| w * 64 + 63 - words[w].leading_zeros() as usize)
}

/// The largest and finite checks of `progress` for a solved entry `v`.
#[inline(always)]
fn note_magnitude(v: f64, progress: &mut Progress) {
    let magnitude = v.abs();
    progress.finite &= magnitude <= f64::MAX;
    progress.largest = if magnitude > progress.largest { magnitude } else { progress.largest };
}

/// Whether a solved entry `v` moved by more than `threshold` from the value `last` passed on (NaN
/// counts as moved).
#[inline(always)]
fn moved_beyond(v: f64, last: f64, threshold: f64) -> bool {
    !((v - last).abs() <= threshold)
}

/// Row `k` was solved to `theta` (its block): [`note_magnitude`] for each entry, and whether it
/// moved ([`moved_beyond`] `propagated`), noted in `moved_rows`. Returns whether it moved.
#[inline(always)]
fn note_solved_row(k: usize, theta: &[f64], propagated: &[f64], threshold: f64, moved_rows: &mut Vec<u32>, progress: &mut Progress) -> bool {
    let mut moved = false;
    for (&v, &last) in theta.iter().zip(propagated) {
        note_magnitude(v, progress);
        moved |= moved_beyond(v, last, threshold);
    }
    if moved {
        moved_rows.push(k as u32);
    }
    moved
}

/// Every scalar of a block set: for the common block sizes by single stores (a loop over a few
/// bools compiles to a call of memset, 1.2 million of them in a run on Victoria Park).
#[inline(always)]
fn mark_moved(block: &mut [bool]) {
    match block {
        [a, b] => (*a, *b) = (true, true),
        [a, b, c] => (*a, *b, *c) = (true, true, true),
        [a, b, c, d, e, f] => (*a, *b, *c, *d, *e, *f) = (true, true, true, true, true, true),
        _ => block.fill(true),
    }
}

impl SqrtInformation {
    /// Back-substitution of what changed (module docs): recompute θ of the block rows that were
    /// touched or whose pattern holds a block that moved in this solve, in place, from the bottom
    /// of R, or of every row when the last solve moved a large share of them (a sweep). A block
    /// moves when a scalar differs from its `propagated` value by more than
    /// `threshold` (0: by anything); the rows that depend on it are then solved too (module docs:
    /// push, pull or sweep). Pivot checks as in
    /// [`SqrtInformation::back_substitute_checked`]. On a singular pivot, or when a recomputed
    /// entry is not finite ([`ChangedSolve::NonFinite`]), θ and `tracking` are left as they were.
    ///
    /// # Panics
    /// If `theta` or `tracking` do not fit R.
    pub(crate) fn back_substitute_changed(&self, theta: &mut Vec<f64>, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<ChangedSolve, SingularPivot> {
        assert_eq!(theta.len(), self.dim(), "θ must have one entry per scalar column of R");
        assert!(tracking.touched.len() == self.len() && tracking.propagated.len() == self.dim(), "the change tracking does not fit R");
        if tracking.pivots_unchecked.len() != self.len() {
            // (a loaded state: every row's pivots are checked once)
            tracking.pivots_unchecked.clear();
            tracking.pivots_unchecked.resize(self.len(), true);
        }
        // When the last solve moved a large share of the rows, a plain sweep is cheaper than
        // either search.
        tracking.swept = SWEEP_SHARE.1 * tracking.last_moved >= SWEEP_SHARE.0 * self.len() && tracking.touched.contains(&true);
        if tracking.swept {
            return self.sweep(theta, tracking, threshold, scale);
        }
        let view = ThetaView::new(theta);
        // SAFETY: one thread; θ has R's dimension.
        let solved = unsafe { self.solve_changed_rows(view, tracking, threshold, scale) };
        match solved {
            Ok(ChangedSolve::Solved { .. }) => {
                for &k in &tracking.moved_rows {
                    let (base, d) = (self.scalar_offset(k as usize), self.block_dim(k as usize));
                    copy_small(&mut tracking.propagated[base..base + d], &theta[base..base + d]);
                }
                tracking.last_moved = tracking.moved_rows.len();
                tracking.touched.iter_mut().for_each(|t| *t = false);
            }
            _ => tracking.undo(theta, |k| self.scalar_offset(k)),
        }
        solved
    }

    /// The loop of [`SqrtInformation::back_substitute_changed`], with the AVX2 + FMA build of the
    /// row kernel when the CPU has it.
    ///
    /// # Safety
    /// `view` is θ of R's dimension, and `tracking` fits R.
    unsafe fn solve_changed_rows(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<ChangedSolve, SingularPivot> {
        #[cfg(target_arch = "x86_64")]
        if super::simd::has_avx2_fma() {
            return self.solve_changed_rows_avx2(view, tracking, threshold, scale);
        }
        self.solve_changed_rows_generic(view, tracking, threshold, scale)
    }

    /// [`SqrtInformation::solve_changed_rows`] compiled for AVX2 + FMA.
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_changed_rows`], and the CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn solve_changed_rows_avx2(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<ChangedSolve, SingularPivot> {
        self.solve_changed_rows_generic(view, tracking, threshold, scale)
    }

    /// # Safety
    /// As [`SqrtInformation::solve_changed_rows`].
    #[inline(always)]
    unsafe fn solve_changed_rows_generic(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<ChangedSolve, SingularPivot> {
        tracking.moved_rows.clear();
        tracking.journal_rows.clear();
        tracking.journal.clear();
        let mut progress = Progress { solved: 0, entries: 0, largest: 0.0, finite: true };
        // Two searches find the same rows. Push marks the dependants of each row that moved: its
        // cost is that of the rows solved and their columns, best when few rows move. Pull checks
        // each row's pattern against the moved blocks, stopping at the first: its cost is that of
        // the rows from the bottom of R to the smallest position that can change, best when many
        // move (an exact solve after a loop closure). The last solve's count
        // chooses.
        if self.has_dependants() && PULL_FRACTION * tracking.last_solved <= self.len() {
            self.push_rows(view, tracking, threshold, scale, &mut progress)?;
        } else {
            self.pull_rows(view, tracking, threshold, scale, &mut progress)?;
        }
        tracking.last_solved = progress.solved;
        Ok(if progress.finite { ChangedSolve::Solved { rows: progress.solved, largest: progress.largest, entries: progress.entries } } else { ChangedSolve::NonFinite })
    }

    /// The sweep of [`SqrtInformation::back_substitute_changed`]: every row solved (eq. 9) into
    /// a second buffer, which then becomes θ; in flat passes over it
    /// ([`SqrtInformation::sweep_checks`]), the rows that moved (by more than `threshold` from
    /// their `propagated` values) into `moved_rows` and the largest and finite checks; then every
    /// value counts as passed on. A sweep reads only θ it has itself solved
    /// (each row's pattern lies to its right), so it needs neither the old θ nor a journal, and a
    /// failed one leaves θ and the tracking as they were.
    fn sweep(&self, theta: &mut Vec<f64>, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<ChangedSolve, SingularPivot> {
        let mut solved = std::mem::take(&mut tracking.journal);
        // Only the length matters: every entry is written before it is read, so the entries
        // already there stay (a growing R fills only the new tail, not the whole buffer).
        solved.resize(self.dim(), 0.0);
        // SAFETY: one thread; the buffer has R's dimension.
        let outcome = unsafe { self.solve_rows(0..self.len(), ThetaView::new(&mut solved), scale, Some(&tracking.pivots_unchecked)) };
        if let Err(pivot) = outcome {
            tracking.journal = solved;
            return Err(pivot);
        }
        let mut progress = Progress { solved: self.len(), entries: self.nnz(), largest: 0.0, finite: true };
        self.sweep_checks(&solved, &tracking.propagated, threshold, &mut progress, &mut tracking.moved, &mut tracking.moved_rows);
        if !progress.finite {
            tracking.journal = solved;
            tracking.last_solved = progress.solved;
            return Ok(ChangedSolve::NonFinite);
        }
        tracking.propagated.copy_from_slice(&solved);
        std::mem::swap(theta, &mut solved);
        tracking.journal = solved;
        tracking.last_solved = progress.solved;
        tracking.last_moved = tracking.moved_rows.len();
        tracking.touched.iter_mut().for_each(|t| *t = false);
        // (every row was solved, and the flagged ones checked)
        tracking.pivots_unchecked.iter_mut().for_each(|t| *t = false);
        Ok(ChangedSolve::Solved { rows: progress.solved, largest: progress.largest, entries: progress.entries })
    }

    /// The checks of [`note_solved_row`] for a sweep, as flat passes over all of θ (`solved`):
    /// the largest and finite into `progress`, each scalar's [`moved_beyond`] into `moved`, then
    /// the rows with a moved scalar into `moved_rows`, from the bottom. With the AVX2 build when
    /// the CPU has it: the first two passes run four scalars at a time.
    fn sweep_checks(&self, solved: &[f64], propagated: &[f64], threshold: f64, progress: &mut Progress, moved: &mut Vec<bool>, moved_rows: &mut Vec<u32>) {
        #[cfg(target_arch = "x86_64")]
        if super::simd::has_avx2_fma() {
            // SAFETY: the CPU has AVX2 and FMA.
            unsafe { self.sweep_checks_avx2(solved, propagated, threshold, progress, moved, moved_rows) };
            return;
        }
        self.sweep_checks_generic(solved, propagated, threshold, progress, moved, moved_rows);
    }

    /// [`SqrtInformation::sweep_checks`] compiled for AVX2 + FMA.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sweep_checks_avx2(&self, solved: &[f64], propagated: &[f64], threshold: f64, progress: &mut Progress, moved: &mut Vec<bool>, moved_rows: &mut Vec<u32>) {
        self.sweep_checks_generic(solved, propagated, threshold, progress, moved, moved_rows);
    }

    #[inline(always)]
    fn sweep_checks_generic(&self, solved: &[f64], propagated: &[f64], threshold: f64, progress: &mut Progress, moved: &mut Vec<bool>, moved_rows: &mut Vec<u32>) {
        let n = self.dim();
        let (solved, propagated) = (&solved[..n], &propagated[..n]);
        // Four independent lanes: the largest magnitude and the conjunction do not depend on the
        // order in which the entries are seen.
        let mut largest = [0.0f64; 4];
        let mut finite = [true; 4];
        let chunks = solved.chunks_exact(4);
        let rest = chunks.remainder();
        for chunk in chunks {
            for lane in 0..4 {
                let magnitude = chunk[lane].abs();
                finite[lane] &= magnitude <= f64::MAX;
                largest[lane] = if magnitude > largest[lane] { magnitude } else { largest[lane] };
            }
        }
        for lane in 0..4 {
            progress.finite &= finite[lane];
            progress.largest = if largest[lane] > progress.largest { largest[lane] } else { progress.largest };
        }
        for &v in rest {
            note_magnitude(v, progress);
        }
        moved.clear();
        moved.extend(solved.iter().zip(propagated).map(|(&v, &last)| moved_beyond(v, last, threshold)));
        moved_rows.clear();
        let offsets = &self.scalar_offsets;
        for k in (0..self.len()).rev() {
            if moved[offsets[k]..offsets[k + 1]].contains(&true) {
                moved_rows.push(k as u32);
            }
        }
    }

    /// The push search of [`SqrtInformation::solve_changed_rows_generic`].
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_changed_rows`], and R's dependants are current.
    #[inline(always)]
    unsafe fn push_rows(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>, progress: &mut Progress) -> Result<(), SingularPivot> {
        let len = self.len();
        let mut candidates = std::mem::take(&mut tracking.candidates);
        candidates.clear();
        candidates.resize(len.div_ceil(64), 0);
        for (k, &t) in tracking.touched.iter().enumerate() {
            if t {
                candidates[k >> 6] |= 1u64 << (k & 63);
            }
        }
        let mut gathered = Vec::new();
        let mut end = candidates.len();
        let mut outcome = Ok(());
        while end > 0 {
            let word = candidates[end - 1];
            if word == 0 {
                end -= 1;
                continue;
            }
            let bit = 63 - word.leading_zeros() as usize;
            candidates[end - 1] = word & !(1u64 << bit);
            let k = (end - 1) * 64 + bit;
            // The rows live in separate allocations: ask for the next candidate's while this one
            // is solved.
            if let Some(next) = next_candidate(&candidates, end) {
                self.prefetch_row(next);
            }
            match self.solve_tracked(k, view, tracking, threshold, scale, &mut gathered, progress) {
                Ok(true) => {
                    for &i in self.dependants(k).expect("push needs R's dependants") {
                        let i = i as usize;
                        candidates[i >> 6] |= 1u64 << (i & 63);
                    }
                }
                Ok(false) => {}
                Err(pivot) => {
                    outcome = Err(pivot);
                    break;
                }
            }
        }
        tracking.candidates = candidates;
        outcome
    }

    /// The pull search of [`SqrtInformation::solve_changed_rows_generic`].
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_changed_rows`].
    #[inline(always)]
    unsafe fn pull_rows(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>, progress: &mut Progress) -> Result<(), SingularPivot> {
        let mut moved = std::mem::take(&mut tracking.moved);
        let mut moved_block = std::mem::take(&mut tracking.moved_block);
        let mut ancestor_moved = std::mem::take(&mut tracking.ancestor_moved);
        moved.clear();
        moved.resize(self.dim(), false);
        moved_block.clear();
        moved_block.resize(self.len(), false);
        ancestor_moved.clear();
        ancestor_moved.resize(self.len(), false);
        let mut gathered = Vec::new();
        let mut outcome = Ok(());
        // At positions before both the first touched row and the first row with a moved block in
        // its pattern (the first of each moved row's dependants, when the transposed pattern is
        // current), no row is solved: the search stops there instead of visiting the rest of R.
        let len = self.len();
        let lowest_touched = tracking.touched.iter().position(|&t| t).unwrap_or(len);
        let stops = self.has_dependants();
        let mut lowest_reached = usize::MAX;
        // (the loop's per-row state as slices of R's length, and the choice between the pattern
        // heads and the rows made once: a visited row that is not solved costs a few loads)
        let touched = std::mem::take(&mut tracking.touched);
        let (touched_rows, ancestor_rows) = (&touched[..len], &mut ancestor_moved[..len]);
        let heads = self.pattern_heads();
        // the parent in the elimination tree: the first block right of the diagonal
        let parent = |k: usize| super::parent_in(heads, &self.rows, k);
        for k in (0..len).rev() {
            if stops && k < lowest_touched && k < lowest_reached {
                break;
            }
            let parent_k = parent(k);
            if parent_k != super::NO_PARENT {
                let p = parent_k as usize;
                ancestor_rows[k] = ancestor_rows[p] || moved_block[p];
            }
            if !touched_rows[k] && !(ancestor_rows[k] && self.pattern_moved(k, &moved, &moved_block)) {
                continue;
            }
            // Ask for the next row while this one is solved if it will likely be solved too:
            // touched, or its parent is this row or has moved or has a moved ancestor.
            if k > 0 {
                let next = k - 1;
                let parent_next = parent(next);
                let likely = touched_rows[next] || (parent_next != super::NO_PARENT && { let p = parent_next as usize; p == k || ancestor_rows[p] || moved_block[p] });
                if likely {
                    self.prefetch_row(next);
                }
            }
            match self.solve_tracked(k, view, tracking, threshold, scale, &mut gathered, progress) {
                Ok(true) => {
                    let (base, d) = (self.scalar_offset(k), self.block_dim(k));
                    mark_moved(&mut moved[base..base + d]);
                    moved_block[k] = true;
                    if let Some(&lowest) = self.dependants(k).and_then(|list| list.first()) {
                        lowest_reached = lowest_reached.min(lowest as usize);
                    }
                }
                Ok(false) => {}
                Err(pivot) => {
                    outcome = Err(pivot);
                    break;
                }
            }
        }
        tracking.touched = touched;
        tracking.moved = moved;
        tracking.moved_block = moved_block;
        tracking.ancestor_moved = ancestor_moved;
        outcome
    }

    /// Solve row `k` for either search, recording θ_K's old value in the journal and, if it moved
    /// (by more than `threshold` from what its dependants last saw), the row in `moved_rows`.
    /// Returns whether it moved.
    ///
    /// # Safety
    /// As [`SqrtInformation::solve_changed_rows`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn solve_tracked(&self, k: usize, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>, gathered: &mut Vec<f64>, progress: &mut Progress) -> Result<bool, SingularPivot> {
        let (base, d) = (self.scalar_offset(k), self.block_dim(k));
        tracking.journal_rows.push(k as u32);
        // (element by element: a block is a few scalars, and a memcpy call costs more)
        tracking.journal.extend(view.slice(base, d).iter().copied());
        let check = tracking.pivots_unchecked[k];
        self.solve_row(k, view, gathered, scale, check)?;
        // (checked now, whether or not this solve succeeds as a whole)
        tracking.pivots_unchecked[k] = false;
        progress.solved += 1;
        progress.entries += self.row(k).nnz();
        Ok(note_solved_row(k, view.slice(base, d), &tracking.propagated[base..base + d], threshold, &mut tracking.moved_rows, progress))
    }

    /// Whether a block of row `k`'s pattern right of the diagonal moved (`moved_block` per block
    /// row, `moved` per scalar: every scalar of a moved block is set, so the first of each block
    /// stands for it). A pattern that fits the row's [`PatternHead`] is tested there, without
    /// reading the row's own allocations.
    ///
    /// [`PatternHead`]: super::PatternHead
    #[inline(always)]
    fn pattern_moved(&self, k: usize, moved: &[bool], moved_block: &[bool]) -> bool {
        if let Some(head) = self.pattern_head(k) {
            let blocks = head[0] as usize;
            if blocks <= super::HEAD_BLOCKS {
                return head[1..=blocks].iter().any(|&p| moved_block[p as usize]);
            }
        }
        match self.theta_index(k) {
            Some(index) => index.iter().any(|&i| moved[i as usize]),
            None => self.row(k).cols.iter().skip(1).any(|&p| moved[self.scalar_offset(p)]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::{LinearizedRows, Workspace};
    use crate::testing::Rng;

    /// The rows a successful changed-only solve recomputed.
    fn rows_solved(solve: Result<ChangedSolve, SingularPivot>) -> usize {
        match solve.unwrap() {
            ChangedSolve::Solved { rows, .. } => rows,
            ChangedSolve::NonFinite => panic!("non-finite solve"),
        }
    }

    /// A random chain-with-loops system: `n` blocks of dimension 1-3, each new block tied to the
    /// previous one and, sometimes, to a random older one.
    fn random_rows(rng: &mut Rng, dims: &[usize], k: usize) -> Vec<(Vec<usize>, LinearizedRows)> {
        let mut out = Vec::new();
        let mut factor = |positions: Vec<usize>, rng: &mut Rng| {
            let rows = positions.iter().map(|&p| dims[p]).max().unwrap_or(1);
            let blocks = positions.iter().map(|&p| (0..rows * dims[p]).map(|_| rng.uniform(-1.0, 1.0)).collect()).collect();
            let rhs = (0..rows).map(|_| rng.uniform(-1.0, 1.0)).collect();
            out.push((positions, LinearizedRows { rows, blocks, rhs }));
        };
        if k == 0 {
            factor(vec![0], rng);
        } else {
            factor(vec![k - 1, k], rng);
            if k > 3 && rng.uniform(0.0, 1.0) < 0.3 {
                let old = (rng.uniform(0.0, 1.0) * (k - 2) as f64) as usize;
                factor(vec![old, k], rng);
            }
        }
        out
    }

    /// Step `k` of [`random_rows`]' system: block `k` added to R, θ and the tracking, then its
    /// factors' rows, the rows they touch recorded.
    fn grow(rng: &mut Rng, dims: &[usize], k: usize, r: &mut SqrtInformation, ws: &mut Workspace, tracking: &mut ChangeTracking, theta: &mut Vec<f64>) {
        r.push_variable(dims[k]);
        theta.resize(r.dim(), 0.0);
        tracking.extend(r.len(), theta);
        for (positions, rows) in random_rows(rng, dims, k) {
            r.add_linearized_rows(&positions, &rows, ws);
            for &t in ws.touched() {
                tracking.touch(t);
            }
        }
    }

    /// Grow R step by step; after each step solve by changed rows only and compare with a full
    /// back-substitution. Returns the largest difference and the rows the changed-only solves did.
    fn run(threshold: f64, seed: u64) -> (f64, usize, usize) {
        run_with(threshold, seed, None)
    }

    /// [`run`] with the search forced before each solve (`Some(true)` push, `Some(false)` pull),
    /// or chosen as the solver chooses it (`None`).
    fn run_with(threshold: f64, seed: u64, push: Option<bool>) -> (f64, usize, usize) {
        run_forced(threshold, seed, push, false)
    }

    /// [`run_with`], every solve a sweep if `sweep`.
    fn run_forced(threshold: f64, seed: u64, push: Option<bool>, sweep: bool) -> (f64, usize, usize) {
        let mut rng = Rng::new(seed);
        let n = 120;
        let dims: Vec<usize> = (0..n).map(|_| 1 + (rng.uniform(0.0, 3.0) as usize).min(2)).collect();
        let mut r = SqrtInformation::new();
        let mut ws = Workspace::default();
        let mut tracking = ChangeTracking::new();
        let mut theta = Vec::new();
        let (mut worst, mut solved, mut full) = (0.0f64, 0, 0);
        for k in 0..n {
            grow(&mut rng, &dims, k, &mut r, &mut ws, &mut tracking, &mut theta);
            match push {
                Some(true) => tracking.last_solved = 0,
                Some(false) => tracking.last_solved = usize::MAX / PULL_FRACTION,
                None => {}
            }
            if sweep {
                tracking.last_moved = r.len();
            } else if push.is_some() {
                tracking.last_moved = 0;
            }
            solved += rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, threshold, None));
            full += r.len();
            let mut reference = vec![0.0; r.dim()];
            r.back_substitute(&mut reference).unwrap();
            for (a, b) in theta.iter().zip(&reference) {
                worst = worst.max((a - b).abs() / (1.0 + b.abs()));
            }
        }
        (worst, solved, full)
    }

    #[test]
    fn threshold_zero_equals_a_full_back_substitution_bit_for_bit() {
        for seed in 1..6 {
            let (worst, solved, full) = run(0.0, seed);
            assert_eq!(worst, 0.0, "seed {seed}");
            assert!(solved <= full);
        }
    }

    /// The work a solve reports is the nonzeros of R in the rows it recomputed: all of R after
    /// `touch_all`, and after each step's updates those of the rows it journaled, by push and pull.
    #[test]
    fn the_entries_reported_are_those_of_the_rows_recomputed() {
        for push in [true, false] {
            let mut rng = Rng::new(7);
            let dims: Vec<usize> = (0..60).map(|_| 1 + (rng.uniform(0.0, 3.0) as usize).min(2)).collect();
            let (mut r, mut ws, mut tracking, mut theta) = (SqrtInformation::new(), Workspace::default(), ChangeTracking::new(), Vec::new());
            let mut partial = 0;
            for k in 0..dims.len() {
                grow(&mut rng, &dims, k, &mut r, &mut ws, &mut tracking, &mut theta);
                tracking.last_solved = if push { 0 } else { usize::MAX / PULL_FRACTION };
                tracking.last_moved = 0;
                r.ensure_dependants();
                let ChangedSolve::Solved { rows, entries, .. } = r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None).unwrap() else { panic!("non-finite") };
                let journaled: usize = tracking.journal_rows.iter().map(|&j| r.row(j as usize).nnz()).sum();
                assert_eq!((rows, entries), (tracking.journal_rows.len(), journaled), "step {k}, push {push}");
                partial += usize::from(rows < r.len());
            }
            assert!(partial > 0, "some solves recomputed only part of R");
            tracking.touch_all();
            let ChangedSolve::Solved { rows, entries, .. } = r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None).unwrap() else { panic!("non-finite") };
            assert_eq!((rows, entries), (r.len(), r.nnz()), "push {push}");
        }
    }

    #[test]
    fn push_and_pull_solve_the_same_rows_to_the_same_bits() {
        for threshold in [0.0, 1e-3] {
            for seed in 1..4 {
                let push = run_with(threshold, seed, Some(true));
                let pull = run_with(threshold, seed, Some(false));
                assert_eq!(push.1, pull.1, "seed {seed}, threshold {threshold}: rows solved");
                assert_eq!(push.0.to_bits(), pull.0.to_bits(), "seed {seed}, threshold {threshold}: difference from the full solve");
                if threshold == 0.0 {
                    assert_eq!(push.0, 0.0);
                }
            }
        }
    }

    /// A sweep solves every row, to the bits of a full back-substitution with or without a
    /// threshold (it is one), and leaves every value passed on; the solver sweeps on its own once
    /// a solve moved most rows.
    #[test]
    fn a_sweep_is_a_full_back_substitution() {
        for threshold in [0.0, 1e-3] {
            for seed in 1..4 {
                let (worst, solved, full) = run_forced(threshold, seed, None, true);
                assert_eq!(worst, 0.0, "seed {seed}, threshold {threshold}");
                assert_eq!(solved, full, "seed {seed}, threshold {threshold}");
            }
        }
        let mut r = SqrtInformation::new();
        let (mut ws, mut tracking, mut theta) = (Workspace::default(), ChangeTracking::new(), Vec::new());
        for k in 0..4 {
            add_chain_link(k, &mut r, &mut ws, &mut tracking, &mut theta);
            rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None));
        }
        // a prior on the last position moves every row: the next solve solves them all, and the
        // one after it sweeps even when only the top row was touched
        r.add_linearized_rows(&[3], &LinearizedRows { rows: 1, blocks: vec![vec![1.0]], rhs: vec![5.0] }, &mut ws);
        ws.touched().iter().for_each(|&t| tracking.touch(t));
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 4);
        assert_eq!(tracking.last_moved, 4);
        assert_eq!(tracking.propagated, theta);
        // one row touched: swept all the same, and nothing moved
        tracking.touch(0);
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 4, "swept");
        assert_eq!(tracking.last_moved, 0, "nothing moved in the sweep");
        tracking.touch(0);
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 1, "no sweep");
        // nothing touched: no sweep
        tracking.last_moved = 4;
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 0);
        let mut reference = vec![0.0; r.dim()];
        r.back_substitute(&mut reference).unwrap();
        assert_eq!(theta, reference);
        assert_close(&theta, &[1.2, 2.4, 3.6, 4.8]);
    }

    #[test]
    fn a_failed_sweep_leaves_theta_and_the_tracking_as_they_were() {
        let mut r = SqrtInformation::new();
        let (mut ws, mut tracking, mut theta) = (Workspace::default(), ChangeTracking::new(), Vec::new());
        for k in 0..3 {
            add_chain_link(k, &mut r, &mut ws, &mut tracking, &mut theta);
        }
        tracking.last_moved = 3;
        let (theta_before, tracking_before) = (theta.clone(), tracking.clone());
        let mut huge = vec![1.0; r.dim()];
        huge[0] = 1e20;
        assert!(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, Some((&huge, 1e-8))).is_err());
        assert!(tracking.swept, "the failed solve was a sweep");
        assert_eq!(theta, theta_before);
        assert_eq!(tracking, tracking_before);
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 3);
        assert!(tracking.swept);
        assert_close(&theta, &[1.0, 2.0, 3.0]);
    }

    /// θ equals `expected` up to the rounding of the updates (reflections, whose arithmetic is not
    /// exact even on a chain of ones).
    fn assert_close(theta: &[f64], expected: &[f64]) {
        assert_eq!(theta.len(), expected.len());
        assert!(theta.iter().zip(expected).all(|(a, b)| (a - b).abs() <= 1e-12 * (1.0 + b.abs())), "{theta:?} against {expected:?}");
    }

    /// Link `k` of a chain of scalars: x0 = 1 (k = 0), else x_k − x_(k−1) = 1, every pivot 1; the
    /// rows it touches are recorded.
    fn add_chain_link(k: usize, r: &mut SqrtInformation, ws: &mut Workspace, tracking: &mut ChangeTracking, theta: &mut Vec<f64>) {
        r.push_variable(1);
        theta.resize(r.dim(), 0.0);
        tracking.extend(r.len(), theta);
        let rows = if k == 0 { LinearizedRows { rows: 1, blocks: vec![vec![1.0]], rhs: vec![1.0] } } else { LinearizedRows { rows: 1, blocks: vec![vec![-1.0], vec![1.0]], rhs: vec![1.0] } };
        let positions: Vec<usize> = if k == 0 { vec![0] } else { vec![k - 1, k] };
        r.add_linearized_rows(&positions, &rows, ws);
        for &t in ws.touched() {
            tracking.touch(t);
        }
    }

    #[test]
    fn a_failed_solve_leaves_theta_and_the_tracking_as_they_were() {
        let mut r = SqrtInformation::new();
        let mut ws = Workspace::default();
        let mut tracking = ChangeTracking::new();
        let mut theta = Vec::new();
        for k in 0..3 {
            add_chain_link(k, &mut r, &mut ws, &mut tracking, &mut theta);
        }
        let (theta_before, tracking_before) = (theta.clone(), tracking.clone());
        // A column norm of 1e20 calls x0's pivot negligible: the solve fails at the last row it
        // solves, after x2 and x1 were written.
        let mut huge = vec![1.0; r.dim()];
        huge[0] = 1e20;
        assert!(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, Some((&huge, 1e-8))).is_err());
        assert_eq!(theta, theta_before);
        assert_eq!(tracking, tracking_before);
        // and then it solves
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 3);
        assert_close(&theta, &[1.0, 2.0, 3.0]);
    }

    /// A prior x_`position` = `value` on the chain of [`add_chain_link`], the rows it touches
    /// recorded. On x1: rows 1 and 2 are touched (not 0), and x1 moves, so row 0 is solved again
    /// through its pattern; on x0: row 0 changes.
    fn add_prior(position: usize, value: f64, r: &mut SqrtInformation, ws: &mut Workspace, tracking: &mut ChangeTracking) {
        r.add_linearized_rows(&[position], &LinearizedRows { rows: 1, blocks: vec![vec![1.0]], rhs: vec![value] }, ws);
        for &t in ws.touched() {
            tracking.touch(t);
        }
    }

    /// The chain of [`add_chain_link`] over three scalars, solved once by a changed-only solve
    /// with `scale`.
    fn solved_chain(scale: Option<(&[f64], f64)>) -> (SqrtInformation, Workspace, ChangeTracking, Vec<f64>) {
        let mut r = SqrtInformation::new();
        let (mut ws, mut tracking, mut theta) = (Workspace::default(), ChangeTracking::new(), Vec::new());
        for k in 0..3 {
            add_chain_link(k, &mut r, &mut ws, &mut tracking, &mut theta);
        }
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, scale)), 3);
        (r, ws, tracking, theta)
    }

    /// The next changed-only solve of `r` forced to be a sweep (0), a push (1) or a pull (2).
    fn force_search(mode: usize, r: &mut SqrtInformation, tracking: &mut ChangeTracking) {
        r.ensure_dependants();
        tracking.last_moved = if mode == 0 { r.len() } else { 0 };
        tracking.last_solved = if mode == 1 { 0 } else { usize::MAX / PULL_FRACTION };
    }

    /// The position of the pivot a changed-only solve of `mode` ([`force_search`]) refuses
    /// against the scale `squares` (tolerance 1e-8); panics if it solves.
    fn refused_at(mode: usize, r: &mut SqrtInformation, tracking: &mut ChangeTracking, theta: &mut Vec<f64>, squares: &[f64]) -> usize {
        force_search(mode, r, tracking);
        r.back_substitute_changed(theta, tracking, 0.0, Some((squares, 1e-8))).unwrap_err().position
    }

    #[test]
    fn a_pivot_that_passed_is_not_checked_again_until_its_row_changes() {
        for mode in 0..3 {
            pivot_checked_until_changed(mode);
        }
    }

    fn pivot_checked_until_changed(mode: usize) {
        let normal = vec![1.0; 3];
        let (mut r, mut ws, mut tracking, mut theta) = solved_chain(Some((&normal, 1e-8)));
        add_prior(1, 5.0, &mut r, &mut ws, &mut tracking);
        assert!(!tracking.touched[0] && tracking.touched[1]);
        // Row 0 is solved again (x1 moved) but has not changed: a scale that would call its
        // pivot negligible is not applied to it, and the solution is a full back-substitution's.
        let mut huge = normal.clone();
        huge[0] = 1e20;
        force_search(mode, &mut r, &mut tracking);
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, Some((&huge, 1e-8)))), 3, "mode {mode}");
        assert_eq!(tracking.swept, mode == 0);
        let mut reference = vec![0.0; r.dim()];
        r.back_substitute(&mut reference).unwrap();
        assert_eq!(theta, reference);
        // once row 0 changes, its pivot is checked again
        add_prior(0, 1.0, &mut r, &mut ws, &mut tracking);
        assert_eq!(refused_at(mode, &mut r, &mut tracking, &mut theta, &huge), 0, "mode {mode}");
    }

    #[test]
    fn a_row_changed_before_a_solved_suffix_has_its_pivots_checked_at_its_next_solve() {
        for mode in 0..3 {
            pivot_checked_after_suffix(mode);
        }
    }

    fn pivot_checked_after_suffix(mode: usize) {
        let (mut r, mut ws, mut tracking, mut theta) = solved_chain(None);
        // Row 0 changes, then the rows from position 1 on are solved by other means and the
        // rows before taken as solved (the solver's new-variables shortcut): nothing is touched,
        // but row 0's pivot has not been checked since it changed.
        add_prior(0, 1.0, &mut r, &mut ws, &mut tracking);
        r.back_substitute_from(&mut theta, 1, None).unwrap();
        tracking.settle_suffix(r.scalar_offset(1), &theta);
        assert!(!tracking.touched.contains(&true));
        add_prior(1, 5.0, &mut r, &mut ws, &mut tracking);
        let mut huge = vec![1.0; r.dim()];
        huge[0] = 1e20;
        assert_eq!(refused_at(mode, &mut r, &mut tracking, &mut theta, &huge), 0, "mode {mode}");
    }

    #[test]
    fn a_threshold_solves_fewer_rows_and_stays_close() {
        for seed in 1..6 {
            let (_, exact, _) = run(0.0, seed);
            let (worst, approximate, _) = run(1e-3, seed);
            assert!(approximate < exact, "seed {seed}: {approximate} rows against {exact}");
            assert!(worst < 0.1, "seed {seed}: {worst}");
        }
    }

    /// The pull search's pattern test through the rows' pattern heads answers as the test through
    /// their θ index and as the rows' own patterns, for rows that fit a head and rows that do not,
    /// over random sets of moved blocks.
    #[test]
    fn the_pattern_test_through_the_heads_matches_the_rows() {
        let mut rng = Rng::new(11);
        let n = 150;
        let dims: Vec<usize> = (0..n).map(|_| 1 + (rng.uniform(0.0, 3.0) as usize).min(2)).collect();
        let (mut r, mut ws, mut tracking, mut theta) = (SqrtInformation::new(), Workspace::default(), ChangeTracking::new(), Vec::new());
        for k in 0..n {
            grow(&mut rng, &dims, k, &mut r, &mut ws, &mut tracking, &mut theta);
        }
        let (mut fit, mut wide) = (0, 0);
        for trial in 0..20 {
            let moved_block: Vec<bool> = (0..r.len()).map(|_| rng.uniform(0.0, 1.0) < 0.02 + 0.01 * trial as f64).collect();
            let moved: Vec<bool> = (0..r.len()).flat_map(|j| std::iter::repeat_n(moved_block[j], r.block_dim(j))).collect();
            for k in 0..r.len() {
                let row = r.row(k);
                let truth = row.cols[1..].iter().any(|&p| moved_block[p]);
                assert_eq!(r.pattern_moved(k, &moved, &moved_block), truth, "row {k}, trial {trial}");
                let head = r.pattern_head(k).expect("kept by the updates");
                assert_eq!(head[0] as usize, row.cols.len() - 1, "row {k}: the head's block count");
                if row.cols.len() - 1 <= crate::sparse::HEAD_BLOCKS {
                    fit += 1;
                    assert!(head[1..row.cols.len()].iter().zip(&row.cols[1..]).all(|(&h, &p)| h as usize == p), "row {k}: the head's positions");
                } else {
                    wide += 1;
                }
            }
        }
        assert!(fit > 0 && wide > 0, "rows of both kinds ({fit} fit a head, {wide} do not)");
    }

    #[test]
    fn untouched_rows_are_not_solved() {
        let mut r = SqrtInformation::new();
        let mut ws = Workspace::default();
        let mut tracking = ChangeTracking::new();
        let mut theta = Vec::new();
        for k in 0..4 {
            add_chain_link(k, &mut r, &mut ws, &mut tracking, &mut theta);
            rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None));
        }
        assert_close(&theta, &[1.0, 2.0, 3.0, 4.0]);
        // (no sweep: the changed-only search)
        tracking.last_moved = 0;
        // nothing touched: nothing solved
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 0);
        // a prior on the last position moves it, and every row above depends on it
        r.add_linearized_rows(&[3], &LinearizedRows { rows: 1, blocks: vec![vec![1.0]], rhs: vec![5.0] }, &mut ws);
        for &t in ws.touched() {
            tracking.touch(t);
        }
        assert_eq!(rows_solved(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None)), 4);
    }
}
