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
//! step. The first pose gets iSAM 1.7's gauge prior (at the origin, square-root information 100·I).

use clap::{Args, ValueEnum};
use isam::association::{AssociationParams, Mode};
use isam::covariance::Covariances;
use isam::factors::Prior;
use isam::io::{parse_line, Entry, Format};
use isam::runner::OnlineRun;
use isam::{Isam, IsamParams, Key, Values, Variable};
use std::collections::HashSet;
use std::io::{BufRead, Write};
use std::path::Path;

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
pub enum StreamCovariance {
    /// None.
    None,
    /// The marginal covariance of the newest pose, every step.
    Last,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum StreamFormat {
    /// iSAM text (ODOMETRY, LANDMARK, EDGE2, EDGE3).
    Isam,
    /// g2o.
    G2o,
    /// TORO.
    Toro,
}

#[derive(Args, Debug)]
pub struct StreamArgs {
    /// Associate the landmark measurements online (their ids are ignored): nn, ml, ml-exact, ml-full.
    #[arg(long, value_name = "MODE", value_parser = parse_mode)]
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
    format: StreamFormat,
    /// Batch step (relinearize, reorder, refactor) every N steps; 0 = never.
    #[arg(long, default_value_t = IsamParams::default().reorder_every)]
    reorder_every: usize,
    /// Skip the final batch step at the end of the input.
    #[arg(long)]
    no_final_batch: bool,
}

fn parse_mode(s: &str) -> Result<Mode, String> {
    s.parse().map_err(|e: isam::Error| e.to_string())
}

/// Run the stream until standard input ends.
pub fn run(args: StreamArgs) -> Result<(), String> {
    let format = match args.format {
        StreamFormat::Isam => Format::Isam,
        StreamFormat::G2o => Format::G2o,
        StreamFormat::Toro => Format::Toro,
    };
    let params = IsamParams { reorder_every: args.reorder_every, final_batch: !args.no_final_batch, ..IsamParams::default() };
    let associate = args.associate.map(|mode| AssociationParams {
        mode,
        gate: args.gate,
        new_landmark_gate: args.gate,
        covariance_scale: args.covariance_scale,
        ..AssociationParams::default()
    });
    if let Some(p) = &associate {
        p.validate().map_err(|e| e.to_string())?;
    }
    let solver = Isam::new(params).map_err(|e| e.to_string())?;
    let mut online = OnlineRun::new(solver, associate, None).map_err(|e| e.to_string())?;
    let file = Path::new("<stdin>");
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut state = State { pending: Vec::new(), seen: HashSet::new(), vertices: Values::new(), steps: 0, gauge: false };
    for (i, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line.map_err(|e| format!("<stdin>: {e}"))?;
        if line.trim().is_empty() {
            state.flush(&mut online, &mut out, args.covariance)?;
            continue;
        }
        let (entries, vertices) = parse_line(&line, format, file, i + 1).map_err(|e| e.to_string())?;
        for (k, v) in vertices.iter() {
            let _ = state.vertices.insert(k, v.clone());
        }
        for entry in entries {
            state.gauge(&entry).map_err(|e| e.to_string())?;
            // a step starts at each record that introduces a pose never seen (as `isam run`)
            let new_pose = entry.keys().iter().any(|k| k.is_pose() && !state.seen.contains(k));
            if new_pose {
                state.flush(&mut online, &mut out, args.covariance)?;
            }
            state.seen.extend(entry.keys().iter().copied());
            state.pending.push(entry);
        }
    }
    state.flush(&mut online, &mut out, args.covariance)?;
    let (mut solver, association) = online.finish().map_err(|e| e.to_string())?;
    solver.finish().map_err(|e| e.to_string())?;
    let chi2 = solver.chi2().map_err(|e| e.to_string())?;
    let g = solver.graph();
    let dof = g.measurement_rows().saturating_sub(g.dim()).max(1);
    let landmarks = match &association {
        Some(a) => a.landmarks.len(),
        None => g.keys().iter().filter(|k| k.is_landmark()).count(),
    };
    let last = serde_json::json!({"final": true, "steps": state.steps, "chi2": chi2, "normalized_chi2": chi2 / dof as f64, "landmarks": landmarks});
    writeln!(out, "{last}").and_then(|_| out.flush()).map_err(|e| format!("<stdout>: {e}"))
}

struct State {
    pending: Vec<Entry>,
    seen: HashSet<Key>,
    vertices: Values,
    steps: usize,
    gauge: bool,
}

impl State {
    /// Before the first record with a pose: the gauge prior on that pose, a step of its own.
    fn gauge(&mut self, entry: &Entry) -> isam::Result<()> {
        if self.gauge {
            return Ok(());
        }
        if let Some(&pose) = entry.keys().iter().find(|k| k.is_pose()) {
            let origin: Variable = match self.vertices.get(pose) {
                Some(v) => v.clone(),
                None if entry.factor.noise().dim() == 6 => isam::geometry::Pose3::IDENTITY.into(),
                None => isam::geometry::Pose2::IDENTITY.into(),
            };
            let noise = isam::noise::Gaussian::isotropic(origin.dim(), 0.01)?;
            self.pending.push(Entry { line: 0, factor: Box::new(Prior::new(pose, origin, noise)?) });
            self.seen.insert(pose);
            self.gauge = true;
        }
        Ok(())
    }

    /// Process the pending step, if any, and write its line.
    fn flush(&mut self, online: &mut OnlineRun, out: &mut impl Write, covariance: StreamCovariance) -> Result<(), String> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let entries = std::mem::take(&mut self.pending);
        let pose = entries.iter().flat_map(|e| e.keys().iter().copied()).filter(|k| k.is_pose()).max_by_key(|k| k.index());
        let outcome = online.step(&entries, &self.vertices, Path::new("<stdin>")).map_err(|e| e.to_string())?;
        let solver = online.solver();
        let mut line = serde_json::json!({"step": outcome.stats.step, "seconds": outcome.stats.seconds_total});
        if let Some(pose) = pose {
            line["pose"] = pose.to_string().into();
            let estimate = solver.estimate_of(pose).map_err(|e| e.to_string())?;
            line["estimate"] = estimate.coordinates().into();
            if covariance == StreamCovariance::Last {
                let m = Covariances::of(solver).and_then(|mut c| c.marginal(pose)).map_err(|e| e.to_string())?;
                let rows: Vec<Vec<f64>> = (0..m.nrows()).map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect()).collect();
                line["covariance"] = rows.into();
            }
        }
        if online.association().is_some() {
            let decisions: Vec<serde_json::Value> = outcome
                .decisions
                .iter()
                .map(|&(l, measured, d)| {
                    serde_json::json!({"line": l, "measured": measured.to_string(), "decision": d.name(), "landmark": d.landmark().map(|k| k.to_string())})
                })
                .collect();
            line["associations"] = decisions.into();
        }
        self.steps += 1;
        writeln!(out, "{line}").and_then(|_| out.flush()).map_err(|e| format!("<stdout>: {e}"))
    }
}
