//! Human summaries on stdout and the machine-readable outputs (`--stats`, `--per-step`, `--output`,
//! `--trajectory`).

use isam::factors::Factor;
use isam::io;
use isam::runner::{BatchRun, IncrementalRun, RunStats};
use isam::solver::UpdateStats;
use isam::Values;
use std::io::Write;
use std::path::PathBuf;

fn accuracy(s: &RunStats) {
    if let Some(t) = &s.trajectory_error {
        println!(
            "against ground truth ({} poses): translation RMSE {:.6}, max {:.6}; rotation RMSE {:.6} rad",
            t.poses, t.translation_rmse, t.translation_max, t.rotation_rmse
        );
    }
}

fn header(s: &RunStats) {
    println!(
        "{}: {} poses, {} landmarks, {} factors ({} variables, n = {} unknowns, m = {} measurement rows)",
        s.dataset, s.poses, s.landmarks, s.factors, s.variables, s.unknowns, s.measurement_rows
    );
}

/// What stopped a batch optimizer, as a reader wants it; `from_incremental` when the run started
/// from iSAM's estimate (`--init incremental`, then not suggested again).
fn stop_sentence(b: &isam::solver::BatchStats, from_incremental: bool) -> String {
    use isam::solver::StopReason::*;
    match b.stop_reason {
        AbsoluteTolerance => "converged (chi2 below the absolute tolerance)".into(),
        RelativeDecrease => "converged (relative decrease below tolerance)".into(),
        StepSize => "converged (step below tolerance)".into(),
        ZeroGradient => "converged (zero gradient)".into(),
        MaxIterations if oscillates(b.initial_chi2, &b.chi2_history) => format!(
            "NOT converged: iteration limit reached with chi2 still going up and down (the steps overshoot from these initial values: try --method dogleg or --method lm{})",
            if from_incremental { "" } else { ", or --init incremental" }
        ),
        MaxIterations => "NOT converged: iteration limit reached (raise --max-iterations)".into(),
        NoDecrease => "NOT converged: stalled, no step lowers chi2 (try --init chordal or another --method)".into(),
    }
}

/// Whether chi2 rose in any of the last iterations, from `initial` through `history` (only
/// Gauss-Newton takes a step that raises chi2, while LM and dog leg reject those; an iterate that
/// keeps overshooting goes up and down instead of settling).
fn oscillates(initial: f64, history: &[f64]) -> bool {
    let chi2: Vec<f64> = std::iter::once(initial).chain(history.iter().copied()).collect();
    chi2[chi2.len().saturating_sub(OSCILLATION_WINDOW + 1)..].windows(2).any(|w| w[1] > w[0])
}

/// Iterations [`oscillates`] looks back over.
const OSCILLATION_WINDOW: usize = 5;

/// A batch result whose normalized chi2 is above this is far from what the noise models predict
/// (about 1): the summary says so, with what to try.
const POOR_FIT_NORMALIZED_CHI2: f64 = 10.0;

/// Summary of a batch run.
pub fn print_batch(run: &BatchRun) {
    let s = &run.stats;
    let from_incremental = s.initialization == Some(isam::runner::Initialization::Incremental);
    header(s);
    println!(
        "batch {}: {} iterations, {}, chi2 {:.6} -> {:.6}, normalized chi2 {:.6}",
        s.method.map_or("isam", |m| m.name()),
        s.iterations,
        stop_sentence(&run.batch, from_incremental),
        s.initial_chi2.unwrap_or(f64::NAN),
        s.chi2,
        s.normalized_chi2
    );
    let p = &s.phase_seconds;
    println!(
        "nnz(R) {}, {:.3} s (read {:.3} s; linearize {:.3}, ordering {:.3}, factor {:.3}, solve {:.3})",
        s.nnz_r, s.total_seconds, s.read_seconds, p.linearize, p.ordering, p.factor, p.solve
    );
    if s.normalized_chi2 > POOR_FIT_NORMALIZED_CHI2 {
        let hint = if from_incremental {
            ""
        } else {
            "; --init incremental starts from iSAM's estimate, which is closer on problems whose dead reckoning drifts"
        };
        println!("note: normalized chi2 {:.1} is far above 1, so the result is likely a poor local minimum (or the noise models are too tight){hint}", s.normalized_chi2);
    }
    accuracy(s);
}

/// Association agreement with the file's ids below which the summary explains what can cause it.
const LOW_AGREEMENT: f64 = 0.8;

/// Summary of an incremental run.
pub fn print_incremental(run: &IncrementalRun) {
    let s = &run.stats;
    header(s);
    println!(
        "iSAM: {} steps, {} batch steps, {} Givens rotations, {} solves of only the new variables, chi2 {:.6}, normalized chi2 {:.6}",
        s.steps, s.batch_steps, s.givens_rotations, s.partial_solves, s.chi2, s.normalized_chi2
    );
    if s.partial_reorders > 0 {
        println!("{} partial reordering steps (the bottom of R reordered without relinearizing; not among the batch steps)", s.partial_reorders);
    }
    if let Some(robust) = s.robust_chi2 {
        println!("robust cost {robust:.6} (chi2 above is the plain sum of squares)");
    }
    if let (Some(associated), Some(created), Some(rejected), Some(agreement), Some(a)) =
        (s.associated, s.new_landmarks, s.rejected, s.association_agreement, &run.association)
    {
        println!(
            "association: {associated} measurements associated, {created} landmarks created, {rejected} rejected; agreement with the file's ids {agreement:.4}; {:.3} s deciding",
            a.seconds.iter().sum::<f64>()
        );
        if agreement < LOW_AGREEMENT {
            println!(
                "note: only {:.0}% of the measurements go to the landmark the file's ids give them: either the noise model is too confident for the loop closures (re-observations fall outside the gate and start duplicate landmarks: try --gate 0.9999, a larger --covariance-scale, or a recalibrated odometry noise), or the landmarks are ambiguous at the uncertainty of the pose (a regular grid of trees); README, \"Real data with the ids hidden\"",
                100.0 * agreement
            );
        }
    }
    let p = &s.phase_seconds;
    println!(
        "nnz(R) {}, {:.3} s total, slowest step {:.4} s (linearize {:.3}, givens {:.3}, ordering {:.3}, factor {:.3}, solve {:.3})",
        s.nnz_r, s.total_seconds, s.max_step_seconds, p.linearize, p.givens, p.ordering, p.factor, p.solve
    );
    accuracy(s);
}

/// Write `bytes` to `path` atomically (`isam::files`: never a partial file, through symlinks, never
/// over a non-regular file).
fn save(path: &PathBuf, bytes: &[u8]) -> Result<(), String> {
    isam::files::write_atomically(path, bytes).map_err(|e| e.to_string())
}

/// Write `--stats`, `--output`, `--trajectory` when asked. `--output` holds `values` and the file's
/// `isolated` vertices (those no measurement uses, with their file values); the trajectory holds the
/// estimated poses only.
#[allow(clippy::too_many_arguments)]
pub fn write_outputs(
    stats_path: &Option<PathBuf>,
    output: &Option<PathBuf>,
    trajectory: &Option<PathBuf>,
    kitti: bool,
    factors: &[Box<dyn Factor>],
    values: &Values,
    isolated: &Values,
    stats: &RunStats,
) -> Result<(), String> {
    if let Some(path) = stats_path {
        let mut f: Vec<u8> = Vec::new();
        serde_json::to_writer_pretty(&mut f, stats).map_err(|e| format!("{}: {e}", path.display()))?;
        writeln!(f).map_err(|e| format!("{}: {e}", path.display()))?;
        save(path, &f)?;
    }
    if let Some(path) = output {
        // the solver's own graph and estimate: g2o, or a graph file (every kind) for .json
        let is_graph = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let mut all = values.clone();
        for (key, value) in isolated.iter() {
            if !all.contains(key) {
                all.insert(key, value.clone()).map_err(|e| e.to_string())?;
            }
        }
        let written = if is_graph { io::write_graph(path, factors, &all) } else { io::write_g2o(path, factors, &all) };
        written.map_err(|e| e.to_string())?;
    }
    if let Some(path) = trajectory {
        if kitti {
            io::write_kitti(path, values).map_err(|e| e.to_string())?;
        } else {
            io::write_tum(path, values).map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// `--per-step`: `step,seconds,batch,givens,nnz_r`, one row per step, and with data association a
/// last column `association_seconds` (the time deciding the step's associations, within `seconds`).
pub fn write_per_step(path: &PathBuf, steps: &[UpdateStats], association_seconds: Option<&[f64]>) -> Result<(), String> {
    let mut f: Vec<u8> = Vec::new();
    let io_err = |e: std::io::Error| format!("{}: {e}", path.display());
    let extra = if association_seconds.is_some() { ",association_seconds" } else { "" };
    writeln!(f, "step,seconds,batch,givens,nnz_r{extra}").map_err(io_err)?;
    for (i, s) in steps.iter().enumerate() {
        write!(f, "{},{:.9},{},{},{}", s.step, s.seconds_total, u8::from(s.batch), s.givens_rotations, s.nnz_r).map_err(io_err)?;
        if let Some(a) = association_seconds {
            write!(f, ",{:.9}", a.get(i).copied().unwrap_or(0.0)).map_err(io_err)?;
        }
        writeln!(f).map_err(io_err)?;
    }
    save(path, &f)
}

/// `--associations`: `line,measured,decision,landmark`, one row per landmark measurement, in
/// arrival order (the decision when it arrived; `landmark` empty when rejected).
pub fn write_associations(path: &PathBuf, decisions: &[(usize, isam::Key, isam::association::Decision)]) -> Result<(), String> {
    let mut f: Vec<u8> = Vec::new();
    let io_err = |e: std::io::Error| format!("{}: {e}", path.display());
    writeln!(f, "line,measured,decision,landmark").map_err(io_err)?;
    for (line, measured, d) in decisions {
        let landmark = d.landmark().map(|k| k.to_string()).unwrap_or_default();
        writeln!(f, "{line},{measured},{},{landmark}", d.name()).map_err(io_err)?;
    }
    save(path, &f)
}

/// One warning on stderr per kind of faulty record that `--bad-records skip|repair` got past: the
/// count, what was done and the first line numbers.
pub fn warn_bad_records(file: &std::path::Path, report: &io::BadRecordReport) {
    for g in report.groups() {
        let lines: Vec<String> = g.first_lines.iter().map(|l| l.to_string()).collect();
        let more = if g.count > g.first_lines.len() { ", ..." } else { "" };
        let what = match g.action {
            io::Action::Repaired => " (replaced by the nearest positive-definite matrix)",
            io::Action::Skipped => "",
        };
        eprintln!(
            "warning: {}: {} {} record{} with {}{what}: line{} {}{more}",
            file.display(),
            g.action.name(),
            g.count,
            if g.count == 1 { "" } else { "s" },
            g.fault.describe(),
            if g.count == 1 { "" } else { "s" },
            lines.join(", ")
        );
    }
}
