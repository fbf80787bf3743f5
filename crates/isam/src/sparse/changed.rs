//! Back-substitution of what changed (beyond the paper: its section VIII's outlook, iSAM2's
//! "wildfire").
//!
//! Row K of Rθ = d is solved by θ_K = R_KK⁻¹ (d_K − Σ_{J>K} R_KJ θ_J) (eq. 9). If neither row K of
//! [R | d] nor θ_J of any block J in its pattern changed since θ_K was last computed, θ_K is what it
//! was, bit for bit: the solve may skip the row. [`ChangeTracking`] records the block rows that the
//! Givens updates (eqs. 10-11) and new variables touched; [`SqrtInformation::back_substitute_changed`]
//! walks R from the bottom and recomputes a row only if it was touched or a block of its pattern
//! moved in this solve.
//!
//! With threshold 0 a block moves when any of its scalars changed at all, and the result equals a
//! full back-substitution exactly. A threshold τ > 0 lets a block move only when a scalar differs
//! by more than τ from the value its dependants last saw (`propagated`): smaller changes are kept in
//! the block itself but not passed on, so each θ_J a row was solved with is within τ of the current
//! one, and the solution is approximate.

use super::solve::{SingularPivot, ThetaView};
use super::SqrtInformation;

/// Which block rows of [R | d] changed since the last solve, and the solution values the rows
/// were last solved against: the state of [`SqrtInformation::back_substitute_changed`].
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChangeTracking {
    /// Per block row: touched since the last solve (its θ must be recomputed).
    touched: Vec<bool>,
    /// Per scalar: θ as last passed on to the rows that depend on it.
    propagated: Vec<f64>,
    /// Per scalar, during one solve: the block moved in this solve (reset at the start of each).
    #[serde(skip)]
    moved: Vec<bool>,
    /// Per block row, during one solve: a block on the path to the root of the elimination tree
    /// moved. A row's pattern lies on that path (the blocks right of its diagonal are its
    /// ancestors), so an untouched row without it is skipped without reading its pattern.
    #[serde(skip)]
    ancestor_moved: Vec<bool>,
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
        self.propagated.extend_from_slice(&theta[old..]);
    }

    /// Row `k` of [R | d] changed (a Givens rotation met it).
    pub fn touch(&mut self, k: usize) {
        if let Some(t) = self.touched.get_mut(k) {
            *t = true;
        }
    }

    /// Every row changed, or what changed is not known: the next changed-only solve is a full one.
    pub fn touch_all(&mut self) {
        self.touched.iter_mut().for_each(|t| *t = true);
    }

    /// `theta` is the full solution of the current R and d (rows `rows`): nothing is touched, and
    /// every value counts as passed on.
    pub fn settle(&mut self, rows: usize, theta: &[f64]) {
        self.touched.clear();
        self.touched.resize(rows, false);
        self.propagated.clear();
        self.propagated.extend_from_slice(theta);
    }

    /// `theta` was solved exactly (up to rounding) by other means at the positions from
    /// `first_scalar` on, and the rows before are taken as solved: nothing is touched.
    pub fn settle_suffix(&mut self, first_scalar: usize, theta: &[f64]) {
        self.touched.iter_mut().for_each(|t| *t = false);
        self.propagated.resize(theta.len(), 0.0);
        self.propagated[first_scalar..].copy_from_slice(&theta[first_scalar..]);
    }

    /// Whether the state fits an R of `rows` block rows and dimension `dim`.
    pub fn fits(&self, rows: usize, dim: usize) -> bool {
        self.touched.len() == rows && self.propagated.len() == dim && self.propagated.iter().all(|v| v.is_finite())
    }
}

impl SqrtInformation {
    /// Back-substitution of what changed (module docs): recompute θ of the block rows that were
    /// touched or whose pattern holds a block that moved in this solve, in place, from the bottom
    /// of R. A block moves when a scalar differs from its `propagated` value by more than
    /// `threshold` (0: by anything). Returns the number of block rows solved. Pivot checks as in
    /// [`SqrtInformation::back_substitute_checked`]; on a singular pivot θ is partly updated (the
    /// caller restores it) and `tracking` is as before.
    ///
    /// # Panics
    /// If `theta` or `tracking` do not fit R.
    pub(crate) fn back_substitute_changed(&self, theta: &mut [f64], tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<usize, SingularPivot> {
        assert_eq!(theta.len(), self.dim(), "θ must have one entry per scalar column of R");
        assert!(tracking.fits(self.len(), self.dim()), "the change tracking does not fit R");
        tracking.moved.clear();
        tracking.moved.resize(self.dim(), false);
        tracking.ancestor_moved.clear();
        tracking.ancestor_moved.resize(self.len(), false);
        let view = ThetaView::new(theta);
        // SAFETY: one thread; θ has R's dimension.
        let solved = unsafe { self.solve_changed_rows(view, tracking, threshold, scale) };
        if solved.is_ok() {
            for (i, moved) in tracking.moved.iter().enumerate() {
                if *moved {
                    tracking.propagated[i] = theta[i];
                }
            }
            tracking.touched.iter_mut().for_each(|t| *t = false);
        }
        solved
    }

    /// The loop of [`SqrtInformation::back_substitute_changed`], with the AVX2 + FMA build of the
    /// row kernel when the CPU has it.
    ///
    /// # Safety
    /// `view` is θ of R's dimension, and `tracking` fits R.
    unsafe fn solve_changed_rows(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<usize, SingularPivot> {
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
    unsafe fn solve_changed_rows_avx2(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<usize, SingularPivot> {
        self.solve_changed_rows_generic(view, tracking, threshold, scale)
    }

    /// # Safety
    /// As [`SqrtInformation::solve_changed_rows`].
    #[inline(always)]
    unsafe fn solve_changed_rows_generic(&self, view: ThetaView, tracking: &mut ChangeTracking, threshold: f64, scale: Option<(&[f64], f64)>) -> Result<usize, SingularPivot> {
        let mut gathered = Vec::new();
        let mut solved = 0;
        for k in (0..self.len()).rev() {
            // the parent in the elimination tree: the first block right of the diagonal
            if let Some(parent) = self.parent(k) {
                tracking.ancestor_moved[k] = tracking.ancestor_moved[parent] || tracking.moved[self.scalar_offset(parent)];
            }
            if !tracking.touched[k] && !(tracking.ancestor_moved[k] && self.pattern_moved(k, &tracking.moved)) {
                continue;
            }
            // Ask for the next row while this one is solved if it will likely be solved too:
            // touched, or its parent is this row or has moved or has a moved ancestor.
            if k > 0 {
                let next = k - 1;
                let likely = tracking.touched[next]
                    || self.parent(next).is_some_and(|p| p == k || tracking.ancestor_moved[p] || tracking.moved[self.scalar_offset(p)]);
                if likely {
                    self.prefetch_row(next);
                }
            }
            self.solve_row(k, view, &mut gathered, scale)?;
            solved += 1;
            let (base, d) = (self.scalar_offset(k), self.block_dim(k));
            // (NaN counts as moved: the caller's finiteness check then sees it)
            let moved = (base..base + d).any(|i| !((view.get(i) - tracking.propagated[i]).abs() <= threshold));
            if moved {
                tracking.moved[base..base + d].iter_mut().for_each(|m| *m = true);
            }
        }
        Ok(solved)
    }

    /// Whether a block of row `k`'s pattern right of the diagonal moved (`moved` per scalar; every
    /// scalar of a moved block is set, so the first of each block stands for it).
    #[inline(always)]
    fn pattern_moved(&self, k: usize, moved: &[bool]) -> bool {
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

    /// Grow R step by step; after each step solve by changed rows only and compare with a full
    /// back-substitution. Returns the largest difference and the rows the changed-only solves did.
    fn run(threshold: f64, seed: u64) -> (f64, usize, usize) {
        let mut rng = Rng::new(seed);
        let n = 120;
        let dims: Vec<usize> = (0..n).map(|_| 1 + (rng.uniform(0.0, 3.0) as usize).min(2)).collect();
        let mut r = SqrtInformation::new();
        let mut ws = Workspace::default();
        let mut tracking = ChangeTracking::new();
        let mut theta = Vec::new();
        let (mut worst, mut solved, mut full) = (0.0f64, 0, 0);
        for k in 0..n {
            r.push_variable(dims[k]);
            theta.resize(r.dim(), 0.0);
            tracking.extend(r.len(), &theta);
            for (positions, rows) in random_rows(&mut rng, &dims, k) {
                r.add_linearized_rows(&positions, &rows, &mut ws);
                for &k in ws.touched() {
                    tracking.touch(k);
                }
            }
            solved += r.back_substitute_changed(&mut theta, &mut tracking, threshold, None).unwrap();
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

    #[test]
    fn a_threshold_solves_fewer_rows_and_stays_close() {
        for seed in 1..6 {
            let (_, exact, _) = run(0.0, seed);
            let (worst, approximate, _) = run(1e-3, seed);
            assert!(approximate < exact, "seed {seed}: {approximate} rows against {exact}");
            assert!(worst < 0.1, "seed {seed}: {worst}");
        }
    }

    #[test]
    fn untouched_rows_are_not_solved() {
        let mut r = SqrtInformation::new();
        let mut ws = Workspace::default();
        let mut tracking = ChangeTracking::new();
        let mut theta = Vec::new();
        for k in 0..4 {
            r.push_variable(1);
            theta.resize(r.dim(), 0.0);
            tracking.extend(r.len(), &theta);
            let rows = if k == 0 { LinearizedRows { rows: 1, blocks: vec![vec![1.0]], rhs: vec![1.0] } } else { LinearizedRows { rows: 1, blocks: vec![vec![-1.0], vec![1.0]], rhs: vec![1.0] } };
            let positions: Vec<usize> = if k == 0 { vec![0] } else { vec![k - 1, k] };
            r.add_linearized_rows(&positions, &rows, &mut ws);
            for &t in ws.touched() {
                tracking.touch(t);
            }
            r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None).unwrap();
        }
        assert_eq!(theta, vec![1.0, 2.0, 3.0, 4.0]);
        // nothing touched: nothing solved
        assert_eq!(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None).unwrap(), 0);
        // a prior on the last position moves it, and every row above depends on it
        r.add_linearized_rows(&[3], &LinearizedRows { rows: 1, blocks: vec![vec![1.0]], rhs: vec![5.0] }, &mut ws);
        for &t in ws.touched() {
            tracking.touch(t);
        }
        assert_eq!(r.back_substitute_changed(&mut theta, &mut tracking, 0.0, None).unwrap(), 4);
    }
}
