//! `isam`: run SLAM datasets through the isam library, incrementally (iSAM, the default) or in batch,
//! and report what happened: a human summary on stdout, `--stats` JSON, `--per-step` CSV, the
//! optimized graph as g2o, the trajectory as TUM/KITTI, and plots.

mod covariance;
mod glyphs;
mod plot;
mod report;
mod reproduce;
mod simulate;
mod stream;

use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use isam::io::{self, Format};
use isam::runner::{run_batch_from, run_incremental_with, IncrementalOptions};
use isam::{BatchParams, IsamParams, Method};
use std::io::IsTerminal;
use std::path::PathBuf;

use std::process::ExitCode;

/// jemalloc: the solver frees and allocates tens of thousands of small vectors per reordering (R's
/// block rows; a batch step frees the previous R and linearization and builds new ones). glibc's
/// malloc spent ~15% of a run on that; mimalloc, which pops each block off a free list stored in
/// the freed block itself, stalled on that cold read (5-6% of Victoria Park's samples in
/// `_mi_page_malloc_zero`). jemalloc's thread cache is an array of pointers: Victoria Park's
/// reorderings ran 0.73x as long and its whole run 0.88x (median of 10 alternating rounds against
/// mimalloc; bench/results.md, session 26).
#[cfg(not(target_env = "msvc"))]
#[global_allocator]
static GLOBAL: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

/// mimalloc under MSVC, where jemalloc does not build. Built with `no_thp`: with transparent huge
/// pages the kernel spent ~8% of a run clearing 2 MiB pages for mimalloc's fresh arenas.
#[cfg(target_env = "msvc")]
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser, Debug)]
#[command(name = "isam", version, about = "Incremental smoothing and mapping (Kaess et al., T-RO 2008)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Threads for the numeric kernels, 1 or 2 (the batch factorizations of large problems split
    /// their elimination tree over two, and the batch linearizations of graphs of 1000 factors or
    /// more split the factors; the results are the same bit for bit). Default: 2 on a
    /// machine with more than one core, or the environment variable ISAM_THREADS (a positive
    /// integer; above 2 counts as 2)
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=2))]
    threads: Option<u64>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a dataset (iSAM text, g2o or TORO): incrementally by default, or in batch with --batch.
    Run(RunArgs),
    /// Continue an incremental run from a checkpoint (written by `run --checkpoint`) with the steps
    /// of FILE after the checkpoint's step counter. The solver parameters (--solve-every,
    /// --reorder-every, final batch) are those saved in the checkpoint; output options apply as for
    /// `run`, and --checkpoint-every / --checkpoint keep checkpointing.
    Resume(ResumeArgs),
    /// Write a simulated dataset (iSAM text) and its ground truth (FILE.truth): the paper's loop
    /// (Table I), 8-loop (Fig. 5), linear exploration (Fig. 4), or a Manhattan-world pose graph.
    Simulate(simulate::SimulateArgs),
    /// Online iSAM: records from standard input as they arrive, one JSON line per step on
    /// standard output (for a robot's front end).
    Stream(stream::StreamArgs),
    /// Regenerate the paper's experiments (Figs. 4, 5, 7, 8, 9, 12, Table I, the Section VI numbers,
    /// the speed comparison) as PNG and SVG figures plus DIR/REPORT.md, our numbers next to the paper's.
    Reproduce(reproduce::ReproduceArgs),
}

#[derive(Args, Debug)]
struct ResumeArgs {
    /// The checkpoint file to continue from.
    checkpoint_file: PathBuf,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum RobustArg {
    Huber,
    Cauchy,
    PseudoHuber,
}

/// An input format (`--format`, of `run` and `stream`).
#[derive(ValueEnum, Clone, Copy, Debug)]
pub(crate) enum FormatArg {
    /// iSAM text (ODOMETRY, LANDMARK, EDGE2, EDGE3).
    Isam,
    /// g2o.
    G2o,
    /// TORO.
    Toro,
}

impl FormatArg {
    /// The library's format.
    fn format(self) -> Format {
        match self {
            FormatArg::Isam => Format::Isam,
            FormatArg::G2o => Format::G2o,
            FormatArg::Toro => Format::Toro,
        }
    }
}

/// `--init`: an [`isam::runner::Initialization`] by its name.
fn parse_init(s: &str) -> Result<isam::runner::Initialization, String> {
    s.parse().map_err(|e: isam::Error| e.to_string())
}

/// `--bad-records`: what to do with a record that is faulty but leaves the rest of the file usable
/// (the library's [`io::BadRecords`]).
#[derive(ValueEnum, Clone, Copy, Debug, Default)]
pub(crate) enum BadRecordsArg {
    /// Refuse the file, naming the file, the line and what is wrong.
    #[default]
    Error,
    /// Drop such records (and say so on stderr, with the first line numbers).
    Skip,
    /// Replace an information matrix that is not positive definite by the nearest positive-definite
    /// one (Frobenius norm: eigenvalues below 1e-6 of the largest raised to that floor); drop the
    /// other faulty records, as skip does.
    Repair,
}

impl BadRecordsArg {
    /// The library's policy.
    pub(crate) fn policy(self) -> io::BadRecords {
        match self {
            BadRecordsArg::Error => io::BadRecords::Error,
            BadRecordsArg::Skip => io::BadRecords::Skip,
            BadRecordsArg::Repair => io::BadRecords::Repair,
        }
    }
}

/// `--method`: a [`Method`] by its name (the library's one mapping).
fn parse_method(s: &str) -> Result<Method, String> {
    s.parse().map_err(|e: isam::Error| e.to_string())
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum FactorizationArg {
    Cholesky,
    Qr,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
enum CovarianceArg {
    Last,
    All,
    None,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum TrajectoryFormat {
    Tum,
    Kitti,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// The dataset file.
    file: PathBuf,
    /// Batch optimization instead of incremental iSAM.
    #[arg(long)]
    batch: bool,
    /// Optimization method: gn (Gauss-Newton), lm (Levenberg-Marquardt, batch only) or dogleg
    /// (Powell's dog leg; incrementally the RISE algorithm, a trust-region step from the same R).
    /// Default gn.
    #[arg(long, value_parser = parse_method)]
    method: Option<Method>,
    /// Batch: initial values: odometry (dead reckoning), file (the file's vertices), chordal
    /// (rotations first by chordal relaxation, then translations; landmarks from their first
    /// sighting) or incremental (an incremental run's estimate). Default: the file's vertices when
    /// it has them, else dead reckoning.
    #[arg(long, value_name = "INIT", value_parser = parse_init, requires = "batch")]
    init: Option<isam::runner::Initialization>,
    /// Force the input format (default: detected from the content).
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// What to do with a record that is faulty but leaves the rest of the file usable: an
    /// information matrix that is not positive definite (iSAM text: a square-root information
    /// diagonal entry that is not positive) or has a non-finite entry, a vertex id given twice, an
    /// edge from a vertex to itself. `skip` and `repair` warn once per kind of fault on stderr
    /// (count and first lines) and count them in --stats (skipped_records, repaired_records).
    #[arg(long, value_enum, default_value = "error", value_name = "POLICY")]
    bad_records: BadRecordsArg,
    /// Batch: factorization of the Gauss-Newton / dog-leg steps.
    #[arg(long, value_enum, default_value = "cholesky", requires = "batch")]
    factorization: FactorizationArg,
    /// Maximum batch iterations.
    #[arg(long, default_value_t = BatchParams::default().max_iterations, requires = "batch")]
    max_iterations: usize,
    /// Batch: converged when an undamped step lowers chi2 by at most this fraction (and the model
    /// predicted little more). GTSAM's Gauss-Newton and Levenberg-Marquardt default is 1e-5.
    #[arg(long, value_name = "T", default_value_t = BatchParams::default().relative_tolerance, requires = "batch")]
    relative_tolerance: f64,
    /// Incremental: back-substitute for the full solution every N steps.
    #[arg(long, value_name = "N", help = format!("Incremental: solve every N steps [default: {}]", IsamParams::default().solve_every))]
    solve_every: Option<usize>,
    /// Incremental: batch step (relinearize, reorder, refactor) every N steps; 0 = never.
    #[arg(long, value_name = "N", help = format!("Incremental: batch step (relinearize, reorder, refactor) every N steps; 0 = never [default: {}]", IsamParams::default().reorder_every))]
    reorder_every: Option<usize>,
    /// Incremental: also a batch step whenever the entries per column of R, nnz(R)/n, have grown by
    /// this factor since the last one (fill-in); with --reorder-every 0, reordering only when it
    /// pays.
    #[arg(long, value_name = "FACTOR")]
    reorder_fill: Option<f64>,
    /// Incremental: also a batch step whenever the steps' work (entries of R their Givens updates
    /// and back-substitutions worked on, mean of the latest 20 steps) has grown by this factor over
    /// that of the first 20 after the last batch step; counted, not timed, so runs repeat exactly.
    #[arg(long, value_name = "FACTOR")]
    reorder_cost: Option<f64>,
    /// Incremental: the changed-only back-substitution passes a variable's change on to the rows
    /// that depend on it only when it exceeds T (metres, radians). 0 (the default) is exact: the
    /// same solution as a full back-substitution. T > 0 is approximate between batch steps
    /// (iSAM2's "wildfire"); the final batch step solves fully.
    #[arg(long, value_name = "T")]
    propagation_threshold: Option<f64>,
    /// Incremental: after each batch step, this many of the batch steps the schedule asks for are
    /// partial reordering steps instead: R reordered and refactored from the lowest row the Givens
    /// updates touched since the last reordering (the fill-in lies there), at the same
    /// linearization point, without relinearizing; the same system and solution. 0 (the default)
    /// = full batch steps only
    #[arg(long, value_name = "N")]
    partial_reorders: Option<usize>,
    /// Incremental: skip the final batch step.
    #[arg(long)]
    no_final_batch: bool,
    /// Incremental: back-substitute all of R at every solve, as iSAM 1.7 does, also on steps whose
    /// new rows only determine the new variables (the default solves just those; same solution).
    #[arg(long)]
    full_back_substitution: bool,
    /// Write run statistics as one JSON object.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    /// Incremental: write per-step statistics as CSV (step,seconds,batch,givens,nnz_r).
    #[arg(long, value_name = "FILE")]
    per_step: Option<PathBuf>,
    /// Write the optimized graph as g2o.
    #[arg(long, value_name = "FILE")]
    output: Option<PathBuf>,
    /// Write the trajectory for evaluation (TUM by default; KITTI with --trajectory-format kitti).
    #[arg(long, value_name = "FILE")]
    trajectory: Option<PathBuf>,
    /// Trajectory file format.
    #[arg(long, value_enum, default_value = "tum")]
    trajectory_format: TrajectoryFormat,
    /// Draw the final map (trajectory, landmarks) and, for incremental runs, the time per step
    /// (PNG, or SVG by extension).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Ground-truth trajectory (a file with vertices, or an odometry chain like the bundled
    /// `*_groundtruth.txt`): report the absolute trajectory error.
    #[arg(long, value_name = "FILE")]
    ground_truth: Option<PathBuf>,
    /// Marginal covariances to compute: of the most recent pose, of every variable, or none.
    #[arg(long, value_enum, default_value = "none")]
    covariances: CovarianceArg,
    /// Write the marginal covariances: one line per variable, its id then its d x d covariance
    /// row-major (tangent order; Pose2: x y theta).
    #[arg(long, value_name = "FILE")]
    covariance_out: Option<PathBuf>,
    /// Incremental: save the complete solver to --checkpoint every N steps (0 = never). Checkpoints
    /// are written atomically; `isam resume` continues from one.
    #[arg(long, default_value_t = 0, value_name = "N", requires = "checkpoint")]
    checkpoint_every: usize,
    /// Incremental: the checkpoint file (with --checkpoint-every).
    #[arg(long, value_name = "PATH", requires = "checkpoint_every")]
    checkpoint: Option<PathBuf>,
    /// Incremental: robust cost on every measurement except the gauge prior (IRLS reweighting).
    #[arg(long, value_enum)]
    robust: Option<RobustArg>,
    /// Width k of the robust kernel, in standard deviations of the whitened residual.
    #[arg(long, default_value_t = 1.0, value_name = "K", requires = "robust")]
    robust_width: f64,
    /// Incremental: ignore the file's landmark ids and associate the landmark measurements online,
    /// one frame at a time: nn (nearest neighbour), ml (maximum likelihood, last block column and
    /// conservative landmark covariances), ml-exact (exact marginals), ml-full (full inverse).
    #[arg(long, value_name = "MODE", value_parser = parse_association)]
    associate: Option<isam::association::Mode>,
    /// With --associate: confidence of the chi-square gate.
    #[arg(long, default_value_t = isam::association::AssociationParams::default().gate, value_name = "P", requires = "associate")]
    gate: f64,
    /// With --associate: factor on the projected pose and landmark uncertainty in the Mahalanobis
    /// distance (1 = the paper's; larger for a noise model too confident for its loop closures).
    #[arg(long, default_value_t = 1.0, value_name = "S", requires = "associate")]
    covariance_scale: f64,
    /// With --associate: write each landmark measurement's association as CSV
    /// (line,measured,decision,landmark: the file's id, and the decision when it arrived).
    #[arg(long, value_name = "FILE", requires = "associate")]
    associations: Option<PathBuf>,
    /// No summary on stdout.
    #[arg(long, short)]
    quiet: bool,
}

/// `--associate`: an association mode by its name (the library's one mapping).
pub(crate) fn parse_association(s: &str) -> Result<isam::association::Mode, String> {
    s.parse().map_err(|e: isam::Error| e.to_string())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match (cli.threads, isam::sparse::parallel::threads_from_environment()) {
        (Some(threads), _) => isam::sparse::parallel::set_threads(threads as usize),
        (None, Err(e)) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
        (None, Ok(_)) => {}
    }
    let result = match cli.command {
        Command::Run(args) => check_paths(&args, None).and_then(|()| run(args, None)),
        Command::Resume(args) => check_paths(&args.run, Some(&args.checkpoint_file)).and_then(|()| {
            isam::Isam::load(&args.checkpoint_file).map_err(|e| e.to_string()).and_then(|solver| run(args.run, Some(solver)))
        }),
        Command::Simulate(args) => simulate::run(args),
        Command::Stream(args) => stream::run(args),
        Command::Reproduce(args) => reproduce::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

/// Before any work: every output can be written (its directory exists and accepts files, it is not
/// a directory or a device), no output is an input (the dataset, the ground truth, the checkpoint
/// resumed: compared as files, not as strings) and no two outputs are the same file.
fn check_paths(args: &RunArgs, resumed: Option<&std::path::Path>) -> Result<(), String> {
    let outputs: Vec<(&str, &PathBuf)> = [
        ("--stats", &args.stats),
        ("--per-step", &args.per_step),
        ("--output", &args.output),
        ("--trajectory", &args.trajectory),
        ("--plot", &args.plot),
        ("--covariance-out", &args.covariance_out),
        ("--checkpoint", &args.checkpoint),
        ("--associations", &args.associations),
    ]
    .into_iter()
    .filter_map(|(flag, p)| p.as_ref().map(|p| (flag, p)))
    .collect();
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("the dataset", args.file.as_path())];
    if let Some(g) = &args.ground_truth {
        inputs.push(("the ground truth", g.as_path()));
    }
    if let Some(c) = resumed {
        inputs.push(("the checkpoint resumed", c));
    }
    for (i, (flag, path)) in outputs.iter().enumerate() {
        for (what, input) in &inputs {
            if isam::files::same_file(path, input) {
                return Err(format!("{flag} {} is {what} ({}): refusing to overwrite an input", path.display(), input.display()));
            }
        }
        for (other, other_path) in &outputs[..i] {
            if isam::files::same_file(path, other_path) {
                return Err(format!("{flag} and {other} are the same file ({}): give each output its own path", path.display()));
            }
        }
        isam::files::check_writable(path).map_err(|e| format!("{flag}: {e}"))?;
    }
    if let Some(path) = &args.plot {
        plot::check_extension(path)?;
    }
    Ok(())
}

fn progress_bar(total: usize) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr_with_hz(10));
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  {msg}  ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

fn run(args: RunArgs, resume: Option<isam::Isam>) -> Result<(), String> {
    let format = args.format.map(FormatArg::format);
    let t_read = std::time::Instant::now();
    let dataset = io::read_with(&args.file, format, args.bad_records.policy()).map_err(|e| with_bad_records_hint(e, &args.file, format))?;
    let read_seconds = t_read.elapsed().as_secs_f64();
    report::warn_bad_records(&args.file, &dataset.bad_records);
    let mut resume = resume;
    if let (Some(solver), true) = (resume.as_mut(), args.full_back_substitution) {
        // the one parameter a resumed run may change: it affects speed, not the solution
        solver.set_full_back_substitution(true);
    }
    if resume.is_some() && (args.solve_every.is_some() || args.reorder_every.is_some() || args.no_final_batch || args.method.is_some() || args.reorder_fill.is_some() || args.reorder_cost.is_some() || args.propagation_threshold.is_some() || args.partial_reorders.is_some()) {
        return Err("--solve-every, --reorder-every, --reorder-fill, --reorder-cost, --propagation-threshold, --partial-reorders, --no-final-batch and --method are the checkpoint's own parameters: a resumed run keeps them (drop the flags)".into());
    }
    if args.batch && (resume.is_some() || args.checkpoint_every > 0 || args.robust.is_some()) {
        return Err("--batch cannot be combined with resume, --checkpoint-every or --robust (incremental runs only)".into());
    }
    if args.checkpoint_every > 0 && args.checkpoint.is_none() {
        return Err("--checkpoint-every needs --checkpoint PATH".into());
    }
    let robust = match args.robust {
        None => None,
        Some(kind) => {
            let name = match kind {
                RobustArg::Huber => "huber",
                RobustArg::Cauchy => "cauchy",
                RobustArg::PseudoHuber => "pseudo-huber",
            };
            Some(isam::factors::RobustKernel::from_name(name, args.robust_width).map_err(|e| e.to_string())?)
        }
    };
    if args.batch && args.per_step.is_some() {
        return Err("--per-step needs an incremental run (drop --batch)".into());
    }
    if args.batch {
        let params = BatchParams {
            method: args.method.unwrap_or(Method::GaussNewton),
            max_iterations: args.max_iterations,
            relative_tolerance: args.relative_tolerance,
            factorization: match args.factorization {
                FactorizationArg::Cholesky => isam::Factorization::Cholesky,
                FactorizationArg::Qr => isam::Factorization::Qr,
            },
            ..BatchParams::default()
        };
        let mut run = run_batch_from(&dataset, &params, args.init).map_err(|e| e.to_string())?;
        run.stats.read_seconds = read_seconds;
        run.stats.trajectory_error = trajectory_error(&args.ground_truth, &run.values)?;
        if !args.quiet {
            report::print_batch(&run);
        }
        report::write_outputs(&args.stats, &args.output, &args.trajectory, matches!(args.trajectory_format, TrajectoryFormat::Kitti), run.graph.factors(), &run.values, &dataset.vertices, &run.stats)?;
        let covariances = covariance::compute(args.covariances, &run.sqrt_information, &run.ordering, &run.keys)?;
        covariance::finish(&args.covariance_out, args.covariances, &covariances)?;
        if let Some(path) = &args.plot {
            plot::draw(path, &run.values, None, &covariances)?;
        }
    } else {
        let params = IsamParams {
            solve_every: args.solve_every.unwrap_or(IsamParams::default().solve_every),
            reorder_every: args.reorder_every.unwrap_or(IsamParams::default().reorder_every),
            final_batch: !args.no_final_batch,
            full_back_substitution: args.full_back_substitution,
            method: args.method.unwrap_or(Method::GaussNewton),
            reorder_fill_factor: args.reorder_fill.unwrap_or(0.0),
            reorder_cost_factor: args.reorder_cost.unwrap_or(0.0),
            propagation_threshold: args.propagation_threshold.unwrap_or(0.0),
            partial_reorders: args.partial_reorders.unwrap_or(0),
            ..IsamParams::default()
        };
        params.validate().map_err(|e| e.to_string())?;
        let params = match &resume {
            Some(solver) => solver.params().clone(),
            None => params,
        };
        let bar = progress_bar(dataset.steps().len());
        let associate = args
            .associate
            .map(|mode| isam::association::AssociationParams::with_gate(mode, args.gate, args.covariance_scale))
            .transpose()
            .map_err(|e| e.to_string())?;
        let options =
            IncrementalOptions { checkpoint_every: args.checkpoint_every, checkpoint: args.checkpoint.clone(), robust, resume, associate };
        let mut run = run_incremental_with(&dataset, &params, options, |s, _total| {
            bar.inc(1);
            if s.step % 50 == 0 {
                bar.set_message(format!("nnz(R) {}", s.nnz_r));
            }
        })
        .map_err(|e| {
            bar.abandon();
            e.to_string()
        })?;
        bar.finish_and_clear();
        run.stats.read_seconds = read_seconds;
        let values = run.solver.estimate();
        run.stats.trajectory_error = trajectory_error(&args.ground_truth, &values)?;
        if !args.quiet {
            report::print_incremental(&run);
        }
                // with association the file's landmark ids are not the map's: its vertices are not merged
        let isolated = if args.associate.is_some() { isam::Values::new() } else { dataset.vertices.clone() };
        report::write_outputs(&args.stats, &args.output, &args.trajectory, matches!(args.trajectory_format, TrajectoryFormat::Kitti), run.solver.graph().factors(), &values, &isolated, &run.stats)?;
        if let Some(path) = &args.per_step {
            report::write_per_step(path, &run.per_step, run.association.as_ref().map(|a| a.seconds.as_slice()))?;
        }
        if let Some(path) = &args.associations {
            let a = run.association.as_ref().ok_or("--associations needs --associate")?;
            report::write_associations(path, &a.decisions)?;
        }
        let keys = run.solver.graph().keys().to_vec();
        let covariances = covariance::compute(args.covariances, run.solver.sqrt_information(), run.solver.ordering(), &keys)?;
        covariance::finish(&args.covariance_out, args.covariances, &covariances)?;
        if let Some(path) = &args.plot {
            plot::draw(path, &values, Some(&run.per_step), &covariances)?;
        }
    }
    Ok(())
}

/// A read error as its message; when the record refused is one that `--bad-records skip` would
/// drop (the file read again leniently reports that line), the message says so.
fn with_bad_records_hint(e: isam::Error, file: &std::path::Path, format: Option<Format>) -> String {
    let message = e.to_string();
    let isam::Error::Parse { line, .. } = e else { return message };
    match io::read_with(file, format, io::BadRecords::Skip) {
        Ok(d) if d.bad_records.records.iter().any(|r| r.line == line) => {
            format!("{message} (--bad-records skip drops such records, --bad-records repair repairs an information matrix)")
        }
        _ => message,
    }
}

fn trajectory_error(path: &Option<PathBuf>, values: &isam::Values) -> Result<Option<isam::evaluation::TrajectoryError>, String> {
    let Some(path) = path else { return Ok(None) };
    let truth = isam::runner::ground_truth(path).map_err(|e| e.to_string())?;
    isam::evaluation::trajectory_error(values, &truth, isam::evaluation::Alignment::None).map(Some).map_err(|e| e.to_string())
}
