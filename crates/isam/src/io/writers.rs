//! g2o writer: the inverse of the [`super::g2o`] reader, so that a written file reads back to the same
//! measurements and noise (chi2 identical up to rounding).
//!
//! Vertices first, for every variable in the values: `VERTEX_SE2` / `VERTEX_XY` (2D) or
//! `VERTEX_SE3:QUAT` / `VERTEX_TRACKXYZ` (3D), poses in id order, then landmarks. g2o has one id space,
//! so landmark `l` is written with id `l + (max pose id + 1)`; the reader maps `VERTEX_XY` /
//! `VERTEX_TRACKXYZ` ids and landmark-edge second ids to `Key::landmark(id)`, so our own files read back
//! consistently (landmark indices are shifted by the offset). Then one edge per factor other than a
//! prior, in factor order (a robust factor as its plain factor: g2o has no kernels): `EDGE_SE2` (Ω = SᵀS), `EDGE_SE2_XY`, `EDGE_SE3:QUAT` (Ω_g2o = D⁻¹ SᵀS D⁻¹,
//! D = diag(I₃, ½I₃)) and `EDGE_SE3_TRACKXYZ` (with a `PARAMS_SE3OFFSET 0` identity offset). Priors
//! (the gauge, FIX) are not written: the reader adds a gauge prior again. Numbers use Rust's shortest
//! round-trip formatting, so they read back exactly.

use super::g2o::scale;
use crate::error::{Error, Result};
use crate::factors::{downcast, BetweenPose2, BetweenPose3, Factor, PosePoint2, PosePoint3, Prior};
use crate::geometry::{Point2, Point3, Pose2, Pose3};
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

/// Write a g2o file of `factors` and `values` (see the module docs for the layout): for example
/// a solver's own graph and estimate, `write_g2o(path, isam.graph().factors(), &isam.estimate())`.
/// An error names a variable or factor kind that g2o cannot hold.
pub fn write_g2o(path: &Path, factors: &[Box<dyn Factor>], values: &Values) -> Result<()> {
    let mut text = Vec::new();
    write_g2o_inner(&mut text, factors, values, path)?;
    crate::files::write_atomically(path, text.as_ref())
}

/// Write g2o text to any writer (io errors are reported with the path `<output>`).
pub fn write_g2o_to<W: Write>(writer: &mut W, factors: &[Box<dyn Factor>], values: &Values) -> Result<()> {
    write_g2o_inner(writer, factors, values, Path::new("<output>"))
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
            Err(Error::Key { key: key, message: "g2o output supports only pose (x) and landmark (l) keys".into() })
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

/// The error for a kind g2o has no record for.
fn cannot_hold(what: &str, kind: &str, keys: &[Key]) -> Error {
    Error::InvalidInput(format!(
        "g2o cannot hold the {what} kind '{kind}' (on {keys:?}): g2o files hold Pose2, Point2, Pose3 and Point3 variables and BetweenPose2, PosePoint2, BetweenPose3 and PosePoint3 factors (write a graph file, isam::io::write_graph, for any registered kind)"
    ))
}

fn write_g2o_inner<W: Write>(w: &mut W, factors: &[Box<dyn Factor>], values: &Values, path: &Path) -> Result<()> {
    let io = io_error(path);
    let max_pose = values
        .keys()
        .iter()
        .copied()
        .chain(factors.iter().flat_map(|f| f.keys().iter().copied()))
        .filter(|k| k.is_pose())
        .map(|k| k.index())
        .max();
    let ids = Ids { offset: max_pose.map_or(0, |m| m + 1) };
    let mut keys: Vec<Key> = values.keys().to_vec();
    keys.sort_by_key(|k| (!k.is_pose(), k.index(), k.0));
    // the plain factor of each (g2o has no robust kernels: the kernel is not written)
    let plain: Vec<&dyn Factor> = factors.iter().map(|f| f.inner().unwrap_or(f.as_ref())).collect();
    if plain.iter().any(|f| downcast::<PosePoint3>(*f).is_some()) {
        writeln!(w, "PARAMS_SE3OFFSET 0 0 0 0 0 0 0 1").map_err(&io)?;
    }
    for key in keys {
        let Some(value) = values.get(key) else { continue };
        let tag = if value.is::<Pose2>() {
            "VERTEX_SE2"
        } else if value.is::<Point2>() {
            "VERTEX_XY"
        } else if value.is::<Pose3>() {
            "VERTEX_SE3:QUAT"
        } else if value.is::<Point3>() {
            "VERTEX_TRACKXYZ"
        } else {
            return Err(cannot_hold("variable", value.kind().name(), &[key]));
        };
        let id = ids.id(key)?;
        writeln!(w, "{tag} {id} {}", join(&value.coordinates())).map_err(&io)?;
    }
    for f in plain {
        let (a, b) = match f.keys() {
            [a, b] => (ids.id(*a)?, ids.id(*b)?),
            _ if downcast::<Prior>(f).is_some() => continue,
            keys => return Err(cannot_hold("factor", f.name(), keys)),
        };
        let noise = f.noise();
        if let Some(z) = downcast::<BetweenPose2>(f) {
            let m = z.measured();
            writeln!(w, "EDGE_SE2 {a} {b} {} {}", join(&[m.x(), m.y(), m.theta()]), join(&upper(&noise.information())))
        } else if let Some(z) = downcast::<PosePoint2>(f) {
            let m = z.measured();
            writeln!(w, "EDGE_SE2_XY {a} {b} {} {}", join(&[m.x, m.y]), join(&upper(&noise.information())))
        } else if let Some(z) = downcast::<BetweenPose3>(f) {
            let m = Variable::new(*z.measured()).coordinates();
            writeln!(w, "EDGE_SE3:QUAT {a} {b} {} {}", join(&m), join(&pose3_information(noise)))
        } else if let Some(z) = downcast::<PosePoint3>(f) {
            let m = z.measured();
            writeln!(w, "EDGE_SE3_TRACKXYZ {a} {b} 0 {} {}", join(&[m.x, m.y, m.z]), join(&upper(&noise.information())))
        } else {
            return Err(cannot_hold("factor", f.name(), f.keys()));
        }
        .map_err(&io)?;
    }
    Ok(())
}
