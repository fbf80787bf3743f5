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

use super::solve::{SingularPivot, PIVOT_TOLERANCE};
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
pub(crate) fn symbolic<'a>(num_positions: usize, patterns: impl Iterator<Item = &'a [usize]>) -> Vec<Vec<usize>> {
    let mut adj: Vec<Vec<usize>> = (0..num_positions).map(|k| vec![k]).collect();
    for pos in patterns {
        for &a in pos {
            for &b in pos {
                if b > a {
                    adj[a].push(b);
                }
            }
        }
    }
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); num_positions];
    let mut patterns: Vec<Vec<usize>> = Vec::with_capacity(num_positions);
    for k in 0..num_positions {
        let mut p = std::mem::take(&mut adj[k]);
        for &c in &children[k] {
            let pc: &Vec<usize> = &patterns[c];
            p.extend(pc.iter().copied().filter(|&j| j > k));
        }
        p.sort_unstable();
        p.dedup();
        if p.len() > 1 {
            children[p[1]].push(k);
        }
        patterns.push(p);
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
    /// The rows of an R of these patterns that is no longer needed ([`Symbolic::recycle`]): the
    /// next factorization zeroes and refills them instead of allocating its own.
    spare: std::cell::RefCell<Option<Vec<BlockRow>>>,
}

impl Symbolic {
    /// Row patterns of R for factors with the given positions; `dims[k]` is the dimension at k.
    pub(crate) fn new<'a>(dims: &[usize], patterns: impl Iterator<Item = &'a [usize]>) -> Symbolic {
        Symbolic { dims: dims.to_vec(), patterns: symbolic(dims.len(), patterns), spare: Default::default() }
    }

    /// The numeric phase: R and d of the factors (whose positions must be those given to
    /// [`Symbolic::new`]), with optional damping.
    pub(crate) fn factor(&self, factors: &[PlacedRows<'_>], damping: Option<Damping>) -> Result<SqrtInformation, SingularPivot> {
        let rows = match self.spare.take() {
            Some(mut rows) if rows.len() == self.patterns.len() && rows.iter().zip(&self.patterns).all(|(r, p)| &r.cols == p) => {
                for row in &mut rows {
                    row.values.iter_mut().for_each(|v| *v = 0.0);
                    row.rhs.iter_mut().for_each(|v| *v = 0.0);
                }
                rows
            }
            _ => empty_rows(&self.dims, self.patterns.clone()),
        };
        numeric(rows, factors, damping)
    }

    /// [`Symbolic::factor`] for a single use: the patterns move into R instead of being copied.
    pub(crate) fn into_factor(self, factors: &[PlacedRows<'_>], damping: Option<Damping>) -> Result<SqrtInformation, SingularPivot> {
        numeric(empty_rows(&self.dims, self.patterns), factors, damping)
    }

    /// Give back an R factored from these patterns that is no longer needed (the previous
    /// iteration's): the next [`Symbolic::factor`] reuses its memory. An R of other patterns is
    /// dropped.
    pub(crate) fn recycle(&self, r: SqrtInformation) {
        self.spare.replace(Some(r.into_rows()));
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

/// The numeric phase into zeroed rows of R's symbolic patterns.
fn numeric(rows: Vec<BlockRow>, factors: &[PlacedRows<'_>], damping: Option<Damping>) -> Result<SqrtInformation, SingularPivot> {
    #[cfg(target_arch = "x86_64")]
    if super::simd::has_avx2_fma() {
        // SAFETY: the CPU has the features.
        return unsafe { numeric_avx2(rows, factors, damping) };
    }
    numeric_generic(rows, factors, damping)
}

/// [`numeric`] compiled for AVX2 + FMA (see `simd`).
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn numeric_avx2(rows: Vec<BlockRow>, factors: &[PlacedRows<'_>], damping: Option<Damping>) -> Result<SqrtInformation, SingularPivot> {
    numeric_generic(rows, factors, damping)
}

/// The portable build of [`numeric`].
#[inline(always)]
pub(super) fn numeric_generic(mut rows: Vec<BlockRow>, factors: &[PlacedRows<'_>], damping: Option<Damping>) -> Result<SqrtInformation, SingularPivot> {
    let n_pos = rows.len();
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
    // Numeric factorization, right-looking.
    let mut d_squared = 0.0;
    for k in 0..n_pos {
        let (head, tail) = rows.split_at_mut(k + 1);
        let row = &mut head[k];
        let d = row.dim();
        let w = row.width();
        // Cholesky of the diagonal block, upper: UᵀU = H_KK, and U⁻ᵀ applied to the rest of the panel.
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
            d_squared += row.rhs[i] * row.rhs[i];
        }
        // Schur complement update of the rows to the right.
        let nb = row.cols.len();
        for a in 1..nb {
            let pa = row.cols[a];
            let target = &mut tail[pa - k - 1];
            let tw = target.width();
            let (oa0, oa1) = (row.offsets[a], row.offsets[a + 1]);
            let da = oa1 - oa0;
            // The blocks a.. of this row in runs that are also consecutive in the target's pattern
            // (the target's pattern contains this row's blocks right of it, usually as one run): each
            // run is one contiguous span in both panels.
            let mut t = 0; // walk target's blocks
            let mut b = a;
            while b < nb {
                while target.cols[t] != row.cols[b] {
                    t += 1;
                }
                let (run_start, target_start) = (b, t);
                while b + 1 < nb && t + 1 < target.cols.len() && target.cols[t + 1] == row.cols[b + 1] {
                    b += 1;
                    t += 1;
                }
                b += 1;
                t += 1;
                let (s0, s1) = (row.offsets[run_start], row.offsets[b]);
                let toff = target.offsets[target_start];
                match (d, da) {
                    // all the target's scalar rows in one pass (each source entry read once)
                    (2, 2) => schur_update_rows::<2, 2>(&mut target.values, tw, toff, &row.values, w, oa0, s0, s1),
                    (3, 3) => schur_update_rows::<3, 3>(&mut target.values, tw, toff, &row.values, w, oa0, s0, s1),
                    (3, 2) => schur_update_rows::<3, 2>(&mut target.values, tw, toff, &row.values, w, oa0, s0, s1),
                    (2, 3) => schur_update_rows::<2, 3>(&mut target.values, tw, toff, &row.values, w, oa0, s0, s1),
                    _ => {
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
    }
    let mut r = SqrtInformation::from_checked_rows(rows);
    if damping.is_none() {
        r.add_residual((b_squared - d_squared).max(0.0));
    }
    Ok(r)
}

/// H_AB += J_Aᵀ J_B into a row-major panel of width `w` at column `off`: `ja` is m x da, `jb`
/// m x db, both row-major. The common block sizes accumulate the da x db block in registers and
/// add it once; the others go scalar row by scalar row.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn scatter_product(values: &mut [f64], w: usize, off: usize, ja: &[f64], da: usize, jb: &[f64], db: usize, m: usize) {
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
/// panel of width `tw`, columns `toff..`, against panel columns `oa0 + i`), for small blocks: each
/// source entry is read once for all of them. Per entry the same sum in the same order as
/// [`schur_update`], so the same bits.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn schur_update_rows<const D: usize, const DA: usize>(target: &mut [f64], tw: usize, toff: usize, panel: &[f64], w: usize, oa0: usize, s0: usize, s1: usize) {
    let n = s1 - s0;
    let coef: [[f64; D]; DA] = std::array::from_fn(|i| std::array::from_fn(|r| panel[r * w + oa0 + i]));
    // every slice exactly n long, so that the loop runs without bounds checks
    let src: [&[f64]; D] = std::array::from_fn(|r| &panel[r * w + s0..][..n]);
    let mut rows = target.chunks_exact_mut(tw);
    let dst: [&mut [f64]; DA] = std::array::from_fn(|_| match rows.next() {
        Some(row) => &mut row[toff..toff + n],
        None => &mut [],
    });
    for j in 0..n {
        for i in 0..DA {
            let mut s = 0.0;
            for r in 0..D {
                s += coef[i][r] * src[r][j];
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
