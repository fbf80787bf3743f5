//! Records as they arrive, grouped into steps: what `isam stream` and Python's `isam.Stream` feed
//! their robot's measurements through. A step is complete when a record introduces a pose never
//! seen before (the replay rule of [`crate::io::Dataset::steps`]), when the caller ends it
//! ([`RecordStream::end_step`], an empty line for `isam stream`), and at the end
//! ([`RecordStream::finish`]). The first pose gets iSAM 1.7's gauge prior (its vertex value or the
//! origin, square-root information 100·I) as a step of its own, as when a file is read.

use super::online::OnlineRun;
use crate::association::{AssociationParams, Decision};
use crate::covariance::Covariances;
use crate::error::Result;
use crate::io::{gauge_entry, parse_line_with, BadRecordReport, BadRecords, Entry, Format};
use crate::key::Key;
use crate::solver::Isam;
use crate::values::{Values, Variable};
use nalgebra::DMatrix;
use std::collections::HashSet;
use std::path::PathBuf;

/// What one completed step reports.
#[derive(Clone, Debug)]
pub struct StepReport {
    /// The step number (0-based).
    pub step: usize,
    /// The step's newest pose, if it has one.
    pub pose: Option<Key>,
    /// That pose's estimate after the step.
    pub estimate: Option<Variable>,
    /// That pose's marginal covariance (tangent order), when asked for.
    pub covariance: Option<DMatrix<f64>>,
    /// With association: per landmark measurement, its line, its id in the input and the decision.
    pub decisions: Vec<(usize, Key, Decision)>,
    /// Seconds the step took.
    pub seconds: f64,
}

/// The end of a stream.
#[derive(Debug)]
pub struct StreamEnd {
    /// The solver after the final batch step (if its parameters ask for one).
    pub solver: Isam,
    /// Steps processed.
    pub steps: usize,
    /// Landmarks in the map (with association: those it created and confirmed).
    pub landmarks: usize,
}

/// An online run fed record by record (see the module docs).
#[derive(Debug)]
pub struct RecordStream {
    online: OnlineRun,
    format: Format,
    file: PathBuf,
    covariance: bool,
    pending: Vec<Entry>,
    seen: HashSet<Key>,
    vertices: Values,
    gauge: bool,
    steps: usize,
    policy: BadRecords,
    bad_records: BadRecordReport,
}

impl RecordStream {
    /// A stream of `format` records into `solver`, associating with `associate` if given; `covariance`
    /// asks for the newest pose's marginal in every report.
    pub fn new(solver: Isam, format: Format, associate: Option<AssociationParams>, covariance: bool) -> Result<RecordStream> {
        Ok(RecordStream {
            online: OnlineRun::new(solver, associate, None)?,
            format,
            file: PathBuf::from("<stream>"),
            covariance,
            pending: Vec::new(),
            seen: HashSet::new(),
            vertices: Values::new(),
            gauge: false,
            steps: 0,
            policy: BadRecords::Error,
            bad_records: BadRecordReport::default(),
        })
    }

    /// The same stream with a [`BadRecords`] policy for faulty records (default
    /// [`BadRecords::Error`]: a faulty record is an error of [`RecordStream::push_line`]).
    pub fn with_bad_records(mut self, policy: BadRecords) -> RecordStream {
        self.policy = policy;
        self
    }

    /// The records skipped or repaired so far.
    pub fn bad_records(&self) -> &BadRecordReport {
        &self.bad_records
    }

    /// The solver (its state after the last completed step).
    pub fn solver(&self) -> &Isam {
        self.online.solver()
    }

    /// One line of input (`number`: its 1-based line, for errors and decisions); returns the step
    /// it completed, if any. An empty line ends the pending step.
    pub fn push_line(&mut self, text: &str, number: usize) -> Result<Vec<StepReport>> {
        let mut reports = Vec::new();
        if text.trim().is_empty() {
            reports.extend(self.end_step()?);
            return Ok(reports);
        }
        let (entries, vertices, report) = parse_line_with(text, self.format, &self.file, number, self.policy)?;
        self.bad_records.records.extend(report.records);
        for (k, v) in vertices.iter() {
            if !self.vertices.contains(k) {
                self.vertices.insert(k, v.clone())?;
            }
        }
        for entry in entries {
            self.add_gauge(&entry)?;
            if entry.keys().iter().any(|k| k.is_pose() && !self.seen.contains(k)) {
                reports.extend(self.end_step()?);
            }
            self.seen.extend(entry.keys().iter().copied());
            self.pending.push(entry);
        }
        Ok(reports)
    }

    /// Process the pending records as a step now, if there are any.
    pub fn end_step(&mut self) -> Result<Option<StepReport>> {
        if self.pending.is_empty() {
            return Ok(None);
        }
        let entries = std::mem::take(&mut self.pending);
        let pose = entries.iter().flat_map(|e| e.keys().iter().copied()).filter(|k| k.is_pose()).max_by_key(|k| k.index());
        let outcome = self.online.step(&entries, &self.vertices, &self.file)?;
        let solver = self.online.solver();
        let estimate = pose.map(|p| solver.estimate_of(p)).transpose()?;
        let covariance = match (pose, self.covariance) {
            (Some(p), true) => Some(Covariances::of(solver)?.marginal(p)?),
            _ => None,
        };
        self.steps += 1;
        Ok(Some(StepReport {
            step: outcome.stats.step,
            pose,
            estimate,
            covariance,
            decisions: outcome.decisions,
            seconds: outcome.stats.seconds_total,
        }))
    }

    /// End of the input: the pending step, the association's end (unconfirmed tentative landmarks
    /// dropped) and the solver's finish (the final batch step). Returns the last step's report and
    /// the end.
    pub fn finish(mut self) -> Result<(Option<StepReport>, StreamEnd)> {
        let last = self.end_step()?;
        let steps = self.steps;
        let (mut solver, association) = self.online.finish()?;
        solver.finish()?;
        let landmarks = match &association {
            Some(a) => a.landmarks.len(),
            None => solver.graph().keys().iter().filter(|k| k.is_landmark()).count(),
        };
        Ok((last, StreamEnd { solver, steps, landmarks }))
    }

    /// Before the first record with a pose: the gauge prior on that pose, a step of its own.
    fn add_gauge(&mut self, entry: &Entry) -> Result<()> {
        if self.gauge {
            return Ok(());
        }
        if let Some(&pose) = entry.keys().iter().find(|k| k.is_pose()) {
            // a 6-dimensional measurement is between poses in space
            let dimension = if entry.factor.noise().dim() == 6 { 3 } else { 2 };
            self.pending.push(gauge_entry(pose, self.vertices.get(pose), dimension)?);
            self.seen.insert(pose);
            self.gauge = true;
        }
        Ok(())
    }
}
