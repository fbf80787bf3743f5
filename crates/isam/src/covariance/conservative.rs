//! Conservative covariance of a newly observed landmark (paper V-C, eq. 18, after Eustice \[9\]):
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
//! The back-projection and its Jacobians come from the factor ([`Factor::back_projection`], right
//! perturbations of the pose in the solver's chart, [`crate::geometry`]), so a user's landmark
//! factor can supply its own. The built-in ones:
//! - PosePoint2: l = t + R z, ∂l/∂pose = [R, R·perp(z)] with perp(z) = (−z_y, z_x), ∂l/∂z = R;
//! - RangeBearing2: z = (r cos b, r sin b) then as above, ∂l/∂(b, r) = R [[−r sin b, cos b],
//!   [r cos b, sin b]] (noise order bearing, range);
//! - PosePoint3: l = t + R z, ∂l/∂pose = \[R, −R \[z\]×\] (order v, w), ∂l/∂z = R.
//!
//! Bearing-only measurements have no back-projection (the landmark is not determined by one
//! bearing) and are refused.

use crate::error::{Error, Result};
use crate::factors::Factor;
use crate::values::Variable;
use nalgebra::DMatrix;

/// The conservative estimate Σ̃ of eq. 18 for the landmark of `factor` (a measurement of a
/// landmark from a pose, [`Factor::back_projection`]) back-projected from `pose` (its value, at
/// which the Jacobian J̄ is evaluated); Γ is the factor's noise covariance and `pose_cov` the pose's
/// marginal covariance (3 x 3 for Pose2, 6 x 6 for Pose3, tangent order).
pub fn conservative_landmark_covariance(pose_cov: &DMatrix<f64>, pose: &Variable, factor: &dyn Factor) -> Result<DMatrix<f64>> {
    let projection = factor.back_projection(pose).ok_or_else(|| {
        Error::InvalidInput(format!(
            "no back-projection for a {} measurement (it is not a measurement of a landmark's position from a pose, or does not determine it, as a bearing does not)",
            factor.name()
        ))
    })??;
    let (j_pose, j_meas) = (&projection.pose_jacobian, &projection.measurement_jacobian);
    let dp = j_pose.ncols();
    if pose_cov.nrows() != dp || pose_cov.ncols() != dp {
        return Err(Error::InvalidInput(format!("pose covariance must be {dp} x {dp}, got {} x {}", pose_cov.nrows(), pose_cov.ncols())));
    }
    let noise = factor.noise();
    if noise.dim() != j_meas.ncols() {
        return Err(Error::InvalidInput(format!("measurement noise must have dimension {}, got {}", j_meas.ncols(), noise.dim())));
    }
    let gamma = noise.covariance();
    let s = j_pose * pose_cov * j_pose.transpose() + j_meas * gamma * j_meas.transpose();
    Ok((&s + s.transpose()) * 0.5)
}
