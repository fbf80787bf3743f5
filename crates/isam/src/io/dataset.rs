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

use super::lexer::parse_error;
use super::Format;
use crate::error::{Error, Result};
use crate::factors::{self, Factor};
use crate::geometry::{Point2, Point3, Pose2, Pose3};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::{Values, Variable};
use std::collections::HashSet;
use std::ops::Range;
use std::path::PathBuf;

/// One measurement of a dataset.
#[derive(Clone, Debug)]
pub enum DatasetMeasurement {
    /// A prior on one variable (the gauge, or a g2o `FIX`).
    Prior {
        /// The variable.
        key: Key,
        /// The prior value.
        value: Variable,
        /// Noise on the variable's tangent space.
        noise: Gaussian,
    },
    /// A planar relative pose of `to` in the frame of `from`.
    BetweenPose2 {
        /// The older pose.
        from: Key,
        /// The pose measured.
        to: Key,
        /// The relative pose.
        measured: Pose2,
        /// Noise on the error of [`factors::BetweenPose2`].
        noise: Gaussian,
    },
    /// A relative pose in space of `to` in the frame of `from`.
    BetweenPose3 {
        /// The older pose.
        from: Key,
        /// The pose measured.
        to: Key,
        /// The relative pose.
        measured: Pose3,
        /// Noise on the error of [`factors::BetweenPose3`] (tangent v then ω).
        noise: Gaussian,
    },
    /// A landmark's position in the frame of a planar pose.
    PosePoint2 {
        /// The observing pose.
        pose: Key,
        /// The landmark.
        landmark: Key,
        /// The landmark in the robot frame.
        measured: Point2,
        /// Noise on the Cartesian error.
        noise: Gaussian,
    },
    /// A landmark's position in the frame of a pose in space.
    PosePoint3 {
        /// The observing pose.
        pose: Key,
        /// The landmark.
        landmark: Key,
        /// The landmark in the robot frame.
        measured: Point3,
        /// Noise on the Cartesian error.
        noise: Gaussian,
    },
}

impl DatasetMeasurement {
    /// The variables the measurement touches: `[key]`, `[from, to]` or `[pose, landmark]`.
    pub fn keys(&self) -> Vec<Key> {
        match self {
            DatasetMeasurement::Prior { key, .. } => vec![*key],
            DatasetMeasurement::BetweenPose2 { from, to, .. } | DatasetMeasurement::BetweenPose3 { from, to, .. } => {
                vec![*from, *to]
            }
            DatasetMeasurement::PosePoint2 { pose, landmark, .. }
            | DatasetMeasurement::PosePoint3 { pose, landmark, .. } => vec![*pose, *landmark],
        }
    }

    /// The noise model.
    pub fn noise(&self) -> &Gaussian {
        match self {
            DatasetMeasurement::Prior { noise, .. }
            | DatasetMeasurement::BetweenPose2 { noise, .. }
            | DatasetMeasurement::BetweenPose3 { noise, .. }
            | DatasetMeasurement::PosePoint2 { noise, .. }
            | DatasetMeasurement::PosePoint3 { noise, .. } => noise,
        }
    }

    /// The factor of this measurement ([`factors::Prior`], [`factors::BetweenPose2`], ...).
    pub fn to_factor(&self) -> Result<Box<dyn Factor>> {
        Ok(match self {
            DatasetMeasurement::Prior { key, value, noise } => {
                Box::new(factors::Prior::new(*key, value.clone(), noise.clone())?)
            }
            DatasetMeasurement::BetweenPose2 { from, to, measured, noise } => {
                Box::new(factors::BetweenPose2::new(*from, *to, *measured, noise.clone())?)
            }
            DatasetMeasurement::BetweenPose3 { from, to, measured, noise } => {
                Box::new(factors::BetweenPose3::new(*from, *to, *measured, noise.clone())?)
            }
            DatasetMeasurement::PosePoint2 { pose, landmark, measured, noise } => {
                Box::new(factors::PosePoint2::new(*pose, *landmark, *measured, noise.clone())?)
            }
            DatasetMeasurement::PosePoint3 { pose, landmark, measured, noise } => {
                Box::new(factors::PosePoint3::new(*pose, *landmark, *measured, noise.clone())?)
            }
        })
    }

    /// If exactly one of the measurement's variables is unknown (`lookup` returns `None`) and the
    /// measurement determines it, its initial value: between, `b = a ∘ z` (or `a = b ∘ z⁻¹` when only
    /// `b` is known); landmark, `R p + t` of the known pose; prior, its value. Otherwise `None`.
    pub fn initialize(&self, lookup: &dyn Fn(Key) -> Option<Variable>) -> Option<(Key, Variable)> {
        match self {
            DatasetMeasurement::Prior { key, value, .. } => match lookup(*key) {
                None => Some((*key, value.clone())),
                Some(_) => None,
            },
            DatasetMeasurement::BetweenPose2 { from, to, measured, .. } => match (lookup(*from), lookup(*to)) {
                (Some(a), None) => Some((*to, a.get::<Pose2>()?.compose(measured).into())),
                (None, Some(b)) => Some((*from, b.get::<Pose2>()?.compose(&measured.inverse()).into())),
                _ => None,
            },
            DatasetMeasurement::BetweenPose3 { from, to, measured, .. } => match (lookup(*from), lookup(*to)) {
                (Some(a), None) => Some((*to, a.get::<Pose3>()?.compose(measured).into())),
                (None, Some(b)) => Some((*from, b.get::<Pose3>()?.compose(&measured.inverse()).into())),
                _ => None,
            },
            DatasetMeasurement::PosePoint2 { pose, landmark, measured, .. } => match (lookup(*pose), lookup(*landmark)) {
                (Some(a), None) => Some((*landmark, a.get::<Pose2>()?.transform_from(measured).into())),
                _ => None,
            },
            DatasetMeasurement::PosePoint3 { pose, landmark, measured, .. } => match (lookup(*pose), lookup(*landmark)) {
                (Some(a), None) => Some((*landmark, a.get::<Pose3>()?.transform_from(measured).into())),
                _ => None,
            },
        }
    }

    /// The measurement kind: "Prior", "BetweenPose2", "BetweenPose3", "PosePoint2" or "PosePoint3".
    pub fn line_kind(&self) -> &'static str {
        match self {
            DatasetMeasurement::Prior { .. } => "Prior",
            DatasetMeasurement::BetweenPose2 { .. } => "BetweenPose2",
            DatasetMeasurement::BetweenPose3 { .. } => "BetweenPose3",
            DatasetMeasurement::PosePoint2 { .. } => "PosePoint2",
            DatasetMeasurement::PosePoint3 { .. } => "PosePoint3",
        }
    }

    /// The largest pose id among the measurement's pose keys (the replay sort key).
    pub fn newest_pose(&self) -> Option<u64> {
        self.keys().into_iter().filter(|k| k.is_pose()).map(|k| k.index()).max()
    }
}

/// One measurement with the line it came from.
#[derive(Clone, Debug)]
pub struct Entry {
    /// 1-based source line; 0 for a synthesized entry (the gauge prior).
    pub line: usize,
    /// The measurement.
    pub measurement: DatasetMeasurement,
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
}

fn pose_identity(dimension: usize) -> Variable {
    if dimension == 3 {
        Variable::new(Pose3::IDENTITY)
    } else {
        Variable::new(Pose2::IDENTITY)
    }
}

/// Square-root information `scale · I` of dimension `dim`.
pub(crate) fn scaled_identity(dim: usize, scale: f64) -> Result<Gaussian> {
    Gaussian::from_sigmas(&vec![1.0 / scale; dim])
}

impl Dataset {
    /// The factor of every entry, in replay order (for writers: `write_g2o(path, &d.factors()?, &values)`).
    pub fn factors(&self) -> Result<Vec<Box<dyn Factor>>> {
        self.entries.iter().map(|e| e.measurement.to_factor()).collect()
    }

    /// Entry ranges of the incremental steps: a step starts at each entry that introduces a pose key
    /// never seen in an earlier entry (landmark-only new keys do not start a step); the gauge prior
    /// belongs to step 0 with the first pose.
    pub fn steps(&self) -> Vec<Range<usize>> {
        let mut seen: HashSet<Key> = HashSet::new();
        let mut starts = Vec::new();
        for (i, entry) in self.entries.iter().enumerate() {
            let mut new_pose = false;
            for key in entry.measurement.keys() {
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
    /// otherwise derived while replaying the entries in order by [`DatasetMeasurement::initialize`]
    /// (dead reckoning). An error names the line of a measurement that touches two unknown variables.
    pub fn initial_values(&self) -> Result<Values> {
        let mut values = Values::new();
        let used: HashSet<Key> = self.entries.iter().flat_map(|e| e.measurement.keys()).collect();
        for (key, value) in self.vertices.iter() {
            if used.contains(&key) {
                values.insert(key, value.clone())?;
            }
        }
        for entry in &self.entries {
            let m = &entry.measurement;
            let unknown: Vec<Key> = m.keys().into_iter().filter(|k| !values.contains(*k)).collect();
            if unknown.is_empty() {
                continue;
            }
            let lookup = |k: Key| values.get(k).cloned();
            match m.initialize(&lookup) {
                Some((key, value)) if unknown.len() == 1 => values.insert(key, value)?,
                _ => return Err(self.replay_error(entry)),
            }
        }
        Ok(values)
    }

    fn replay_error(&self, entry: &Entry) -> Error {
        replay_error(&self.path, entry)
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
            self.entries.iter().flat_map(|e| e.measurement.keys()).filter(|k| keep(*k)).collect();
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

fn replay_error(path: &std::path::Path, entry: &Entry) -> Error {
    let keys = entry.measurement.keys();
    let message = match &entry.measurement {
        DatasetMeasurement::PosePoint2 { pose, landmark, .. } | DatasetMeasurement::PosePoint3 { pose, landmark, .. } => {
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
}

impl Parsed {
    pub fn new(format: Format) -> Parsed {
        Parsed { format, dimension: None, entries: Vec::new(), vertices: Values::new(), has_fix: false }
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

    /// Add a measurement read at `line`.
    pub fn push(&mut self, line: usize, measurement: DatasetMeasurement) {
        self.entries.push(Entry { line, measurement });
    }

    /// Add a vertex value; a duplicate id is an error at the record.
    pub fn vertex(&mut self, record: &super::lexer::Record<'_>, key: Key, value: Variable) -> Result<()> {
        if self.vertices.contains(key) {
            return Err(record.error(format!("{}: vertex {} is given twice", record.name, key.index())));
        }
        self.vertices.insert(key, value).map_err(|e| record.wrap(e))
    }
}

/// Order, add the gauge and validate: the common tail of every reader.
pub(crate) fn assemble(path: PathBuf, parsed: Parsed) -> Result<Dataset> {
    let Parsed { format, dimension, mut entries, vertices, has_fix } = parsed;
    let fixes_only = entries.iter().all(|e| matches!(e.measurement, DatasetMeasurement::Prior { .. }));
    if entries.is_empty() || fixes_only {
        return Err(parse_error(&path, 0, "no measurements in file"));
    }
    let dimension = dimension.unwrap_or(2);
    let newest = |e: &Entry| e.measurement.newest_pose().unwrap_or(0);
    let sorted = entries.windows(2).all(|w| newest(&w[0]) <= newest(&w[1]));
    let reordered = !sorted;
    if reordered {
        entries.sort_by_key(newest); // stable
    }
    if !has_fix {
        let first = entries.iter().flat_map(|e| e.measurement.keys()).find(|k| k.is_pose());
        if let Some(key) = first {
            let value = vertices.get(key).cloned().unwrap_or_else(|| pose_identity(dimension));
            let noise = scaled_identity(value.dim(), 100.0)?;
            entries.insert(0, Entry { line: 0, measurement: DatasetMeasurement::Prior { key, value, noise } });
        }
    }
    // Validate the replay on keys alone.
    let mut known: HashSet<Key> = vertices.keys().iter().copied().collect();
    for entry in &entries {
        let keys = entry.measurement.keys();
        let unknown: Vec<Key> = keys.iter().copied().filter(|k| !known.contains(k)).collect();
        let ok = match (&entry.measurement, unknown.len()) {
            (_, 0) => true,
            (DatasetMeasurement::Prior { .. }, _) => true,
            (DatasetMeasurement::BetweenPose2 { .. } | DatasetMeasurement::BetweenPose3 { .. }, 1) => true,
            (DatasetMeasurement::PosePoint2 { .. } | DatasetMeasurement::PosePoint3 { .. }, 1) => unknown[0].is_landmark(),
            _ => false,
        };
        if !ok {
            return Err(replay_error(&path, entry));
        }
        known.extend(unknown);
    }
    Ok(Dataset { path, format, dimension, entries, vertices, reordered })
}
