//! Running a whole dataset: incrementally as iSAM 1.7's `isam` program does (a step per new pose,
//! new poses initialized by composing the measurement onto the current estimate of the older pose,
//! new landmarks from their first measurement), or in batch from the dataset's initial values.
//!
//! The results carry the statistics the CLI writes with `--stats` ([`RunStats`]). Nothing is printed:
//! progress reaches the caller through a callback.

use crate::error::{Error, Result};
use crate::io::Dataset;
mod association_table;
mod online;
mod stream;

pub use association_table::{association_row, AssociationRow};
pub use online::{OnlineRun, StepOutcome};
pub use stream::{RecordStream, StepReport, StreamEnd};

use crate::association::{self, AssociationParams, AssociationStats};
use crate::key::Key;
use crate::solver::{optimize, BatchParams, BatchStats, FactorGraph, Isam, IsamParams, Method, UpdateStats};
pub use crate::solver::PhaseSeconds;
use crate::values::Values;
use std::time::Instant;

/// How a dataset was solved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Incremental iSAM, one step per new pose.
    #[default]
    Incremental,
    /// Batch optimization of the whole problem.
    Batch,
}

impl Mode {
    /// "incremental" or "batch".
    pub const fn name(self) -> &'static str {
        match self {
            Mode::Incremental => "incremental",
            Mode::Batch => "batch",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The `method` of [`RunStats`]: a batch [`Method`]'s name, or "isam" for an incremental run.
mod method_or_isam {
    use crate::solver::Method;
    use serde::{Deserialize, Deserializer, Serializer};
    const INCREMENTAL: &str = "isam";
    pub fn serialize<S: Serializer>(m: &Option<Method>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(m.map_or(INCREMENTAL, Method::name))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Method>, D::Error> {
        let name = String::deserialize(d)?;
        if name == INCREMENTAL {
            return Ok(None);
        }
        name.parse().map(Some).map_err(serde::de::Error::custom)
    }
}

/// Statistics of a run, the keys of the CLI's `--stats` JSON.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunStats {
    /// Dataset name (file stem).
    pub dataset: String,
    /// "incremental" or "batch".
    pub mode: Mode,
    /// Optimization method of batch runs ("gn", "lm", "dogleg", [`Method::name`]); `None`, written
    /// "isam", for incremental runs.
    #[serde(with = "method_or_isam")]
    pub method: Option<Method>,
    /// Number of poses.
    pub poses: usize,
    /// Number of landmarks.
    pub landmarks: usize,
    /// Number of factors, priors included.
    pub factors: usize,
    /// Number of variables (poses, landmarks and any other kind).
    pub variables: usize,
    /// Scalar dimension n of the variables (the unknowns of the least-squares problem: 3 per
    /// Pose2, 6 per Pose3, 2 per Point2...).
    #[serde(default)]
    pub unknowns: usize,
    /// Scalar measurement rows m, priors included.
    pub measurement_rows: usize,
    /// chi2 = Σ ||S e||² at the result.
    pub chi2: f64,
    /// chi2 / (m - n).
    pub normalized_chi2: f64,
    /// chi2 over all factors at the dataset's initial values ([`Dataset::initial_values`]: the file's
    /// vertices, else dead reckoning), where batch optimization starts; incremental runs compute it
    /// once at the end for comparison. Absent with data association (its factors are not the file's).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub initial_chi2: Option<f64>,
    /// Structural nonzeros of R's upper triangle at the end.
    pub nnz_r: usize,
    /// Batch: optimizer iterations. Incremental: batch steps (each one Gauss-Newton iteration).
    pub iterations: usize,
    /// Whether the batch optimizer met a convergence criterion.
    pub converged: bool,
    /// Batch: where the solve started (`None`: the file's vertices or dead reckoning).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub initialization: Option<Initialization>,
    /// Batch: seconds computing the initial values (part of `total_seconds`).
    #[serde(default)]
    pub initialization_seconds: f64,
    /// Batch: what stopped the optimizer ([`crate::solver::StopReason`]).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub stop_reason: Option<crate::solver::StopReason>,
    /// Wall-clock seconds of the solve (reading the file excluded).
    pub total_seconds: f64,
    /// Batch: seconds in the optimizer alone (ordering, linearizations, factorizations, solves and
    /// cost evaluations; building the graph and the initial values excluded), the figure to set
    /// against another solver's optimization time. 0 for incremental runs.
    #[serde(default)]
    pub optimizer_seconds: f64,
    /// Incremental steps (0 for batch).
    pub steps: usize,
    /// Batch steps of an incremental run, the final one included.
    pub batch_steps: usize,
    /// Givens rotations over the run.
    pub givens_rotations: usize,
    /// Incremental solves that back-substituted only the new variables' rows, the older variables
    /// being determined as before (see [`IsamParams::full_back_substitution`]); over the solver's
    /// whole life, like `givens_rotations` (a resumed run counts the steps before the checkpoint).
    #[serde(default)]
    pub partial_solves: usize,
    /// Incremental: block rows of R back-substituted over the run, batch steps included (a full
    /// back-substitution every step would solve every row of R at every step).
    #[serde(default)]
    pub solved_rows: usize,
    /// Numeric factorizations (batch iterations, or the batch steps of an incremental run) whose
    /// elimination tree was split over two threads ([`crate::sparse::parallel`]); 0 on one thread
    /// or when no factorization was large enough to pay.
    #[serde(default)]
    pub two_thread_factorizations: usize,
    /// Incremental: partial reordering steps, the bottom of R reordered without relinearizing
    /// ([`IsamParams::partial_reorders`]; not counted in `batch_steps`).
    #[serde(default)]
    pub partial_reorders: usize,
    /// Incremental: how each solve moved the estimate, "gn" (Gauss-Newton) or "dogleg" (RISE).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub incremental_method: Option<Method>,
    /// Incremental dog leg: trial steps rejected by their gain ratio over the run.
    #[serde(default)]
    pub rejected_steps: usize,
    /// Incremental Gauss-Newton: batch steps whose relinearization was rejected because their step
    /// would have increased the cost (the previous linearization point was kept).
    #[serde(default)]
    pub rejected_relinearizations: usize,
    /// Incremental: solves that met pivots small against their columns at variables the factors
    /// determine by structure (ill-scaled, typically a diverging iterate), and went on.
    #[serde(default)]
    pub ill_scaled_solves: usize,
    /// The slowest step's seconds.
    pub max_step_seconds: f64,
    /// Seconds reading and parsing the file.
    pub read_seconds: f64,
    /// Seconds by phase over the run: linearize, givens, ordering, factor, solve.
    pub phase_seconds: PhaseSeconds,
    /// Records of the file dropped under [`crate::io::BadRecords::Skip`] / `Repair`
    /// ([`Dataset::bad_records`]); 0 by default.
    #[serde(default)]
    pub skipped_records: usize,
    /// Records whose information matrix was replaced by the nearest positive-definite one under
    /// [`crate::io::BadRecords::Repair`]; 0 by default.
    #[serde(default)]
    pub repaired_records: usize,
    /// Robust cost Σ ρ(||S e||) at the result, for runs with a robust kernel.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub robust_chi2: Option<f64>,
    /// Error of the trajectory against ground truth, when one was given.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub trajectory_error: Option<crate::evaluation::TrajectoryError>,
    /// With data association ([`IncrementalOptions::associate`]): measurements assigned to a
    /// landmark of the map (those that confirmed a tentative landmark included).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub associated: Option<usize>,
    /// With data association: landmarks created (`landmarks` is then the map's count).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub new_landmarks: Option<usize>,
    /// With data association: measurements rejected (tentative landmarks never confirmed).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rejected: Option<usize>,
    /// With data association: the fraction of the measurements whose landmark is the file's under
    /// the best one-to-one relabelling of the landmarks created to the file's ids
    /// ([`crate::association::agreement`]).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub association_agreement: Option<f64>,
}

/// The result of an incremental run.
#[derive(Debug)]
pub struct IncrementalRun {
    /// The solver at the end (R, ordering, estimate, covariances...).
    pub solver: Isam,
    /// Per-step statistics, the final batch step last (if any).
    pub per_step: Vec<UpdateStats>,
    /// With data association: seconds spent deciding the associations of each step (as
    /// `per_step`, the final batch step's 0 included), and each measurement's fate.
    pub association: Option<AssociationRun>,
    /// Summary statistics.
    pub stats: RunStats,
}

/// What data association did over an incremental run.
#[derive(Clone, Debug, Default)]
pub struct AssociationRun {
    /// Seconds deciding the associations, per step.
    pub seconds: Vec<f64>,
    /// Per landmark measurement of the file, in replay order: its line, the file's landmark key, and
    /// the decision made when it arrived.
    pub decisions: Vec<(usize, Key, crate::association::Decision)>,
    /// The run's counters.
    pub stats: AssociationStats,
    /// The landmarks created, in creation order.
    pub landmarks: Vec<Key>,
}

impl AssociationRun {
    /// Per landmark measurement, in replay order: its line, the file's landmark key, and the
    /// landmark it belongs to in the end (`None`: rejected, or the single sighting of a tentative
    /// landmark never confirmed), derived from the decisions and the map.
    pub fn measurements(&self) -> Vec<(usize, Key, Option<Key>)> {
        let map: std::collections::HashSet<Key> = self.landmarks.iter().copied().collect();
        self.decisions
            .iter()
            .map(|&(line, file_key, d)| (line, file_key, d.landmark().filter(|k| map.contains(k))))
            .collect()
    }
}

/// The result of a batch run.
#[derive(Debug)]
pub struct BatchRun {
    /// The optimized values.
    pub values: Values,
    /// R and d of the last linearization, for covariances.
    pub sqrt_information: crate::sparse::SqrtInformation,
    /// The elimination order of `sqrt_information`.
    pub ordering: crate::ordering::Ordering,
    /// Variable keys by index (the ordering's variable indices).
    pub keys: Vec<crate::key::Key>,
    /// The problem solved (its factors, for writers).
    pub graph: FactorGraph,
    /// The optimizer's statistics.
    pub batch: BatchStats,
    /// Summary statistics.
    pub stats: RunStats,
}

fn base_stats(dataset: &Dataset, graph: &FactorGraph) -> RunStats {
    RunStats {
        dataset: dataset.name(),
        poses: dataset.num_poses(),
        landmarks: dataset.num_landmarks(),
        factors: graph.num_factors(),
        variables: graph.num_variables(),
        unknowns: graph.dim(),
        measurement_rows: graph.measurement_rows(),
        skipped_records: dataset.bad_records.skipped(),
        repaired_records: dataset.bad_records.repaired(),
        ..Default::default()
    }
}

fn normalized(chi2: f64, m: usize, n: usize) -> f64 {
    if m > n {
        chi2 / (m - n) as f64
    } else {
        f64::NAN
    }
}

fn with_line(dataset: &Dataset, line: usize, e: Error) -> Error {
    at_line(&dataset.path, line, e)
}

/// `e` as a parse error at `line` of `file` (unless it is one already, or `line` is 0).
pub(crate) fn at_line(file: &std::path::Path, line: usize, e: Error) -> Error {
    match e {
        Error::Parse { .. } => e,
        other if line > 0 => Error::Parse { file: file.to_path_buf(), line, message: other.to_string() },
        other => other,
    }
}

/// Build the whole factor graph of a dataset (variables registered with their kinds).
pub fn build_graph(dataset: &Dataset, initial: &Values) -> Result<FactorGraph> {
    let mut graph = FactorGraph::new();
    for entry in &dataset.entries {
        for &key in entry.keys() {
            if graph.index_of(key).is_none() {
                let kind = initial.at(key)?.kind();
                graph.add_variable(key, kind)?;
            }
        }
        graph.add_factor(entry.factor.clone()).map_err(|e| with_line(dataset, entry.line, e))?;
    }
    Ok(graph)
}

/// Where a batch solve starts ([`run_batch_from`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Initialization {
    /// Dead reckoning: the measurements composed in file order ([`Dataset::dead_reckoning`]),
    /// the file's vertex values ignored.
    Odometry,
    /// The file's vertex values (g2o and TORO files have them), dead reckoning for variables
    /// without one; an error for a file without vertices.
    File,
    /// Rotations first by chordal relaxation, then translations by one linear solve, landmarks from
    /// their first sighting ([`crate::initialization::chordal`]).
    Chordal,
    /// The estimate of an incremental run with the default parameters.
    Incremental,
}

impl Initialization {
    /// Every initialization, in the order of their names in messages.
    pub const ALL: [Initialization; 4] = [Initialization::Odometry, Initialization::File, Initialization::Chordal, Initialization::Incremental];
    /// "odometry", "file", "chordal" or "incremental".
    pub const fn name(self) -> &'static str {
        match self {
            Initialization::Odometry => "odometry",
            Initialization::File => "file",
            Initialization::Chordal => "chordal",
            Initialization::Incremental => "incremental",
        }
    }
}

impl std::str::FromStr for Initialization {
    type Err = Error;
    fn from_str(s: &str) -> Result<Initialization> {
        Initialization::ALL.into_iter().find(|i| i.name() == s.to_ascii_lowercase()).ok_or_else(|| {
            let names: Vec<&str> = Initialization::ALL.iter().map(|i| i.name()).collect();
            Error::InvalidParameter { name: "init", message: format!("unknown initialization '{s}', expected {}", names.join(", ")) }
        })
    }
}

/// The values a batch solve of `dataset` starts from before any solve: dead reckoning for
/// [`Initialization::Odometry`], else those of [`Dataset::initial_values`] (the file's vertices, or
/// dead reckoning); the chordal and incremental starts are computed from them and the graph.
fn base_values(dataset: &Dataset, init: Option<Initialization>) -> Result<Values> {
    match init {
        Some(Initialization::Odometry) => dataset.dead_reckoning(),
        Some(Initialization::File) if dataset.vertices.is_empty() => Err(Error::InvalidParameter {
            name: "init",
            message: format!("{} has no vertex records to start from: use odometry, chordal or incremental", dataset.path.display()),
        }),
        _ => dataset.initial_values(),
    }
}

/// Batch optimization of a dataset from its initial values ([`Dataset::initial_values`]).
pub fn run_batch(dataset: &Dataset, params: &BatchParams) -> Result<BatchRun> {
    run_batch_from(dataset, params, None)
}

/// Batch optimization of a dataset from the initial values `init` gives (`None`: those of
/// [`Dataset::initial_values`], the file's vertices or dead reckoning). The time to initialize
/// counts in the run's `total_seconds` and is also given alone (`initialization_seconds`).
pub fn run_batch_from(dataset: &Dataset, params: &BatchParams, init: Option<Initialization>) -> Result<BatchRun> {
    params.validate()?;
    let start = Instant::now();
    let base = base_values(dataset, init)?;
    let mut initialization_seconds = start.elapsed().as_secs_f64();
    // the graph needs the variables' kinds only: built once, from whichever start
    let graph = build_graph(dataset, &base)?;
    let t = Instant::now();
    let initial = match init {
        Some(Initialization::Chordal) => crate::initialization::chordal(&graph, &base)?,
        Some(Initialization::Incremental) => run_incremental(dataset, &IsamParams::default(), |_, _| {})?.solver.estimate(),
        _ => base,
    };
    initialization_seconds += t.elapsed().as_secs_f64();
    let result = optimize(&graph, &initial, params)?;
    let mut stats = base_stats(dataset, &graph);
    stats.mode = Mode::Batch;
    stats.method = Some(params.method);
    stats.chi2 = result.stats.final_chi2;
    stats.initial_chi2 = Some(result.stats.initial_chi2);
    stats.normalized_chi2 = normalized(stats.chi2, stats.measurement_rows, stats.unknowns);
    stats.nnz_r = result.stats.nnz_r;
    stats.two_thread_factorizations = result.stats.two_thread_factorizations;
    stats.phase_seconds = result.stats.phase_seconds.clone();
    stats.iterations = result.stats.iterations;
    stats.converged = result.stats.converged;
    stats.stop_reason = Some(result.stats.stop_reason);
    stats.initialization = init;
    stats.initialization_seconds = initialization_seconds;
    stats.optimizer_seconds = result.stats.seconds;
    stats.total_seconds = start.elapsed().as_secs_f64();
    Ok(BatchRun {
        values: result.values,
        sqrt_information: result.sqrt_information,
        ordering: result.ordering,
        keys: graph.keys().to_vec(),
        graph,
        batch: result.stats,
        stats,
    })
}

/// Options of [`run_incremental_with`] beyond the solver parameters: checkpoints, robust costs and
/// resuming from a checkpoint.
#[derive(Debug, Default)]
pub struct IncrementalOptions {
    /// Save the solver to `checkpoint` after every this many steps (0 = never).
    pub checkpoint_every: usize,
    /// Where checkpoints are written (atomically, see [`Isam::save`]); needed with `checkpoint_every`.
    pub checkpoint: Option<std::path::PathBuf>,
    /// Wrap every measurement except priors in [`crate::factors::Robust`] with this kernel.
    pub robust: Option<crate::factors::RobustKernel>,
    /// Continue this solver (loaded by [`Isam::load`]) with the dataset steps after its step counter,
    /// instead of starting from scratch. Its parameters replace `params`.
    pub resume: Option<Isam>,
    /// Associate the landmark measurements online ([`crate::association`]) instead of using the
    /// file's landmark ids, one frame (one new pose's measurements) at a time. Not with `resume` or
    /// checkpoints (the association state is not saved).
    pub associate: Option<AssociationParams>,
}

/// Incremental iSAM over a dataset, one step per new pose; `progress(step_stats, total_steps)` is
/// called after every step.
pub fn run_incremental(
    dataset: &Dataset,
    params: &IsamParams,
    progress: impl FnMut(&UpdateStats, usize),
) -> Result<IncrementalRun> {
    run_incremental_with(dataset, params, IncrementalOptions::default(), progress)
}

/// [`run_incremental`] with checkpoints, robust costs, or resuming a checkpoint ([`IncrementalOptions`]).
/// A resumed run continues with the steps of `dataset` after the checkpoint's step counter; the
/// checkpoint must come from the same dataset (its factor count is checked against the steps done).
/// Per-step statistics cover the steps run here.
pub fn run_incremental_with(
    dataset: &Dataset,
    params: &IsamParams,
    options: IncrementalOptions,
    mut progress: impl FnMut(&UpdateStats, usize),
) -> Result<IncrementalRun> {
    params.validate()?;
    if let Some(kernel) = &options.robust {
        kernel.validate()?;
    }
    if options.checkpoint_every > 0 && options.checkpoint.is_none() {
        return Err(Error::InvalidParameter { name: "checkpoint", message: "checkpoint_every needs a checkpoint path".into() });
    }
    let start = Instant::now();
    let steps = dataset.steps();
    let total = steps.len();
    let (solver, done) = match options.resume {
        Some(solver) => {
            let done = solver.steps();
            if done > total {
                return Err(Error::InvalidInput(format!(
                    "the checkpoint is at step {done} but {} has only {total} steps",
                    dataset.path.display()
                )));
            }
            let factors: usize = steps[..done].iter().map(|r| r.len()).sum();
            if !solver.has_pending_removals() && solver.graph().num_factors() != factors {
                return Err(Error::InvalidInput(format!(
                    "the checkpoint does not come from {}: it has {} factors after {done} steps, the file has {factors}",
                    dataset.path.display(),
                    solver.graph().num_factors()
                )));
            }
            if !solver.has_pending_removals() {
                check_consumed(dataset, &solver, factors, options.robust)?;
            }
            (solver, done)
        }
        None => (Isam::new(params.clone())?, 0),
    };
    let mut per_step = Vec::with_capacity(total + 1 - done);
    let mut phases = PhaseSeconds::default();
    let mut max_step = 0.0f64;
    if options.associate.is_some() && (done > 0 || options.checkpoint_every > 0) {
        return Err(Error::InvalidParameter {
            name: "associate",
            message: "data association cannot resume a checkpoint or write checkpoints (its state is not saved)".into(),
        });
    }
    let mut online = OnlineRun::new(solver, options.associate.clone(), options.robust)?;
    let mut association_seconds = Vec::new();
    for range in steps.into_iter().skip(done) {
        let outcome = online.step(&dataset.entries[range], &dataset.vertices, &dataset.path)?;
        let s = outcome.stats;
        max_step = max_step.max(s.seconds_total);
        phases.add(&s);
        progress(&s, total);
        association_seconds.push(outcome.association_seconds);
        if let (true, Some(path)) = (options.checkpoint_every > 0, &options.checkpoint) {
            if online.solver().steps() % options.checkpoint_every == 0 {
                online.solver().save(path)?;
            }
        }
        per_step.push(s);
    }
    let (mut solver, association_run) = online.finish()?;
    let mut association_run = association_run.map(|mut a| {
        a.seconds = association_seconds;
        a
    });
    if let Some(mut s) = solver.finish()? {
        s.step = solver.steps();
        max_step = max_step.max(s.seconds_total);
        phases.add(&s);
        per_step.push(s);
        if let Some(a) = association_run.as_mut() {
            a.seconds.push(0.0);
        }
    }
    let total_seconds = start.elapsed().as_secs_f64();
    let graph = solver.graph();
    let mut stats = base_stats(dataset, graph);
    stats.mode = Mode::Incremental;
    stats.method = None;
    if let Some((key, _)) = solver.estimate().iter().find(|(_, v)| !v.is_finite()) {
        return Err(Error::Numerical(format!("the final estimate of {key} is not finite")));
    }
    stats.chi2 = solver.chi2()?;
    if options.robust.is_some() || solver.graph().has_robust_kernel() {
        stats.robust_chi2 = Some(solver.robust_chi2()?);
    }
    stats.normalized_chi2 = normalized(stats.chi2, stats.measurement_rows, stats.unknowns);
    if options.associate.is_none() {
        stats.initial_chi2 = initial_chi2(dataset, solver.graph());
    }
    stats.nnz_r = solver.sqrt_information().nnz();
    stats.iterations = solver.batch_steps();
    stats.converged = true;
    stats.total_seconds = total_seconds;
    stats.steps = total;
    stats.batch_steps = solver.batch_steps();
    stats.givens_rotations = solver.total_givens_rotations();
    stats.partial_solves = solver.partial_solves();
    stats.incremental_method = Some(solver.params().method);
    let counters = solver.counters();
    stats.rejected_steps = counters.rejected_steps;
    stats.rejected_relinearizations = counters.rejected_relinearizations;
    stats.ill_scaled_solves = counters.ill_scaled_solves;
    stats.solved_rows = counters.solved_rows;
    stats.two_thread_factorizations = counters.two_thread_factorizations;
    stats.partial_reorders = counters.partial_reorders;
    stats.max_step_seconds = max_step;
    stats.phase_seconds = phases;
    let association = association_run.map(|association_run| {
        let a = &association_run.stats;
        stats.landmarks = association_run.landmarks.len();
        stats.associated = Some(a.associated);
        stats.new_landmarks = Some(a.new_landmarks);
        stats.rejected = Some(a.rejected);
        let pairs: Vec<(Key, Option<Key>)> = association_run.measurements().into_iter().map(|(_, f, o)| (f, o)).collect();
        stats.association_agreement = Some(association::agreement(&pairs));
        association_run
    });
    Ok(IncrementalRun { solver, per_step, association, stats })
}

/// chi2 of `graph` at the dataset's initial values (vertices, else dead reckoning); `None` if the
/// graph's variables are not the dataset's (removals) or the chi2 is not finite.
fn initial_chi2(dataset: &Dataset, graph: &FactorGraph) -> Option<f64> {
    let initial = dataset.initial_values().ok()?;
    let x = graph.values_from(&initial).ok()?;
    graph.chi2(&x).ok().filter(|c| c.is_finite())
}

/// A resumed checkpoint must have consumed exactly the dataset's first `factors` entries, each as
/// this run would build it (with the same robust kernel): compared factor by factor in their saved
/// form (kind, keys, measurement, noise, kernel), bit for bit. The error names the first line that
/// differs, or the flag.
fn check_consumed(dataset: &Dataset, solver: &Isam, factors: usize, robust: Option<crate::factors::RobustKernel>) -> Result<()> {
    use crate::registry::save_factor;
    for (f, entry) in dataset.entries[..factors].iter().enumerate() {
        let ours = solver.graph().factor(f);
        let mut theirs = entry.factor.clone();
        if let (Some(kernel), false) = (robust, entry.is_prior()) {
            theirs = Box::new(crate::factors::Robust::new(theirs, kernel)?);
        }
        let (a, b) = (save_factor(ours)?, save_factor(theirs.as_ref())?);
        if a == b {
            continue;
        }
        if a.robust != b.robust {
            let name = |k: Option<crate::factors::RobustKernel>| k.map_or("none".to_string(), |k| k.to_string());
            return Err(Error::InvalidParameter {
                name: "robust",
                message: format!(
                    "the checkpoint was made with robust kernel {}, this run asks for {}: resume with the same --robust and --robust-width",
                    name(a.robust),
                    name(b.robust)
                ),
            });
        }
        return Err(at_line(
            &dataset.path,
            entry.line,
            Error::InvalidInput(format!(
                "this record differs from the one the checkpoint consumed as its factor {f} ({} on {:?}): the checkpoint does not come from this file",
                b.kind,
                entry.keys()
            )),
        ));
    }
    Ok(())
}

/// Ground-truth poses from a file: its vertices if it has them, else its measurements composed from
/// the first pose (the bundled `*_groundtruth.txt` files are noise-free odometry chains).
pub fn ground_truth(path: &std::path::Path) -> Result<Values> {
    let dataset = crate::io::read(path, None)?;
    if !dataset.vertices.is_empty() {
        return Ok(dataset.vertices.clone());
    }
    dataset.initial_values()
}
