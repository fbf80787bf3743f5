//! TORO format: `VERTEX2 id x y θ`, `EDGE2 i j dx dy dθ` + information in TORO's order
//! (xx xy yy tt xt yt), `VERTEX3 id x y z roll pitch yaw`, `EDGE3 i j x y z roll pitch yaw` + 21
//! information upper-triangle entries in the order x y z roll pitch yaw.
//!
//! 2D: noise = chol(Ω) on the error of [`crate::factors::BetweenPose2`]. 3D (rotation
//! Rz(yaw)Ry(pitch)Rx(roll)): the file's square root S = chol(Ω) is treated as iSAM's
//! square-root information and carried to our tangent at the measurement exactly as for iSAM's
//! `EDGE3` ([`super::isam_text`]). Edges listed new→old are kept as given (the factor handles either
//! direction); the replay sort orders them.

use super::dataset::Parsed;
use super::bad_records::BadRecords;
use super::isam_text::pose3_noise;
use super::lexer::{records, unknown_record, Arity, Record};
use super::Format;
use crate::error::Result;
use crate::factors;
use crate::geometry::{Point3, Pose2, Pose3, Rot3};
use crate::key::Key;
use crate::noise::{unpack_upper, Gaussian};
use crate::values::Variable;
use nalgebra::DMatrix;
use std::path::Path;

/// The record names read.
pub const RECORDS: &[&str] = &["VERTEX2", "EDGE2", "VERTEX3", "EDGE3"];

/// Parse TORO text into entries in file order and vertices.
pub(crate) fn parse(file: &Path, text: &str, policy: BadRecords) -> Result<Parsed> {
    let mut parsed = Parsed::new(Format::Toro, policy);
    for (line, name, tokens) in records(text) {
        let arity = match name {
            "VERTEX2" => Arity::OneOf(&[4]),
            "EDGE2" => Arity::OneOf(&[11]),
            "VERTEX3" => Arity::OneOf(&[7]),
            "EDGE3" => Arity::OneOf(&[29]),
            _ => return Err(unknown_record(file, line, name, RECORDS)),
        };
        let r = Record::read(file, line, name, tokens, arity)?;
        match name {
            "VERTEX2" => {
                parsed.set_dimension(&r, 2)?;
                let v = r.nums(1, 3)?;
                parsed.vertex(&r, Key::pose(r.id(0)?), Variable::new(Pose2::new(v[0], v[1], v[2])))?;
            }
            "VERTEX3" => {
                parsed.set_dimension(&r, 3)?;
                let v = r.nums(1, 6)?;
                parsed.vertex(&r, Key::pose(r.id(0)?), Variable::new(ypr_pose(&v)))?;
            }
            "EDGE2" => {
                parsed.set_dimension(&r, 2)?;
                let Some((from, to)) = parsed.pose_pair(&r)? else { continue };
                let z = r.nums(2, 3)?;
                // xx xy yy tt xt yt
                let arrange = |i: &[f64]| Ok(DMatrix::from_row_slice(3, 3, &[i[0], i[1], i[4], i[1], i[2], i[5], i[4], i[5], i[3]]));
                let Some(omega) = parsed.information(&r, 5, 6, arrange)? else { continue };
                let noise = Gaussian::from_information(&omega).map_err(|e| r.wrap(e))?;
                parsed.push(&r, factors::BetweenPose2::new(from, to, Pose2::new(z[0], z[1], z[2]), noise))?;
            }
            "EDGE3" => {
                parsed.set_dimension(&r, 3)?;
                let Some((from, to)) = parsed.pose_pair(&r)? else { continue };
                let z = r.nums(2, 6)?;
                let measured = ypr_pose(&z);
                let Some(omega) = parsed.information(&r, 8, 21, |v| unpack_upper(6, v, true))? else { continue };
                let s = Gaussian::from_information(&omega).map_err(|e| r.wrap(e))?.sqrt_information();
                let noise = pose3_noise(&s, &measured).map_err(|e| r.wrap(e))?;
                parsed.push(&r, factors::BetweenPose3::new(from, to, measured, noise))?;
            }
            _ => {}
        }
    }
    Ok(parsed)
}

/// A Pose3 from `x y z roll pitch yaw`.
fn ypr_pose(v: &[f64]) -> Pose3 {
    Pose3::new(Rot3::from_ypr(v[5], v[4], v[3]), Point3::new(v[0], v[1], v[2]))
}
