//! Landmark measurements from a pose: Cartesian (2D and 3D), range-bearing and bearing-only (2D).
//!
//! With q = R_aᵀ (l - t_a) the landmark in the robot frame:
//!   Cartesian: e = q - z,  J_a = [-I, -perp(q)] (2D) or [-I, [q]×] (3D),  J_l = R_aᵀ.
//!   Bearing:   e = wrap(atan2(q_y, q_x) - z_b),  d/dq = (-q_y, q_x) / |q|².
//!   Range:     e = |q| - z_r,  d/dq = qᵀ / |q|.

use super::{check_noise_dim, put, record_keys, record_numbers, typed, BackProjection, Factor, MeasurementRecord, SaveFactor};
use nalgebra::DMatrix;
use crate::error::{Error, Result};
use crate::geometry::{wrap_angle, Point2, Point3, Pose2};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::Variable;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, SMatrix, Vector3};

fn pose2_point2<'a>(name: &str, v: &[&'a Variable]) -> Result<(&'a Pose2, &'a Point2)> {
    Ok((typed::<Pose2>(name, 0, v)?, typed::<Point2>(name, 1, v)?))
}

/// Landmark position q and its Jacobians (w.r.t. pose, landmark) in the frame of a planar pose.
fn local_point2(a: &Pose2, l: &Point2) -> (Point2, Matrix2x3<f64>, Matrix2<f64>) {
    let rt = a.rotation.matrix().transpose();
    let q = rt * (l - a.translation);
    let ja = Matrix2x3::new(-1.0, 0.0, q.y, 0.0, -1.0, -q.x);
    (q, ja, rt.into_owned())
}

macro_rules! factor_common {
    () => {
        fn keys(&self) -> &[Key] {
            &self.keys
        }
        fn noise(&self) -> &Gaussian {
            &self.noise
        }
        fn name(&self) -> &str {
            Self::KIND
        }
        fn is_relative(&self) -> bool {
            true
        }
    };
}

/// The [`SaveFactor`] of a two-key landmark factor: its kind name, its measurement's numbers, and
/// the constructor that takes them back.
macro_rules! save_landmark_factor {
    ($t:ident, $n:literal, |$f:ident| $numbers:expr, |$keys:ident, $z:ident, $noise:ident| $make:expr) => {
        impl SaveFactor for $t {
            const KIND: &'static str = stringify!($t);
            fn measurement(&self) -> MeasurementRecord {
                let $f = self;
                MeasurementRecord { numbers: $numbers, value: None }
            }
            fn from_measurement($keys: &[Key], m: &MeasurementRecord, $noise: Gaussian) -> Result<Self> {
                record_keys(Self::KIND, $keys, 2)?;
                let $z = record_numbers(Self::KIND, m, $n)?;
                $make
            }
        }
    };
}

save_landmark_factor!(PosePoint2, 2, |f| vec![f.measured.x, f.measured.y], |keys, z, noise| PosePoint2::new(
    keys[0],
    keys[1],
    Point2::new(z[0], z[1]),
    noise
));
save_landmark_factor!(PosePoint3, 3, |f| vec![f.measured.x, f.measured.y, f.measured.z], |keys, z, noise| {
    PosePoint3::new(keys[0], keys[1], Point3::new(z[0], z[1], z[2]), noise)
});
save_landmark_factor!(RangeBearing2, 2, |f| vec![f.bearing, f.range], |keys, z, noise| RangeBearing2::new(
    keys[0], keys[1], z[0], z[1], noise
));
save_landmark_factor!(Bearing2, 1, |f| vec![f.bearing], |keys, z, noise| Bearing2::new(keys[0], keys[1], z[0], noise));

/// The Cartesian position of landmark `l` measured in the frame of planar pose `a` (iSAM's LANDMARK).
#[derive(Clone, Debug)]
pub struct PosePoint2 {
    keys: [Key; 2],
    measured: Point2,
    noise: Gaussian,
}

impl PosePoint2 {
    /// A measurement `measured` = landmark in the robot frame, with 2-dimensional noise.
    pub fn new(pose: Key, landmark: Key, measured: Point2, noise: Gaussian) -> Result<PosePoint2> {
        check_noise_dim("PosePoint2", &noise, 2)?;
        Ok(PosePoint2 { keys: [pose, landmark], measured, noise })
    }
    /// The measured position in the robot frame.
    pub fn measured(&self) -> &Point2 {
        &self.measured
    }
}

impl Factor for PosePoint2 {
    factor_common!();
    /// l = R_a z + t_a: J̄ = [∂l/∂a, R_a].
    fn back_projection(&self, pose: &Variable) -> Option<Result<BackProjection>> {
        Some(typed::<Pose2>(Self::KIND, 0, &[pose]).map(|x| {
            let (l, jt, jp) = x.transform_from_jacobians(&self.measured);
            BackProjection {
                landmark: l.into(),
                pose_jacobian: DMatrix::from_iterator(2, 3, jt.iter().copied()),
                measurement_jacobian: DMatrix::from_iterator(2, 2, jp.iter().copied()),
            }
        }))
    }
    fn error(&self, v: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let (a, l) = pose2_point2(Self::KIND, v)?;
        let (q, ja, jl) = local_point2(a, l);
        if let Some(j) = jacobians {
            put(&mut j[0], &ja);
            put(&mut j[1], &jl);
        }
        Ok(vec![q.x - self.measured.x, q.y - self.measured.y])
    }
}

/// The Cartesian position of landmark `l` measured in the frame of pose `a`, in space.
#[derive(Clone, Debug)]
pub struct PosePoint3 {
    keys: [Key; 2],
    measured: Point3,
    noise: Gaussian,
}

impl PosePoint3 {
    /// A measurement `measured` = landmark in the robot frame, with 3-dimensional noise.
    pub fn new(pose: Key, landmark: Key, measured: Point3, noise: Gaussian) -> Result<PosePoint3> {
        check_noise_dim("PosePoint3", &noise, 3)?;
        Ok(PosePoint3 { keys: [pose, landmark], measured, noise })
    }
    /// The measured position in the robot frame.
    pub fn measured(&self) -> &Point3 {
        &self.measured
    }
}

impl Factor for PosePoint3 {
    factor_common!();
    /// l = R_a z + t_a: J̄ = [∂l/∂a, R_a].
    fn back_projection(&self, pose: &Variable) -> Option<Result<BackProjection>> {
        Some(typed::<crate::geometry::Pose3>(Self::KIND, 0, &[pose]).map(|x| {
            let (l, jt, jp) = x.transform_from_jacobians(&self.measured);
            BackProjection {
                landmark: l.into(),
                pose_jacobian: DMatrix::from_iterator(3, 6, jt.iter().copied()),
                measurement_jacobian: DMatrix::from_iterator(3, 3, jp.iter().copied()),
            }
        }))
    }
    fn error(&self, v: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let a = typed::<crate::geometry::Pose3>(Self::KIND, 0, v)?;
        let l = typed::<Point3>(Self::KIND, 1, v)?;
        let rt = a.rotation.matrix().transpose();
        let q: Vector3<f64> = rt * (l - a.translation);
        if let Some(j) = jacobians {
            let mut ja = SMatrix::<f64, 3, 6>::zeros();
            ja.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-Matrix3::identity()));
            let qx = Matrix3::new(0.0, -q.z, q.y, q.z, 0.0, -q.x, -q.y, q.x, 0.0);
            ja.fixed_view_mut::<3, 3>(0, 3).copy_from(&qx);
            put(&mut j[0], &ja);
            put(&mut j[1], &rt.into_owned());
        }
        Ok(vec![q.x - self.measured.x, q.y - self.measured.y, q.z - self.measured.z])
    }
}

fn too_close(name: &str, keys: &[Key]) -> Error {
    Error::Numerical(format!(
        "factor {name}: landmark {} coincides with pose {}, bearing undefined",
        keys[1], keys[0]
    ))
}

/// Bearing (rad, robot frame) and range to landmark `l` from planar pose `a`.
#[derive(Clone, Debug)]
pub struct RangeBearing2 {
    keys: [Key; 2],
    bearing: f64,
    range: f64,
    noise: Gaussian,
}

impl RangeBearing2 {
    /// A measurement with 2-dimensional noise on (bearing, range).
    pub fn new(pose: Key, landmark: Key, bearing: f64, range: f64, noise: Gaussian) -> Result<RangeBearing2> {
        check_noise_dim("RangeBearing2", &noise, 2)?;
        if !(bearing.is_finite() && range.is_finite() && range >= 0.0) {
            return Err(Error::InvalidInput(format!("RangeBearing2: bearing {bearing}, range {range} is not a measurement")));
        }
        Ok(RangeBearing2 { keys: [pose, landmark], bearing: wrap_angle(bearing), range, noise })
    }
    /// The measured bearing (rad, robot frame, wrapped to (-π, π]).
    pub fn bearing(&self) -> f64 {
        self.bearing
    }
    /// The measured range.
    pub fn range(&self) -> f64 {
        self.range
    }
}

impl Factor for RangeBearing2 {
    factor_common!();
    /// l = R_a (r cos b, r sin b) + t_a: J̄ = [∂l/∂a, R_a ∂z/∂(b, r)].
    fn back_projection(&self, pose: &Variable) -> Option<Result<BackProjection>> {
        Some(typed::<Pose2>(Self::KIND, 0, &[pose]).map(|x| {
            let (s, c) = self.bearing.sin_cos();
            let z = Point2::new(self.range * c, self.range * s);
            let (l, jt, jp) = x.transform_from_jacobians(&z);
            let dz = Matrix2::new(-self.range * s, c, self.range * c, s);
            BackProjection {
                landmark: l.into(),
                pose_jacobian: DMatrix::from_iterator(2, 3, jt.iter().copied()),
                measurement_jacobian: DMatrix::from_iterator(2, 2, (jp * dz).iter().copied()),
            }
        }))
    }
    fn error(&self, v: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let (a, l) = pose2_point2(Self::KIND, v)?;
        let (q, ja, jl) = local_point2(a, l);
        let r2 = q.norm_squared();
        if r2 == 0.0 {
            return Err(too_close("RangeBearing2", &self.keys));
        }
        let r = r2.sqrt();
        if let Some(j) = jacobians {
            let dq = Matrix2::new(-q.y / r2, q.x / r2, q.x / r, q.y / r);
            put(&mut j[0], &(dq * ja));
            put(&mut j[1], &(dq * jl));
        }
        Ok(vec![wrap_angle(q.y.atan2(q.x) - self.bearing), r - self.range])
    }
}

/// Bearing (rad, robot frame) to landmark `l` from planar pose `a`.
#[derive(Clone, Debug)]
pub struct Bearing2 {
    keys: [Key; 2],
    bearing: f64,
    noise: Gaussian,
}

impl Bearing2 {
    /// A measurement with 1-dimensional noise on the bearing.
    pub fn new(pose: Key, landmark: Key, bearing: f64, noise: Gaussian) -> Result<Bearing2> {
        check_noise_dim("Bearing2", &noise, 1)?;
        if !bearing.is_finite() {
            return Err(Error::InvalidInput(format!("Bearing2: bearing {bearing} is not finite")));
        }
        Ok(Bearing2 { keys: [pose, landmark], bearing: wrap_angle(bearing), noise })
    }
    /// The measured bearing (rad, robot frame, wrapped to (-π, π]).
    pub fn bearing(&self) -> f64 {
        self.bearing
    }
}

impl Factor for Bearing2 {
    factor_common!();
    fn error(&self, v: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let (a, l) = pose2_point2(Self::KIND, v)?;
        let (q, ja, jl) = local_point2(a, l);
        let r2 = q.norm_squared();
        if r2 == 0.0 {
            return Err(too_close("Bearing2", &self.keys));
        }
        if let Some(j) = jacobians {
            let dq = SMatrix::<f64, 1, 2>::new(-q.y / r2, q.x / r2);
            put(&mut j[0], &(dq * ja));
            put(&mut j[1], &(dq * jl));
        }
        Ok(vec![wrap_angle(q.y.atan2(q.x) - self.bearing)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::test_support::check_jacobians;
    use crate::geometry::{Pose3, Rot3};

    #[test]
    fn jacobians() {
        let a = Variable::from(Pose2::new(1.0, 2.0, 2.5));
        let l = Variable::from(Point2::new(4.0, -1.0));
        let n2 = Gaussian::unit(2);
        check_jacobians(&PosePoint2::new(Key::pose(0), Key::landmark(0), Point2::new(1.0, 1.0), n2.clone()).unwrap(), &[a.clone(), l.clone()]);
        check_jacobians(&RangeBearing2::new(Key::pose(0), Key::landmark(0), 0.3, 2.0, n2).unwrap(), &[a.clone(), l.clone()]);
        check_jacobians(&Bearing2::new(Key::pose(0), Key::landmark(0), -0.3, Gaussian::unit(1)).unwrap(), &[a, l]);
        let a3 = Variable::from(Pose3::new(Rot3::from_ypr(0.4, -0.3, 0.2), Point3::new(1.0, 0.0, 2.0)));
        let l3 = Variable::from(Point3::new(3.0, -1.0, 0.5));
        check_jacobians(&PosePoint3::new(Key::pose(0), Key::landmark(0), Point3::new(1.0, 1.0, 0.0), Gaussian::unit(3)).unwrap(), &[a3, l3]);
    }

    #[test]
    fn coincident_landmark_is_an_error() {
        let a = Variable::from(Pose2::new(1.0, 2.0, 0.0));
        let l = Variable::from(Point2::new(1.0, 2.0));
        let f = Bearing2::new(Key::pose(0), Key::landmark(0), 0.0, Gaussian::unit(1)).unwrap();
        assert!(f.error(&[&a, &l], None).is_err());
    }
}
