//! g2o format: vertices with initial values and edges with information matrices Ω (upper triangle,
//! row first).
//!
//! - `VERTEX_SE2 id x y θ`, `VERTEX_XY id x y` (a landmark), `VERTEX_SE3:QUAT id x y z qx qy qz qw`
//!   (quaternion normalized; zero norm is an error), `VERTEX_TRACKXYZ id x y z` (a landmark).
//! - `EDGE_SE2 i j dx dy dθ` + Ω (xx xy xt yy yt tt): g2o's error is exactly that of
//!   [`crate::factors::BetweenPose2`], noise = chol(Ω).
//! - `EDGE_SE2_XY i l x y` + Ω (xx xy yy): [`crate::factors::PosePoint2`], `l` a landmark.
//! - `EDGE_SE3:QUAT i j x y z qx qy qz qw` + 21 entries of Ω in [t; q_xyz] order. g2o's error
//!   (t, q_xyz of z⁻¹ rel) is D e to first order, e our (v, ω) error and D = diag(I₃, ½I₃), so our
//!   information is D Ω D (off-diagonal blocks included).
//! - `EDGE_SE3_TRACKXYZ i l param x y z` + 6: [`crate::factors::PosePoint3`]; the sensor offset
//!   `param` is assumed to be the identity (`PARAMS_SE3OFFSET` lines are ignored).
//! - `FIX id...`: g2o's hard constraint, represented by a stiff prior at the vertex value with
//!   square-root information 10⁶·I (an error if the vertex is unknown). With a `FIX` no gauge prior is
//!   added.
//!
//! Ignored: `PARAMS_SE3OFFSET` lines and `#` comments. Ids share one space in g2o; poses map to
//! `Key::pose(id)`, `VERTEX_XY` / `VERTEX_TRACKXYZ` ids and the second id of landmark edges to
//! `Key::landmark(id)`.

use super::dataset::{scaled_identity, Entry, Parsed};
use super::bad_records::BadRecords;
use super::lexer::{records, unknown_record, Arity, Record};
use super::Format;
use crate::error::Result;
use crate::factors;
use crate::geometry::{Point2, Point3, Pose2, Pose3, Rot3};
use crate::key::Key;
use crate::noise::{unpack_upper, Gaussian};
use crate::values::Variable;
use std::path::Path;

/// The record names read.
pub const RECORDS: &[&str] = &[
    "VERTEX_SE2",
    "VERTEX_XY",
    "EDGE_SE2",
    "EDGE_SE2_XY",
    "VERTEX_SE3:QUAT",
    "EDGE_SE3:QUAT",
    "VERTEX_TRACKXYZ",
    "EDGE_SE3_TRACKXYZ",
    "FIX",
];

/// Record names skipped without reading.
pub const IGNORED: &[&str] = &["PARAMS_SE3OFFSET"];

/// Square-root information of the stiff prior standing for `FIX`.
pub const FIX_SQRT_INFORMATION: f64 = 1e6;

/// Scale of the rotation rows of g2o's SE3 error relative to ours (the D of the module docs).
const QUAT_SCALE: f64 = 0.5;

/// Parse g2o text into entries in file order and vertices.
pub(crate) fn parse(file: &Path, text: &str, policy: BadRecords) -> Result<Parsed> {
    let mut parsed = Parsed::new(Format::G2o, policy);
    let mut fixes: Vec<(usize, usize, u64)> = Vec::new(); // (insert position, line, id)
    for (line, name, tokens) in records(text) {
        if IGNORED.contains(&name) {
            continue;
        }
        let arity = match name {
            "VERTEX_SE2" => Arity::OneOf(&[4]),
            "VERTEX_XY" => Arity::OneOf(&[3]),
            "EDGE_SE2" => Arity::OneOf(&[11]),
            "EDGE_SE2_XY" => Arity::OneOf(&[7]),
            "VERTEX_SE3:QUAT" => Arity::OneOf(&[8]),
            "EDGE_SE3:QUAT" => Arity::OneOf(&[30]),
            "VERTEX_TRACKXYZ" => Arity::OneOf(&[4]),
            "EDGE_SE3_TRACKXYZ" => Arity::OneOf(&[12]),
            "FIX" => Arity::Between(1, 4096),
            _ => {
                let mut known = RECORDS.to_vec();
                known.extend_from_slice(IGNORED);
                return Err(unknown_record(file, line, name, &known));
            }
        };
        let r = Record::read(file, line, name, tokens, arity)?;
        match name {
            "VERTEX_SE2" => {
                parsed.set_dimension(&r, 2)?;
                let v = r.nums(1, 3)?;
                parsed.vertex(&r, Key::pose(r.id(0)?), Variable::new(Pose2::new(v[0], v[1], v[2])))?;
            }
            "VERTEX_XY" => {
                parsed.set_dimension(&r, 2)?;
                let v = r.nums(1, 2)?;
                parsed.vertex(&r, Key::landmark(r.id(0)?), Variable::new(Point2::new(v[0], v[1])))?;
            }
            "VERTEX_SE3:QUAT" => {
                parsed.set_dimension(&r, 3)?;
                let v = r.nums(1, 7)?;
                let pose = pose3(&r, &v)?;
                parsed.vertex(&r, Key::pose(r.id(0)?), Variable::new(pose))?;
            }
            "VERTEX_TRACKXYZ" => {
                parsed.set_dimension(&r, 3)?;
                let v = r.nums(1, 3)?;
                parsed.vertex(&r, Key::landmark(r.id(0)?), Variable::new(Point3::new(v[0], v[1], v[2])))?;
            }
            "EDGE_SE2" => {
                parsed.set_dimension(&r, 2)?;
                let Some((from, to)) = parsed.pose_pair(&r)? else { continue };
                let z = r.nums(2, 3)?;
                let Some(noise) = information(&mut parsed, &r, 3, 5)? else { continue };
                parsed.push(&r, factors::BetweenPose2::new(from, to, Pose2::new(z[0], z[1], z[2]), noise))?;
            }
            "EDGE_SE2_XY" => {
                parsed.set_dimension(&r, 2)?;
                let pose = Key::pose(r.id(0)?);
                let landmark = Key::landmark(r.id(1)?);
                let z = r.nums(2, 2)?;
                let Some(noise) = information(&mut parsed, &r, 2, 4)? else { continue };
                parsed.push(&r, factors::PosePoint2::new(pose, landmark, Point2::new(z[0], z[1]), noise))?;
            }
            "EDGE_SE3:QUAT" => {
                parsed.set_dimension(&r, 3)?;
                let Some((from, to)) = parsed.pose_pair(&r)? else { continue };
                let z = r.nums(2, 7)?;
                let measured = pose3(&r, &z)?;
                let Some(mut omega) = parsed.information(&r, 9, 21, |v| unpack_upper(6, v, true))? else { continue };
                for i in 0..6 {
                    for j in 0..6 {
                        omega[(i, j)] *= scale(i) * scale(j);
                    }
                }
                let noise = Gaussian::from_information(&omega).map_err(|e| r.wrap(e))?;
                parsed.push(&r, factors::BetweenPose3::new(from, to, measured, noise))?;
            }
            "EDGE_SE3_TRACKXYZ" => {
                parsed.set_dimension(&r, 3)?;
                let pose = Key::pose(r.id(0)?);
                let landmark = Key::landmark(r.id(1)?);
                r.id(2)?;
                let z = r.nums(3, 3)?;
                let Some(noise) = information(&mut parsed, &r, 3, 6)? else { continue };
                parsed.push(&r, factors::PosePoint3::new(pose, landmark, Point3::new(z[0], z[1], z[2]), noise))?;
            }
            "FIX" => {
                for i in 0..r.len() {
                    fixes.push((parsed.entries.len(), line, r.id(i)?));
                }
            }
            _ => {}
        }
    }
    for &(position, line, id) in fixes.iter().rev() {
        let key = [Key::pose(id), Key::landmark(id)].into_iter().find(|k| parsed.vertices.contains(*k));
        let Some((key, value)) = key.and_then(|k| parsed.vertices.get(k).map(|v| (k, v.clone()))) else {
            return Err(super::lexer::parse_error(file, line, format!("FIX: vertex {id} is not defined by a VERTEX line")));
        };
        let noise = scaled_identity(value.dim(), FIX_SQRT_INFORMATION)?;
        let prior = factors::Prior::new(key, value, noise).map_err(|e| super::lexer::parse_error(file, line, e.to_string()))?;
        parsed.entries.insert(position, Entry { line, factor: Box::new(prior) });
        parsed.has_fix = true;
    }
    Ok(parsed)
}

/// Row scale of g2o's SE3 error: 1 for translation rows, ½ for quaternion rows.
pub(crate) fn scale(i: usize) -> f64 {
    if i < 3 {
        1.0
    } else {
        QUAT_SCALE
    }
}

/// A Pose3 from `x y z qx qy qz qw`.
fn pose3(r: &Record<'_>, v: &[f64]) -> Result<Pose3> {
    let rotation = Rot3::from_quaternion(v[3], v[4], v[5], v[6])
        .ok_or_else(|| r.error(format!("{}: the quaternion ({}, {}, {}, {}) has zero norm", r.name, v[3], v[4], v[5], v[6])))?;
    Ok(Pose3::new(rotation, Point3::new(v[0], v[1], v[2])))
}

/// Noise from `dim(dim+1)/2` information entries starting at field index `start`; `None` when the
/// record is skipped under the reader's [`BadRecords`] policy (a repaired matrix is used as given).
fn information(parsed: &mut Parsed, r: &Record<'_>, dim: usize, start: usize) -> Result<Option<Gaussian>> {
    let Some(omega) = parsed.information(r, start, dim * (dim + 1) / 2, |v| unpack_upper(dim, v, true))? else { return Ok(None) };
    Gaussian::from_information(&omega).map(Some).map_err(|e| r.wrap(e))
}
