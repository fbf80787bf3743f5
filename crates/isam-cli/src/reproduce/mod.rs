//! `isam reproduce`: regenerate the experiments of the iSAM paper (Kaess, Ranganathan, Dellaert,
//! T-RO 2008) as PNG and SVG figures plus `REPORT.md`, our number next to the paper's.
//!
//! Items built (paper figure or section, and what is run):
//! - Fig. 4: Givens rotations per step of the simulated linear exploration task (no reordering,
//!   Section III-A): constant in the length of the trajectory.
//! - Fig. 5: the 8-loop traversed twice (Section IV-A): R's block pattern without reordering and
//!   after block COLAMD, and the time per step (log scale) for purely incremental updates, a batch
//!   step every step, and reordering every 100 steps.
//! - Table I (Section V-E): data association (NN, ML conservative, ML exact, ML full) on the
//!   simulated 500-pose loop, timed and scored against the truth (`--quick`: without ML full).
//! - Fig. 7 (Section V-C, V-D): landmark covariances projected into the current robot frame on a
//!   short simulated run: conservative (eq. 18, from the first sighting), exact (eqs. 20-23) and by
//!   full inversion of the information matrix.
//! - Figs. 8 and 9: final maps of Victoria Park with unknown correspondences (maximum likelihood
//!   association on conservative covariances, eq. 18) and of Manhattan 3500.
//! - Fig. 12: average entries per column of R, nnz(R)/n, over time for every bundled dataset and
//!   every `--dataset` (Section VI-C).
//! - Section VI numbers: times, normalized chi2 (incremental, after one extra relinearization, at
//!   convergence), nnz(R), entries per column.
//! - Our speed against other implementations: `bench/results.md`'s latest table (embedded at
//!   build time) with iSAM 1.7's constants; GTSAM only when `import gtsam` works.
//!
//! `--quick` runs smaller simulations (the datasets stay whole: they take seconds).

use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use isam::io::{self, Dataset};
use isam::runner::{run_incremental_with, IncrementalOptions, IncrementalRun};
use isam::simulation::{simulate, Scenario, SimulationParams};
use isam::solver::UpdateStats;
use isam::IsamParams;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `isam reproduce`.
#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Smaller simulations (Fig. 4: 2000 steps, Fig. 5: a 400-pose 8-loop): under 2 minutes.
    #[arg(long)]
    quick: bool,
    /// A further dataset for Fig. 12 and the Section VI table (e.g. Intel or Killian Court); repeatable.
    #[arg(long, value_name = "FILE")]
    dataset: Vec<PathBuf>,
    /// The output directory (created if missing): REPORT.md and the figures.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// The sizes of one run.
struct Sizes {
    exploration: usize,
    eight: usize,
    label: &'static str,
}

/// The bundled datasets of `datasets/` (inside the repository, found from the crate's directory at
/// build time).
const BUNDLED: [&str; 5] = ["victoriaPark.txt", "manhattanOlson3500.txt", "cityTrees10000.txt", "sphere2500.txt", "sphere400.txt"];

/// The paper's figures (Section VI and the captions of Figs. 8-12).
mod paper {
    /// Victoria Park, unknown correspondences, solving every step / every 10 steps (s).
    pub const VP_UNKNOWN: (f64, f64) = (464.0, 270.0);
    /// Victoria Park, known correspondences, solving every step / every 10 steps (s).
    pub const VP_KNOWN: (f64, f64) = (351.0, 159.0);
    /// Victoria Park, mean time per step over the last 100 steps, unknown / known (s).
    pub const VP_LAST100: (f64, f64) = (0.120, 0.095);
    /// Victoria Park: nnz(R), variables, entries per column, distinct landmarks.
    pub const VP_R: (usize, usize, f64, usize) = (207_422, 21_187, 9.79, 140);
    /// Manhattan 3500: normalized chi2 incrementally, after one relinearization, at convergence.
    pub const MH_CHI2: (f64, f64, f64) = (1.0406, 1.0375, 1.0375);
    /// Manhattan 3500: total time (s), mean per step (s), last 100 steps (s).
    pub const MH_TIME: (f64, f64, f64) = (140.9, 0.040, 0.048);
    /// Manhattan 3500: nnz(R), side length, entries per column.
    pub const MH_R: (usize, usize, f64) = (187_423, 10_500, 17.8);
    /// Table I: mode, overall (s), mean per step (ms), max per step (ms).
    pub const TABLE1: [(&str, f64, f64, f64); 4] =
        [("nn", 2.03, 4.1, 81.0), ("ml", 2.80, 5.6, 95.0), ("ml-exact", 27.5, 55.0, 304.0), ("ml-full", 429.0, 858.0, 3300.0)];
    /// Entries per column of the final R of Intel and Killian Court (Figs. 10, 11).
    pub const INTEL_PER_COLUMN: f64 = 33.1;
    /// See [`INTEL_PER_COLUMN`].
    pub const KILLIAN_PER_COLUMN: f64 = 9.0;
}

/// iSAM 1.7's incremental times (s) on this kind of machine: Release build, medians of 3, from the
/// project's anchors as recorded in `bench/results.md` (2026-12-13) and `bench/README.md`. Constants,
/// not measured by this command.
const ISAM17_INCREMENTAL: [(&str, f64); 5] =
    [("manhattanOlson3500", 2.22), ("victoriaPark", 5.99), ("cityTrees10000", 12.40), ("sphere400", 0.31), ("sphere2500", 19.84)];

/// `bench/results.md` as of this build.
static BENCH_RESULTS: &str = include_str!("../../../../bench/results.md");

mod draw;
mod figures;

use figures::*;

/// `isam reproduce`.
pub fn run(args: ReproduceArgs) -> Result<(), String> {
    let sizes = if args.quick {
        Sizes { exploration: 2000, eight: 400, label: "--quick sizes" }
    } else {
        Sizes { exploration: 10_000, eight: 800, label: "full sizes" }
    };
    let start = Instant::now();
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create the output directory {}: {e}", args.out.display()))?;
    // the datasets first: a bad --dataset is refused before any long phase
    let mut given = Vec::new();
    for path in &args.dataset {
        let d = io::read(path, None).map_err(|e| format!("cannot read --dataset {}: {e}", path.display()))?;
        given.push(d);
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets");
    let mut bundled = Vec::new();
    for name in BUNDLED {
        let path = dir.join(name);
        let d = io::read(&path, None).map_err(|e| format!("cannot read the bundled dataset {}: {e}", path.display()))?;
        bundled.push(d);
    }
    let mut report = String::new();
    let command = if args.quick {
        "isam reproduce --quick"
    } else {
        "isam reproduce"
    };
    let _ = writeln!(report, "# Reproducing the iSAM paper (Kaess, Ranganathan, Dellaert, T-RO 2008)\n");
    let _ = writeln!(
        report,
        "Generated by `{command} --out DIR` ({}). Paper timings are from a 2 GHz Pentium M laptop running the authors' OCaml implementation; ours from a release build on this machine (2 cores, shared), so times are compared by their shape and order of magnitude, not their value.\n",
        sizes.label
    );
    let out = &args.out;

    fig4(out, &sizes, &mut report)?;
    fig5(out, &sizes, &mut report)?;
    table1(args.quick, &mut report)?;
    fig7(out, &mut report)?;

    // known-correspondence runs of every dataset (Fig. 12, Section VI)
    let mut runs: Vec<(String, &Dataset, IncrementalRun)> = Vec::new();
    for d in bundled.iter().chain(given.iter()) {
        let run = incremental(d, "known correspondences, solve every step", params(1, 100), None)?;
        runs.push((d.name(), d, run));
    }
    fig12(out, &runs, &given, &mut report)?;
    maps_and_section6(out, &bundled, &mut runs, &mut report)?;
    speed(&mut report);

    let _ = writeln!(report, "\nTotal time of this run: {:.1} s.", start.elapsed().as_secs_f64());
    let path = out.join("REPORT.md");
    isam::files::write_atomically(&path, report.as_bytes()).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    eprintln!("reproduce: wrote {} ({:.1} s)", path.display(), start.elapsed().as_secs_f64());
    Ok(())
}

/// Incremental parameters: solve every `solve_every` steps, batch step every `reorder_every`, no
/// final batch step (the paper's incremental runs end with the incremental estimate).
fn params(solve_every: usize, reorder_every: usize) -> IsamParams {
    IsamParams { solve_every, reorder_every, final_batch: false, ..IsamParams::default() }
}

/// A progress bar on stderr for a phase of `total` steps, after a line naming it.
fn bar(phase: &str, total: usize) -> ProgressBar {
    eprintln!("reproduce: {phase}");
    let bar = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr_with_hz(10));
    bar.set_style(
        ProgressStyle::with_template("  {bar:40} {pos}/{len} steps  {per_sec}  ETA {eta}").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// An incremental run of `dataset` with progress.
fn incremental(dataset: &Dataset, what: &str, params: IsamParams, associate: Option<isam::association::AssociationParams>) -> Result<IncrementalRun, String> {
    let total = dataset.steps().len();
    let b = bar(&format!("{}: {what}", dataset.name()), total);
    let options = IncrementalOptions { associate, ..IncrementalOptions::default() };
    let run = run_incremental_with(dataset, &params, options, |_, _| b.inc(1)).map_err(|e| format!("{}: {e}", dataset.path.display()));
    b.finish_and_clear();
    run
}

/// A simulated scenario as a dataset.
fn simulated(scenario: Scenario, poses: usize) -> Result<Dataset, String> {
    // no spurious measurements: Figs. 4 and 5 are about R's structure with known correspondences
    let params = SimulationParams { poses: Some(poses), spurious: Some(0.0), ..SimulationParams::new(scenario) };
    let sim = simulate(&params).map_err(|e| e.to_string())?;
    io::read_str(&sim.text, &format!("simulated {scenario} ({poses} poses)"), None).map_err(|e| e.to_string())
}

/// Mean of the per-step totals of the last `k` dataset steps (the final batch step excluded).
fn last_mean(steps: &[UpdateStats], dataset_steps: usize, k: usize) -> f64 {
    let s = &steps[..dataset_steps.min(steps.len())];
    let tail = &s[s.len().saturating_sub(k)..];
    tail.iter().map(|s| s.seconds_total).sum::<f64>() / tail.len().max(1) as f64
}

