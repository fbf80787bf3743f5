//! Marginal covariances from the square-root information matrix R (paper V-B to V-D).
//!
//! The covariance of the tangent-space perturbation δ (x = x⁰ ⊕ δ) at the current linearization
//! point x⁰ is (eq. 19)
//!
//! ```text
//! Σ = (AᵀA)⁻¹ = (RᵀR)⁻¹
//! ```
//!
//! in the current elimination order (positions); every query here is answered per variable
//! [`Key`], mapped through the ordering, with blocks in the variable's tangent order (Pose2:
//! x y θ; Pose3: vx vy vz wx wy wz; points: their coordinates).
//!
//! Three ways of obtaining entries of Σ, as in the paper:
//!
//! - **Last block column** ([`column`](mod@column), eqs. 14-17): with B the unit columns of one variable's
//!   block (eq. 14), RᵀR X = B (eq. 15) is solved by RᵀY = B, RX = Y (eq. 16). Because R is upper
//!   triangular, Y is zero above the variable's position, and when the variable is last
//!   Y = [0, …, 0, R_ii⁻¹]ᵀ (eq. 17). X is the block column Σ_{·,i}: the pose uncertainty Σ_ii
//!   and all its cross covariances Σ_ji, for d_i triangular solve pairs. [`restricted`] solves
//!   it on the rows some targets need only (their elimination-tree ancestors).
//! - **Exact recursion** ([`Covariances`], eqs. 20-23): from RΣ = R⁻ᵀ (eqs. 20-21) and R⁻ᵀ being
//!   lower triangular with diagonal blocks U_ii⁻ᵀ, block row i of R (diagonal block U_ii, blocks
//!   U_ij to its right) gives, at block granularity,
//!
//!   ```text
//!   Σ_ii = U_ii⁻¹ (U_ii⁻ᵀ − Σ_{j∈row(i), j>i} U_ij Σ_ji)        (eq. 22)
//!   Σ_il = −U_ii⁻¹ Σ_{j∈row(i), j>i} U_ij Σ_jl      (l > i)     (eq. 23)
//!   ```
//!
//!   with Σ_jl = Σ_ljᵀ for j > l. The sums run over the nonzero blocks of row i only, so a
//!   query needs the entries of the rows reachable from its variable's row. [`Covariances`]
//!   evaluates this as dynamic programming with a cache, computing only what a query needs: the
//!   entries of Σ on R's block pattern are computed a block row at a time and kept aligned with
//!   R's rows, any other entry (outside the pattern) goes to a hash map keyed by the position
//!   pair. The evaluation uses an explicit stack (dependencies only point to larger positions, and
//!   chains can be thousands of rows long). Asking for all marginals runs one bottom-up sweep over
//!   all rows, O(Σ_i |row(i)|²) block products.
//! - **Conservative estimates** ([`conservative`], eq. 18) for a newly observed landmark:
//!   Σ̃ = J̄ diag(Σ_pose, Γ) J̄ᵀ through the back-projection Jacobian J̄.
//!
//! The baselines of paper Table I ("ML exact, full") are in [`full`]: the dense inverse of RᵀR
//! (small problems) and the sparse full inversion that computes all n² entries of Σ from R
//! column by column.
//!
//! # Validity
//!
//! A [`Covariances`] borrows R ([`Covariances::of`] a solver, or [`Covariances::new`]), so the borrow
//! checker guarantees that its cache never outlives the factor it was computed from: after the
//! next [`crate::Isam::update`] (new rows, reordering, relinearization) a new object has to be
//! created, and the results refer to the new ordering and linearization point.

pub mod column;
pub mod conservative;
pub mod full;
pub mod output;
pub mod restricted;

pub use column::BlockColumn;
pub use conservative::conservative_landmark_covariance;
pub use full::{dense_covariance, full_inversion_marginals};
pub use restricted::RestrictedColumn;
pub use output::{export_linear_system, marginals, write_covariances, write_marginals, CovarianceSelection};

use crate::error::{Error, Result};
use crate::key::Key;
use crate::ordering::Ordering;
use crate::solver::Isam;
use crate::sparse::SqrtInformation;
use nalgebra::DMatrix;
use std::collections::HashMap;

/// From this many keys on, [`Covariances::joint_marginal`] solves block columns restricted to the
/// keys' ancestor rows ([`Covariances::joint_marginal_by_columns`]) instead of recursing entry by
/// entry: the number of cross blocks grows quadratically with the keys, the columns linearly.
pub const JOINT_BY_COLUMNS_MIN_KEYS: usize = 16;

/// A fast hasher for position pairs (FxHash's multiply-rotate; the keys are not adversarial).
#[derive(Clone, Copy, Debug, Default)]
pub struct PairHasher(u64);

impl std::hash::Hasher for PairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

type PairMap<V> = HashMap<(usize, usize), V, std::hash::BuildHasherDefault<PairHasher>>;

/// Counters of the work done by a [`Covariances`] object.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecursionStats {
    /// Block rows of Σ on R's pattern computed (eqs. 22-23 for a whole block row).
    pub rows: usize,
    /// Blocks of Σ outside R's pattern computed (eq. 23 for a single block).
    pub entries: usize,
}

/// A unit of the dynamic program: a whole block row of Σ on R's pattern, or one block outside it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Task {
    /// Σ_{i, l} for every l in row(i) (the diagonal block included).
    Row(usize),
    /// Σ_{a, b} with a < b and b not in row(a).
    Entry(usize, usize),
}

/// Exact marginal covariances from R by the recursion of eqs. 22-23, with a cache.
///
/// Created by [`Covariances::of`] (a solver) or [`Covariances::new`]; it borrows R, so it cannot be
/// kept across a change of R (see the [module docs](self)). Queries take `&mut self` because they
/// fill the cache; repeated and overlapping queries reuse earlier results.
#[derive(Debug)]
pub struct Covariances<'a> {
    r: &'a SqrtInformation,
    /// Position of each key.
    position_of: HashMap<Key, usize>,
    /// Key at each position.
    keys: Vec<Key>,
    /// Σ on the pattern of block row i, laid out like R's row i (d_i x width_i, row-major).
    rows: Vec<Option<Box<[f64]>>>,
    /// Blocks Σ_{a,b} (a < b) outside R's pattern, row-major d_a x d_b.
    cache: PairMap<Box<[f64]>>,
    /// Inverse of each diagonal block U_ii (upper triangular, row-major), once computed.
    diag_inverse: Vec<Option<Box<[f64]>>>,
    stats: RecursionStats,
    stack: Vec<Task>,
}

impl<'a> Covariances<'a> {
    /// Covariances of R under `ordering`, where `keys[v]` is the key of variable index `v`
    /// (e.g. [`crate::solver::FactorGraph::keys`]). Fails if the sizes disagree or R has a zero
    /// pivot (Σ does not exist: some variable is not determined by the measurements).
    pub fn new(r: &'a SqrtInformation, ordering: &Ordering, keys: &[Key]) -> Result<Covariances<'a>> {
        let n = r.len();
        if ordering.len() != n {
            return Err(Error::InvalidInput(format!("ordering has {} variables but R has {n} block rows", ordering.len())));
        }
        let mut by_position = Vec::with_capacity(n);
        let mut position_of = HashMap::with_capacity(n);
        for (p, &v) in ordering.order.iter().enumerate() {
            let key = *keys.get(v).ok_or_else(|| Error::InvalidInput(format!("no key for variable index {v}")))?;
            by_position.push(key);
            position_of.insert(key, p);
        }
        for (p, row) in r.rows().iter().enumerate() {
            for i in 0..row.dim() {
                let pivot = row.row(i)[i];
                if pivot == 0.0 || !pivot.is_finite() {
                    return Err(Error::UnderConstrained {
                        variables: vec![by_position[p]],
                        detail: format!("R has a zero pivot (row {i} of its block): the covariance does not exist"),
                    });
                }
            }
        }
        Ok(Covariances {
            r,
            position_of,
            keys: by_position,
            rows: vec![None; n],
            cache: PairMap::default(),
            diag_inverse: vec![None; n],
            stats: RecursionStats::default(),
            stack: Vec::new(),
        })
    }

    /// The factor R these covariances come from.
    pub fn sqrt_information(&self) -> &'a SqrtInformation {
        self.r
    }

    /// The position of `key` in R.
    pub fn position(&self, key: Key) -> Result<usize> {
        self.position_of.get(&key).copied().ok_or_else(|| Error::Key { key: key, message: "is not a variable of R".into() })
    }

    /// The key at `position`.
    pub fn key_at(&self, position: usize) -> Key {
        self.keys[position]
    }

    /// Work done so far.
    pub fn stats(&self) -> RecursionStats {
        self.stats
    }

    /// Blocks currently cached outside R's pattern.
    pub fn cached_entries(&self) -> usize {
        self.cache.len()
    }

    /// The marginal covariance Σ_kk (d x d) of one variable.
    pub fn marginal(&mut self, key: Key) -> Result<DMatrix<f64>> {
        let p = self.position(key)?;
        self.ensure(Task::Row(p));
        Ok(self.block(p, p))
    }

    /// The covariance block Σ_{a,b} (d_a x d_b) between two variables.
    pub fn entry(&mut self, a: Key, b: Key) -> Result<DMatrix<f64>> {
        let (pa, pb) = (self.position(a)?, self.position(b)?);
        let t = self.task_for(pa.min(pb), pa.max(pb));
        self.ensure(t);
        Ok(self.block(pa, pb))
    }

    /// The blocks Σ_{a,b} of several pairs, in the given order.
    pub fn entries(&mut self, pairs: &[(Key, Key)]) -> Result<Vec<DMatrix<f64>>> {
        let positions: Vec<(usize, usize)> = pairs.iter().map(|&(a, b)| Ok((self.position(a)?, self.position(b)?))).collect::<Result<_>>()?;
        // Larger positions first: their entries are the dependencies of the smaller ones.
        let mut order: Vec<usize> = (0..positions.len()).collect();
        order.sort_by_key(|&k| std::cmp::Reverse(positions[k].0.min(positions[k].1)));
        for k in order {
            let (a, b) = positions[k];
            let t = self.task_for(a.min(b), a.max(b));
            self.ensure(t);
        }
        Ok(positions.iter().map(|&(a, b)| self.block(a, b)).collect())
    }

    /// The joint marginal covariance of `keys`: the (Σ d) x (Σ d) matrix of all blocks Σ_{a,b},
    /// diagonal and cross blocks, in the given key order.
    pub fn joint_marginal(&mut self, keys: &[Key]) -> Result<DMatrix<f64>> {
        if keys.len() >= JOINT_BY_COLUMNS_MIN_KEYS {
            return self.joint_marginal_by_columns(keys);
        }
        self.joint_marginal_recursive(keys)
    }

    /// [`Covariances::joint_marginal`] by the entry recursion of eqs. 22-23 (cached), whatever the
    /// number of keys.
    pub fn joint_marginal_recursive(&mut self, keys: &[Key]) -> Result<DMatrix<f64>> {
        let positions: Vec<usize> = keys.iter().map(|&k| self.position(k)).collect::<Result<_>>()?;
        let dims: Vec<usize> = positions.iter().map(|&p| self.r.block_dim(p)).collect();
        let mut offsets = vec![0usize; keys.len() + 1];
        for k in 0..keys.len() {
            offsets[k + 1] = offsets[k] + dims[k];
        }
        // Compute the needed blocks from the bottom of R up.
        let mut pairs: Vec<(usize, usize)> = Vec::with_capacity(keys.len() * (keys.len() + 1) / 2);
        for a in 0..keys.len() {
            for b in a..keys.len() {
                let (pa, pb) = (positions[a], positions[b]);
                pairs.push((pa.min(pb), pa.max(pb)));
            }
        }
        pairs.sort_unstable_by(|x, y| y.cmp(x));
        for &(a, b) in &pairs {
            let t = self.task_for(a, b);
            self.ensure(t);
        }
        let total = offsets[keys.len()];
        let mut out = DMatrix::zeros(total, total);
        let mut buf = vec![0.0; 36];
        for a in 0..keys.len() {
            for b in a..keys.len() {
                let (pa, pb) = (positions[a], positions[b]);
                let (da, db) = (dims[a], dims[b]);
                buf.resize(da * db, 0.0);
                self.get_into(pa, pb, &mut buf);
                for i in 0..da {
                    for j in 0..db {
                        let v = buf[i * db + j];
                        out[(offsets[a] + i, offsets[b] + j)] = v;
                        out[(offsets[b] + j, offsets[a] + i)] = v;
                    }
                }
            }
        }
        Ok(out)
    }

    /// The joint marginal of `keys` (same result and layout as [`Covariances::joint_marginal`]) by
    /// block columns instead of the entry recursion: with A the set of positions reachable from
    /// the keys' rows (their ancestors in the elimination tree, the only rows the recursion of
    /// eqs. 22-23 can touch), W = R_AA⁻ᵀ E (eqs. 16-17 for all the keys' unit columns E at once)
    /// and X = R_AA⁻¹ W are solved on the rows of A only, and the keys' rows of X are Σ_{S,S}.
    /// Σ on A only depends on R_AA because R has no entries from rows in A to columns outside it.
    /// Costs 2 · (Σ d) · nnz(R_AA): the better choice for many keys; [`Covariances::joint_marginal`]
    /// switches to it above [`JOINT_BY_COLUMNS_MIN_KEYS`] keys.
    pub fn joint_marginal_by_columns(&self, keys: &[Key]) -> Result<DMatrix<f64>> {
        let positions: Vec<usize> = keys.iter().map(|&k| self.position(k)).collect::<Result<_>>()?;
        Ok(column::joint_by_columns(self.r, &positions))
    }

    /// The number of block rows reachable from the rows of `keys` (their elimination-tree
    /// ancestors, the keys included): the rows a joint marginal of `keys` touches.
    pub fn ancestor_rows(&self, keys: &[Key]) -> Result<usize> {
        let n = self.r.len();
        let mut mark = vec![false; n];
        let mut start = n;
        for &k in keys {
            let p = self.position(k)?;
            mark[p] = true;
            start = start.min(p);
        }
        let mut count = 0;
        for p in start..n {
            if mark[p] {
                count += 1;
                for &c in &self.r.row(p).cols {
                    mark[c] = true;
                }
            }
        }
        Ok(count)
    }

    /// The marginal covariance of every variable, by one bottom-up sweep over all block rows;
    /// returned by position (use [`Covariances::key_at`] for the keys).
    pub fn all_marginals(&mut self) -> Vec<DMatrix<f64>> {
        self.compute_all_rows();
        (0..self.r.len()).map(|p| self.block(p, p)).collect()
    }

    /// Compute Σ on the whole block pattern of R (all rows), bottom-up.
    pub fn compute_all_rows(&mut self) {
        for p in (0..self.r.len()).rev() {
            if self.rows[p].is_none() {
                self.ensure(Task::Row(p));
            }
        }
    }

    /// The last block column Σ_{·,k} of `key` by eqs. 14-17 (independent of the cache).
    pub fn block_column(&self, key: Key) -> Result<BlockColumn> {
        Ok(BlockColumn::solve(self.r, self.position(key)?))
    }

    /// Σ_{j,k} (d_j x d_k) for variable `j` from the block column of `k`.
    pub fn column_block(&self, column: &BlockColumn, j: Key) -> Result<DMatrix<f64>> {
        Ok(column.block(self.r, self.position(j)?))
    }

    /// Store the blocks of a solved block column in the cache, so that later queries involving
    /// its variable reuse them (entries outside R's pattern only; pattern rows are computed whole).
    pub fn insert_column(&mut self, column: &BlockColumn) {
        let p = column.position();
        let dp = self.r.block_dim(p);
        for j in 0..self.r.len() {
            if j == p {
                continue;
            }
            let (a, b) = (j.min(p), j.max(p));
            if self.in_pattern(a, b) || self.cache.contains_key(&(a, b)) {
                continue;
            }
            let blk = column.block(self.r, j); // d_j x d_p
            let dj = blk.nrows();
            let mut v = vec![0.0; dj * dp];
            for r in 0..dj {
                for c in 0..dp {
                    if j < p {
                        v[r * dp + c] = blk[(r, c)];
                    } else {
                        v[c * dj + r] = blk[(r, c)];
                    }
                }
            }
            self.cache.insert((a, b), v.into_boxed_slice());
        }
    }

    // ---- the dynamic program ----

    fn in_pattern(&self, a: usize, b: usize) -> bool {
        a == b || self.r.row(a).find(b).is_some()
    }

    fn task_for(&self, a: usize, b: usize) -> Task {
        if self.in_pattern(a, b) {
            Task::Row(a)
        } else {
            Task::Entry(a, b)
        }
    }

    fn done(&self, t: Task) -> bool {
        match t {
            Task::Row(i) => self.rows[i].is_some(),
            Task::Entry(a, b) => self.cache.contains_key(&(a, b)),
        }
    }

    /// Whether Σ_{a,b} (a <= b) is available.
    fn available(&self, a: usize, b: usize) -> bool {
        if self.rows[a].is_some() && self.in_pattern(a, b) {
            return true;
        }
        a != b && self.cache.contains_key(&(a, b))
    }

    /// Run the dynamic program until `task` is done (explicit stack, no recursion).
    fn ensure(&mut self, task: Task) {
        if self.done(task) {
            return;
        }
        let mut stack = std::mem::take(&mut self.stack);
        stack.clear();
        stack.push(task);
        while let Some(&t) = stack.last() {
            if self.done(t) {
                stack.pop();
                continue;
            }
            let before = stack.len();
            self.push_missing(t, &mut stack);
            if stack.len() == before {
                match t {
                    Task::Row(i) => self.compute_row(i),
                    Task::Entry(a, b) => self.compute_entry(a, b),
                }
                stack.pop();
            }
        }
        self.stack = stack;
    }

    fn push_missing(&self, t: Task, stack: &mut Vec<Task>) {
        match t {
            Task::Row(i) => {
                let row = self.r.row(i);
                let cols = &row.cols;
                for bj in 1..cols.len() {
                    let j = cols[bj];
                    if self.rows[j].is_none() {
                        stack.push(Task::Row(j));
                        continue;
                    }
                    let rj = self.r.row(j);
                    for &l in &cols[bj + 1..] {
                        if rj.find(l).is_none() && !self.cache.contains_key(&(j, l)) {
                            stack.push(Task::Entry(j, l));
                        }
                    }
                }
            }
            Task::Entry(a, b) => {
                let row = self.r.row(a);
                for &k in &row.cols[1..] {
                    let (x, y) = (k.min(b), k.max(b));
                    if !self.available(x, y) {
                        stack.push(self.task_for(x, y));
                    }
                }
            }
        }
    }

    /// U_ii⁻¹ (row-major d x d, upper triangular).
    fn diag_inv(&mut self, i: usize) -> &[f64] {
        if self.diag_inverse[i].is_none() {
            let row = self.r.row(i);
            let d = row.dim();
            let w = row.width();
            let mut inv = vec![0.0; d * d];
            // Solve U X = I column by column (back substitution).
            for c in 0..d {
                for r in (0..=c).rev() {
                    let mut acc = if r == c { 1.0 } else { 0.0 };
                    for k in (r + 1)..=c {
                        acc -= row.values[r * w + k] * inv[k * d + c];
                    }
                    inv[r * d + c] = acc / row.values[r * w + r];
                }
            }
            self.diag_inverse[i] = Some(inv.into_boxed_slice());
        }
        self.diag_inverse[i].as_deref().unwrap()
    }

    /// Write Σ_{j,l} (d_j x d_l, row-major) into `out`; it must be available.
    fn get_into(&self, j: usize, l: usize, out: &mut [f64]) {
        let (a, b, transposed) = if j <= l { (j, l, false) } else { (l, j, true) };
        let (da, db) = (self.r.block_dim(a), self.r.block_dim(b));
        let (src, stride, off): (&[f64], usize, usize) = match (&self.rows[a], self.r.row(a).find(b)) {
            (Some(panel), Some(k)) => {
                let row = self.r.row(a);
                (panel, row.width(), row.offsets[k])
            }
            _ => (self.cache.get(&(a, b)).expect("covariance block not computed"), db, 0),
        };
        for r in 0..da {
            for c in 0..db {
                let v = src[r * stride + off + c];
                if transposed {
                    out[c * da + r] = v;
                } else {
                    out[r * db + c] = v;
                }
            }
        }
    }

    fn block(&self, j: usize, l: usize) -> DMatrix<f64> {
        let (dj, dl) = (self.r.block_dim(j), self.r.block_dim(l));
        let mut buf = vec![0.0; dj * dl];
        self.get_into(j, l, &mut buf);
        DMatrix::from_row_slice(dj, dl, &buf)
    }

    /// Eqs. 22-23 for the whole block row i: Σ_{i,off} = −U_ii⁻¹ U_off S_off and
    /// Σ_ii = U_ii⁻¹ (U_ii⁻ᵀ − U_off Σ_{i,off}ᵀ), with S_off = Σ over the off-diagonal blocks.
    fn compute_row(&mut self, i: usize) {
        let r = self.r;
        let row = r.row(i);
        let d = row.dim();
        let w = row.width();
        let m = w - d;
        let nb = row.cols.len();
        // S_off, m x m, symmetric.
        let mut s = vec![0.0; m * m];
        let mut buf = [0.0f64; 36];
        for bj in 1..nb {
            let j = row.cols[bj];
            let oj = row.offsets[bj] - d;
            let dj = row.offsets[bj + 1] - row.offsets[bj];
            for bl in bj..nb {
                let l = row.cols[bl];
                let ol = row.offsets[bl] - d;
                let dl = row.offsets[bl + 1] - row.offsets[bl];
                self.get_into(j, l, &mut buf[..dj * dl]);
                for x in 0..dj {
                    for y in 0..dl {
                        let v = buf[x * dl + y];
                        s[(oj + x) * m + ol + y] = v;
                        s[(ol + y) * m + oj + x] = v;
                    }
                }
            }
        }
        // T = U_off S_off (d x m).
        let mut t = vec![0.0; d * m];
        for x in 0..d {
            let u = &row.values[x * w + d..(x + 1) * w];
            let tx = &mut t[x * m..(x + 1) * m];
            for (k, &uk) in u.iter().enumerate() {
                if uk == 0.0 {
                    continue;
                }
                let sk = &s[k * m..(k + 1) * m];
                for (tv, sv) in tx.iter_mut().zip(sk) {
                    *tv += uk * sv;
                }
            }
        }
        let inv: Vec<f64> = self.diag_inv(i).to_vec();
        let mut panel = vec![0.0; d * w];
        // X = Σ_{i,off} = −U_ii⁻¹ T.
        for x in 0..d {
            for c in 0..m {
                let mut acc = 0.0;
                for k in x..d {
                    acc += inv[x * d + k] * t[k * m + c];
                }
                panel[x * w + d + c] = -acc;
            }
        }
        // M = U_ii⁻ᵀ − U_off Xᵀ (d x d); Σ_ii = U_ii⁻¹ M.
        let mut mm = vec![0.0; d * d];
        for x in 0..d {
            let u = &row.values[x * w + d..(x + 1) * w];
            for y in 0..d {
                let xy = &panel[y * w + d..(y + 1) * w];
                let mut acc = 0.0;
                for (a, b) in u.iter().zip(xy) {
                    acc += a * b;
                }
                mm[x * d + y] = inv[y * d + x] - acc;
            }
        }
        let mut sii = vec![0.0; d * d];
        for x in 0..d {
            for y in 0..d {
                let mut acc = 0.0;
                for k in x..d {
                    acc += inv[x * d + k] * mm[k * d + y];
                }
                sii[x * d + y] = acc;
            }
        }
        for x in 0..d {
            for y in 0..d {
                panel[x * w + y] = 0.5 * (sii[x * d + y] + sii[y * d + x]);
            }
        }
        self.rows[i] = Some(panel.into_boxed_slice());
        self.stats.rows += 1;
    }

    /// Eq. 23 for one block outside the pattern: Σ_ab = −U_aa⁻¹ Σ_{k∈row(a), k>a} U_ak Σ_kb.
    fn compute_entry(&mut self, a: usize, b: usize) {
        let r = self.r;
        let row = r.row(a);
        let d = row.dim();
        let w = row.width();
        let db = r.block_dim(b);
        let mut t = vec![0.0; d * db];
        let mut buf = [0.0f64; 36];
        for bk in 1..row.cols.len() {
            let k = row.cols[bk];
            let ok = row.offsets[bk];
            let dk = row.offsets[bk + 1] - ok;
            self.get_into(k, b, &mut buf[..dk * db]);
            for x in 0..d {
                for y in 0..dk {
                    let u = row.values[x * w + ok + y];
                    if u == 0.0 {
                        continue;
                    }
                    for c in 0..db {
                        t[x * db + c] += u * buf[y * db + c];
                    }
                }
            }
        }
        let inv: Vec<f64> = self.diag_inv(a).to_vec();
        let mut out = vec![0.0; d * db];
        for x in 0..d {
            for c in 0..db {
                let mut acc = 0.0;
                for k in x..d {
                    acc += inv[x * d + k] * t[k * db + c];
                }
                out[x * db + c] = -acc;
            }
        }
        self.cache.insert((a, b), out.into_boxed_slice());
        self.stats.entries += 1;
    }
}

impl<'a> Covariances<'a> {
    /// Exact covariances of a solver's current R (paper V-D), through its public R, ordering and
    /// keys. The object borrows the solver: after the next update it must be created anew (its
    /// cache refers to this R, ordering and linearization point).
    pub fn of(solver: &'a Isam) -> Result<Covariances<'a>> {
        Covariances::new(solver.sqrt_information(), solver.ordering(), solver.graph().keys())
    }

    /// The block column Σ_{·,p} of the solver's most recent pose ([`Isam::last_pose_key`]) by eqs.
    /// 14-17, with the key of that pose.
    pub fn last_pose_column(solver: &'a Isam) -> Result<(Key, BlockColumn)> {
        let key = solver.last_pose_key().ok_or_else(|| Error::InvalidInput("there is no pose in R".into()))?;
        // Through `Covariances`, which refuses an R with a zero or non-finite pivot.
        let column = Covariances::of(solver)?.block_column(key)?;
        Ok((key, column))
    }
}
