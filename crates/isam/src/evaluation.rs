//! Accuracy against ground truth: absolute trajectory error (ATE) of the poses.
//!
//! ATE RMSE = sqrt(mean_i ||t_i - t_i^gt||²) over the poses present in both, after no alignment (both
//! trajectories are anchored by the same gauge: the first pose at its prior) or, with
//! [`Alignment::FirstPose`], after expressing both in the frame of their first common pose.

use crate::error::{Error, Result};
use crate::values::{Values, Variable};

/// How the two trajectories are brought into one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Alignment {
    /// Compare coordinates as they are.
    None,
    /// Express both in the frame of their first common pose.
    FirstPose,
}

/// Translation and rotation errors of a trajectory against ground truth.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrajectoryError {
    /// Poses compared.
    pub poses: usize,
    /// Root mean square translation error.
    pub translation_rmse: f64,
    /// Largest translation error.
    pub translation_max: f64,
    /// Root mean square rotation error (rad, geodesic).
    pub rotation_rmse: f64,
}

fn planar(v: &Variable) -> Option<crate::geometry::Pose3> {
    use crate::geometry::{Point3, Pose3, Rot3};
    match (v.as_pose2(), v.as_pose3()) {
        (Some(p), _) => Some(Pose3::new(Rot3::from_ypr(p.theta(), 0.0, 0.0), Point3::new(p.x(), p.y(), 0.0))),
        (_, Some(p)) => Some(*p),
        _ => None,
    }
}

/// Compare the poses of `estimate` with those of `ground_truth` (matched by key).
///
/// The two must describe the same trajectory: poses of the same kind (both planar or both in
/// space) and the same pose count; otherwise the error says what differs (an RMSE over a
/// mismatched file would be meaningless).
pub fn trajectory_error(estimate: &Values, ground_truth: &Values, alignment: Alignment) -> Result<TrajectoryError> {
    let poses = |v: &Values| v.iter().filter(|(k, _)| k.is_pose()).map(|(_, x)| x.kind()).collect::<Vec<_>>();
    let (ours, truth) = (poses(estimate), poses(ground_truth));
    if let (Some(a), Some(b)) = (ours.first(), truth.first()) {
        if a != b {
            return Err(Error::InvalidInput(format!("the ground truth has {b} poses, the estimate {a} poses: not the same problem")));
        }
    }
    if ours.len() != truth.len() {
        return Err(Error::InvalidInput(format!(
            "the ground truth has {} poses, the estimate {}: not the same trajectory",
            truth.len(),
            ours.len()
        )));
    }
    let mut pairs = Vec::new();
    for (key, value) in estimate.iter() {
        if !key.is_pose() {
            continue;
        }
        if let (Some(a), Some(b)) = (planar(value), ground_truth.get(key).and_then(planar)) {
            pairs.push((key, a, b));
        }
    }
    pairs.sort_by_key(|p| p.0);
    if pairs.is_empty() {
        return Err(Error::InvalidInput("no pose of the estimate has a ground-truth value".into()));
    }
    let (a0, b0) = (pairs[0].1.clone(), pairs[0].2.clone());
    let (mut sum_t, mut max_t, mut sum_r) = (0.0, 0.0f64, 0.0);
    for (_, a, b) in &pairs {
        let (a, b) = match alignment {
            Alignment::None => (a.clone(), b.clone()),
            Alignment::FirstPose => (a0.between(a), b0.between(b)),
        };
        let dt = (a.translation - b.translation).norm();
        let dr = a.rotation.between(&b.rotation).log().norm();
        sum_t += dt * dt;
        max_t = max_t.max(dt);
        sum_r += dr * dr;
    }
    let n = pairs.len() as f64;
    Ok(TrajectoryError { poses: pairs.len(), translation_rmse: (sum_t / n).sqrt(), translation_max: max_t, rotation_rmse: (sum_r / n).sqrt() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Point3, Pose2, Pose3};
    use crate::key::Key;

    #[test]
    fn a_ground_truth_of_another_size_or_dimension_is_refused() {
        let mut est = Values::new();
        let mut truth = Values::new();
        for i in 0..3u64 {
            est.insert(Key::pose(i), Pose2::new(i as f64, 0.0, 0.0)).unwrap();
            truth.insert(Key::pose(i), Pose2::new(i as f64, 0.1, 0.0)).unwrap();
        }
        let e = trajectory_error(&est, &truth, Alignment::None).unwrap();
        assert_eq!(e.poses, 3);
        assert!((e.translation_rmse - 0.1).abs() < 1e-12);
        let mut short = truth.clone();
        short.insert(Key::pose(7), Pose2::new(0.0, 0.0, 0.0)).unwrap();
        assert!(trajectory_error(&est, &short, Alignment::None).unwrap_err().to_string().contains("4 poses"));
        let mut space = Values::new();
        for i in 0..3u64 {
            space.insert(Key::pose(i), Pose3::new(crate::geometry::Rot3::from_ypr(0.0, 0.0, 0.0), Point3::new(i as f64, 0.0, 0.0))).unwrap();
        }
        assert!(trajectory_error(&est, &space, Alignment::None).unwrap_err().to_string().contains("Pose3"));
    }
}
