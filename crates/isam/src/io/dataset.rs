//! The format-independent dataset: measurements in replay order, optional initial values, the gauge.
//!
//! Every reader produces a [`Dataset`]. Its measurements are in *replay order*: file order when the
//! newest pose id of each entry (the largest pose id among its pose keys) never decreases, otherwise
//! a stable sort by that id ([`Dataset::reordered`] says which). A gauge prior with line 0 comes first
//! unless the file fixes a pose itself (g2o `FIX`): at the first pose mentioned, at its vertex value
//! when the file has vertices, else at the origin as iSAM 1.7 does, with square-root information
//! 100·I. After ordering, every entry must touch at most one variable not yet known (from a vertex
//! or an earlier entry), and a landmark must be seen from a known pose; otherwise reading fails with
//! the line of the first entry that cannot be replayed.

use super::bad_records::{Action, BadRecordReport, BadRecords, Fault};
use super::lexer::parse_error;
use super::Format;
use crate::error::{Error, Result};
use crate::factors::{self, Factor};
use crate::geometry::{Pose2, Pose3};
use crate::key::Key;
use crate::noise::{nearest_positive_definite, unpack_upper, Gaussian};
use super::lexer::check_sqrt_diagonal;
use nalgebra::DMatrix;
use crate::values::{Values, Variable};
use std::collections::HashSet;
use std::ops::Range;
use std::path::PathBuf;

/// One measurement of a dataset, as its factor, with the line it came from.
#[derive(Clone, Debug)]
pub struct Entry {
    /// 1-based source line; 0 for a synthesized entry (the gauge prior).
    pub line: usize,
    /// The measurement's factor ([`factors::Prior`], [`factors::BetweenPose2`], ...).
    pub factor: Box<dyn Factor>,
}

impl Entry {
    /// The variables the measurement touches.
    pub fn keys(&self) -> &[Key] {
        self.factor.keys()
    }
    /// The largest pose id among the measurement's pose keys (the replay sort key).
    pub fn newest_pose(&self) -> Option<u64> {
        self.keys().iter().filter(|k| k.is_pose()).map(|k| k.index()).max()
    }
    /// If exactly one of the measurement's variables is unknown (`lookup` returns `None`) and the
    /// measurement determines it ([`Factor::initial_value`]: between, `b = a ∘ z` or `a = b ∘ z⁻¹`;
    /// landmark, back-projected from the known pose; prior, its value), that variable and its
    /// initial value. Otherwise `None`.
    pub fn initialize(&self, lookup: &dyn Fn(Key) -> Option<Variable>) -> Option<(Key, Variable)> {
        let mut unknown = self.keys().iter().copied().filter(|&k| lookup(k).is_none());
        let key = unknown.next()?;
        if unknown.next().is_some() {
            return None;
        }
        self.factor.initial_value(key, lookup).map(|v| (key, v))
    }
    /// Whether this is a prior (a unary factor: the gauge or a g2o `FIX`).
    pub fn is_prior(&self) -> bool {
        self.keys().len() == 1
    }
}

/// A dataset read from a file: measurements in replay order and the file's initial values.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The file read (`<input>` or the given name for in-memory text).
    pub path: PathBuf,
    /// The format it was read as.
    pub format: Format,
    /// 2 or 3.
    pub dimension: usize,
    /// Measurements in replay order (the gauge prior, if any, first).
    pub entries: Vec<Entry>,
    /// Initial values from VERTEX lines (empty if the file has none).
    pub vertices: Values,
    /// Whether a stable sort by newest pose id was applied to the file order.
    pub reordered: bool,
    /// The records skipped or repaired under the reader's [`BadRecords`] policy (empty by default).
    pub bad_records: BadRecordReport,
}

fn pose_identity(dimension: usize) -> Variable {
    if dimension == 3 {
        Variable::new(Pose3::IDENTITY)
    } else {
        Variable::new(Pose2::IDENTITY)
    }
}

/// The gauge prior a reader adds on the first pose (iSAM 1.7's): at its vertex value if it has one,
/// else at the origin of a `dimension`-D pose, with square-root information 100·I; line 0.
pub fn gauge_entry(pose: Key, vertex: Option<&Variable>, dimension: usize) -> Result<Entry> {
    let value = vertex.cloned().unwrap_or_else(|| pose_identity(dimension));
    let noise = scaled_identity(value.dim(), 100.0)?;
    Ok(Entry { line: 0, factor: Box::new(factors::Prior::new(pose, value, noise)?) })
}

/// Square-root information `scale · I` of dimension `dim`.
pub(crate) fn scaled_identity(dim: usize, scale: f64) -> Result<Gaussian> {
    Gaussian::from_sigmas(&vec![1.0 / scale; dim])
}

impl Dataset {
    /// The factor of every entry, in replay order (for writers: `write_g2o(path, &d.factors(), &values)`).
    pub fn factors(&self) -> Vec<Box<dyn Factor>> {
        self.entries.iter().map(|e| e.factor.clone()).collect()
    }

    /// Entry ranges of the incremental steps: a step starts at each entry that introduces a pose key
    /// never seen in an earlier entry (landmark-only new keys do not start a step); the gauge prior
    /// belongs to step 0 with the first pose.
    pub fn steps(&self) -> Vec<Range<usize>> {
        let mut seen: HashSet<Key> = HashSet::new();
        let mut starts = Vec::new();
        for (i, entry) in self.entries.iter().enumerate() {
            let mut new_pose = false;
            for &key in entry.keys() {
                if seen.insert(key) && key.is_pose() {
                    new_pose = true;
                }
            }
            if i == 0 || new_pose {
                starts.push(i);
            }
        }
        let mut steps = Vec::with_capacity(starts.len());
        for (k, &s) in starts.iter().enumerate() {
            let end = starts.get(k + 1).copied().unwrap_or(self.entries.len());
            steps.push(s..end);
        }
        steps
    }

    /// Initial values for every variable the entries use: the vertex value when the file has one,
    /// otherwise derived while replaying the entries in order by [`Entry::initialize`]
    /// (dead reckoning). An error names the line of a measurement that touches two unknown variables.
    pub fn initial_values(&self) -> Result<Values> {
        let mut values = Values::new();
        let used: HashSet<Key> = self.entries.iter().flat_map(|e| e.keys().iter().copied()).collect();
        for (key, value) in self.vertices.iter() {
            if used.contains(&key) {
                values.insert(key, value.clone())?;
            }
        }
        replay(&self.path, &self.entries, &mut values)?;
        Ok(values)
    }

    /// Initial values by dead reckoning alone: every variable derived while replaying the entries in
    /// order ([`Entry::initialize`]), the file's vertex values ignored.
    pub fn dead_reckoning(&self) -> Result<Values> {
        let mut values = Values::new();
        replay(&self.path, &self.entries, &mut values)?;
        Ok(values)
    }

    /// Number of distinct pose keys the entries use.
    pub fn num_poses(&self) -> usize {
        self.distinct(|k| k.is_pose())
    }

    /// Number of distinct landmark keys the entries use.
    pub fn num_landmarks(&self) -> usize {
        self.distinct(|k| k.is_landmark())
    }

    fn distinct(&self, keep: impl Fn(Key) -> bool) -> usize {
        let set: HashSet<Key> =
            self.entries.iter().flat_map(|e| e.keys().iter().copied()).filter(|k| keep(*k)).collect();
        set.len()
    }

    /// The file stem (`manhattanOlson3500` for `datasets/manhattanOlson3500.txt`).
    pub fn name(&self) -> String {
        self.path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.path.display().to_string())
    }
}

/// Give every variable of `entries` not in `values` its value by replaying them in order
/// ([`Entry::initialize`]); an error names the line of a measurement that touches two unknown
/// variables or does not determine the one it introduces.
fn replay(path: &std::path::Path, entries: &[Entry], values: &mut Values) -> Result<()> {
    for entry in entries {
        if entry.keys().iter().all(|&k| values.contains(k)) {
            continue;
        }
        let lookup = |k: Key| values.get(k).cloned();
        match entry.initialize(&lookup) {
            Some((key, value)) => values.insert(key, value)?,
            None => return Err(replay_error(path, entry)),
        }
    }
    Ok(())
}

fn replay_error(path: &std::path::Path, entry: &Entry) -> Error {
    let keys = entry.keys();
    let message = match keys {
        [pose, landmark] if landmark.is_landmark() => {
            format!(
                "landmark measurement from pose {} (landmark {}) never seen before: the file cannot be replayed incrementally; give VERTEX lines or order the measurements in time",
                pose.index(),
                landmark.index()
            )
        }
        _ => format!(
            "edge between two poses never seen before ({}, {}): the file cannot be replayed incrementally; give VERTEX lines or order the edges in time",
            keys.first().map(|k| k.index()).unwrap_or(0),
            keys.get(1).map(|k| k.index()).unwrap_or(0)
        ),
    };
    parse_error(path, entry.line, message)
}

/// What a format reader hands to [`assemble`]: entries in file order and the vertices.
#[derive(Debug)]
pub(crate) struct Parsed {
    pub format: Format,
    pub dimension: Option<usize>,
    pub entries: Vec<Entry>,
    pub vertices: Values,
    /// Whether the file fixes poses itself (then no gauge prior is added).
    pub has_fix: bool,
    /// What to do with a faulty record.
    pub policy: BadRecords,
    /// What was skipped or repaired.
    pub report: BadRecordReport,
}

impl Parsed {
    pub fn new(format: Format, policy: BadRecords) -> Parsed {
        Parsed {
            format,
            dimension: None,
            entries: Vec::new(),
            vertices: Values::new(),
            has_fix: false,
            policy,
            report: BadRecordReport::default(),
        }
    }

    /// Record the dimension of a record; mixing 2D and 3D records is an error.
    pub fn set_dimension(&mut self, record: &super::lexer::Record<'_>, dimension: usize) -> Result<()> {
        match self.dimension {
            None => {
                self.dimension = Some(dimension);
                Ok(())
            }
            Some(d) if d == dimension => Ok(()),
            Some(d) => Err(record.error(format!(
                "{} is a {dimension}D record but the file has {d}D records before it: 2D and 3D records cannot be mixed",
                record.name
            ))),
        }
    }

    /// Add the factor of the record `record` (a constructor's error is reported at its line).
    pub fn push<F: Factor>(&mut self, record: &super::lexer::Record<'_>, factor: Result<F>) -> Result<()> {
        let factor = factor.map_err(|e| record.wrap(e))?;
        self.entries.push(Entry { line: record.line, factor: Box::new(factor) });
        Ok(())
    }

    /// Under [`BadRecords::Error`] the error `error` of a record with `fault`; otherwise the record
    /// is noted as skipped and `Ok(())` returned.
    fn skip(&mut self, record: &super::lexer::Record<'_>, fault: Fault, error: Error) -> Result<()> {
        if self.policy == BadRecords::Error {
            return Err(error);
        }
        self.report.note(record.line, fault, Action::Skipped, error.to_string());
        Ok(())
    }

    /// Add a vertex value; a duplicate id is an error at the record (or the record is skipped, the
    /// first value kept, under [`BadRecords::Skip`] / [`BadRecords::Repair`]).
    pub fn vertex(&mut self, record: &super::lexer::Record<'_>, key: Key, value: Variable) -> Result<()> {
        if self.vertices.contains(key) {
            let error = record.error(format!("{}: vertex {} is given twice", record.name, key.index()));
            return self.skip(record, Fault::DuplicateVertex, error);
        }
        self.vertices.insert(key, value).map_err(|e| record.wrap(e))
    }

    /// Fields 1 and 2 as two distinct pose keys; `None` for an edge to itself that the policy skips.
    pub fn pose_pair(&mut self, record: &super::lexer::Record<'_>) -> Result<Option<(Key, Key)>> {
        let i = record.id(0)?;
        let j = record.id(1)?;
        if i == j {
            let error = record.error(format!("{}: edge from pose {i} to itself", record.name));
            self.skip(record, Fault::SelfEdge, error)?;
            return Ok(None);
        }
        Ok(Some((Key::pose(i), Key::pose(j))))
    }

    /// The `n` numbers of fields `start..start + n`; `None` when one is not finite and the policy
    /// skips the record (an information matrix with a nan or inf).
    fn information_fields(&mut self, record: &super::lexer::Record<'_>, start: usize, n: usize) -> Result<Option<Vec<f64>>> {
        match record.nums(start, n) {
            Ok(v) => Ok(Some(v)),
            Err(error) => {
                let all_numbers = (start..start + n).all(|i| record.fields.get(i).is_some_and(|t| t.parse::<f64>().is_ok()));
                if !all_numbers {
                    return Err(error);
                }
                self.skip(record, Fault::NonFiniteInformation, error)?;
                Ok(None)
            }
        }
    }

    /// The information matrix Ω of a record from its `n` fields at `start` (`build` arranges them
    /// into the symmetric matrix), checked to be positive definite. Under the policy, a faulty one is
    /// refused, skipped (`None`) or replaced by [`crate::noise::nearest_positive_definite`].
    pub fn information(
        &mut self,
        record: &super::lexer::Record<'_>,
        start: usize,
        n: usize,
        build: impl Fn(&[f64]) -> Result<DMatrix<f64>>,
    ) -> Result<Option<DMatrix<f64>>> {
        let Some(values) = self.information_fields(record, start, n)? else { return Ok(None) };
        let omega = build(&values).map_err(|e| record.wrap(e))?;
        let error = match Gaussian::from_information(&omega) {
            Ok(_) => return Ok(Some(omega)),
            Err(e) => record.wrap(e),
        };
        self.repair(record, error, || nearest_positive_definite(&omega))
    }

    /// The packed upper-triangular square-root information S (`dim` rows) of an iSAM text record
    /// from its fields at `start`, with a positive diagonal. Under the policy, one with a diagonal
    /// entry that is not positive is refused, skipped (`None`) or repaired: S' = chol(Ω'), Ω' the
    /// nearest positive-definite matrix to Ω = SᵀS (for a negative entry Ω itself: only the sign
    /// changes).
    pub fn sqrt_information(&mut self, record: &super::lexer::Record<'_>, dim: usize, start: usize) -> Result<Option<Vec<f64>>> {
        let n = dim * (dim + 1) / 2;
        let Some(s) = self.information_fields(record, start, n)? else { return Ok(None) };
        let error = match check_sqrt_diagonal(record, dim, &s, start) {
            Ok(()) => return Ok(Some(s)),
            Err(e) => e,
        };
        let repaired = self.repair(record, error, || {
            let m = unpack_upper(dim, &s, false)?;
            nearest_positive_definite(&(m.transpose() * m))
        })?;
        let Some(omega) = repaired else { return Ok(None) };
        let root = Gaussian::from_information(&omega).map_err(|e| record.wrap(e))?.sqrt_information();
        Ok(Some((0..dim).flat_map(|i| (i..dim).map(move |j| (i, j))).map(|(i, j)| root[(i, j)]).collect()))
    }

    /// A faulty information matrix (`error` under [`BadRecords::Error`]): skipped, or `repair`ed
    /// and noted (a repair that fails is an error at the record).
    fn repair(
        &mut self,
        record: &super::lexer::Record<'_>,
        error: Error,
        repair: impl FnOnce() -> Result<DMatrix<f64>>,
    ) -> Result<Option<DMatrix<f64>>> {
        match self.policy {
            BadRecords::Error => Err(error),
            BadRecords::Skip => {
                self.report.note(record.line, Fault::NotPositiveDefinite, Action::Skipped, error.to_string());
                Ok(None)
            }
            BadRecords::Repair => {
                let repaired = repair().map_err(|e| record.wrap(e))?;
                self.report.note(record.line, Fault::NotPositiveDefinite, Action::Repaired, error.to_string());
                Ok(Some(repaired))
            }
        }
    }
}

/// Order, add the gauge and validate: the common tail of every reader.
pub(crate) fn assemble(path: PathBuf, parsed: Parsed) -> Result<Dataset> {
    let Parsed { format, dimension, mut entries, vertices, has_fix, report, .. } = parsed;
    let fixes_only = entries.iter().all(Entry::is_prior);
    if entries.is_empty() || fixes_only {
        return Err(parse_error(&path, 0, "no measurements in file"));
    }
    let dimension = dimension.unwrap_or(2);
    let newest = |e: &Entry| e.newest_pose().unwrap_or(0);
    let sorted = entries.windows(2).all(|w| newest(&w[0]) <= newest(&w[1]));
    let reordered = !sorted;
    if reordered {
        entries.sort_by_key(newest); // stable
    }
    if !has_fix {
        let first = entries.iter().flat_map(|e| e.keys().iter().copied()).find(|k| k.is_pose());
        if let Some(key) = first {
            entries.insert(0, gauge_entry(key, vertices.get(key), dimension)?);
        }
    }
    // Validate the replay: every variable gets a value from a vertex or by dead reckoning.
    replay(&path, &entries, &mut vertices.clone())?;
    Ok(Dataset { path, format, dimension, entries, vertices, reordered, bad_records: report })
}
