//! The parts of the incremental solver's state, each owning its invariants and serializing itself
//! (the checkpoint, [`super::checkpoint`], is derived from them):
//!
//! - [`Problem`]: the factor graph, the linearization point x⁰ and the factors' handles;
//! - [`LinearState`]: R and d (paper eq. 8) in the current ordering, δ of the last solve, the column
//!   norms of A and the rule for partial solves;
//! - [`PendingChanges`]: variables and factors not yet in R, cached linearizations, queued removals;
//! - [`Counters`]: steps, batch steps, Givens rotations, partial solves.
//!
//! Caches (scratch buffers, the Givens workspace, linearizations computed by `add_factor`) are not
//! saved: they are rebuilt, and never change a result.

use super::removal::{FactorId, PendingRemovals};
use super::schedule::StepWork;
use super::system::FactorGraph;
use crate::error::{Error, Result};
use crate::factors::Linearization;
use crate::key::Key;
use crate::ordering::Ordering;
use crate::registry::{self, SavedFactor, SavedVariable};
use crate::sparse::givens::Workspace;
use crate::sparse::{ChangeTracking, SqrtInformation};
use crate::values::Variable;

/// The nonlinear problem: variables and factors, and the linearization point x⁰ of R and d.
#[derive(Debug, Default)]
pub(crate) struct Problem {
    pub graph: FactorGraph,
    /// x⁰ by variable index.
    pub linpoint: Vec<Variable>,
    /// The handle of each factor of the graph, by factor index.
    pub factor_ids: Vec<FactorId>,
    /// The handle the next added factor gets.
    pub next_factor_id: u64,
}

/// [`Problem`] as saved, through the kind registry ([`crate::registry`]).
#[derive(serde::Serialize, serde::Deserialize)]
struct SavedProblem {
    variables: Vec<(u64, SavedVariable)>,
    factors: Vec<(u64, SavedFactor)>,
    next_factor_id: u64,
}

impl serde::Serialize for Problem {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::Error as _;
        self.saved().map_err(S::Error::custom)?.serialize(serializer)
    }
}

impl<'de> serde::Deserialize<'de> for Problem {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error as _;
        let saved = SavedProblem::deserialize(deserializer)?;
        Problem::from_saved(saved).map_err(D::Error::custom)
    }
}

impl Problem {
    fn saved(&self) -> Result<SavedProblem> {
        let variables = (0..self.graph.num_variables())
            .map(|v| Ok((self.graph.key(v).0, registry::save_variable(&self.linpoint[v])?)))
            .collect::<Result<_>>()?;
        let factors = (0..self.graph.num_factors())
            .map(|f| {
                registry::save_factor(self.graph.factor(f))
                    .map(|saved| (self.factor_ids[f].0, saved))
                    .map_err(|e| Error::InvalidInput(format!("cannot save factor {f} ({}): {e}", self.factor_ids[f])))
            })
            .collect::<Result<_>>()?;
        Ok(SavedProblem { variables, factors, next_factor_id: self.next_factor_id })
    }

    fn from_saved(saved: SavedProblem) -> Result<Problem> {
        let mut problem = Problem { next_factor_id: saved.next_factor_id, ..Problem::default() };
        for (key, value) in &saved.variables {
            let value = registry::load_variable(value).map_err(|e| Error::InvalidInput(format!("variable {}: {e}", Key(*key))))?;
            problem.graph.add_variable(Key(*key), value.kind())?;
            problem.linpoint.push(value);
        }
        for (i, (id, f)) in saved.factors.iter().enumerate() {
            if *id >= saved.next_factor_id || problem.factor_ids.last().is_some_and(|&FactorId(last)| last >= *id) {
                return Err(Error::InvalidInput(format!("factor {i}: handle {id} out of order")));
            }
            let factor = registry::load_factor(f).map_err(|e| Error::InvalidInput(format!("factor {i} ({}): {e}", f.kind)))?;
            // The factor must evaluate on the saved values (kinds match), as `Isam::add_factor` checks.
            let vars: Vec<&Variable> = factor
                .keys()
                .iter()
                .map(|&k| {
                    problem.graph.index_of(k).map(|v| &problem.linpoint[v]).ok_or_else(|| {
                        Error::InvalidInput(format!("factor {i}: variable {k} is not in the checkpoint"))
                    })
                })
                .collect::<Result<_>>()?;
            // (a numerical failure at the saved point, e.g. a landmark on its pose, is not damage)
            if let Err(e @ Error::InvalidInput(_)) = crate::factors::evaluate(factor.as_ref(), &vars, None) {
                return Err(Error::InvalidInput(format!("factor {i}: {e}")));
            }
            problem.graph.add_factor(factor).map_err(|e| Error::InvalidInput(format!("factor {i}: {e}")))?;
            problem.factor_ids.push(FactorId(*id));
        }
        Ok(problem)
    }

    /// The estimate of variable `v` from x⁰ and δ (x⁰ for variables not in R yet).
    pub fn value_at(&self, linear: &LinearState, v: usize) -> Variable {
        let x0 = &self.linpoint[v];
        match linear.ordering.position.get(v).copied() {
            Some(p) if p < linear.r.len() && linear.r.scalar_offset(p) + x0.dim() <= linear.delta.len() => {
                let o = linear.r.scalar_offset(p);
                x0.retract(&linear.delta[o..o + x0.dim()])
            }
            _ => x0.clone(),
        }
    }
}

fn initial_trust_radius() -> f64 {
    super::params::IsamParams::default().trust_region_initial
}

/// The linear system at x⁰: R and d, the ordering, δ = R⁻¹d of the last solve and what it covers.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub(crate) struct LinearState {
    pub r: SqrtInformation,
    pub ordering: Ordering,
    /// δ of the last solve, by scalar position; the estimate is x⁰ ⊕ δ.
    pub delta: Vec<f64>,
    /// Squared column norms of A, (AᵀA)_ii, by scalar position: the scale against which a pivot of
    /// R counts as zero (|r_ii| ≤ tol·‖A_i‖ means the column is a combination of the others).
    pub column_norms_squared: Vec<f64>,
    /// Whether δ reflects every row in R.
    pub solved: bool,
    /// δ of the positions before this one is the least-squares solution of the current R and d
    /// (exactly, up to rounding): every step since the last solve added exactly as many rows as its
    /// new variables' dimensions, which those variables absorb (see
    /// [`super::IsamParams::full_back_substitution`]). The next solve back-substitutes from here on;
    /// 0 forces a full solve (after a step that was not absorbed, a failed update, a removal).
    pub solved_positions: usize,
    /// nnz(R)/n after the last batch step or partial reordering step: the reference of
    /// [`super::IsamParams::reorder_fill_factor`] (0 before the first batch step).
    #[serde(default)]
    pub fill_reference: f64,
    /// The work of the steps since the last batch step: the reference of
    /// [`super::IsamParams::reorder_cost_factor`]. Saved, so that a resumed run takes the same
    /// batch steps as one that never stopped.
    #[serde(default)]
    pub step_work: StepWork,
    /// Partial reordering steps since the last batch step ([`super::IsamParams::partial_reorders`]).
    #[serde(default)]
    pub partials_since_batch: usize,
    /// The lowest block row a Givens update touched since the last batch step or partial
    /// reordering step (R's length then, when none; 0, everything, in a checkpoint without it):
    /// where a partial reordering step starts (the solver's `partial_reorder` module).
    #[serde(default)]
    pub lowest_touched: usize,
    /// The dog leg's trust-region radius Δ (in the units of δ; see [`super::dogleg`]).
    #[serde(default = "initial_trust_radius")]
    pub trust_radius: f64,
    /// The dog leg's cost F at the estimate x⁰ ⊕ δ over the first `.0` factors (a cache: later
    /// factors are added to it as they arrive; dropped by batch steps). Saved, so that a resumed
    /// run sums the same numbers as one that never stopped.
    #[serde(default)]
    pub cost: Option<(usize, f64)>,
    /// The block rows changed since the last solve and the values their dependants last saw: the
    /// state of the changed-only back-substitution ([`super::IsamParams::propagation_threshold`]).
    /// Saved, so that a resumed run solves the same rows as one that never stopped.
    #[serde(default)]
    pub changes: ChangeTracking,
    /// Spare solution buffer (no allocation per solve).
    #[serde(skip)]
    pub scratch: Vec<f64>,
    /// Buffers of the Givens updates.
    #[serde(skip)]
    pub workspace: Workspace,
}

impl LinearState {
    /// An empty system (no variables).
    pub fn new() -> LinearState {
        LinearState {
            r: SqrtInformation::new(),
            ordering: Ordering::natural(0),
            delta: Vec::new(),
            column_norms_squared: Vec::new(),
            solved: true,
            solved_positions: 0,
            fill_reference: 0.0,
            step_work: StepWork::default(),
            partials_since_batch: 0,
            lowest_touched: 0,
            trust_radius: initial_trust_radius(),
            cost: None,
            changes: ChangeTracking::new(),
            scratch: Vec::new(),
            workspace: Workspace::default(),
        }
    }

    /// Check a deserialized state against the problem's variables in R (`dims` by variable index)
    /// and rebuild R's derived data.
    pub fn validated(mut self, dims: &[usize]) -> Result<LinearState> {
        let bad = |m: String| Error::InvalidInput(m);
        if self.ordering.order.len() != dims.len() || Ordering::from_order(self.ordering.order.clone())? != self.ordering {
            return Err(bad(format!("the ordering is not a permutation of the {} variables in R", dims.len())));
        }
        if self.r.len() != dims.len() {
            return Err(bad(format!("R has {} block rows, but {} variables are in R", self.r.len(), dims.len())));
        }
        let by_position: Vec<usize> = self.ordering.order.iter().map(|&v| dims[v]).collect();
        for (k, row) in self.r.rows().iter().enumerate() {
            if !row.fits(k, &by_position) {
                return Err(bad(format!("block row {k} of R does not match the variables")));
            }
            if row.values.iter().chain(&row.rhs).any(|v| !v.is_finite()) {
                return Err(bad(format!("block row {k} of R has a non-finite entry")));
            }
        }
        if let Some(k) = self.r.first_row_outside_its_parent() {
            return Err(bad(format!("block row {k} of R holds a block that the row of its parent does not: not the pattern of a factorization")));
        }
        let residual = self.r.residual_squared();
        let mut r = SqrtInformation::from_checked_rows(std::mem::replace(&mut self.r, SqrtInformation::new()).into_rows());
        r.add_residual(residual);
        self.r = r;
        if self.delta.len() != self.r.dim() || self.column_norms_squared.len() != self.r.dim() {
            return Err(bad("δ or the column norms do not match the dimension of R".into()));
        }
        if self.delta.iter().chain(&self.column_norms_squared).any(|v| !v.is_finite()) || !residual.is_finite() {
            return Err(bad("δ, the column norms or the residual have a non-finite entry".into()));
        }
        self.lowest_touched = self.lowest_touched.min(self.r.len());
        if self.solved_positions > self.r.len() {
            return Err(bad(format!("{} solved positions, but R has {} block rows", self.solved_positions, self.r.len())));
        }
        if !self.changes.fits(self.r.len(), self.r.dim()) {
            // (a checkpoint without it, or a damaged one: the next solve recomputes every row)
            self.changes = ChangeTracking::new();
            self.changes.extend(self.r.len(), &self.delta);
        }
        if !self.step_work.fits() {
            return Err(bad("the work of the steps since the last batch step holds more steps than its windows".into()));
        }
        Ok(self)
    }

    /// The references of the reordering rules start again from here: the current nnz(R)/n for
    /// [`super::IsamParams::reorder_fill_factor`], the next steps' work for
    /// [`super::IsamParams::reorder_cost_factor`]. After a batch step, and after a rejected one.
    pub fn restart_schedule(&mut self) {
        self.fill_reference = self.r.nnz() as f64 / self.r.dim().max(1) as f64;
        self.step_work.restart();
    }

    /// What the last solve left is no longer known to hold (a failed step, a removal, a step that
    /// is not δ = R⁻¹d): the next solve back-substitutes every row.
    pub fn forget_partial_solution(&mut self) {
        self.solved_positions = 0;
        self.changes.settle(self.r.len(), &self.delta);
        self.changes.touch_all();
    }
}

/// What was added or queued since the last update and is not in R yet.
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct PendingChanges {
    /// Variables with index ≥ this are not in R yet.
    pub variables: usize,
    /// Factors with index ≥ this are not in R yet.
    pub factors: usize,
    /// Linearizations computed by `add_factor` (its validity check) at x⁰, by factor index, for the
    /// next update's Givens rows. Dropped whenever x⁰ or the factor indices change.
    #[serde(skip)]
    pub linearizations: Vec<(usize, Linearization)>,
    /// Factors and variables to remove at the next update.
    pub removals: PendingRemovals,
    /// Whether the graph was rebuilt (after removals) and R must be refactored by a batch step.
    pub needs_batch: bool,
}

impl PendingChanges {
    /// Check a deserialized state against the problem.
    pub fn validate(&self, problem: &Problem) -> Result<()> {
        let graph = &problem.graph;
        if self.variables > graph.num_variables() || self.factors > graph.num_factors() {
            return Err(Error::InvalidInput("pending counts exceed the problem".into()));
        }
        // Factors already in R may only use variables already in R.
        for f in 0..self.factors {
            if graph.factor_variables(f).iter().any(|&v| v >= self.variables) {
                return Err(Error::InvalidInput(format!("factor {f} is in R but uses a variable that is not")));
            }
        }
        for id in &self.removals.factors {
            if !problem.factor_ids.contains(id) {
                return Err(Error::InvalidInput(format!("{id} queued for removal is not a factor")));
            }
        }
        for &key in &self.removals.variables {
            if graph.index_of(key).is_none() {
                return Err(Error::InvalidInput(format!("variable {key} queued for removal is not a variable")));
            }
        }
        Ok(())
    }
}

/// Counters over the whole run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    /// Steps processed.
    pub steps: usize,
    /// Batch steps performed.
    pub batch_steps: usize,
    /// Givens rotations applied.
    pub givens_rotations: usize,
    /// Solves that back-substituted only part of R.
    pub partial_solves: usize,
    /// Dog-leg trial steps rejected by their gain ratio ([`super::IsamParams::method`]).
    #[serde(default)]
    pub rejected_steps: usize,
    /// Gauss-Newton batch steps whose relinearized step would have increased the cost, and that
    /// kept the previous linearization point instead.
    #[serde(default)]
    pub rejected_relinearizations: usize,
    /// Solves that met pivots negligible against their columns of A at variables the factors
    /// determine by structure, and went on (the solver's `determined` module).
    #[serde(default)]
    pub ill_scaled_solves: usize,
    /// Block rows of R back-substituted, by incremental solves and batch steps (a full solve
    /// counts every row; see [`super::IsamParams::propagation_threshold`]).
    #[serde(default)]
    pub solved_rows: usize,
    /// Batch-step factorizations whose elimination tree was split over two threads
    /// ([`crate::sparse::parallel`]; the result is the same on one).
    #[serde(default)]
    pub two_thread_factorizations: usize,
    /// Partial reordering steps: the bottom of R reordered without relinearizing
    /// ([`super::IsamParams::partial_reorders`]).
    #[serde(default)]
    pub partial_reorders: usize,
}
