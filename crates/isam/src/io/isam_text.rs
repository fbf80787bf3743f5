//! iSAM 1.7 text format (Kaess's datasets): `NAME id1 id2 measurement... sqrtinf...`, measurements only.
//!
//! - `ODOMETRY` / `EDGE2` / `Constraint2 i j x y t` + 6: upper-triangular square-root information
//!   S (row first) of iSAM's error e_isam = (t_rel − t_z, wrap(θ_rel − θ_z)), rel = a⁻¹b. Our
//!   [`crate::factors::BetweenPose2`] error is e = (R_zᵀ(t_rel − t_z), wrap(θ_rel − θ_z)), so
//!   e_isam = A e with A = blockdiag(R(θ_z), 1) and the noise is the QR of S·A (chi2 identical).
//! - `LANDMARK i l x y` + 3: landmark `l` in the frame of pose `i` ([`crate::factors::PosePoint2`],
//!   same error as iSAM, S used as is).
//! - `EDGE3 i j x y z roll pitch yaw` + 21 (or + 0: S = I): rotation Rz(yaw)Ry(pitch)Rx(roll), S in
//!   the order x y z roll pitch yaw. If i > j the measurement is inverted and the ids swapped (S is
//!   not transformed, as iSAM does). S is carried to our tangent (v, ω) at the measurement, see
//!   `pose3_noise` below.
//!
//! Square-root information diagonals must be positive. There are no vertices: initial values come
//! from dead reckoning and a gauge prior at the origin is added on the first pose (iSAM 1.7).

use super::dataset::Parsed;
use super::bad_records::BadRecords;
use super::lexer::{records, unknown_record, Arity, Record};
use super::Format;
use crate::error::Result;
use crate::factors;
use crate::geometry::{Point2, Point3, Pose2, Pose3, Rot3};
use crate::key::Key;
use crate::noise::{unpack_upper, Gaussian};
use nalgebra::{DMatrix, Matrix3};
use std::path::Path;

/// The record names of the format.
pub const RECORDS: &[&str] = &["ODOMETRY", "EDGE2", "Constraint2", "LANDMARK", "EDGE3"];

/// Parse iSAM text into entries in file order.
pub(crate) fn parse(file: &Path, text: &str, policy: BadRecords) -> Result<Parsed> {
    let mut parsed = Parsed::new(Format::Isam, policy);
    for (line, name, tokens) in records(text) {
        match name {
            "ODOMETRY" | "EDGE2" | "Constraint2" => {
                let r = Record::read(file, line, name, tokens, Arity::OneOf(&[11]))?;
                parsed.set_dimension(&r, 2)?;
                let Some((i, j)) = parsed.pose_pair(&r)? else { continue };
                let z = r.nums(2, 3)?;
                let measured = Pose2::new(z[0], z[1], z[2]);
                let Some(s) = parsed.sqrt_information(&r, 3, 5)? else { continue };
                let noise = pose2_noise(&s, &measured).map_err(|e| r.wrap(e))?;
                parsed.push(&r, factors::BetweenPose2::new(i, j, measured, noise))?;
            }
            "LANDMARK" => {
                let r = Record::read(file, line, name, tokens, Arity::OneOf(&[7]))?;
                parsed.set_dimension(&r, 2)?;
                let pose = Key::pose(r.id(0)?);
                let landmark = Key::landmark(r.id(1)?);
                let z = r.nums(2, 2)?;
                let Some(s) = parsed.sqrt_information(&r, 2, 4)? else { continue };
                let noise = Gaussian::from_sqrt_information_upper(2, &s).map_err(|e| r.wrap(e))?;
                parsed.push(&r, factors::PosePoint2::new(pose, landmark, Point2::new(z[0], z[1]), noise))?;
            }
            "EDGE3" => {
                let r = Record::read(file, line, name, tokens, Arity::OneOf(&[8, 29]))?;
                parsed.set_dimension(&r, 3)?;
                let Some((mut i, mut j)) = parsed.pose_pair(&r)? else { continue };
                let z = r.nums(2, 6)?;
                let mut measured = Pose3::new(Rot3::from_ypr(z[5], z[4], z[3]), Point3::new(z[0], z[1], z[2]));
                let s = if r.len() == 29 {
                    let Some(s) = parsed.sqrt_information(&r, 6, 8)? else { continue };
                    unpack_upper(6, &s, false).map_err(|e| r.wrap(e))?
                } else {
                    DMatrix::identity(6, 6)
                };
                if i.index() > j.index() {
                    measured = measured.inverse();
                    std::mem::swap(&mut i, &mut j);
                }
                let noise = pose3_noise(&s, &measured).map_err(|e| r.wrap(e))?;
                parsed.push(&r, factors::BetweenPose3::new(i, j, measured, noise))?;
            }
            _ => return Err(unknown_record(file, line, name, RECORDS)),
        }
    }
    Ok(parsed)
}

/// Noise of an iSAM 2D odometry/loop closure: QR of S·blockdiag(R(θ_z), 1), `upper` the 6 packed
/// entries of S.
pub(crate) fn pose2_noise(upper: &[f64], measured: &Pose2) -> Result<Gaussian> {
    let s = unpack_upper(3, upper, false)?;
    let mut a = DMatrix::<f64>::identity(3, 3);
    let r = measured.rotation.matrix();
    for i in 0..2 {
        for k in 0..2 {
            a[(i, k)] = r[(i, k)];
        }
    }
    Gaussian::from_sqrt_information_any(&(s * a))
}

/// The Jacobian E = d ypr(R_z Exp(ω)) / dω at ω = 0, rows (yaw, pitch, roll).
pub(crate) fn ypr_rate_jacobian(measured: &Rot3) -> Matrix3<f64> {
    let (_, pitch, roll) = measured.ypr();
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    Matrix3::new(0.0, sr / cp, cr / cp, 0.0, cr, -sr, 1.0, sr * sp / cp, cr * sp / cp)
}

/// Noise of a 3D edge whose file square-root information `s` (6x6, order x y z roll pitch yaw) is
/// iSAM's: M = S with its rotation block reversed into iSAM's error order (x y z yaw pitch roll),
/// `M[3..6, 3..6]` rows `[S55 S45 S35; 0 S44 S34; 0 0 S33]` (0-based), `M[0..3, 3..6] = S[0..3, 3..6]`;
/// iSAM's error is e_isam = (t_rel − t_z, ypr(rel) − ypr(z)) ≈ A e with A = [[R_z, 0], [0, E]] for
/// our error e = (R_zᵀ(t_rel − t_z), Log(R_zᵀ R_rel)), E from [`ypr_rate_jacobian`]. The noise is the
/// QR of M·A, so chi2 agrees with iSAM's to first order at the measurement.
pub(crate) fn pose3_noise(s: &DMatrix<f64>, measured: &Pose3) -> Result<Gaussian> {
    let mut m = s.clone();
    m[(3, 3)] = s[(5, 5)];
    m[(3, 4)] = s[(4, 5)];
    m[(3, 5)] = s[(3, 5)];
    m[(4, 3)] = 0.0;
    m[(4, 4)] = s[(4, 4)];
    m[(4, 5)] = s[(3, 4)];
    m[(5, 3)] = 0.0;
    m[(5, 4)] = 0.0;
    m[(5, 5)] = s[(3, 3)];
    let mut a = DMatrix::<f64>::zeros(6, 6);
    let r = measured.rotation.matrix();
    let e = ypr_rate_jacobian(&measured.rotation);
    for i in 0..3 {
        for k in 0..3 {
            a[(i, k)] = r[(i, k)];
            a[(3 + i, 3 + k)] = e[(i, k)];
        }
    }
    Gaussian::from_sqrt_information_any(&(m * a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::LieGroup;

    #[test]
    fn ypr_rate_jacobian_matches_finite_differences() {
        let r = Rot3::from_ypr(0.7, -0.4, 1.1);
        let e = ypr_rate_jacobian(&r);
        let h = 1e-6;
        let (y0, p0, r0) = r.ypr();
        for c in 0..3 {
            let mut w = [0.0; 3];
            w[c] = h;
            let (y, p, rr) = r.retract(&w).ypr();
            let num = [(y - y0) / h, (p - p0) / h, (rr - r0) / h];
            for row in 0..3 {
                assert!((num[row] - e[(row, c)]).abs() < 1e-5, "row {row} col {c}: {} vs {}", num[row], e[(row, c)]);
            }
        }
    }
}
