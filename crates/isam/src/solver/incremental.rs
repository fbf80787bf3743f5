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
//!    and only the new variables' rows, the bottom of R, are back-substituted: R_SS δ_S = d_S.
//!    Otherwise only the rows whose inputs changed since the last solve are (the rows the Givens
//!    updates touched, and those with a variable in their pattern that moved; exact, or
//!    approximate with [`IsamParams::propagation_threshold`]; all of R when the last such solve
//!    moved most of it; see `sparse::changed`). The step's factors are eliminated together
//!    (`SqrtInformation::add_rows_stacked`: one pass down R where their paths meet).
//!    [`IsamParams::full_back_substitution`] turns both off;
//! 4. every `reorder_every` steps (and, with [`IsamParams::reorder_fill_factor`], whenever nnz(R)/n
//!    has grown by that factor since the last one; with [`IsamParams::reorder_cost_factor`], whenever
//!    the steps' work has, module `schedule`) a batch step instead: x⁰ ← estimate, every factor
//!    relinearized, the variables reordered by block COLAMD (most recent pose last), R refactored
//!    (paper IV-A/B). A relinearization that is rejected makes the fill and work it met the new
//!    references, so that the next attempt waits for more growth.
//!
//! The estimate is materialized lazily from x⁰ and δ: [`Isam::estimate_of`] costs one retraction.
//!
//! Factors and variables can be removed ([`Isam::remove_factor`], [`Isam::remove_variable`]); the
//! removal takes effect by a batch step at the next update (see [`FactorId`]). The complete solver
//! state can be saved and restored bit for bit ([`Isam::save`], [`Isam::load`]).

use super::batch::add_column_norms;
use super::batch_step::{self, BatchStep};
use super::params::{IsamParams, Method};
use super::stats::UpdateStats;
use super::state::{Counters, LinearState, PendingChanges, Problem};
use super::determined::Determination;
use crate::error::{Error, Result};
use crate::factors::{Factor, Linearization};
use crate::key::Key;
use crate::ordering::Ordering;
use crate::sparse::givens::NewRows;
use crate::sparse::{ChangedSolve, SqrtInformation};
use crate::values::{Values, Variable};
use super::system::FactorGraph;
use std::time::Instant;

pub use super::removal::FactorId;

/// The incremental solver: the problem, its linear system, the pending changes and the counters
/// (the solver's `state` module), each owning its invariants.
#[derive(Debug)]
pub struct Isam {
    pub(super) params: IsamParams,
    pub(super) problem: Problem,
    pub(super) linear: LinearState,
    pub(super) pending: PendingChanges,
    pub(super) counters: Counters,
    /// Which variables the factors determine by structure, extended lazily when a pivot test needs
    /// it (derived from the graph, never saved; reset when removals renumber the graph).
    pub(super) structure: Determination,
    /// The last batch step's linearizations, kept for their buffers: the next batch step
    /// relinearizes into them instead of allocating its own (scratch, never saved).
    pub(super) batch_linearizations: Vec<Linearization>,
    /// How many of the first factors have their linearization at x⁰ in `batch_linearizations`
    /// (those of the last batch step and of the Givens updates since; scratch, never saved: the
    /// rest are computed again when a partial reordering step needs them, the same numbers).
    pub(super) linearized_factors: usize,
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

/// The final batch step of the dog leg is repeated at most this many times in all ...
const FINAL_DOGLEG_STEPS: usize = 10;
/// ... while each one lowers the cost by more than this fraction.
const FINAL_DOGLEG_TOLERANCE: f64 = 1e-6;

/// A pivot |r_ii| at most this fraction of its column's norm ‖A_i‖ marks an under-constrained system.
const RELATIVE_PIVOT_TOLERANCE: f64 = 1e-7;

/// The phases of a batch step computed on this thread, into the step's statistics.
fn add_batch_seconds(stats: &mut UpdateStats, step: &BatchStep) {
    let [linearize, ordering, factor, solve] = step.seconds;
    stats.seconds_linearize += linearize;
    stats.seconds_ordering += ordering;
    stats.seconds_factor += factor;
    stats.seconds_solve += solve;
}

impl Isam {
    /// A solver with the given parameters (validated).
    pub fn new(params: IsamParams) -> Result<Isam> {
        params.validate()?;
        Ok(Isam {
            params,
            problem: Problem::default(),
            linear: LinearState::new(),
            pending: PendingChanges::default(),
            counters: Counters::default(),
            structure: Determination::default(),
            batch_linearizations: Vec::new(),
            linearized_factors: 0,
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
            return Err(Error::key(key, format!("initial value is not finite: {value:?}")));
        }
        self.problem.graph.add_variable(key, value.kind())?;
        self.problem.linpoint.push(value);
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
                    self.problem.graph
                        .index_of(k)
                        .map(|i| &self.problem.linpoint[i])
                        .ok_or_else(|| Error::key(k, format!("is used by factor {} but was never added as a variable", factor.name())))
                })
                .collect::<Result<_>>()?;
            let lin = crate::factors::linearize(factor.as_ref(), &vars)?;
            // Kept for the next update: x⁰ of existing variables only changes in batch steps,
            // which drop this cache.
            self.pending.linearizations.push((self.problem.graph.num_factors(), lin));
        }
        if let Err(e) = self.problem.graph.add_factor(factor) {
            self.pending.linearizations.pop();
            return Err(e);
        }
        let id = FactorId(self.problem.next_factor_id);
        self.problem.next_factor_id += 1;
        self.problem.factor_ids.push(id);
        Ok(id)
    }

    /// Process everything added since the last update as one step; returns its statistics.
    pub fn update(&mut self) -> Result<UpdateStats> {
        self.update_inner().map_err(|e| {
            // whatever part of the step was applied, the next solve starts from scratch
            self.linear.forget_partial_solution();
            self.explain_under_constrained(e)
        })
    }

    fn update_inner(&mut self) -> Result<UpdateStats> {
        let t0 = Instant::now();
        let mut stats = UpdateStats { step: self.counters.steps, ..Default::default() };
        // (counted before removals, which rebuild the graph and reset the pending counts)
        stats.new_variables = self.problem.graph.num_variables() - self.pending.variables;
        stats.new_factors = self.problem.graph.num_factors() - self.pending.factors;
        self.apply_removals()?;
        let batch = self.pending.needs_batch
            || (self.params.reorder_every > 0 && self.counters.steps > 0 && self.counters.steps % self.params.reorder_every == 0)
            || self.fill_has_grown()
            || self.work_has_grown();
        // 1. New variables at the end of the ordering, then relinearize, reorder, refactor; or
        // 1-2. new variables and the Givens updates of the new factors, 3. back-substitution (after
        // a partial reordering step, module `partial_reorder`, when that is what is due).
        let partial = batch && self.partial_reorder_due() && self.partial_reorder(&mut stats)?;
        if !(batch && !partial && self.batch_step_or_keep(&mut stats)?) {
            let solve = stats.relinearization_rejected || (self.counters.steps + 1) % self.params.solve_every == 0;
            self.incremental_step(&mut stats, solve)?;
        }
        self.counters.givens_rotations += stats.givens_rotations;
        stats.nnz_r = self.linear.r.nnz();
        if self.linear.fill_reference == 0.0 && self.linear.r.dim() > 0 {
            // before the first batch step, the fill of the first step is the reference
            self.linear.fill_reference = stats.nnz_r as f64 / self.linear.r.dim() as f64;
        }
        self.counters.steps += 1;
        stats.seconds_total = t0.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// Eliminate the variables and factors added since the last update into R by Givens rotations
    /// now, without a solve and without counting a step: the next [`Isam::update`] completes the
    /// step (its solve covers these rows too, and its batch schedule is unchanged). For a step
    /// built in parts, such as data association, which needs the new pose in R (its covariance,
    /// paper V-B) before the frame's landmark measurements are decided. When removals are queued
    /// the next update is a batch step anyway, and nothing is done.
    pub fn incorporate(&mut self) -> Result<UpdateStats> {
        let t0 = Instant::now();
        let mut stats = UpdateStats { step: self.counters.steps, ..Default::default() };
        if self.pending.needs_batch || !self.pending.removals.is_empty() {
            return Ok(stats);
        }
        stats.new_variables = self.problem.graph.num_variables() - self.pending.variables;
        stats.new_factors = self.problem.graph.num_factors() - self.pending.factors;
        let work_before = self.linear.step_work.current();
        self.extend(&mut stats).map_err(|e| {
            self.linear.forget_partial_solution();
            self.explain_under_constrained(e)
        })?;
        stats.work = (self.linear.step_work.current() - work_before) as usize;
        self.counters.givens_rotations += stats.givens_rotations;
        stats.nnz_r = self.linear.r.nnz();
        stats.seconds_total = t0.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// An incremental step: [`Isam::extend`], then the solve if `solve`, its work counted for
    /// [`IsamParams::reorder_cost_factor`] (into `stats.work` and the step windows).
    fn incremental_step(&mut self, stats: &mut UpdateStats, solve: bool) -> Result<()> {
        let work_before = self.linear.step_work.current();
        self.extend(stats)?;
        if solve {
            self.solve_timed(stats)?;
        }
        stats.work = (self.linear.step_work.current() - work_before) as usize;
        self.linear.step_work.finish_step();
        Ok(())
    }

    /// The incremental part of a step: the new variables at the end of the ordering (paper III-B),
    /// then the Givens updates (eqs. 10-11) of every pending factor, and the partial-solve rule.
    fn extend(&mut self, stats: &mut UpdateStats) -> Result<()> {
        let first_new = self.linear.r.len();
        self.push_pending_variables();
        let new_dims = self.linear.r.dim() - self.linear.r.scalar_offset(first_new);
        let n_factors = self.problem.graph.num_factors();
        let mut new_rows = 0;
        // The step's factors linearized (up to the first that fails), then eliminated into R by one
        // stacked update (`add_rows_stacked`: rows on the shared part of their paths rotated once).
        let mut lins = Vec::new();
        let mut failure = None;
        for f in self.pending.factors..n_factors {
            let tl = Instant::now();
            let cached = self.pending.linearizations.iter().position(|(g, _)| *g == f);
            let lin = match cached {
                Some(i) => Ok(self.pending.linearizations.swap_remove(i).1),
                None => self.problem.graph.linearize(f, &self.problem.linpoint),
            };
            stats.seconds_linearize += tl.elapsed().as_secs_f64();
            match lin {
                Ok(lin) => lins.push((f, lin)),
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            }
        }
        if !lins.is_empty() {
            let tg = Instant::now();
            let positions: Vec<Vec<usize>> = lins.iter().map(|(f, _)| self.problem.graph.factor_variables(*f).iter().map(|&v| self.linear.ordering.position[v]).collect()).collect();
            for ((_, lin), positions) in lins.iter().zip(&positions) {
                new_rows += lin.rows;
                add_column_norms(&mut self.linear.column_norms_squared, &self.linear.r, positions, lin);
            }
            let rows: Vec<NewRows> = lins
                .iter()
                .zip(&positions)
                .map(|((_, lin), positions)| NewRows { rows: lin.rows, blocks: positions.iter().zip(&lin.blocks).map(|(&p, b)| (p, b.as_slice())).collect(), rhs: &lin.rhs })
                .collect();
            stats.givens_rotations += self.linear.r.add_rows_stacked(&rows, &mut self.linear.workspace);
            let mut entries = 0;
            for &k in self.linear.workspace.touched() {
                self.linear.lowest_touched = self.linear.lowest_touched.min(k);
                self.linear.changes.touch(k);
                entries += self.linear.r.row(k).nnz();
            }
            self.linear.step_work.add(entries);
            self.linear.solved = false;
            for (f, lin) in lins {
                if self.linearized_factors == f && self.batch_linearizations.len() >= f && self.partial_reorders_on() {
                    // kept for the partial reordering steps (at x⁰, as the rows just added)
                    self.batch_linearizations.truncate(f);
                    self.batch_linearizations.push(lin);
                    self.linearized_factors = f + 1;
                }
                self.pending.factors = f + 1;
            }
            stats.seconds_givens += tg.elapsed().as_secs_f64();
        }
        if let Some(e) = failure {
            return Err(e);
        }
        // As many new rows as new unknowns: the new variables can satisfy the new rows exactly
        // whatever the older variables are (the new variables' block of the new rows is square,
        // and nonsingular unless the solve's pivot check fails), so the minimum over the older
        // variables is where it was. Otherwise every position may have moved.
        if new_rows != new_dims {
            self.linear.solved_positions = 0;
        }
        Ok(())
    }

    /// A batch step now (relinearize, reorder, refactor, solve), outside the step schedule. Any
    /// pending variables and factors are included.
    pub fn batch_step(&mut self) -> Result<UpdateStats> {
        self.batch_step_outer().map_err(|e| {
            // variables it pushed into R are not counted by any step: the next solve is full
            self.linear.forget_partial_solution();
            self.explain_under_constrained(e)
        })
    }

    fn batch_step_outer(&mut self) -> Result<UpdateStats> {
        let t0 = Instant::now();
        let mut stats = UpdateStats { step: self.counters.steps, ..Default::default() };
        stats.new_variables = self.problem.graph.num_variables() - self.pending.variables;
        stats.new_factors = self.problem.graph.num_factors() - self.pending.factors;
        self.apply_removals()?;
        if !self.batch_step_or_keep(&mut stats)? {
            // rejected: an incremental step, whose work counts as a step's
            self.incremental_step(&mut stats, true)?;
        }
        stats.nnz_r = self.linear.r.nnz();
        stats.seconds_total = t0.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// Extend R by empty block rows (and d, δ, the column norms by zeros) for the variables added
    /// since the last update, at the end of the ordering (paper III-B).
    fn push_pending_variables(&mut self) {
        let n_vars = self.problem.graph.num_variables();
        for v in self.pending.variables..n_vars {
            let p = self.linear.r.push_variable(self.problem.graph.kind(v).dim());
            let q = self.linear.ordering.push();
            debug_assert_eq!(p, q);
        }
        self.linear.delta.resize(self.linear.r.dim(), 0.0);
        self.linear.column_norms_squared.resize(self.linear.r.dim(), 0.0);
        self.linear.changes.extend(self.linear.r.len(), &self.linear.delta);
        self.pending.variables = n_vars;
    }

    /// End of a run: the final batch step if `final_batch` is set, else a solve if one is due.
    pub fn finish(&mut self) -> Result<Option<UpdateStats>> {
        if self.params.final_batch {
            let mut stats = self.batch_step()?;
            if self.params.method == Method::DogLeg {
                // A trust-region step may stop short of the model's minimum: relinearize and step
                // again while the cost still falls (at most FINAL_DOGLEG_STEPS steps in all).
                let mut cost = self.current_cost()?;
                for _ in 1..FINAL_DOGLEG_STEPS {
                    let more = self.batch_step()?;
                    stats.include_batch(&more);
                    let new = self.current_cost()?;
                    let done = !(cost - new > FINAL_DOGLEG_TOLERANCE * cost);
                    cost = new;
                    if done {
                        break;
                    }
                }
            }
            return Ok(Some(stats));
        }
        if !self.linear.solved {
            let mut stats = UpdateStats::default();
            self.solve_timed(&mut stats)?;
        }
        Ok(None)
    }

    /// The cost F at the current estimate: the dog leg's cache when it covers every factor (it is
    /// the cost of the same values), else evaluated.
    fn current_cost(&self) -> Result<f64> {
        match self.linear.cost {
            Some((counted, cost)) if counted == self.problem.graph.num_factors() => Ok(cost),
            _ => self.problem.graph.robust_cost(&self.estimate_vec()?),
        }
    }

    /// Whether nnz(R)/n has grown by [`IsamParams::reorder_fill_factor`] since the last batch step.
    fn fill_has_grown(&self) -> bool {
        let factor = self.params.reorder_fill_factor;
        let dim = self.linear.r.dim();
        factor > 0.0 && self.linear.fill_reference > 0.0 && dim > 0 && self.linear.r.nnz() as f64 / dim as f64 > factor * self.linear.fill_reference
    }

    /// Whether the steps' work has grown by [`IsamParams::reorder_cost_factor`] since the last batch
    /// step (the module `schedule`).
    fn work_has_grown(&self) -> bool {
        let factor = self.params.reorder_cost_factor;
        factor > 0.0 && self.linear.step_work.has_grown(factor)
    }

    /// The solve of a step (Gauss-Newton or dog leg, [`IsamParams::method`]), timed into `stats`.
    fn solve_timed(&mut self, stats: &mut UpdateStats) -> Result<()> {
        let ts = Instant::now();
        stats.solved_rows = match self.params.method {
            Method::DogLeg => {
                let gauss_newton = self.back_substitute_all()?;
                let outcome = self.dogleg_solve(gauss_newton)?;
                stats.rejected_steps += outcome.rejected;
                self.counters.rejected_steps += outcome.rejected;
                self.linear.solved = true;
                self.linear.forget_partial_solution(); // δ is the dog leg's, not R⁻¹d
                self.check_estimate_finite()?;
                self.linear.step_work.add(self.linear.r.nnz());
                self.linear.r.len()
            }
            _ => self.solve_now()?,
        };
        self.counters.solved_rows += stats.solved_rows;
        stats.solved = true;
        stats.seconds_solve += ts.elapsed().as_secs_f64();
        Ok(())
    }

    /// A batch step (the pending variables pushed first, every factor relinearized), unless it is a
    /// Gauss-Newton one whose relinearized step would increase the cost: then nothing changes, and
    /// `false` asks the caller for an ordinary incremental step instead (Givens updates of the
    /// pending factors at the previous linearization point, and a solve). Steps that must
    /// relinearize (after removals) are always taken.
    fn batch_step_or_keep(&mut self, stats: &mut UpdateStats) -> Result<bool> {
        self.push_pending_variables();
        let taken = self.batch_step_inner(stats)?;
        if taken {
            self.pending.factors = self.problem.graph.num_factors();
        } else {
            // (the step goes on as an incremental one, and its statistics say so; the fill and the
            // work it met are the new references, so that the next attempt waits for more growth
            // instead of coming at every step)
            stats.batch = false;
            self.linear.restart_schedule();
            stats.relinearization_rejected = true;
            self.counters.rejected_relinearizations += 1;
        }
        Ok(taken)
    }

    fn batch_step_inner(&mut self, stats: &mut UpdateStats) -> Result<bool> {
        stats.batch = true;
        self.check_gauge()?;
        // x⁰ ← current estimate.
        let estimate = self.estimate_vec()?;
        // (the buffers are relinearized at the new estimate: at x⁰ again only if it is taken)
        self.linearized_factors = 0;
        let mut lins = std::mem::take(&mut self.batch_linearizations);
        let step = batch_step::compute(&self.problem.graph, estimate, self.params.keep_last_poses, self.batch_guard(), &mut lins);
        self.batch_linearizations = lins;
        let step = step?;
        add_batch_seconds(stats, &step);
        self.counters.two_thread_factorizations += step.two_thread_factorizations;
        if !step.accepted {
            return Ok(false);
        }
        self.commit_batch_step(stats, step)?;
        self.linearized_factors = self.batch_linearizations.len().min(self.problem.graph.num_factors());
        Ok(true)
    }

    /// Whether a batch step now is guarded ([`IsamParams::reject_worse_relinearizations`]): a
    /// Gauss-Newton one that need not relinearize (no removals queued).
    fn batch_guard(&self) -> bool {
        self.params.method != Method::DogLeg && !self.pending.needs_batch && self.params.reject_worse_relinearizations
    }

    /// Make an accepted batch step the solver's state: x⁰, the ordering, R and d, δ.
    fn commit_batch_step(&mut self, stats: &mut UpdateStats, step: BatchStep) -> Result<()> {
        let BatchStep { estimate, ordering, r, delta, column_norms_squared, .. } = step;
        // Commit only once everything succeeded: a failure leaves the previous state intact.
        self.linear.column_norms_squared = column_norms_squared;
        self.problem.linpoint = estimate;
        self.pending.linearizations.clear();
        self.linear.ordering = ordering;
        self.linear.r = r;
        self.linear.restart_schedule();
        self.linear.partials_since_batch = 0;
        self.linear.lowest_touched = self.linear.r.len();
        self.pending.needs_batch = false;
        self.counters.batch_steps += 1;
        self.linear.cost = None;
        if self.params.method == Method::DogLeg {
            // δ_c = 0 at the new x⁰ (the estimate is unchanged), then a dog-leg step from there
            self.linear.delta = vec![0.0; delta.len()];
            self.linear.trust_radius = self.linear.trust_radius.max(self.params.trust_region_initial);
            let outcome = self.dogleg_solve(delta)?;
            stats.rejected_steps += outcome.rejected;
            self.counters.rejected_steps += outcome.rejected;
            self.linear.forget_partial_solution();
        } else {
            self.linear.delta = delta;
            self.linear.solved_positions = self.linear.r.len();
            self.linear.changes.settle(self.linear.r.len(), &self.linear.delta);
        }
        self.linear.solved = true;
        stats.solved_rows = self.linear.r.len();
        self.counters.solved_rows += stats.solved_rows;
        stats.solved = true;
        self.check_estimate_finite()
    }

    /// Back-substitution of the rows not solved yet; returns the number of block rows solved:
    /// - every row with [`IsamParams::full_back_substitution`];
    /// - only the new variables' rows when the steps since the last solve were absorbed by them
    ///   (see `solved_positions`);
    /// - else the rows whose inputs changed ([`IsamParams::propagation_threshold`]).
    fn solve_now(&mut self) -> Result<usize> {
        let len = self.linear.r.len();
        let first = self.linear.solved_positions.min(len);
        let solved = if self.params.full_back_substitution {
            self.solve_all()?;
            self.linear.changes.settle(len, &self.linear.delta);
            self.linear.step_work.add(self.linear.r.nnz());
            len
        } else if first > 0 {
            self.solve_suffix(first)?;
            self.linear.changes.settle_suffix(self.linear.r.scalar_offset(first), &self.linear.delta);
            self.linear.step_work.add(self.linear.r.rows()[first..].iter().map(|row| row.nnz()).sum());
            len - first
        } else {
            self.solve_changed()?
        };
        self.linear.solved_positions = len;
        if solved < len {
            self.counters.partial_solves += 1;
        }
        Ok(solved)
    }

    /// Back-substitution of the rows whose inputs changed, in place; a failure restores δ and
    /// leaves the next solve a full one. Returns the number of block rows solved.
    fn solve_changed(&mut self) -> Result<usize> {
        let threshold = self.params.propagation_threshold;
        let solved = {
            let LinearState { r, delta, changes, column_norms_squared, .. } = &mut self.linear;
            r.ensure_dependants();
            r.back_substitute_changed(delta, changes, threshold, Some((column_norms_squared.as_slice(), RELATIVE_PIVOT_TOLERANCE)))
        };
        let solved = match solved {
            Err(_) if self.small_pivots_are_determined()? => {
                let LinearState { r, delta, changes, .. } = &mut self.linear;
                r.back_substitute_changed(delta, changes, threshold, None)
            }
            other => other,
        };
        match solved {
            Ok(ChangedSolve::Solved { rows, largest, entries }) => {
                self.linear.solved = true;
                self.linear.step_work.add(entries);
                // (the rows not recomputed passed this check when they were; after a failed one
                // the next solve recomputes every row, whichever caller sees the error)
                if let Err(e) = self.check_estimate_finite_with(largest) {
                    self.linear.forget_partial_solution();
                    return Err(e);
                }
                Ok(rows)
            }
            // δ is as it was
            _ => {
                self.linear.forget_partial_solution();
                self.solve_failed().map(|_| 0)
            }
        }
    }

    /// Back-substitution of the rows at positions `first..` in place, the others' δ kept; a failure
    /// restores the previous δ of those rows.
    fn solve_suffix(&mut self, first: usize) -> Result<()> {
        let offset = self.linear.r.scalar_offset(first);
        self.linear.scratch.clear();
        self.linear.scratch.extend_from_slice(&self.linear.delta[offset..]);
        let scale = Some((self.linear.column_norms_squared.as_slice(), RELATIVE_PIVOT_TOLERANCE));
        let mut solved = self.linear.r.back_substitute_from(&mut self.linear.delta, first, scale).is_ok();
        if !solved && self.small_pivots_are_determined()? {
            solved = self.linear.r.back_substitute_from(&mut self.linear.delta, first, None).is_ok();
        }
        let (finite, largest) = finite_and_largest(&self.linear.delta[offset..]);
        if !solved || !finite {
            self.linear.delta[offset..].copy_from_slice(&self.linear.scratch);
            return self.solve_failed();
        }
        self.linear.solved = true;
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
        let (theta, largest) = self.back_substitute_all_largest()?;
        self.linear.scratch = std::mem::replace(&mut self.linear.delta, theta);
        self.linear.solved = true;
        self.check_estimate_finite_with(largest)
    }

    /// δ_gn = R⁻¹d by a full back-substitution, checked (pivots, finiteness); the state is unchanged.
    pub(super) fn back_substitute_all(&mut self) -> Result<Vec<f64>> {
        self.back_substitute_all_largest().map(|(theta, _)| theta)
    }

    /// [`Isam::back_substitute_all`] and the largest |δ_i|.
    fn back_substitute_all_largest(&mut self) -> Result<(Vec<f64>, f64)> {
        // Solve into a spare buffer so that a failure leaves the previous solution intact.
        let mut theta = std::mem::take(&mut self.linear.scratch);
        theta.resize(self.linear.r.dim(), 0.0);
        let scale = Some((self.linear.column_norms_squared.as_slice(), RELATIVE_PIVOT_TOLERANCE));
        let mut solved = self.linear.r.back_substitute_checked(&mut theta, scale).is_ok();
        if !solved {
            match self.small_pivots_are_determined() {
                Ok(true) => solved = self.linear.r.back_substitute_checked(&mut theta, None).is_ok(),
                Ok(false) => {}
                Err(e) => {
                    self.linear.scratch = theta;
                    return Err(e);
                }
            }
        }
        let (finite, largest) = finite_and_largest(&theta);
        if !solved || !finite {
            self.linear.scratch = theta;
            return Err(self.solve_failed().err().unwrap_or_else(|| Error::Numerical("back-substitution failed".into())));
        }
        Ok((theta, largest))
    }

    /// δ is finite (checked by the solve), but x⁰ ⊕ δ may still overflow for a huge δ, and the
    /// estimate would be silently non-finite. Checked only when δ is large (cheap otherwise).
    fn check_estimate_finite(&self) -> Result<()> {
        self.check_estimate_finite_with(self.linear.delta.iter().fold(0.0f64, |a, v| a.max(v.abs())))
    }

    /// [`Isam::check_estimate_finite`] given the largest |δ_i|.
    fn check_estimate_finite_with(&self, largest: f64) -> Result<()> {
        if largest < 1e12 {
            return Ok(());
        }
        for v in 0..self.problem.graph.num_variables() {
            if !self.value_at(v).is_finite() {
                return Err(Error::Numerical(format!(
                    "the estimate of {} is not finite after a step of size {largest:e} (diverged: check the measurements and noise models)",
                    self.problem.graph.key(v)
                )));
            }
        }
        Ok(())
    }

    /// After a back-substitution refused a pivot negligible against its column of A: `Ok(true)` if
    /// every such pivot belongs to a variable that the factors determine by structure
    /// ([`super::determined`]: its column is merely large, as the lever arms of a diverging iterate
    /// make it), so that the solve may go on with the exact-singularity test alone; `Ok(false)` if no
    /// pivot is negligible (the refusal had another cause); an under-constrained error naming the
    /// variables that are not determined otherwise.
    fn small_pivots_are_determined(&mut self) -> Result<bool> {
        let (bad, _) = self.negligible_pivots(false);
        if bad.is_empty() {
            return Ok(false);
        }
        self.structure.extend(&self.problem.graph, &self.problem.linpoint)?;
        self.check_pivots()?;
        self.counters.ill_scaled_solves += 1;
        Ok(true)
    }

    /// Under-constrained variables: pivots of R negligible against their column of A, of variables
    /// the factors do not determine by structure (see [`Isam::small_pivots_are_determined`]; only
    /// the variables the last structural pass covered are exempt). Rounding leaves such pivots tiny
    /// but nonzero after Givens rotations, so an exact-zero test is not enough.
    fn check_pivots(&self) -> Result<()> {
        let (bad, worst) = self.negligible_pivots(true);
        if bad.is_empty() {
            return Ok(());
        }
        let mut keys: Vec<crate::key::Key> = bad.iter().map(|&v| self.problem.graph.key(v)).collect();
        keys.sort();
        let shown: Vec<Key> = keys.iter().take(20).copied().collect();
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

    /// The variables (by index) with a pivot of R negligible against its column of A, skipping
    /// those structurally determined when `skip_determined`, and the first one's ratio and coordinate.
    fn negligible_pivots(&self, skip_determined: bool) -> (Vec<usize>, (f64, usize)) {
        let mut bad = Vec::new();
        let mut worst = (0.0f64, 0usize);
        for k in 0..self.linear.r.len() {
            let row = self.linear.r.row(k);
            let o = self.linear.r.scalar_offset(k);
            for i in 0..row.dim() {
                let scale = self.linear.column_norms_squared[o + i].sqrt();
                let pivot = row.diag(i, i).abs();
                if !(pivot * pivot > RELATIVE_PIVOT_TOLERANCE * RELATIVE_PIVOT_TOLERANCE * scale * scale) || scale == 0.0 {
                    let v = self.linear.ordering.order[k];
                    if skip_determined && pivot != 0.0 && scale > 0.0 && self.structure.is_determined(v) {
                        continue;
                    }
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
        (bad, worst)
    }

    fn value_at(&self, v: usize) -> Variable {
        self.problem.value_at(&self.linear, v)
    }

    pub(super) fn estimate_vec(&self) -> Result<Vec<Variable>> {
        Ok((0..self.problem.graph.num_variables()).map(|v| self.value_at(v)).collect())
    }

    /// The current estimate of one variable (x⁰ ⊕ δ of the last solve; the initial value for
    /// variables not yet solved for).
    pub fn estimate_of(&self, key: Key) -> Result<Variable> {
        let v = self.problem.graph.index_of(key).ok_or_else(|| Error::key(key, "is not a variable"))?;
        Ok(self.value_at(v))
    }

    /// The full current estimate.
    pub fn estimate(&self) -> Values {
        let values: Vec<Variable> = (0..self.problem.graph.num_variables()).map(|v| self.value_at(v)).collect();
        self.problem.graph.values_to(&values)
    }

    /// The linearization point x⁰ of R and d.
    pub fn linearization_point(&self) -> Values {
        self.problem.graph.values_to(&self.problem.linpoint)
    }

    /// chi2 of all factors at the current estimate; an error if it overflows (never NaN or ∞).
    pub fn chi2(&self) -> Result<f64> {
        let x = self.estimate_vec()?;
        let chi2 = self.problem.graph.chi2(&x)?;
        if !chi2.is_finite() {
            return Err(Error::Numerical(format!("chi2 at the current estimate is not finite ({chi2}): a residual overflows")));
        }
        Ok(chi2)
    }

    /// The robust cost Σ ρ(||S e||) of all factors at the current estimate (equal to [`Isam::chi2`]
    /// when no factor has a robust kernel, see [`crate::factors::Robust`]).
    pub fn robust_chi2(&self) -> Result<f64> {
        self.problem.graph.robust_cost(&self.estimate_vec()?)
    }

    /// The factor graph (variables and factors).
    pub fn graph(&self) -> &FactorGraph {
        &self.problem.graph
    }

    /// R and d.
    pub fn sqrt_information(&self) -> &SqrtInformation {
        &self.linear.r
    }

    /// The current elimination ordering (variable index ↔ position).
    pub fn ordering(&self) -> &Ordering {
        &self.linear.ordering
    }

    /// The most recently added pose in R, the default variable of the last block column of the
    /// covariance (paper V-B; the batch ordering keeps it last).
    pub fn last_pose_key(&self) -> Option<Key> {
        let r = self.linear.r.len();
        let keys = self.problem.graph.keys();
        keys[..r.min(keys.len())].iter().rev().copied().find(|k| k.is_pose())
    }

    /// Steps processed.
    pub fn steps(&self) -> usize {
        self.counters.steps
    }

    /// Batch steps performed.
    pub fn batch_steps(&self) -> usize {
        self.counters.batch_steps
    }

    /// Solves over the whole run that back-substituted only the rows of new variables (the older
    /// variables being determined as before; see [`IsamParams::full_back_substitution`]).
    pub fn partial_solves(&self) -> usize {
        self.counters.partial_solves
    }

    /// What the solver counted over its whole life (steps, batch steps, rotations, rejected steps).
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Givens rotations applied over the whole run.
    pub fn total_givens_rotations(&self) -> usize {
        self.counters.givens_rotations
    }

    /// The linearization of every factor in R at x⁰, in the current ordering: (positions, rows).
    /// This is the A, b that R and d factor (the test oracle: RᵀR = AᵀA, Rᵀd = Aᵀb).
    pub fn linear_system(&self) -> Result<Vec<(Vec<usize>, crate::factors::Linearization)>> {
        (0..self.pending.factors)
            .map(|f| {
                let pos = self.problem.graph.factor_variables(f).iter().map(|&v| self.linear.ordering.position[v]).collect();
                Ok((pos, self.problem.graph.linearize(f, &self.problem.linpoint)?))
            })
            .collect()
    }
}
