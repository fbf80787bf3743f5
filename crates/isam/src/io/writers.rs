//! g2o writer: the inverse of the [`super::g2o`] reader, so that a written file reads back to the same
//! measurements and noise (chi2 identical up to rounding).
//!
//! Vertices first, for every variable in the values: `VERTEX_SE2` / `VERTEX_XY` (2D) or
//! `VERTEX_SE3:QUAT` / `VERTEX_TRACKXYZ` (3D), poses in id order, then landmarks. g2o has one id space,
//! so landmark `l` is written with id `l + (max pose id + 1)`; the reader maps `VERTEX_XY` /
//! `VERTEX_TRACKXYZ` ids and landmark-edge second ids to `Key::landmark(id)`, so our own files read back
//! consistently (landmark indices are shifted by the offset). Then one edge per non-prior entry, in
//! entry order: `EDGE_SE2` (Ω = SᵀS), `EDGE_SE2_XY`, `EDGE_SE3:QUAT` (Ω_g2o = D⁻¹ SᵀS D⁻¹,
//! D = diag(I₃, ½I₃)) and `EDGE_SE3_TRACKXYZ` (with a `PARAMS_SE3OFFSET 0` identity offset). Priors
//! (the gauge, FIX) are not written: the reader adds a gauge prior again. Numbers use Rust's shortest
//! round-trip formatting, so they read back exactly.

use super::dataset::{DatasetMeasurement, Entry};
use super::g2o::scale;
use crate::error::{Error, Result};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::{Values, Variable};
use std::fmt;
use std::io::Write;
use std::path::Path;

/// A number in shortest round-trip form (exponent notation for very large or small magnitudes).
pub(crate) struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.0)
    }
}

/// Map an io error of writing to `path`.
pub(crate) fn io_error(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_path_buf(), source }
}

/// Write a g2o file (see the module docs for the layout).
pub fn write_g2o(path: &Path, dataset_entries: &[Entry], values: &Values) -> Result<()> {
    let file = std::fs::File::create(path).map_err(io_error(path))?;
    let mut w = std::io::BufWriter::new(file);
    write_g2o_inner(&mut w, dataset_entries, values, path)?;
    w.flush().map_err(io_error(path))
}

/// Write g2o text to any writer (io errors are reported with the path `<output>`).
pub fn write_g2o_to<W: Write>(writer: &mut W, dataset_entries: &[Entry], values: &Values) -> Result<()> {
    write_g2o_inner(writer, dataset_entries, values, Path::new("<output>"))
}

struct Ids {
    offset: u64,
}

impl Ids {
    fn id(&self, key: Key) -> Result<u64> {
        if key.is_pose() {
            Ok(key.index())
        } else if key.is_landmark() {
            Ok(key.index() + self.offset)
        } else {
            Err(Error::Key { key: key.to_string(), message: "g2o output supports only pose (x) and landmark (l) keys".into() })
        }
    }
}

fn upper(m: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut out = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        for j in i..n {
            out.push(m[(i, j)]);
        }
    }
    out
}

fn join(nums: &[f64]) -> String {
    let parts: Vec<String> = nums.iter().map(|v| Num(*v).to_string()).collect();
    parts.join(" ")
}

fn pose3_information(noise: &Gaussian) -> Vec<f64> {
    let mut omega = noise.information();
    for i in 0..6 {
        for j in 0..6 {
            omega[(i, j)] /= scale(i) * scale(j);
        }
    }
    // symmetric by construction; write the upper triangle
    upper(&omega)
}

fn write_g2o_inner<W: Write>(w: &mut W, entries: &[Entry], values: &Values, path: &Path) -> Result<()> {
    let io = io_error(path);
    let max_pose = values
        .keys()
        .iter()
        .copied()
        .chain(entries.iter().flat_map(|e| e.measurement.keys()))
        .filter(|k| k.is_pose())
        .map(|k| k.index())
        .max();
    let ids = Ids { offset: max_pose.map_or(0, |m| m + 1) };
    let mut keys: Vec<Key> = values.keys().to_vec();
    keys.sort_by_key(|k| (!k.is_pose(), k.index(), k.0));
    let has_point3 = entries.iter().any(|e| matches!(e.measurement, DatasetMeasurement::PosePoint3 { .. }));
    if has_point3 {
        writeln!(w, "PARAMS_SE3OFFSET 0 0 0 0 0 0 0 1").map_err(&io)?;
    }
    for key in keys {
        let id = ids.id(key)?;
        let Some(value) = values.get(key) else { continue };
        match value {
            Variable::Pose2(p) => writeln!(w, "VERTEX_SE2 {id} {}", join(&[p.x(), p.y(), p.theta()])),
            Variable::Point2(p) => writeln!(w, "VERTEX_XY {id} {}", join(&[p.x, p.y])),
            Variable::Pose3(_) => writeln!(w, "VERTEX_SE3:QUAT {id} {}", join(&value.coordinates())),
            Variable::Point3(p) => writeln!(w, "VERTEX_TRACKXYZ {id} {}", join(&[p.x, p.y, p.z])),
        }
        .map_err(&io)?;
    }
    for entry in entries {
        match &entry.measurement {
            DatasetMeasurement::Prior { .. } => {}
            DatasetMeasurement::BetweenPose2 { from, to, measured, noise } => writeln!(
                w,
                "EDGE_SE2 {} {} {} {}",
                ids.id(*from)?,
                ids.id(*to)?,
                join(&[measured.x(), measured.y(), measured.theta()]),
                join(&upper(&noise.information()))
            )
            .map_err(&io)?,
            DatasetMeasurement::PosePoint2 { pose, landmark, measured, noise } => writeln!(
                w,
                "EDGE_SE2_XY {} {} {} {}",
                ids.id(*pose)?,
                ids.id(*landmark)?,
                join(&[measured.x, measured.y]),
                join(&upper(&noise.information()))
            )
            .map_err(&io)?,
            DatasetMeasurement::BetweenPose3 { from, to, measured, noise } => writeln!(
                w,
                "EDGE_SE3:QUAT {} {} {} {}",
                ids.id(*from)?,
                ids.id(*to)?,
                join(&Variable::Pose3(*measured).coordinates()),
                join(&pose3_information(noise))
            )
            .map_err(&io)?,
            DatasetMeasurement::PosePoint3 { pose, landmark, measured, noise } => writeln!(
                w,
                "EDGE_SE3_TRACKXYZ {} {} 0 {} {}",
                ids.id(*pose)?,
                ids.id(*landmark)?,
                join(&[measured.x, measured.y, measured.z]),
                join(&upper(&noise.information()))
            )
            .map_err(&io)?,
        }
    }
    Ok(())
}
