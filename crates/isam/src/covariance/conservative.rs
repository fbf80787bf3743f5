//! Conservative covariance of a newly observed landmark (paper V-C, eq. 18, after Eustice [9]):
//!
//! ```text
//! Σ̃_jj = J̄ diag(Σ_ii, Γ) J̄ᵀ
//! ```
//!
//! with J̄ = [∂l/∂x_i, ∂l/∂z] the Jacobian of the back-projection l = g(x_i, z) of the measurement
//! z from pose x_i, Σ_ii the current pose uncertainty and Γ the measurement noise. Uncertainty
//! never grows as measurements are added (at a fixed linearization point), so Σ̃_jj bounds the
//! exact Σ_jj from above, with equality right after the landmark's first measurement.
//!
//! Back-projections and their Jacobians (right perturbations of the pose in the solver's chart,
//! [`crate::geometry`]):
//! - PosePoint2: l = t + R z, ∂l/∂pose = [R, R·perp(z)] with perp(z) = (−z_y, z_x), ∂l/∂z = R;
//! - RangeBearing2: z = (r cos b, r sin b) then as above, ∂l/∂(b, r) = R [[−r sin b, cos b],
//!   [r cos b, sin b]] (noise order bearing, range);
//! - PosePoint3: l = t + R z, ∂l/∂pose = [R, −R [z]×] (order v, w), ∂l/∂z = R.
//!
//! Bearing-only measurements have no back-projection (the landmark is not determined by one
//! bearing) and are refused.

use crate::error::{Error, Result};
use crate::factors::Measurement;
use crate::geometry::Point2;
use crate::noise::Gaussian;
use crate::values::Variable;
use nalgebra::DMatrix;

/// The conservative estimate Σ̃ of eq. 18 for a landmark back-projected from `pose` (its value,
/// at which the Jacobian is evaluated) with `measurement` and its noise model `noise` (Γ is
/// its covariance); `pose_cov` is the pose's marginal covariance (3 x 3 for Pose2, 6 x 6 for
/// Pose3, tangent order).
pub fn conservative_landmark_covariance(
    pose_cov: &DMatrix<f64>,
    pose: &Variable,
    measurement: &Measurement,
    noise: &Gaussian,
) -> Result<DMatrix<f64>> {
    let (j_pose, j_meas): (DMatrix<f64>, DMatrix<f64>) = match (pose, measurement) {
        (Variable::Pose2(x), Measurement::PosePoint2(z)) => {
            let (_, jt, jp) = x.transform_from_jacobians(z);
            (DMatrix::from_iterator(2, 3, jt.iter().copied()), DMatrix::from_iterator(2, 2, jp.iter().copied()))
        }
        (Variable::Pose2(x), Measurement::RangeBearing2 { bearing, range }) => {
            let (s, c) = bearing.sin_cos();
            let z = Point2::new(range * c, range * s);
            let (_, jt, jp) = x.transform_from_jacobians(&z);
            let dz = nalgebra::Matrix2::new(-range * s, c, range * c, s);
            (DMatrix::from_iterator(2, 3, jt.iter().copied()), DMatrix::from_iterator(2, 2, (jp * dz).iter().copied()))
        }
        (Variable::Pose3(x), Measurement::PosePoint3(z)) => {
            let (_, jt, jp) = x.transform_from_jacobians(z);
            (DMatrix::from_iterator(3, 6, jt.iter().copied()), DMatrix::from_iterator(3, 3, jp.iter().copied()))
        }
        (v, m) => {
            return Err(Error::InvalidInput(format!(
                "no back-projection for a {:?} measurement from a {} (supported: PosePoint2 and RangeBearing2 from Pose2, PosePoint3 from Pose3)",
                m,
                v.kind().name()
            )))
        }
    };
    let dp = j_pose.ncols();
    if pose_cov.nrows() != dp || pose_cov.ncols() != dp {
        return Err(Error::InvalidInput(format!("pose covariance must be {dp} x {dp}, got {} x {}", pose_cov.nrows(), pose_cov.ncols())));
    }
    if noise.dim() != j_meas.ncols() {
        return Err(Error::InvalidInput(format!("measurement noise must have dimension {}, got {}", j_meas.ncols(), noise.dim())));
    }
    let gamma = noise.covariance();
    let s = &j_pose * pose_cov * j_pose.transpose() + &j_meas * gamma * j_meas.transpose();
    Ok((&s + s.transpose()) * 0.5)
}
