//! Saved state of the incremental solver: [`Isam::save`] / [`Isam::load`].
//!
//! A checkpoint holds the complete solver: the variables (key, kind, linearization point), the
//! factors (built-in kinds only: kind, keys, measurement, square-root information, robust kernel,
//! handle), δ, the block rows of R and d with the accumulated residual, the ordering, the parameters,
//! the step counter, the pending counts, the column norms and the counters. Every float is stored so
//! that it reads back bit for bit, so a run saved at step k and continued is identical to an
//! uninterrupted run.
//!
//! Format: the line [`CHECKPOINT_MAGIC`], the line `version N` ([`CHECKPOINT_VERSION`]), then one
//! JSON document. Files are written atomically: to `PATH.tmp` in the same directory, flushed to disk
//! (fsync), renamed over `PATH`, and the directory fsynced, so a crash at any moment leaves either the
//! previous checkpoint or the new one, never a partial file. Loading validates every size and index,
//! so a damaged or foreign file is an error, never a panic.

use super::removal::{FactorId, PendingRemovals};
use super::Isam;
use crate::error::{Error, Result};
use crate::factors::{self, Factor, Measurement, RobustKernel};
use crate::geometry::{Point2, Point3, Pose2, Pose3, Rot2, Rot3};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::ordering::Ordering;
use crate::solver::params::IsamParams;
use crate::solver::system::FactorGraph;
use crate::sparse::givens::Workspace;
use crate::sparse::{BlockRow, SqrtInformation};
use crate::values::{Variable, VariableKind};
use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The first line of every checkpoint file.
pub const CHECKPOINT_MAGIC: &str = "ISAM-RS CHECKPOINT";
/// The format version written (and the only one read).
pub const CHECKPOINT_VERSION: u32 = 1;

#[derive(serde::Serialize, serde::Deserialize)]
struct SavedValue {
    kind: VariableKind,
    /// Pose2: x y cos sin; Point2: x y; Pose3: rotation matrix row-major (9) then x y z; Point3: x y z.
    coords: Vec<f64>,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct SavedVariable {
    key: u64,
    value: SavedValue,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct SavedFactor {
    id: u64,
    /// "Prior", "BetweenPose2", "BetweenPose3", "PosePoint2", "PosePoint3", "RangeBearing2", "Bearing2".
    kind: String,
    keys: Vec<u64>,
    /// The measurement's numbers (a prior's value in `prior`).
    measurement: Vec<f64>,
    prior: Option<SavedValue>,
    /// Row-major upper-triangular square-root information.
    sqrt_information: Vec<f64>,
    robust: Option<RobustKernel>,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct SavedState {
    params: IsamParams,
    variables: Vec<SavedVariable>,
    factors: Vec<SavedFactor>,
    delta: Vec<f64>,
    rows: Vec<BlockRow>,
    residual_squared: f64,
    order: Vec<usize>,
    pending_variables: usize,
    pending_factors: usize,
    step: usize,
    solved: bool,
    /// Positions whose δ is current (absent in files written before it existed: derived from
    /// `solved`).
    #[serde(default)]
    solved_positions: Option<usize>,
    /// Absent in files written before it existed: 0.
    #[serde(default)]
    partial_solves: usize,
    total_rotations: usize,
    batch_steps: usize,
    column_norms_squared: Vec<f64>,
    next_factor_id: u64,
    pending_removals: PendingRemovals,
    needs_batch: bool,
}

fn encode_value(v: &Variable) -> SavedValue {
    let coords = match v {
        Variable::Pose2(p) => vec![p.x(), p.y(), p.rotation.cos(), p.rotation.sin()],
        Variable::Point2(p) => vec![p.x, p.y],
        Variable::Pose3(p) => {
            let m = p.rotation.matrix();
            let mut c: Vec<f64> = (0..9).map(|i| m[(i / 3, i % 3)]).collect();
            c.extend_from_slice(&[p.translation.x, p.translation.y, p.translation.z]);
            c
        }
        Variable::Point3(p) => vec![p.x, p.y, p.z],
    };
    SavedValue { kind: v.kind(), coords }
}

fn bad(what: impl Into<String>) -> Error {
    Error::InvalidInput(format!("checkpoint: {}", what.into()))
}

fn need(what: &str, coords: &[f64], n: usize) -> Result<()> {
    if coords.len() != n {
        return Err(bad(format!("{what} needs {n} numbers, got {}", coords.len())));
    }
    if coords.iter().any(|c| !c.is_finite()) {
        return Err(bad(format!("{what} has a non-finite number")));
    }
    Ok(())
}

fn rot3(c: &[f64]) -> Result<Rot3> {
    let m = Matrix3::from_row_slice(&c[..9]);
    if ((m.transpose() * m) - Matrix3::identity()).abs().max() > 1e-6 {
        return Err(bad("a rotation matrix is not orthonormal"));
    }
    Ok(Rot3::from_matrix_unchecked(m))
}

fn rot2(c: f64, s: f64) -> Result<Rot2> {
    if ((c * c + s * s) - 1.0).abs() > 1e-6 {
        return Err(bad("a planar rotation is not a unit (cos, sin) pair"));
    }
    Ok(Rot2::from_cos_sin_unchecked(c, s))
}

fn decode_value(v: &SavedValue) -> Result<Variable> {
    let c = &v.coords;
    Ok(match v.kind {
        VariableKind::Pose2 => {
            need("a Pose2", c, 4)?;
            Variable::Pose2(Pose2::from_parts(rot2(c[2], c[3])?, Vector2::new(c[0], c[1])))
        }
        VariableKind::Point2 => {
            need("a Point2", c, 2)?;
            Variable::Point2(Point2::new(c[0], c[1]))
        }
        VariableKind::Pose3 => {
            need("a Pose3", c, 12)?;
            Variable::Pose3(Pose3::new(rot3(c)?, Point3::new(c[9], c[10], c[11])))
        }
        VariableKind::Point3 => {
            need("a Point3", c, 3)?;
            Variable::Point3(Point3::new(c[0], c[1], c[2]))
        }
    })
}

/// The built-in factor name of each measurement kind.
fn builtin_name(m: &Measurement) -> &'static str {
    match m {
        Measurement::Prior(_) => "Prior",
        Measurement::BetweenPose2(_) => "BetweenPose2",
        Measurement::BetweenPose3(_) => "BetweenPose3",
        Measurement::PosePoint2(_) => "PosePoint2",
        Measurement::PosePoint3(_) => "PosePoint3",
        Measurement::RangeBearing2 { .. } => "RangeBearing2",
        Measurement::Bearing2(_) => "Bearing2",
    }
}

fn encode_factor(index: usize, id: FactorId, factor: &dyn Factor) -> Result<SavedFactor> {
    let user = || {
        Error::InvalidInput(format!(
            "cannot save factor {index} ({id}) '{}' on {:?}: it is a user-defined factor type; checkpoints hold the built-in factors only (Prior, BetweenPose2, BetweenPose3, PosePoint2, PosePoint3, RangeBearing2, Bearing2, optionally Robust)",
            factor.name(),
            factor.keys()
        ))
    };
    let m = factor.measurement().ok_or_else(user)?;
    let kind = builtin_name(&m);
    if factor.name() != kind {
        return Err(user());
    }
    let (measurement, prior) = match &m {
        Measurement::Prior(v) => (Vec::new(), Some(encode_value(v))),
        Measurement::BetweenPose2(p) => (encode_value(&Variable::Pose2(*p)).coords, None),
        Measurement::BetweenPose3(p) => (encode_value(&Variable::Pose3(*p)).coords, None),
        Measurement::PosePoint2(p) => (vec![p.x, p.y], None),
        Measurement::PosePoint3(p) => (vec![p.x, p.y, p.z], None),
        Measurement::RangeBearing2 { bearing, range } => (vec![*bearing, *range], None),
        Measurement::Bearing2(b) => (vec![*b], None),
    };
    Ok(SavedFactor {
        id: id.0,
        kind: kind.to_string(),
        keys: factor.keys().iter().map(|k| k.0).collect(),
        measurement,
        prior,
        sqrt_information: factor.noise().sqrt_information_row_major().to_vec(),
        robust: factor.robust_kernel(),
    })
}

fn decode_factor(i: usize, f: &SavedFactor) -> Result<Box<dyn Factor>> {
    let ctx = |e: Error| bad(format!("factor {i} ({}): {e}", f.kind));
    let keys: Vec<Key> = f.keys.iter().map(|&k| Key(k)).collect();
    let n = (f.sqrt_information.len() as f64).sqrt() as usize;
    if n == 0 || n * n != f.sqrt_information.len() {
        return Err(bad(format!("factor {i}: square-root information of {} entries is not square", f.sqrt_information.len())));
    }
    let noise = Gaussian::from_sqrt_information(&DMatrix::from_row_slice(n, n, &f.sqrt_information)).map_err(ctx)?;
    let arity = if f.kind == "Prior" { 1 } else { 2 };
    if keys.len() != arity {
        return Err(bad(format!("factor {i} ({}) needs {arity} keys, got {}", f.kind, keys.len())));
    }
    let z = &f.measurement;
    let factor: Box<dyn Factor> = match f.kind.as_str() {
        "Prior" => {
            let v = f.prior.as_ref().ok_or_else(|| bad(format!("factor {i}: a Prior without its value")))?;
            Box::new(factors::Prior::new(keys[0], decode_value(v)?, noise).map_err(ctx)?)
        }
        "BetweenPose2" => {
            let p = decode_value(&SavedValue { kind: VariableKind::Pose2, coords: z.clone() })?;
            let Variable::Pose2(p) = p else { return Err(bad("unreachable")) };
            Box::new(factors::BetweenPose2::new(keys[0], keys[1], p, noise).map_err(ctx)?)
        }
        "BetweenPose3" => {
            let p = decode_value(&SavedValue { kind: VariableKind::Pose3, coords: z.clone() })?;
            let Variable::Pose3(p) = p else { return Err(bad("unreachable")) };
            Box::new(factors::BetweenPose3::new(keys[0], keys[1], p, noise).map_err(ctx)?)
        }
        "PosePoint2" => {
            need("a PosePoint2 measurement", z, 2)?;
            Box::new(factors::PosePoint2::new(keys[0], keys[1], Point2::new(z[0], z[1]), noise).map_err(ctx)?)
        }
        "PosePoint3" => {
            need("a PosePoint3 measurement", z, 3)?;
            Box::new(factors::PosePoint3::new(keys[0], keys[1], Vector3::new(z[0], z[1], z[2]), noise).map_err(ctx)?)
        }
        "RangeBearing2" => {
            need("a RangeBearing2 measurement", z, 2)?;
            Box::new(factors::RangeBearing2::new(keys[0], keys[1], z[0], z[1], noise).map_err(ctx)?)
        }
        "Bearing2" => {
            need("a Bearing2 measurement", z, 1)?;
            Box::new(factors::Bearing2::new(keys[0], keys[1], z[0], noise).map_err(ctx)?)
        }
        other => return Err(bad(format!("factor {i}: unknown factor kind '{other}'"))),
    };
    Ok(match f.robust {
        Some(kernel) => Box::new(factors::Robust::new(factor, kernel).map_err(ctx)?),
        None => factor,
    })
}

/// `PATH.tmp`, in the same directory as `PATH`.
fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Write `bytes` to `path` atomically: temporary file, fsync, rename, fsync of the directory.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| Error::Io { path: p, source }
    };
    let tmp = temporary_path(path);
    {
        let mut file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        file.write_all(bytes).map_err(io(&tmp))?;
        file.sync_all().map_err(io(&tmp))?;
    }
    std::fs::rename(&tmp, path).map_err(io(path))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // Make the rename durable. Opening a directory for fsync is not possible on every platform.
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

impl Isam {
    /// The complete solver state as checkpoint bytes (the content [`Isam::save`] writes). An error
    /// names a user-defined factor, which cannot be saved.
    pub fn to_checkpoint_bytes(&self) -> Result<Vec<u8>> {
        let variables = (0..self.graph.num_variables())
            .map(|v| SavedVariable { key: self.graph.key(v).0, value: encode_value(&self.linpoint[v]) })
            .collect();
        let factors = (0..self.graph.num_factors())
            .map(|f| encode_factor(f, self.factor_ids[f], self.graph.factor(f)))
            .collect::<Result<Vec<_>>>()?;
        let state = SavedState {
            params: self.params.clone(),
            variables,
            factors,
            delta: self.delta.clone(),
            rows: self.r.rows().to_vec(),
            residual_squared: self.r.residual_squared(),
            order: self.ordering.order.clone(),
            pending_variables: self.pending_variables,
            pending_factors: self.pending_factors,
            step: self.step,
            solved: self.solved,
            solved_positions: Some(self.solved_positions),
            partial_solves: self.partial_solves,
            total_rotations: self.total_rotations,
            batch_steps: self.batch_steps,
            column_norms_squared: self.column_norms_squared.clone(),
            next_factor_id: self.next_factor_id,
            pending_removals: self.pending_removals.clone(),
            needs_batch: self.needs_batch,
        };
        let mut out = format!("{CHECKPOINT_MAGIC}\nversion {CHECKPOINT_VERSION}\n").into_bytes();
        serde_json::to_writer(&mut out, &state).map_err(|e| Error::InvalidInput(format!("checkpoint: cannot encode: {e}")))?;
        out.push(b'\n');
        Ok(out)
    }

    /// Save the complete solver to `path`, atomically (see the module docs of `checkpoint`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let bytes = self.to_checkpoint_bytes()?;
        write_atomically(path.as_ref(), &bytes)
    }

    /// Load a solver saved by [`Isam::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Isam> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        Isam::from_checkpoint_bytes(&bytes).map_err(|e| match e {
            Error::InvalidInput(m) => Error::Parse { file: path.to_path_buf(), line: 0, message: m },
            other => other,
        })
    }

    /// A solver from checkpoint bytes ([`Isam::to_checkpoint_bytes`]); every size and index is
    /// validated.
    pub fn from_checkpoint_bytes(bytes: &[u8]) -> Result<Isam> {
        let mut lines = bytes.splitn(3, |&b| b == b'\n');
        let magic = lines.next().unwrap_or_default();
        if magic != CHECKPOINT_MAGIC.as_bytes() {
            return Err(bad(format!("not a checkpoint file (the first line is not '{CHECKPOINT_MAGIC}')")));
        }
        let version = lines.next().unwrap_or_default();
        let version = std::str::from_utf8(version)
            .ok()
            .and_then(|v| v.strip_prefix("version "))
            .and_then(|v| v.trim().parse::<u32>().ok())
            .ok_or_else(|| bad("the second line is not 'version N'"))?;
        if version != CHECKPOINT_VERSION {
            return Err(bad(format!("format version {version} is not supported (this build reads version {CHECKPOINT_VERSION})")));
        }
        let body = lines.next().unwrap_or_default();
        let state: SavedState = serde_json::from_slice(body)
            .map_err(|e| bad(format!("damaged or truncated content: {e}")))?;
        Isam::from_state(state)
    }

    fn from_state(s: SavedState) -> Result<Isam> {
        s.params.validate()?;
        let mut graph = FactorGraph::new();
        let mut linpoint = Vec::with_capacity(s.variables.len());
        for v in &s.variables {
            let value = decode_value(&v.value)?;
            graph.add_variable(Key(v.key), value.kind()).map_err(|e| bad(e.to_string()))?;
            linpoint.push(value);
        }
        let mut factor_ids = Vec::with_capacity(s.factors.len());
        for (i, f) in s.factors.iter().enumerate() {
            if f.id >= s.next_factor_id || factor_ids.last().is_some_and(|&FactorId(last)| last >= f.id) {
                return Err(bad(format!("factor {i}: handle {} out of order", f.id)));
            }
            let factor = decode_factor(i, f)?;
            // The factor must evaluate on the saved values (kinds match), as `Isam::add_factor` checks.
            {
                let vars: Vec<&Variable> = factor
                    .keys()
                    .iter()
                    .map(|&k| graph.index_of(k).map(|v| &linpoint[v]).ok_or_else(|| bad(format!("factor {i}: variable {k} is not in the checkpoint"))))
                    .collect::<Result<_>>()?;
                // (a numerical failure at the saved point, e.g. a landmark on its pose, is not damage)
                if let Err(e @ Error::InvalidInput(_)) = factor.error(&vars, None) {
                    return Err(bad(format!("factor {i}: {e}")));
                }
            }
            graph.add_factor(factor).map_err(|e| bad(format!("factor {i}: {e}")))?;
            factor_ids.push(FactorId(f.id));
        }
        let n_vars = graph.num_variables();
        if s.pending_variables > n_vars || s.pending_factors > graph.num_factors() {
            return Err(bad("pending counts exceed the problem"));
        }
        // Factors already in R may only use variables already in R.
        for f in 0..s.pending_factors {
            if graph.factor_variables(f).iter().any(|&v| v >= s.pending_variables) {
                return Err(bad(format!("factor {f} is in R but uses a variable that is not")));
            }
        }
        if s.rows.len() != s.pending_variables || s.order.len() != s.rows.len() {
            return Err(bad(format!(
                "R has {} block rows and the ordering {} entries, but {} variables are in R",
                s.rows.len(),
                s.order.len(),
                s.pending_variables
            )));
        }
        let ordering = Ordering::from_order(s.order).map_err(|e| bad(e.to_string()))?;
        let dims: Vec<usize> = ordering.order.iter().map(|&v| graph.kind(v).dim()).collect();
        for (k, row) in s.rows.iter().enumerate() {
            if !row.fits(k, &dims) {
                return Err(bad(format!("block row {k} of R does not match the variables")));
            }
            if row.values.iter().chain(&row.rhs).any(|v| !v.is_finite()) {
                return Err(bad(format!("block row {k} of R has a non-finite entry")));
            }
        }
        let mut r = SqrtInformation::from_checked_rows(s.rows);
        r.add_residual(s.residual_squared);
        if s.delta.len() != r.dim() || s.column_norms_squared.len() != r.dim() {
            return Err(bad("δ or the column norms do not match the dimension of R"));
        }
        if s.delta.iter().chain(&s.column_norms_squared).any(|v| !v.is_finite()) || !s.residual_squared.is_finite() {
            return Err(bad("δ, the column norms or the residual have a non-finite entry"));
        }
        for &FactorId(id) in &s.pending_removals.factors {
            if !factor_ids.contains(&FactorId(id)) {
                return Err(bad(format!("factor #{id} queued for removal is not a factor")));
            }
        }
        for &key in &s.pending_removals.variables {
            if graph.index_of(key).is_none() {
                return Err(bad(format!("variable {key} queued for removal is not a variable")));
            }
        }
        let solved_positions = match s.solved_positions {
            Some(p) if p <= r.len() => p,
            Some(p) => return Err(bad(format!("{p} solved positions, but R has {} block rows", r.len()))),
            None if s.solved => r.len(),
            None => 0,
        };
        // Variables of the graph outside R are pending: they may not appear in the ordering.
        Ok(Isam {
            pending_linearizations: Vec::new(),
            params: s.params,
            graph,
            linpoint,
            delta: s.delta,
            r,
            ordering,
            workspace: Workspace::default(),
            pending_variables: s.pending_variables,
            pending_factors: s.pending_factors,
            step: s.step,
            solved: s.solved,
            solved_positions,
            partial_solves: s.partial_solves,
            total_rotations: s.total_rotations,
            batch_steps: s.batch_steps,
            column_norms_squared: s.column_norms_squared,
            scratch: Vec::new(),
            factor_ids,
            next_factor_id: s.next_factor_id,
            pending_removals: s.pending_removals,
            needs_batch: s.needs_batch,
        })
    }
}
