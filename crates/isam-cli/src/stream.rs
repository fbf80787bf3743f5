//! `isam stream`: online iSAM for a robot's front end. Records (iSAM text by default) are read from
//! standard input as they arrive; a step is processed as soon as it is complete, that is when a
//! record introduces a pose never seen before (the replay rule of `isam run`) or an empty line ends
//! it, and at the end of the input. Each step writes one JSON line to standard output, flushed:
//!
//! ```text
//! {"step":12,"pose":"x12","estimate":[x,y,theta],"covariance":[[...]],"seconds":0.0004,
//!  "associations":[{"line":40,"measured":"l7","decision":"landmark","landmark":"l3"}]}
//! ```
//!
//! `covariance` (the newest pose's marginal, tangent order) only with `--covariance last`;
//! `associations` only with `--associate`. After the input ends, one last line
//! `{"final":true,"steps":N,"chi2":...,"normalized_chi2":...,"landmarks":M}` follows the final batch
//! step. The grouping into steps is the library's [`isam::runner::RecordStream`]; the first pose gets
//! iSAM 1.7's gauge prior (at the origin, square-root information 100·I).

use clap::{Args, ValueEnum};
use isam::association::{AssociationParams, Mode};
use isam::runner::{RecordStream, StepReport};
use isam::{Isam, IsamParams};
use std::io::{BufRead, Write};

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
pub enum StreamCovariance {
    /// None.
    None,
    /// The marginal covariance of the newest pose, every step.
    Last,
}

#[derive(Args, Debug)]
pub struct StreamArgs {
    /// Associate the landmark measurements online (their ids are ignored): nn, ml, ml-exact, ml-full.
    #[arg(long, value_name = "MODE", value_parser = crate::parse_association)]
    associate: Option<Mode>,
    /// With --associate: confidence of the chi-square gate.
    #[arg(long, default_value_t = AssociationParams::default().gate, value_name = "P")]
    gate: f64,
    /// With --associate: factor on the projected state uncertainty in the Mahalanobis distance.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    covariance_scale: f64,
    /// Marginal covariance to report each step.
    #[arg(long, value_enum, default_value = "none")]
    covariance: StreamCovariance,
    /// The record format of the input.
    #[arg(long, value_enum, default_value = "isam")]
    format: crate::FormatArg,
    /// Batch step (relinearize, reorder, refactor) every N steps; 0 = never.
    #[arg(long, default_value_t = IsamParams::default().reorder_every)]
    reorder_every: usize,
    /// Skip the final batch step at the end of the input.
    #[arg(long)]
    no_final_batch: bool,
    /// What to do with a faulty record (as for `isam run`): error, skip or repair.
    #[arg(long, value_enum, default_value = "error", value_name = "POLICY")]
    bad_records: crate::BadRecordsArg,
}

/// Run the stream until standard input ends.
pub fn run(args: StreamArgs) -> Result<(), String> {
    let format = args.format.format();
    let params = IsamParams { reorder_every: args.reorder_every, final_batch: !args.no_final_batch, ..IsamParams::default() };
    let associate = args
        .associate
        .map(|mode| AssociationParams::with_gate(mode, args.gate, args.covariance_scale))
        .transpose()
        .map_err(|e| e.to_string())?;
    let solver = Isam::new(params).map_err(|e| e.to_string())?;
    let associating = associate.is_some();
    let mut stream = RecordStream::new(solver, format, associate, args.covariance == StreamCovariance::Last)
        .map_err(|e| e.to_string())?
        .with_bad_records(args.bad_records.policy());
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for (i, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line.map_err(|e| format!("<stdin>: {e}"))?;
        for report in stream.push_line(&line, i + 1).map_err(|e| e.to_string())? {
            write_report(&mut out, &report, associating)?;
        }
    }
    let bad_records = stream.bad_records().clone();
    crate::report::warn_bad_records(std::path::Path::new("<stdin>"), &bad_records);
    let (last, end) = stream.finish().map_err(|e| e.to_string())?;
    if let Some(report) = last {
        write_report(&mut out, &report, associating)?;
    }
    let chi2 = end.solver.chi2().map_err(|e| e.to_string())?;
    let g = end.solver.graph();
    let dof = g.measurement_rows().saturating_sub(g.dim()).max(1);
    let summary = serde_json::json!({"final": true, "steps": end.steps, "chi2": chi2, "normalized_chi2": chi2 / dof as f64, "landmarks": end.landmarks,
        "skipped_records": bad_records.skipped(), "repaired_records": bad_records.repaired()});
    writeln!(out, "{summary}").and_then(|_| out.flush()).map_err(|e| format!("<stdout>: {e}"))
}

/// One step's JSON line, flushed.
fn write_report(out: &mut impl Write, report: &StepReport, associating: bool) -> Result<(), String> {
    let mut line = serde_json::json!({"step": report.step, "seconds": report.seconds});
    if let Some(pose) = report.pose {
        line["pose"] = pose.to_string().into();
    }
    if let Some(estimate) = &report.estimate {
        line["estimate"] = estimate.coordinates().into();
    }
    if let Some(m) = &report.covariance {
        let rows: Vec<Vec<f64>> = (0..m.nrows()).map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect()).collect();
        line["covariance"] = rows.into();
    }
    if associating {
        let decisions: Vec<serde_json::Value> = report
            .decisions
            .iter()
            .map(|&(l, measured, d)| {
                serde_json::json!({"line": l, "measured": measured.to_string(), "decision": d.name(), "landmark": d.landmark().map(|k| k.to_string())})
            })
            .collect();
        line["associations"] = decisions.into();
    }
    writeln!(out, "{line}").and_then(|_| out.flush()).map_err(|e| format!("<stdout>: {e}"))
}
