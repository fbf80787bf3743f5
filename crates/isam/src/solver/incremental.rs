//! iSAM: incremental smoothing and mapping (paper III and IV).
//!
//! The solver keeps the linearized system at a linearization point x⁰ as R and d in the current
//! elimination order. Each [`Isam::update`] is one step:
//! 1. new variables extend R by empty block rows/columns and d by zeros (paper III-B), at the end of
//!    the ordering, with x⁰ = their initial value;
//! 2. new factors are linearized at x⁰ and their whitened rows eliminated into R and d by Givens
//!    rotations (eqs. 10-11);
//! 3. every `solve_every` steps the full solution δ = R⁻¹d is recovered by back-substitution
//!    (eq. 9), and the estimate is x⁰ ⊕ δ. When every step since the last solve added exactly as
//!    many rows as its new variables' dimensions, the new variables absorb those rows (their block
//!    of the new rows is square; if it is singular, so is R, and the pivot check of the solve
//!    reports it), the least-squares values of the older variables are those of the previous solve,
//!    and only the new variables' rows, the bottom of R, are back-substituted: R_SS δ_S = d_S
//!    ([`IsamParams::full_back_substitution`] turns this off);
//! 4. every `reorder_every` steps a batch step instead: x⁰ ← estimate, every factor relinearized, the
//!    variables reordered by block COLAMD (most recent pose last), R refactored (paper IV-A/B).
//!
//! The estimate is materialized lazily from x⁰ and δ: [`Isam::estimate_of`] costs one retraction.
//!
//! Factors and variables can be removed ([`Isam::remove_factor`], [`Isam::remove_variable`]); the
//! removal takes effect by a batch step at the next update (see [`FactorId`]). The complete solver
//! state can be saved and restored bit for bit ([`Isam::save`], [`Isam::load`]).

use super::batch::{add_column_norms, factor_system, last_poses, linearize_all, order, solve};
use super::params::IsamParams;
use super::stats::UpdateStats;
use super::system::{placed_positions, FactorGraph};
use crate::error::{Error, Result};
use crate::factors::Factor;
use crate::key::Key;
use crate::ordering::Ordering;
use crate::sparse::givens::{NewRows, Workspace};
use crate::sparse::SqrtInformation;
use crate::values::{Values, Variable};
use std::time::Instant;

#[path = "checkpoint.rs"]
mod checkpoint;
#[path = "removal.rs"]
mod removal;

pub use checkpoint::{CHECKPOINT_MAGIC, CHECKPOINT_VERSION};
pub use removal::FactorId;

/// The incremental solver.
#[derive(Debug)]
pub struct Isam {
    params: IsamParams,
    graph: FactorGraph,
    /// Linearization point x⁰ by variable index.
    linpoint: Vec<Variable>,
    /// δ of the last solve, by position (scalar); the estimate is x⁰ ⊕ δ.
    delta: Vec<f64>,
    r: SqrtInformation,
    ordering: Ordering,
    workspace: Workspace,
    /// Variables and factors not yet in R.
    pending_variables: usize,
    pending_factors: usize,
    step: usize,
    /// Whether δ reflects every row in R.
    solved: bool,
    /// δ of the positions before this one is the least-squares solution of the current R and d
    /// (exactly, up to rounding): every step since the last solve added exactly as many rows as its
    /// new variables' dimensions, which those variables absorb (see
    /// [`IsamParams::full_back_substitution`]). The next solve back-substitutes from here on; 0
    /// forces a full solve (after a step that was not absorbed, a failed update, a removal).
    solved_positions: usize,
    /// Solves that back-substituted only part of R (see `solved_positions`).
    partial_solves: usize,
    total_rotations: usize,
    batch_steps: usize,
    /// Squared column norms of A, (AᵀA)_ii, by scalar position: the scale against which a pivot of R
    /// counts as zero (|r_ii| ≤ tol·‖A_i‖ means the column is a combination of the others).
    column_norms_squared: Vec<f64>,
    /// Spare solution buffer (no allocation per solve).
    scratch: Vec<f64>,
    /// Linearizations computed by `add_factor` (its validity check) at x⁰, by factor index, for the
    /// next update's Givens rows. Dropped whenever x⁰ or the factor indices change.
    pending_linearizations: Vec<(usize, crate::factors::Linearization)>,
    /// Handle of each factor of the graph, by factor index.
    factor_ids: Vec<FactorId>,
    /// The handle the next added factor gets.
    next_factor_id: u64,
    /// Factors and variables to remove at the next update.
    pending_removals: removal::PendingRemovals,
    /// Whether the graph was rebuilt (after removals) and R must be refactored by a batch step.
    needs_batch: bool,
}

/// One pass for both: whether every entry is finite, and the largest |entry| (for
/// `check_estimate_finite_with`); written so that it vectorizes.
fn finite_and_largest(values: &[f64]) -> (bool, f64) {
    let (mut finite, mut largest) = (true, 0.0f64);
    for v in values {
        let a = v.abs();
        finite &= a <= f64::MAX;
        largest = if a > largest { a } else { largest };
    }
    (finite, largest)
}

/// A pivot |r_ii| at most this fraction of its column's norm ‖A_i‖ marks an under-constrained system.
const RELATIVE_PIVOT_TOLERANCE: f64 = 1e-7;

impl Isam {
    /// A solver with the given parameters (validated).
    pub fn new(params: IsamParams) -> Result<Isam> {
        params.validate()?;
        Ok(Isam {
            params,
            graph: FactorGraph::new(),
            linpoint: Vec::new(),
            delta: Vec::new(),
            r: SqrtInformation::new(),
            ordering: Ordering::natural(0),
            workspace: Workspace::default(),
            pending_variables: 0,
            pending_factors: 0,
            step: 0,
            solved: true,
            solved_positions: 0,
            partial_solves: 0,
            total_rotations: 0,
            batch_steps: 0,
            column_norms_squared: Vec::new(),
            scratch: Vec::new(),
            pending_linearizations: Vec::new(),
            factor_ids: Vec::new(),
            next_factor_id: 0,
            pending_removals: removal::PendingRemovals::default(),
            needs_batch: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &IsamParams {
        &self.params
    }

    /// Switch [`IsamParams::full_back_substitution`] at any time (e.g. for a resumed run): it changes
    /// how much of R the solves back-substitute, not the solution. Takes effect at the next solve.
    pub fn set_full_back_substitution(&mut self, full: bool) {
        self.params.full_back_substitution = full;
    }

    /// Add a variable with its initial value; it enters R at the next [`Isam::update`].
    pub fn add_variable(&mut self, key: Key, initial: impl Into<Variable>) -> Result<()> {
        let value = initial.into();
        if !value.is_finite() {
            return Err(Error::Key { key: key.to_string(), message: format!("initial value is not finite: {value:?}") });
        }
        self.graph.add_variable(key, value.kind())?;
        self.linpoint.push(value);
        Ok(())
    }

    /// Add a factor over variables already added; it enters R at the next [`Isam::update`].
    /// Its linearization is checked now, so a factor that cannot be evaluated is refused.
    /// Returns the factor's handle, for [`Isam::remove_factor`].
    pub fn add_factor(&mut self, factor: Box<dyn Factor>) -> Result<FactorId> {
        {
            let vars: Vec<&Variable> = factor
                .keys()
                .iter()
                .map(|&k| {
                    self.graph
                        .index_of(k)
                        .map(|i| &self.linpoint[i])
                        .ok_or_else(|| Error::Key { key: k.to_string(), message: format!("is used by factor {} but was never added as a variable", factor.name()) })
                })
                .collect::<Result<_>>()?;
            let lin = crate::factors::linearize(factor.as_ref(), &vars)?;
            // Kept for the next update: x⁰ of existing variables only changes in batch steps,
            // which drop this cache.
            self.pending_linearizations.push((self.graph.num_factors(), lin));
        }
        if let Err(e) = self.graph.add_factor(factor) {
            self.pending_linearizations.pop();
            return Err(e);
        }
        let id = FactorId(self.next_factor_id);
        self.next_factor_id += 1;
        self.factor_ids.push(id);
        Ok(id)
    }

    /// Process everything added since the last update as one step; returns its statistics.
    pub fn update(&mut self) -> Result<UpdateStats> {
        self.update_inner().map_err(|e| {
            // whatever part of the step was applied, the next solve starts from scratch
            self.solved_positions = 0;
            self.explain_under_constrained(e)
        })
    }

    fn update_inner(&mut self) -> Result<UpdateStats> {
        let t0 = Instant::now();
        let mut stats = UpdateStats { step: self.step, ..Default::default() };
        // (counted before removals, which rebuild the graph and reset the pending counts)
        stats.new_variables = self.graph.num_variables() - self.pending_variables;
        stats.new_factors = self.graph.num_factors() - self.pending_factors;
        self.apply_removals()?;
        let n_factors = self.graph.num_factors();
        // 1. New variables at the end of the ordering.
        let first_new = self.r.len();
        self.push_pending_variables();
        let new_dims = self.r.dim() - self.r.scalar_offset(first_new);
        let mut new_rows = 0;
        let batch = self.needs_batch
            || (self.params.reorder_every > 0 && self.step > 0 && self.step % self.params.reorder_every == 0);
        if batch {
            self.batch_step_inner(&mut stats)?;
            self.pending_factors = n_factors;
        } else {
            // 2. Givens updates for the new factors.
            for f in self.pending_factors..n_factors {
                let tl = Instant::now();
                let cached = self.pending_linearizations.iter().position(|(g, _)| *g == f);
                let lin = match cached {
                    Some(i) => self.pending_linearizations.swap_remove(i).1,
                    None => self.graph.linearize(f, &self.linpoint)?,
                };
                stats.seconds_linearize += tl.elapsed().as_secs_f64();
                new_rows += lin.rows;
                let tg = Instant::now();
                let positions: Vec<usize> = self.graph.factor_variables(f).iter().map(|&v| self.ordering.position[v]).collect();
                let rows = NewRows {
                    rows: lin.rows,
                    blocks: positions.iter().zip(&lin.blocks).map(|(&p, b)| (p, b.as_slice())).collect(),
                    rhs: &lin.rhs,
                };
                add_column_norms(&mut self.column_norms_squared, &self.r, &positions, &lin);
                stats.givens_rotations += self.r.add_rows(&rows, &mut self.workspace);
                stats.seconds_givens += tg.elapsed().as_secs_f64();
                self.solved = false;
                self.pending_factors = f + 1;
            }
            // As many new rows as new unknowns: the new variables can satisfy the new rows exactly
            // whatever the older variables are (the new variables' block of the new rows is square,
            // and nonsingular unless the solve's pivot check fails), so the minimum over the older
            // variables is where it was. Otherwise every position may have moved.
            if new_rows != new_dims {
                self.solved_positions = 0;
            }
            // 3. Back-substitution.
            if (self.step + 1) % self.params.solve_every == 0 {
                let ts = Instant::now();
                stats.solved_rows = self.solve_now()?;
                stats.solved = true;
                stats.seconds_solve = ts.elapsed().as_secs_f64();
            }
        }
        self.total_rotations += stats.givens_rotations;
        stats.nnz_r = self.r.nnz();
        self.step += 1;
        stats.seconds_total = t0.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// A batch step now (relinearize, reorder, refactor, solve), outside the step schedule. Any
    /// pending variables and factors are included.
    pub fn batch_step(&mut self) -> Result<UpdateStats> {
        self.batch_step_outer().map_err(|e| {
            // variables it pushed into R are not counted by any step: the next solve is full
            self.solved_positions = 0;
            self.explain_under_constrained(e)
        })
    }

    fn batch_step_outer(&mut self) -> Result<UpdateStats> {
        let t0 = Instant::now();
        let mut stats = UpdateStats { step: self.step, ..Default::default() };
        stats.new_variables = self.graph.num_variables() - self.pending_variables;
        stats.new_factors = self.graph.num_factors() - self.pending_factors;
        self.apply_removals()?;
        self.push_pending_variables();
        self.batch_step_inner(&mut stats)?;
        self.pending_factors = self.graph.num_factors();
        stats.nnz_r = self.r.nnz();
        stats.seconds_total = t0.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// Extend R by empty block rows (and d, δ, the column norms by zeros) for the variables added
    /// since the last update, at the end of the ordering (paper III-B).
    fn push_pending_variables(&mut self) {
        let n_vars = self.graph.num_variables();
        for v in self.pending_variables..n_vars {
            let p = self.r.push_variable(self.graph.kind(v).dim());
            let q = self.ordering.push();
            debug_assert_eq!(p, q);
        }
        self.delta.resize(self.r.dim(), 0.0);
        self.column_norms_squared.resize(self.r.dim(), 0.0);
        self.pending_variables = n_vars;
    }

    /// End of a run: the final batch step if `final_batch` is set, else a solve if one is due.
    pub fn finish(&mut self) -> Result<Option<UpdateStats>> {
        if self.params.final_batch {
            return self.batch_step().map(Some);
        }
        if !self.solved {
            self.solve_now()?;
        }
        Ok(None)
    }

    fn batch_step_inner(&mut self, stats: &mut UpdateStats) -> Result<()> {
        stats.batch = true;
        self.check_gauge()?;
        // x⁰ ← current estimate.
        let tl = Instant::now();
        let estimate = self.estimate_vec()?;
        let lins = linearize_all(&self.graph, &estimate)?;
        stats.seconds_linearize += tl.elapsed().as_secs_f64();
        let to = Instant::now();
        let last = last_poses(&self.graph, self.params.keep_last_poses);
        let ordering = order(&self.graph, &last)?;
        let positions = placed_positions(&self.graph, &ordering.position);
        stats.seconds_ordering = to.elapsed().as_secs_f64();
        let tf = Instant::now();
        let r = factor_system(&self.graph, &ordering, &positions, &lins, None)?;
        stats.seconds_factor = tf.elapsed().as_secs_f64();
        let ts = Instant::now();
        let delta = solve(&self.graph, &ordering, &r)?;
        stats.seconds_solve = ts.elapsed().as_secs_f64();
        let mut column_norms_squared = vec![0.0; r.dim()];
        for (pos, lin) in positions.iter().zip(&lins) {
            add_column_norms(&mut column_norms_squared, &r, pos, lin);
        }
        // Commit only once everything succeeded: a failure leaves the previous state intact.
        self.column_norms_squared = column_norms_squared;
        self.linpoint = estimate;
        self.pending_linearizations.clear();
        self.ordering = ordering;
        self.r = r;
        self.delta = delta;
        self.solved = true;
        self.solved_positions = self.r.len();
        stats.solved_rows = self.r.len();
        self.needs_batch = false;
        stats.solved = true;
        self.batch_steps += 1;
        self.check_estimate_finite()?;
        Ok(())
    }

    /// Back-substitution of the rows not solved yet (all of them, or only the new variables' rows,
    /// see `solved_positions`); returns the number of block rows solved.
    fn solve_now(&mut self) -> Result<usize> {
        let first = if self.params.full_back_substitution { 0 } else { self.solved_positions.min(self.r.len()) };
        if first == 0 {
            self.solve_all()?;
        } else {
            self.solve_suffix(first)?;
        }
        self.solved_positions = self.r.len();
        if first > 0 {
            self.partial_solves += 1;
        }
        Ok(self.r.len() - first)
    }

    /// Back-substitution of the rows at positions `first..` in place, the others' δ kept; a failure
    /// restores the previous δ of those rows.
    fn solve_suffix(&mut self, first: usize) -> Result<()> {
        let offset = self.r.scalar_offset(first);
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.delta[offset..]);
        let scale = Some((self.column_norms_squared.as_slice(), RELATIVE_PIVOT_TOLERANCE));
        let solved = self.r.back_substitute_from(&mut self.delta, first, scale).is_ok();
        let (finite, largest) = finite_and_largest(&self.delta[offset..]);
        if !solved || !finite {
            self.delta[offset..].copy_from_slice(&self.scratch);
            return self.solve_failed();
        }
        self.solved = true;
        // the other positions' δ passed this check when they were solved
        self.check_estimate_finite_with(largest)
    }

    /// The error of a failed back-substitution (δ already restored): an under-constrained system if
    /// a pivot is negligible, else a non-finite solution.
    fn solve_failed(&self) -> Result<()> {
        self.check_pivots()?;
        Err(Error::Numerical("back-substitution produced a non-finite solution".into()))
    }

    fn solve_all(&mut self) -> Result<()> {
        // Solve into a spare buffer so that a failure leaves the previous solution intact.
        let mut theta = std::mem::take(&mut self.scratch);
        theta.resize(self.r.dim(), 0.0);
        let scale = Some((self.column_norms_squared.as_slice(), RELATIVE_PIVOT_TOLERANCE));
        let solved = self.r.back_substitute_checked(&mut theta, scale).is_ok();
        let (finite, largest) = finite_and_largest(&theta);
        if !solved || !finite {
            self.scratch = theta;
            return self.solve_failed();
        }
        self.scratch = std::mem::replace(&mut self.delta, theta);
        self.solved = true;
        self.check_estimate_finite_with(largest)
    }

    /// δ is finite (checked by the solve), but x⁰ ⊕ δ may still overflow for a huge δ, and the
    /// estimate would be silently non-finite. Checked only when δ is large (cheap otherwise).
    fn check_estimate_finite(&self) -> Result<()> {
        self.check_estimate_finite_with(self.delta.iter().fold(0.0f64, |a, v| a.max(v.abs())))
    }

    /// [`Isam::check_estimate_finite`] given the largest |δ_i|.
    fn check_estimate_finite_with(&self, largest: f64) -> Result<()> {
        if largest < 1e12 {
            return Ok(());
        }
        for v in 0..self.graph.num_variables() {
            if !self.value_at(v).is_finite() {
                return Err(Error::Numerical(format!(
                    "the estimate of {} is not finite after a step of size {largest:e} (diverged: check the measurements and noise models)",
                    self.graph.key(v)
                )));
            }
        }
        Ok(())
    }

    /// Under-constrained variables: pivots of R negligible against their column of A. Rounding leaves
    /// such pivots tiny but nonzero after Givens rotations, so an exact-zero test is not enough.
    fn check_pivots(&self) -> Result<()> {
        let mut bad = Vec::new();
        let mut worst = (0.0f64, 0usize);
        for k in 0..self.r.len() {
            let row = self.r.row(k);
            let o = self.r.scalar_offset(k);
            for i in 0..row.dim() {
                let scale = self.column_norms_squared[o + i].sqrt();
                let pivot = row.diag(i, i).abs();
                if !(pivot * pivot > RELATIVE_PIVOT_TOLERANCE * RELATIVE_PIVOT_TOLERANCE * scale * scale) || scale == 0.0 {
                    let v = self.ordering.order[k];
                    if bad.last() != Some(&v) {
                        bad.push(v);
                    }
                    let ratio = if scale > 0.0 { pivot / scale } else { 0.0 };
                    if bad.len() == 1 {
                        worst = (ratio, i);
                    }
                }
            }
        }
        if bad.is_empty() {
            return Ok(());
        }
        let mut keys: Vec<crate::key::Key> = bad.iter().map(|&v| self.graph.key(v)).collect();
        keys.sort();
        let shown: Vec<String> = keys.iter().take(20).map(|k| k.to_string()).collect();
        let more = if keys.len() > 20 { format!(" and {} more", keys.len() - 20) } else { String::new() };
        Err(Error::UnderConstrained {
            variables: shown,
            detail: format!(
                "{} variable(s){more} have a pivot of R negligible against their measurements (|r_ii|/||A_i|| = {:.1e} in coordinate {}): a gauge freedom (no prior?), a landmark seen too few times, or a disconnected part",
                keys.len(),
                worst.0,
                worst.1
            ),
        })
    }

    fn value_at(&self, v: usize) -> Variable {
        let x0 = &self.linpoint[v];
        let p = self.ordering.position.get(v).copied();
        match p {
            Some(p) if p < self.r.len() && self.r.scalar_offset(p) + x0.dim() <= self.delta.len() => {
                let o = self.r.scalar_offset(p);
                x0.retract(&self.delta[o..o + x0.dim()])
            }
            _ => x0.clone(),
        }
    }

    fn estimate_vec(&self) -> Result<Vec<Variable>> {
        Ok((0..self.graph.num_variables()).map(|v| self.value_at(v)).collect())
    }

    /// The current estimate of one variable (x⁰ ⊕ δ of the last solve; the initial value for
    /// variables not yet solved for).
    pub fn estimate_of(&self, key: Key) -> Result<Variable> {
        let v = self.graph.index_of(key).ok_or_else(|| Error::Key { key: key.to_string(), message: "is not a variable".into() })?;
        Ok(self.value_at(v))
    }

    /// The full current estimate.
    pub fn estimate(&self) -> Values {
        let values: Vec<Variable> = (0..self.graph.num_variables()).map(|v| self.value_at(v)).collect();
        self.graph.values_to(&values)
    }

    /// The linearization point x⁰ of R and d.
    pub fn linearization_point(&self) -> Values {
        self.graph.values_to(&self.linpoint)
    }

    /// chi2 of all factors at the current estimate; an error if it overflows (never NaN or ∞).
    pub fn chi2(&self) -> Result<f64> {
        let x = self.estimate_vec()?;
        let chi2 = self.graph.chi2(&x)?;
        if !chi2.is_finite() {
            return Err(Error::Numerical(format!("chi2 at the current estimate is not finite ({chi2}): a residual overflows")));
        }
        Ok(chi2)
    }

    /// The robust cost Σ ρ(||S e||) of all factors at the current estimate (equal to [`Isam::chi2`]
    /// when no factor has a robust kernel, see [`crate::factors::Robust`]).
    pub fn robust_chi2(&self) -> Result<f64> {
        let x = self.estimate_vec()?;
        let mut total = 0.0;
        for f in 0..self.graph.num_factors() {
            let vars: Vec<&Variable> = self.graph.factor_variables(f).iter().map(|&v| &x[v]).collect();
            total += crate::factors::robust_chi2(self.graph.factor(f), &vars)?;
        }
        Ok(total)
    }

    /// The factor graph (variables and factors).
    pub fn graph(&self) -> &FactorGraph {
        &self.graph
    }

    /// R and d.
    pub fn sqrt_information(&self) -> &SqrtInformation {
        &self.r
    }

    /// The current elimination ordering (variable index ↔ position).
    pub fn ordering(&self) -> &Ordering {
        &self.ordering
    }

    /// Steps processed.
    pub fn steps(&self) -> usize {
        self.step
    }

    /// Batch steps performed.
    pub fn batch_steps(&self) -> usize {
        self.batch_steps
    }

    /// Solves over the whole run that back-substituted only the rows of new variables (the older
    /// variables being determined as before; see [`IsamParams::full_back_substitution`]).
    pub fn partial_solves(&self) -> usize {
        self.partial_solves
    }

    /// Givens rotations applied over the whole run.
    pub fn total_givens_rotations(&self) -> usize {
        self.total_rotations
    }

    /// The linearization of every factor in R at x⁰, in the current ordering: (positions, rows).
    /// This is the A, b that R and d factor (the test oracle: RᵀR = AᵀA, Rᵀd = Aᵀb).
    pub fn linear_system(&self) -> Result<Vec<(Vec<usize>, crate::factors::Linearization)>> {
        (0..self.pending_factors)
            .map(|f| {
                let pos = self.graph.factor_variables(f).iter().map(|&v| self.ordering.position[v]).collect();
                Ok((pos, self.graph.linearize(f, &self.linpoint)?))
            })
            .collect()
    }
}
