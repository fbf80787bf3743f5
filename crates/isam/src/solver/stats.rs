//! Statistics returned by the solvers (the library never prints; callers format these).

/// What one incremental update did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpdateStats {
    /// Step number (0-based).
    pub step: usize,
    /// Whether this step was a batch step (relinearize, reorder, refactor).
    pub batch: bool,
    /// Whether the full solution was recovered by back-substitution.
    pub solved: bool,
    /// Block rows of R back-substituted for it: all of them, only the new variables' (see
    /// [`crate::IsamParams::full_back_substitution`]), or 0 without a solve.
    #[serde(default)]
    pub solved_rows: usize,
    /// Dog-leg trial steps rejected by their gain ratio in this step ([`crate::IsamParams::method`]).
    #[serde(default)]
    pub rejected_steps: usize,
    /// Whether this step's relinearization was rejected (its Gauss-Newton step would have increased
    /// the cost; see [`crate::IsamParams::reject_worse_relinearizations`]): the step was then an
    /// ordinary incremental one.
    #[serde(default)]
    pub relinearization_rejected: bool,
    /// Givens rotations applied (0 in batch steps).
    pub givens_rotations: usize,
    /// Structural nonzeros of R in the block rows this step's Givens updates changed, plus those in
    /// the rows its back-substitution recomputed (0 in batch steps): the step's work, the measure of
    /// [`crate::IsamParams::reorder_cost_factor`].
    #[serde(default)]
    pub work: usize,
    /// Structural nonzeros of R after the step.
    pub nnz_r: usize,
    /// Variables added since the previous update (counted before this update's removals).
    pub new_variables: usize,
    /// Factors added since the previous update (counted before this update's removals).
    pub new_factors: usize,
    /// Seconds linearizing.
    pub seconds_linearize: f64,
    /// Seconds in Givens updates.
    pub seconds_givens: f64,
    /// Seconds ordering (batch steps).
    pub seconds_ordering: f64,
    /// Seconds factorizing (batch steps).
    pub seconds_factor: f64,
    /// Seconds in back-substitution.
    pub seconds_solve: f64,
    /// Total seconds of the update.
    pub seconds_total: f64,
    /// Whether the step began with a partial reordering step of the bottom of R
    /// ([`crate::IsamParams::partial_reorders`]; its seconds are in the ordering and factor phases,
    /// and in the linearization phase those of factors it linearized again at x⁰, after a
    /// checkpoint was loaded or a relinearization rejected).
    pub partial_reorder: bool,
}

impl UpdateStats {
    /// Add the work of an [`crate::Isam::incorporate`] of the same step (its rotations, new
    /// variables and factors, and seconds) to this update's statistics.
    pub fn include_part(&mut self, part: &UpdateStats) {
        self.givens_rotations += part.givens_rotations;
        self.work += part.work;
        self.new_variables += part.new_variables;
        self.new_factors += part.new_factors;
        self.seconds_linearize += part.seconds_linearize;
        self.seconds_givens += part.seconds_givens;
        self.seconds_total += part.seconds_total;
    }
}

impl UpdateStats {
    /// Add the work of a further batch step of the same step (the dog leg's final steps).
    pub fn include_batch(&mut self, more: &UpdateStats) {
        self.include_part(more);
        self.rejected_steps += more.rejected_steps;
        self.seconds_ordering += more.seconds_ordering;
        self.seconds_factor += more.seconds_factor;
        self.seconds_solve += more.seconds_solve;
        self.nnz_r = more.nnz_r;
    }
}

/// What a batch optimization did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BatchStats {
    /// Iterations (linearizations) performed.
    pub iterations: usize,
    /// chi2 at the initial values.
    pub initial_chi2: f64,
    /// chi2 at the result.
    pub final_chi2: f64,
    /// chi2 after each iteration.
    pub chi2_history: Vec<f64>,
    /// Whether a convergence criterion was met ([`StopReason::is_convergence`]), rather than the
    /// iteration limit or a stall.
    pub converged: bool,
    /// What stopped the optimization.
    #[serde(default)]
    pub stop_reason: StopReason,
    /// Structural nonzeros of the last R.
    pub nnz_r: usize,
    /// Factorizations whose elimination tree was split over two threads
    /// ([`crate::sparse::parallel`]; the result is the same on one).
    #[serde(default)]
    pub two_thread_factorizations: usize,
    /// Seconds in total.
    pub seconds: f64,
    /// Seconds by phase: linearize, ordering, factor, solve (the rest of `seconds` is the steps'
    /// arithmetic: placing the factors in the ordering, retraction, gradients, LM's damping
    /// diagonal, dog leg's products with A).
    #[serde(default)]
    pub phase_seconds: PhaseSeconds,
}

/// What stopped a batch optimization ([`BatchStats::stop_reason`]). The names are those of the run
/// statistics' `stop_reason`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// chi2 fell below [`crate::BatchParams::absolute_tolerance`].
    AbsoluteTolerance,
    /// An undamped step (Gauss-Newton; Levenberg-Marquardt with λ ≤ 1e-3; a dog-leg step inside its
    /// trust region) lowered chi2 by less than [`crate::BatchParams::relative_tolerance`] of it.
    RelativeDecrease,
    /// The largest component of an undamped step was below [`crate::BatchParams::step_tolerance`].
    StepSize,
    /// The gradient Aᵀb is zero (dog leg).
    ZeroGradient,
    /// [`crate::BatchParams::max_iterations`] iterations were taken without convergence.
    #[default]
    MaxIterations,
    /// No step lowers chi2 any more: Levenberg-Marquardt's λ passed `lambda_max`, or the dog leg's
    /// trust region collapsed. A stall, not convergence.
    NoDecrease,
}

impl StopReason {
    /// Whether this is a convergence criterion (not the iteration limit, not a stall).
    pub const fn is_convergence(self) -> bool {
        matches!(self, StopReason::AbsoluteTolerance | StopReason::RelativeDecrease | StopReason::StepSize | StopReason::ZeroGradient)
    }

    /// The name used in the run statistics.
    pub const fn name(self) -> &'static str {
        match self {
            StopReason::AbsoluteTolerance => "absolute_tolerance",
            StopReason::RelativeDecrease => "relative_decrease",
            StopReason::StepSize => "step_size",
            StopReason::ZeroGradient => "zero_gradient",
            StopReason::MaxIterations => "max_iterations",
            StopReason::NoDecrease => "no_decrease",
        }
    }
}

/// Seconds spent in each phase over a run: of an incremental run's steps
/// ([`UpdateStats`]), or of a batch optimization's iterations ([`BatchStats`]; no Givens phase).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhaseSeconds {
    /// Linearizing factors (in batch also evaluating chi2 at a candidate step).
    pub linearize: f64,
    /// Givens updates.
    pub givens: f64,
    /// COLAMD ordering.
    pub ordering: f64,
    /// Batch factorization (in batch also the symbolic analysis, once).
    pub factor: f64,
    /// Back-substitution.
    pub solve: f64,
}

impl PhaseSeconds {
    /// Add the phases of one step.
    pub(crate) fn add(&mut self, s: &UpdateStats) {
        self.linearize += s.seconds_linearize;
        self.givens += s.seconds_givens;
        self.ordering += s.seconds_ordering;
        self.factor += s.seconds_factor;
        self.solve += s.seconds_solve;
    }
}
