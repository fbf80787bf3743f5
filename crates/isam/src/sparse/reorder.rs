//! Reordering the bottom of R without relinearizing (beyond the paper: its batch steps, section
//! IV-B, reorder and refactor all of R, at a new linearization point).
//!
//! Split R at a position into the top block rows P and the bottom ones S:
//! R = [R_PP R_PS; 0 R_SS], with RᵀR = AᵀA = Λ (eqs. 7-8). Blockwise, Λ_SS = R_PSᵀR_PS + R_SSᵀR_SS, so
//! the information of the bottom once the top is eliminated (its Schur complement) is
//!
//! > R_SSᵀR_SS = Λ_SS − R_PSᵀR_PS,  Λ_SS = Σ_f A_f,Sᵀ A_f,S  (1)
//!
//! over the factors f that touch S, linearized at the same point as R. Its pattern is that of the
//! elimination of P: a clique over the S-part of each top row's pattern, and the factors within S.
//! The fill-in that the Givens updates (eqs. 10-11) left in R_SS is not in it: those entries cancel
//! in (1). For a new order Π of the bottom, block Cholesky of Πᵀ(Λ_SS − R_PSᵀR_PS)Π (the module
//! `cholesky`) gives the new bottom rows R'_SS in the pattern of that order, and their right-hand
//! side solves
//!
//! > R'_SSᵀ d'_S = Πᵀ R_SSᵀ d_S  (2)
//!
//! (Rᵀd = Aᵀb restricted to S after eliminating P, eq. 9's right-hand side with the columns
//! moved). The top rows keep their values: only their blocks in S move to the new positions. R
//! describes the same least-squares problem in the new column order, so its solution is the same
//! up to rounding, and so is the residual ‖e‖² of eq. 8.

use super::cholesky::{eliminate_assembled, empty_rows, scatter_product, symbolic, PlacedRows};
use super::solve::SingularPivot;
use super::{BlockRow, SqrtInformation};

impl SqrtInformation {
    /// Reorder and refactor the block rows from position `first` on (module docs): `order[i]` is
    /// the current position of the block that moves to position `first + i`, and `factors` are
    /// the linearized factors at R's linearization point with their current positions (those not
    /// touching the bottom are skipped; every factor that does must be there). On an error R is
    /// as it was.
    ///
    /// # Errors
    /// A pivot of the new bottom that vanishes: (1) lost positive definiteness to rounding, or a
    /// factor touching the bottom was left out. The position is the new one.
    ///
    /// # Panics
    /// If `order` is not a permutation of `first..len()`, or a factor's positions or blocks do not
    /// fit R.
    pub(crate) fn reorder_bottom(&mut self, first: usize, order: &[usize], factors: &[PlacedRows<'_>]) -> Result<(), SingularPivot> {
        #[cfg(target_arch = "x86_64")]
        if super::simd::has_avx2_fma() {
            // SAFETY: the CPU has the features.
            return unsafe { self.reorder_bottom_avx2(first, order, factors) };
        }
        self.reorder_bottom_generic(first, order, factors)
    }

    /// [`SqrtInformation::reorder_bottom`] compiled for AVX2 + FMA (the assembly of (1); see `simd`).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn reorder_bottom_avx2(&mut self, first: usize, order: &[usize], factors: &[PlacedRows<'_>]) -> Result<(), SingularPivot> {
        self.reorder_bottom_generic(first, order, factors)
    }

    #[inline(always)]
    fn reorder_bottom_generic(&mut self, first: usize, order: &[usize], factors: &[PlacedRows<'_>]) -> Result<(), SingularPivot> {
        let n = self.len();
        assert!(first <= n && order.len() == n - first, "the new order must cover the bottom of R");
        let m = n - first;
        // local[p - first]: the new index (from 0) of the block now at position p
        let mut local = vec![usize::MAX; m];
        for (i, &p) in order.iter().enumerate() {
            assert!(p >= first && p < n && local[p - first] == usize::MAX, "the new order must be a permutation of the bottom");
            local[p - first] = i;
        }
        let to_local = |p: usize| local[p - first];
        let dims: Vec<usize> = order.iter().map(|&p| self.block_dim(p)).collect();
        let tops = self.rows_reaching(first);
        // The pattern of (1) in the new order: the bottom parts of the top rows whose parent is in
        // the bottom (`parts_entering`: they cover the other top rows' parts), and the factors'
        // (those lie inside the cliques of the top rows they touch, but are listed so that every
        // entry scattered below has its place).
        let mut structure: Vec<Vec<usize>> = self.parts_entering(first).map(|part| part.iter().map(|&c| to_local(c)).collect()).collect();
        for f in factors {
            assert!(f.positions.iter().all(|&p| p < n), "a factor's position is outside R");
            let part: Vec<usize> = f.positions.iter().filter(|&&p| p >= first).map(|&p| to_local(p)).collect();
            if !part.is_empty() {
                structure.push(part);
            }
        }
        let mut rows = empty_rows(&dims, symbolic(m, structure.iter().map(|s| s.as_slice())));
        // Λ_SS = Σ_f A_f,Sᵀ A_f,S (upper blocks)
        for f in factors {
            let lin = f.linearization;
            for (ia, &pa) in f.positions.iter().enumerate() {
                if pa < first {
                    continue;
                }
                let la = to_local(pa);
                for (ib, &pb) in f.positions.iter().enumerate() {
                    if pb < first || to_local(pb) < la {
                        continue;
                    }
                    let row = &mut rows[la];
                    let w = row.width();
                    let block = row.find(to_local(pb)).expect("the structure holds every factor's bottom blocks");
                    let off = row.offsets[block];
                    scatter_product(&mut row.values, w, off, &lin.blocks[ia], dims[la], &lin.blocks[ib], dims[to_local(pb)], lin.rows);
                }
            }
        }
        // − R_PSᵀR_PS, one top row at a time: its bottom blocks as row-major d x dim arrays, one
        // after the other in `values` (and negated in `negated`), `blocks` their (local index,
        // start) (buffers shared by all top rows)
        let (mut blocks, mut values, mut negated): (Vec<(usize, usize)>, Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new(), Vec::new());
        for &(k, start) in &tops {
            let row = &self.rows[k];
            let (d, w) = (row.dim(), row.width());
            blocks.clear();
            values.clear();
            for b in start..row.cols.len() {
                let (o0, o1) = (row.offsets[b], row.offsets[b + 1]);
                blocks.push((to_local(row.cols[b]), values.len()));
                for i in 0..d {
                    values.extend_from_slice(&row.values[i * w + o0..i * w + o1]);
                }
            }
            negated.clear();
            negated.extend(values.iter().map(|v| -v));
            for &(la, at_a) in &blocks {
                let size_a = d * dims[la];
                for &(lb, at_b) in &blocks {
                    if lb < la {
                        continue;
                    }
                    let target = &mut rows[la];
                    let tw = target.width();
                    let at = target.find(lb).expect("the structure holds the top rows' bottom parts");
                    let off = target.offsets[at];
                    scatter_product(&mut target.values, tw, off, &negated[at_a..at_a + size_a], dims[la], &values[at_b..at_b + d * dims[lb]], dims[lb], d);
                }
            }
        }
        // the right-hand side of (2): Πᵀ R_SSᵀ d_S
        for row in &self.rows[first..] {
            let (d, w) = (row.dim(), row.width());
            for (b, &p) in row.cols.iter().enumerate() {
                let target = &mut rows[to_local(p)];
                let o = row.offsets[b];
                for (j, g) in target.rhs.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for i in 0..d {
                        acc += row.values[i * w + o + j] * row.rhs[i];
                    }
                    *g += acc;
                }
            }
        }
        eliminate_assembled(&mut rows).map_err(|p| SingularPivot { position: first + p.position, ..p })?;
        // Commit: nothing below can fail.
        for row in &mut rows {
            row.cols.iter_mut().for_each(|c| *c += first);
        }
        for &(k, start) in &tops {
            self.rows[k] = moved_blocks(&self.rows[k], start, |p| first + to_local(p));
        }
        let mut affected: Vec<usize> = tops.iter().map(|&(k, _)| k).collect();
        self.rows.truncate(first);
        self.rows.extend(rows);
        for k in first..n {
            self.scalar_offsets[k + 1] = self.scalar_offsets[k] + self.rows[k].dim();
        }
        self.nnz = Some(self.rows.iter().map(BlockRow::nnz).sum());
        affected.extend(first..n);
        for k in affected {
            self.refresh_theta_index(k);
        }
        // (rebuilt when a changed-only solve next needs it)
        self.dependants = Vec::new();
        Ok(())
    }
}

impl SqrtInformation {
    /// The parts from position `first` on of the rows above it whose parent in the elimination
    /// tree (their first block right of the diagonal) lies at `first` or after it: their
    /// patterns after the diagonal. They give the whole pattern of R_PSᵀR_PS: the pattern of any
    /// other row above that reaches the bottom lies, right of its parent, in its parent's (R's
    /// rows have the patterns of a factorization, which the Givens updates keep), and so, by
    /// induction, in that of the first ancestor whose parent is at `first` or after it.
    pub(crate) fn parts_entering(&self, first: usize) -> impl Iterator<Item = &[usize]> + '_ {
        (0..first.min(self.len())).filter(move |&k| self.parent(k).is_some_and(|p| p >= first)).map(|k| &self.rows[k].cols[1..])
    }

    /// The rows above position `first` with blocks from `first` on, each with the index in its
    /// pattern of the first such block: R_PS of [`SqrtInformation::reorder_bottom`].
    pub(crate) fn rows_reaching(&self, first: usize) -> Vec<(usize, usize)> {
        (0..first.min(self.len()))
            .filter_map(|k| {
                let cols = &self.rows[k].cols;
                let start = cols.partition_point(|&c| c < first);
                (start < cols.len()).then_some((k, start))
            })
            .collect()
    }
}

/// `values` (by scalar position) from `first` on in the blocks' new order after
/// [`SqrtInformation::reorder_bottom`]: `moved[i]` is the (scalar offset, dimension) before the
/// reordering of the block now `i`-th from `first` on. For θ, the column norms, and the values
/// the change tracking passed on.
pub(crate) fn move_blocks(values: &mut [f64], first: usize, moved: &[(usize, usize)]) {
    let old = values[first..].to_vec();
    let mut at = first;
    for &(offset, dim) in moved {
        values[at..at + dim].copy_from_slice(&old[offset - first..offset - first + dim]);
        at += dim;
    }
}

/// Row `row` with its blocks from `start` on moved to the positions `new_position` gives them,
/// in ascending order again; values and rhs as they were.
fn moved_blocks(row: &BlockRow, start: usize, new_position: impl Fn(usize) -> usize) -> BlockRow {
    let (d, w) = (row.dim(), row.width());
    let mut moved: Vec<(usize, usize)> = (start..row.cols.len()).map(|b| (new_position(row.cols[b]), b)).collect();
    moved.sort_unstable();
    let mut cols = row.cols[..start].to_vec();
    let mut offsets = row.offsets[..=start].to_vec();
    for &(p, b) in &moved {
        cols.push(p);
        offsets.push(offsets[offsets.len() - 1] + row.offsets[b + 1] - row.offsets[b]);
    }
    let mut values = vec![0.0; d * w];
    let kept = row.offsets[start];
    for i in 0..d {
        values[i * w..i * w + kept].copy_from_slice(&row.values[i * w..i * w + kept]);
        for (t, &(_, b)) in moved.iter().enumerate() {
            let (o0, o1) = (row.offsets[b], row.offsets[b + 1]);
            let to = offsets[start + t];
            values[i * w + to..i * w + to + o1 - o0].copy_from_slice(&row.values[i * w + o0..i * w + o1]);
        }
    }
    BlockRow { cols, offsets, values, rhs: row.rhs.clone() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::{LinearizedRows, Workspace};
    use crate::testing::Rng;
    use nalgebra::DMatrix;

    /// A random system over `dims`: a chain with random loops, each factor a few random rows.
    fn system(rng: &mut Rng, dims: &[usize]) -> Vec<(Vec<usize>, LinearizedRows)> {
        let mut out = Vec::new();
        let mut factor = |positions: Vec<usize>, rng: &mut Rng| {
            let rows = positions.iter().map(|&p| dims[p]).max().unwrap_or(1) + 1;
            let blocks = positions.iter().map(|&p| (0..rows * dims[p]).map(|_| rng.uniform(-1.0, 1.0)).collect()).collect();
            let rhs = (0..rows).map(|_| rng.uniform(-1.0, 1.0)).collect();
            out.push((positions, LinearizedRows { rows, blocks, rhs }));
        };
        factor(vec![0], rng);
        for k in 1..dims.len() {
            factor(vec![k - 1, k], rng);
            if k > 3 && rng.uniform(0.0, 1.0) < 0.4 {
                let old = (rng.uniform(0.0, 1.0) * (k - 2) as f64) as usize;
                factor(vec![old, k], rng);
            }
        }
        out
    }

    /// R of the system built row by row by Givens updates (fill-in and all), in natural order.
    fn by_givens(dims: &[usize], system: &[(Vec<usize>, LinearizedRows)]) -> SqrtInformation {
        let mut r = SqrtInformation::with_dims(dims);
        let mut ws = Workspace::default();
        for (positions, rows) in system {
            r.add_linearized_rows(positions, rows, &mut ws);
        }
        r
    }

    /// The permutation matrix taking old scalar columns to new ones for the new block order
    /// `new_order` (old position of each new position).
    fn permutation(old: &SqrtInformation, new_order: &[usize]) -> DMatrix<f64> {
        let n = old.dim();
        let mut p = DMatrix::zeros(n, n);
        let mut at = 0;
        for &k in new_order {
            for j in 0..old.block_dim(k) {
                p[(old.scalar_offset(k) + j, at)] = 1.0;
                at += 1;
            }
        }
        p
    }

    fn reorder_case(seed: u64, first_fraction: f64) -> (SqrtInformation, SqrtInformation, Vec<usize>) {
        let mut rng = Rng::new(seed);
        let n = 40;
        let dims: Vec<usize> = (0..n).map(|_| 1 + (rng.uniform(0.0, 3.0) as usize).min(2)).collect();
        let system = system(&mut rng, &dims);
        let before = by_givens(&dims, &system);
        let first = (first_fraction * n as f64) as usize;
        let mut bottom: Vec<usize> = (first..n).collect();
        for i in (1..bottom.len()).rev() {
            let j = (rng.uniform(0.0, 1.0) * (i + 1) as f64) as usize;
            bottom.swap(i, j.min(i));
        }
        let placed: Vec<PlacedRows> = system.iter().map(|(positions, rows)| PlacedRows { positions, linearization: rows }).collect();
        let mut after = before.clone();
        after.reorder_bottom(first, &bottom, &placed).unwrap();
        let new_order: Vec<usize> = (0..first).chain(bottom.iter().copied()).collect();
        (before, after, new_order)
    }

    #[test]
    fn the_reordered_r_is_the_same_system_in_the_new_column_order() {
        for (seed, fraction) in [(1, 0.5), (2, 0.0), (3, 0.8), (4, 0.3), (5, 0.95)] {
            let (before, after, new_order) = reorder_case(seed, fraction);
            let p = permutation(&before, &new_order);
            // RᵀR and Rᵀd move with the columns (eqs. 1 and 2)
            let information = p.transpose() * before.information_dense() * &p;
            let vector = p.transpose() * before.information_vector_dense();
            let scale = information.abs().max();
            assert!((after.information_dense() - &information).abs().max() <= 1e-10 * scale, "seed {seed}: RᵀR");
            assert!((after.information_vector_dense() - &vector).abs().max() <= 1e-10 * scale, "seed {seed}: Rᵀd");
            // upper triangular, and the same solution, moved
            let dense = after.to_dense();
            assert!((0..dense.nrows()).all(|i| (0..i).all(|j| dense[(i, j)] == 0.0)), "seed {seed}: upper triangular");
            let (mut x_before, mut x_after) = (vec![0.0; before.dim()], vec![0.0; after.dim()]);
            before.back_substitute(&mut x_before).unwrap();
            after.back_substitute(&mut x_after).unwrap();
            let moved = p.transpose() * nalgebra::DVector::from_vec(x_before);
            for (a, b) in x_after.iter().zip(moved.iter()) {
                assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "seed {seed}: solution {a} against {b}");
            }
            // derived data rebuilt: θ index and pattern heads as fresh ones
            let fresh = SqrtInformation::from_checked_rows(after.clone().into_rows());
            for k in 0..after.len() {
                assert_eq!(after.theta_index(k), fresh.theta_index(k), "seed {seed}: θ index of row {k}");
                assert_eq!(after.pattern_head(k), fresh.pattern_head(k), "seed {seed}: head of row {k}");
            }
            assert_eq!(after.nnz(), fresh.nnz());
        }
    }

    /// The pairs of bottom positions that the given bottom parts of rows above `first` join.
    fn joined_pairs<'a>(parts: impl Iterator<Item = &'a [usize]>, first: usize) -> std::collections::BTreeSet<(usize, usize)> {
        let mut pairs = std::collections::BTreeSet::new();
        for cols in parts {
            assert!(cols.iter().all(|&c| c >= first));
            for &a in cols {
                for &b in cols {
                    pairs.insert((a, b));
                }
            }
        }
        pairs
    }

    /// The parts of the rows entering the bottom (`parts_entering`) join the same pairs of bottom
    /// positions as all the rows that reach it, on R filled in by Givens updates in a shuffled
    /// order, for splits anywhere; and some splits need fewer rows.
    #[test]
    fn the_rows_entering_the_bottom_give_the_whole_pattern_of_its_schur_complement() {
        let mut fewer = 0;
        for seed in 1..6 {
            let mut rng = Rng::new(seed);
            let n = 50;
            let dims: Vec<usize> = (0..n).map(|_| 1 + rng.below(3)).collect();
            let system = system(&mut rng, &dims);
            let mut shuffled: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                shuffled.swap(i, rng.below(i + 1));
            }
            let moved: Vec<(Vec<usize>, LinearizedRows)> = system.iter().map(|(p, rows)| (p.iter().map(|&b| shuffled[b]).collect(), rows.clone())).collect();
            let mut moved_dims = vec![0; n];
            for (b, &d) in dims.iter().enumerate() {
                moved_dims[shuffled[b]] = d;
            }
            let r = by_givens(&moved_dims, &moved);
            for first in 0..=n {
                let reaching = r.rows_reaching(first);
                let entering = r.parts_entering(first).count();
                let reaching_parts = reaching.iter().map(|&(k, start)| &r.row(k).cols[start..]);
                assert_eq!(joined_pairs(r.parts_entering(first), first), joined_pairs(reaching_parts, first), "seed {seed}, split at {first}");
                fewer += usize::from(entering < reaching.len());
            }
        }
        assert!(fewer > 0, "no split had rows that another row's pattern covers");
    }

    #[test]
    fn the_bottom_gets_the_pattern_of_a_fresh_factorization_in_its_new_order() {
        // R in a poor order (the bottom shuffled, filled in by Givens updates of the whole
        // system), its bottom reordered to natural: the bottom's pattern is then that of a fresh
        // Cholesky in natural order, and no fill-in of the poor order is left.
        let mut rng = Rng::new(7);
        let n = 60;
        let dims = vec![3; n];
        let system = system(&mut rng, &dims);
        let first = n / 2;
        // (position of each block: the bottom shuffled)
        let mut poor: Vec<usize> = (0..n).collect();
        for i in (first + 1..n).rev() {
            let j = first + (rng.uniform(0.0, 1.0) * (i - first + 1) as f64) as usize;
            poor.swap(i, j.min(i));
        }
        let moved: Vec<(Vec<usize>, LinearizedRows)> = system.iter().map(|(p, rows)| (p.iter().map(|&b| poor[b]).collect(), rows.clone())).collect();
        let mut r = by_givens(&dims, &moved);
        let poor_nnz = r.nnz();
        let placed: Vec<PlacedRows> = moved.iter().map(|(positions, rows)| PlacedRows { positions, linearization: rows }).collect();
        // back to natural: new position b takes the block now at poor[b]
        r.reorder_bottom(first, &(first..n).map(|b| poor[b]).collect::<Vec<_>>(), &placed).unwrap();
        let fresh = SqrtInformation::cholesky(&dims, &system).unwrap();
        for k in first..n {
            assert_eq!(r.row(k).cols, fresh.row(k).cols, "row {k}");
        }
        assert!(r.nnz() < poor_nnz, "the poor order's fill-in is gone: {} against {poor_nnz}", r.nnz());
        let scale = fresh.information_dense().abs().max();
        assert!((r.information_dense() - fresh.information_dense()).abs().max() <= 1e-10 * scale);
        assert!((r.information_vector_dense() - fresh.information_vector_dense()).abs().max() <= 1e-10 * scale);
    }

    #[test]
    fn a_factor_left_out_is_an_error_and_r_is_unchanged() {
        let mut rng = Rng::new(9);
        let dims = vec![2; 20];
        let system = system(&mut rng, &dims);
        let before = by_givens(&dims, &system);
        // without the factors, (1) is −R_PSᵀR_PS: not positive definite
        let mut after = before.clone();
        let first = 10;
        assert!(after.reorder_bottom(first, &(first..20).rev().collect::<Vec<_>>(), &[]).is_err());
        assert_eq!(after, before);
    }
}
