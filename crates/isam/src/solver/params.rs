//! Solver parameters: one documented struct per solver, each with `validate()`.

use crate::error::{Error, Result};

/// The nonlinear optimization method of batch solves. Its names ([`Method::name`]: "gn", "lm",
/// "dogleg") are the one mapping used by the CLI's `--method`, the run statistics, the serialized
/// parameters and Python's `method=`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Method {
    /// Gauss-Newton: the full step δ = R⁻¹d every iteration (paper II-B).
    #[serde(rename = "gn", alias = "GaussNewton")]
    GaussNewton,
    /// Levenberg-Marquardt: (AᵀA + λ diag(AᵀA)) δ = Aᵀb, λ adapted to the cost decrease.
    #[serde(rename = "lm", alias = "LevenbergMarquardt")]
    LevenbergMarquardt,
    /// Powell's dog leg: a trust-region blend of the Gauss-Newton and steepest-descent steps.
    #[serde(rename = "dogleg", alias = "DogLeg")]
    DogLeg,
}

impl Method {
    /// Every method, in the order of their names in messages.
    pub const ALL: [Method; 3] = [Method::GaussNewton, Method::LevenbergMarquardt, Method::DogLeg];
    /// The short name: "gn", "lm" or "dogleg".
    pub const fn name(self) -> &'static str {
        match self {
            Method::GaussNewton => "gn",
            Method::LevenbergMarquardt => "lm",
            Method::DogLeg => "dogleg",
        }
    }
    /// The long name, also accepted by [`str::parse`]: "gauss-newton", "levenberg-marquardt", "dog-leg".
    pub const fn long_name(self) -> &'static str {
        match self {
            Method::GaussNewton => "gauss-newton",
            Method::LevenbergMarquardt => "levenberg-marquardt",
            Method::DogLeg => "dog-leg",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = Error;
    /// A short or long name ([`Method::name`], [`Method::long_name`]), any case, '-' optional.
    fn from_str(s: &str) -> Result<Method> {
        let wanted = s.to_ascii_lowercase().replace(['-', '_'], "");
        Method::ALL
            .into_iter()
            .find(|m| wanted == m.name() || wanted == m.long_name().replace('-', ""))
            .ok_or_else(|| {
                let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
                Error::InvalidParameter { name: "method", message: format!("unknown method '{s}', expected {}", names.join(", ")) }
            })
    }
}

/// How batch steps compute R from the linearized system (paper II-B/C).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Factorization {
    /// Block Cholesky of AᵀA = RᵀR (the default: the faster one on every bundled dataset).
    Cholesky,
    /// QR of A by Givens rotations into an empty R (no squared condition number, slower).
    Qr,
}

/// Parameters of batch optimization ([`crate::solver::optimize`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BatchParams {
    /// Optimization method. Default Gauss-Newton.
    pub method: Method,
    /// Maximum number of iterations (linearizations). Default 100.
    pub max_iterations: usize,
    /// Stop when the relative decrease of chi2 in an iteration is below this. Default 1e-6.
    pub relative_tolerance: f64,
    /// Stop when chi2 is below this. Default 1e-12.
    pub absolute_tolerance: f64,
    /// Stop when the largest step component is below this. Default 1e-9.
    pub step_tolerance: f64,
    /// Initial λ of Levenberg-Marquardt. Default 1e-5.
    pub lambda_initial: f64,
    /// Factor by which λ grows after a rejected step, doubled after each further rejection in a row
    /// (Nielsen's rule; an accepted step scales λ by max(1/3, 1 - (2ρ - 1)³), ρ the ratio of the
    /// actual to the predicted decrease). Default 2.
    pub lambda_factor: f64,
    /// λ above which Levenberg-Marquardt gives up. Default 1e10.
    pub lambda_max: f64,
    /// Initial trust-region radius of dog leg. Default 1.
    pub trust_region_initial: f64,
    /// Keep this many of the most recent poses at the end of the ordering (constrained COLAMD).
    /// Default 1.
    pub keep_last_poses: usize,
    /// Factorization of Gauss-Newton and dog-leg steps. Default Cholesky (Levenberg-Marquardt always
    /// uses Cholesky, which takes the damping directly).
    pub factorization: Factorization,
}

impl Default for BatchParams {
    fn default() -> Self {
        BatchParams {
            method: Method::GaussNewton,
            max_iterations: 100,
            relative_tolerance: 1e-6,
            absolute_tolerance: 1e-12,
            step_tolerance: 1e-9,
            lambda_initial: 1e-5,
            lambda_factor: 2.0,
            lambda_max: 1e10,
            trust_region_initial: 1.0,
            keep_last_poses: 1,
            factorization: Factorization::Cholesky,
        }
    }
}

fn positive(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter { name, message: format!("must be a positive finite number, got {v}") })
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter { name, message: format!("must be a non-negative finite number, got {v}") })
    }
}

impl BatchParams {
    /// Check every field's range.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(Error::InvalidParameter { name: "max_iterations", message: "must be at least 1".into() });
        }
        non_negative("relative_tolerance", self.relative_tolerance)?;
        non_negative("absolute_tolerance", self.absolute_tolerance)?;
        non_negative("step_tolerance", self.step_tolerance)?;
        positive("lambda_initial", self.lambda_initial)?;
        positive("lambda_max", self.lambda_max)?;
        positive("trust_region_initial", self.trust_region_initial)?;
        if !(self.lambda_factor > 1.0 && self.lambda_factor.is_finite()) {
            return Err(Error::InvalidParameter { name: "lambda_factor", message: format!("must be > 1, got {}", self.lambda_factor) });
        }
        Ok(())
    }
}

/// Parameters of the incremental solver [`crate::Isam`] (iSAM 1.7's defaults).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IsamParams {
    /// Back-substitute for the full solution every this many steps. Default 1 (every step).
    pub solve_every: usize,
    /// Every this many steps a batch step: relinearize all factors at the current estimate, reorder
    /// by block COLAMD, refactor (paper IV). 0 = never. Default 100.
    pub reorder_every: usize,
    /// Finish a run ([`crate::Isam::finish`]) with one more batch step, as iSAM 1.7 does. Default true.
    pub final_batch: bool,
    /// Keep this many of the most recent poses last in batch orderings. Default 1.
    pub keep_last_poses: usize,
    /// Back-substitute every row of R at every solve. Default false: when every step since the last
    /// solve added exactly as many rows as its new variables' dimensions (odometry to a new pose,
    /// the first sighting of a landmark), the new variables absorb those rows exactly and the
    /// least-squares values of the older variables cannot have changed, so only the new variables'
    /// rows (the bottom of R) are back-substituted, and only their pivots are checked. Other
    /// solves recompute only the rows whose inputs changed (see `propagation_threshold`). When
    /// both succeed the solution is the same up to rounding; this flag gives iSAM 1.7's full
    /// back-substitution, for comparison.
    #[serde(default)]
    pub full_back_substitution: bool,
    /// How each solve moves the estimate: [`Method::GaussNewton`] (the default, the paper's: the
    /// estimate is x⁰ ⊕ R⁻¹d) or [`Method::DogLeg`] (RISE, see [`crate::solver`]'s `dogleg`
    /// module: a trust-region step from the same R, accepted by its gain ratio, for problems where
    /// Gauss-Newton diverges). Levenberg-Marquardt is batch-only.
    #[serde(default = "default_method")]
    pub method: Method,
    /// Initial trust-region radius of the incremental dog leg (in the units of δ: metres and
    /// radians). Default 1.
    #[serde(default = "default_trust_region")]
    pub trust_region_initial: f64,
    /// A Gauss-Newton batch step (relinearization) whose step from the relinearized point would
    /// increase the cost (by more than rounding, 1e-12 relative) keeps the previous linearization
    /// point, and the step is an ordinary incremental one (counted as `rejected_relinearizations`).
    /// Default true; false takes every relinearization, as iSAM 1.7 does.
    #[serde(default = "default_true")]
    pub reject_worse_relinearizations: bool,
    /// Also take a batch step when the average number of entries per column of R, nnz(R)/n, has
    /// grown by this factor since the last batch step (the fill-in of the Givens updates, paper
    /// IV-A), whatever `reorder_every` says. 0 (the default) = off: the paper's fixed interval only.
    #[serde(default)]
    pub reorder_fill_factor: f64,
    /// Also take a batch step when the incremental steps' work has grown by this factor since the
    /// last batch step: the mean, over the latest 20 steps, of the entries of R each step's Givens
    /// updates and back-substitution worked on, against the same mean over the first 20 steps after
    /// the last batch step (the module `schedule`; counted, not timed, so runs repeat bit for bit).
    /// 0 (the default) = off.
    #[serde(default)]
    pub reorder_cost_factor: f64,
    /// The changed-only back-substitution's threshold τ (metres and radians, the units of δ). A
    /// solve recomputes a variable's δ only if a Givens update touched its row of R or a variable
    /// of its row's pattern moved (or, after a changed-only solve that moved at least 2/5 of R's
    /// rows, every δ: a sweep, exact whatever τ); with τ = 0 (the default) "moved" means changed at all, and the
    /// solution equals a full back-substitution exactly. With τ > 0 a variable moves only when
    /// its δ differs by more than τ from what its dependants last saw, so the estimate between
    /// batch steps is approximate, each input of a row within τ of current (iSAM2's "wildfire";
    /// paper VIII). Batch steps solve fully either way.
    #[serde(default)]
    pub propagation_threshold: f64,
    /// After each batch step, this many of the batch steps the schedule asks for are partial
    /// reordering steps instead (the solver's `partial_reorder` module): the variables from the
    /// lowest row of R a Givens update touched since the last reordering on are reordered by block
    /// COLAMD and refactored from their Schur complement, at the same linearization point, so that
    /// the fill-in the Givens updates left there goes without relinearizing every factor. The
    /// system and its solution stay the same up to rounding; only the full batch steps
    /// relinearize. 0 (the default) = every one is a full batch step; so it is with the dog leg,
    /// and when removals are queued.
    #[serde(default)]
    pub partial_reorders: usize,
}

fn default_true() -> bool {
    true
}

fn default_method() -> Method {
    Method::GaussNewton
}

fn default_trust_region() -> f64 {
    1.0
}

impl Default for IsamParams {
    fn default() -> Self {
        IsamParams {
            solve_every: 1,
            reorder_every: 100,
            final_batch: true,
            keep_last_poses: 1,
            full_back_substitution: false,
            method: default_method(),
            trust_region_initial: default_trust_region(),
            reject_worse_relinearizations: true,
            reorder_fill_factor: 0.0,
            reorder_cost_factor: 0.0,
            propagation_threshold: 0.0,
            partial_reorders: 0,
        }
    }
}

impl IsamParams {
    /// Check every field's range.
    pub fn validate(&self) -> Result<()> {
        if self.solve_every == 0 {
            return Err(Error::InvalidParameter { name: "solve_every", message: "must be at least 1".into() });
        }
        if self.method == Method::LevenbergMarquardt {
            return Err(Error::InvalidParameter {
                name: "method",
                message: "incremental solves take gn (Gauss-Newton) or dogleg (Powell's dog leg, RISE); lm is for batch solves".into(),
            });
        }
        positive("trust_region_initial", self.trust_region_initial)?;
        if !(self.propagation_threshold.is_finite() && self.propagation_threshold >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "propagation_threshold",
                message: format!("must be a finite value of at least 0 (0 = exact), got {}", self.propagation_threshold),
            });
        }
        for (name, factor) in [("reorder_fill_factor", self.reorder_fill_factor), ("reorder_cost_factor", self.reorder_cost_factor)] {
            if !(factor == 0.0 || factor.is_finite() && factor > 1.0) {
                return Err(Error::InvalidParameter { name, message: format!("must be 0 (off) or a finite factor above 1, got {factor}") });
            }
        }
        Ok(())
    }
}
