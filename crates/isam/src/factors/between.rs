//! Relative-pose factors (odometry, loop closures): e = local(z, a⁻¹ b).
//!
//! Pose2, with rel = a⁻¹ b, t_rel = R_aᵀ (t_b - t_a):
//!   e = (R_zᵀ (t_rel - t_z), wrap(θ_rel - θ_z))  (g2o's EDGE_SE2 error),
//!   J_b = [[R_zᵀ R_rel, 0], [0, 1]],  J_a = [[-R_zᵀ, -R_zᵀ perp(t_rel)], [0, -1]], perp(t) = (-t_y, t_x).
//! Pose3: e = (R_zᵀ (t_rel - t_z), Log(R_zᵀ R_rel)), tangent (v, ω):
//!   J_b = [[R_zᵀ R_rel, 0], [0, Jr⁻¹(e_ω)]],  J_a = [[-R_zᵀ, R_zᵀ [t_rel]×], [0, -Jr⁻¹(e_ω) R_relᵀ]].

use super::{check_noise_dim, put, record_keys, record_numbers, typed, Factor, MeasurementRecord, SaveFactor};
use crate::error::Result;
use crate::geometry::{LieGroup, Pose2, Pose3, Rot3};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::{Manifold, Variable};
use nalgebra::{Matrix3, Matrix6, Vector3};

/// A measured planar pose of `b` in the frame of `a`.
#[derive(Clone, Debug)]
pub struct BetweenPose2 {
    keys: [Key; 2],
    measured: Pose2,
    noise: Gaussian,
}

impl BetweenPose2 {
    /// A factor measuring `b` in the frame of `a`, with a 3-dimensional noise model on (x, y, θ) of the
    /// error above.
    pub fn new(a: Key, b: Key, measured: Pose2, noise: Gaussian) -> Result<BetweenPose2> {
        check_noise_dim("BetweenPose2", &noise, 3)?;
        if measured.to_saved().iter().any(|v| !v.is_finite()) {
            return Err(crate::Error::InvalidInput(format!("BetweenPose2 from {a} to {b}: the measured pose is not finite")));
        }
        if a == b {
            return Err(crate::Error::InvalidInput(format!("BetweenPose2 from {a} to itself")));
        }
        Ok(BetweenPose2 { keys: [a, b], measured, noise })
    }
    /// The measured relative pose.
    pub fn measured(&self) -> &Pose2 {
        &self.measured
    }
}

impl Factor for BetweenPose2 {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    /// b = a ∘ z, or a = b ∘ z⁻¹.
    fn initial_value(&self, key: Key, known: &dyn Fn(Key) -> Option<Variable>) -> Option<Variable> {
        let [a, b] = self.keys;
        if key == b {
            Some(known(a)?.get::<Pose2>()?.compose(&self.measured).into())
        } else if key == a {
            Some(known(b)?.get::<Pose2>()?.compose(&self.measured.inverse()).into())
        } else {
            None
        }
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
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let a = typed::<Pose2>(Self::KIND, 0, variables)?;
        let b = typed::<Pose2>(Self::KIND, 1, variables)?;
        let rel = a.between(b);
        let e = LieGroup::local(&self.measured, &rel);
        if let Some(j) = jacobians {
            let rz_t = self.measured.rotation.matrix().transpose();
            let r_rel = rel.rotation.matrix();
            let t = rel.translation;
            let perp = nalgebra::Vector2::new(-t.y, t.x);
            let mut jb = Matrix3::identity();
            jb.fixed_view_mut::<2, 2>(0, 0).copy_from(&(rz_t * r_rel));
            let mut ja = Matrix3::zeros();
            ja.fixed_view_mut::<2, 2>(0, 0).copy_from(&(-rz_t));
            ja.fixed_view_mut::<2, 1>(0, 2).copy_from(&(-(rz_t * perp)));
            ja[(2, 2)] = -1.0;
            put(&mut j[0], &ja);
            put(&mut j[1], &jb);
        }
        Ok(e)
    }
}

impl SaveFactor for BetweenPose2 {
    const KIND: &'static str = "BetweenPose2";
    /// The measured pose's saved numbers ([`Manifold::to_saved`]).
    fn measurement(&self) -> MeasurementRecord {
        MeasurementRecord { numbers: self.measured.to_saved(), value: None }
    }
    fn from_measurement(keys: &[Key], m: &MeasurementRecord, noise: Gaussian) -> Result<Self> {
        record_keys(Self::KIND, keys, 2)?;
        let measured = Pose2::from_saved(record_numbers(Self::KIND, m, 4)?)?;
        BetweenPose2::new(keys[0], keys[1], measured, noise)
    }
}

/// A measured pose of `b` in the frame of `a`, in space.
#[derive(Clone, Debug)]
pub struct BetweenPose3 {
    keys: [Key; 2],
    measured: Pose3,
    noise: Gaussian,
}

impl BetweenPose3 {
    /// A factor measuring `b` in the frame of `a`, with a 6-dimensional noise model on the error above
    /// (tangent order vx vy vz wx wy wz).
    pub fn new(a: Key, b: Key, measured: Pose3, noise: Gaussian) -> Result<BetweenPose3> {
        check_noise_dim("BetweenPose3", &noise, 6)?;
        if measured.to_saved().iter().any(|v| !v.is_finite()) {
            return Err(crate::Error::InvalidInput(format!("BetweenPose3 from {a} to {b}: the measured pose is not finite")));
        }
        if a == b {
            return Err(crate::Error::InvalidInput(format!("BetweenPose3 from {a} to itself")));
        }
        Ok(BetweenPose3 { keys: [a, b], measured, noise })
    }
    /// The measured relative pose.
    pub fn measured(&self) -> &Pose3 {
        &self.measured
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

impl Factor for BetweenPose3 {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    /// b = a ∘ z, or a = b ∘ z⁻¹.
    fn initial_value(&self, key: Key, known: &dyn Fn(Key) -> Option<Variable>) -> Option<Variable> {
        let [a, b] = self.keys;
        if key == b {
            Some(known(a)?.get::<Pose3>()?.compose(&self.measured).into())
        } else if key == a {
            Some(known(b)?.get::<Pose3>()?.compose(&self.measured.inverse()).into())
        } else {
            None
        }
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
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let a = typed::<Pose3>(Self::KIND, 0, variables)?;
        let b = typed::<Pose3>(Self::KIND, 1, variables)?;
        let rel = a.between(b);
        let e = LieGroup::local(&self.measured, &rel);
        if let Some(j) = jacobians {
            let rz_t = self.measured.rotation.matrix().transpose();
            let r_rel = rel.rotation.matrix();
            let jr_inv = Rot3::right_jacobian_inverse(&Vector3::new(e[3], e[4], e[5]));
            let mut jb = Matrix6::zeros();
            jb.fixed_view_mut::<3, 3>(0, 0).copy_from(&(rz_t * r_rel));
            jb.fixed_view_mut::<3, 3>(3, 3).copy_from(&jr_inv);
            let mut ja = Matrix6::zeros();
            ja.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-rz_t));
            ja.fixed_view_mut::<3, 3>(0, 3).copy_from(&(rz_t * skew(&rel.translation)));
            ja.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-(jr_inv * r_rel.transpose())));
            put(&mut j[0], &ja);
            put(&mut j[1], &jb);
        }
        Ok(e)
    }
}

impl SaveFactor for BetweenPose3 {
    const KIND: &'static str = "BetweenPose3";
    /// The measured pose's saved numbers ([`Manifold::to_saved`]).
    fn measurement(&self) -> MeasurementRecord {
        MeasurementRecord { numbers: self.measured.to_saved(), value: None }
    }
    fn from_measurement(keys: &[Key], m: &MeasurementRecord, noise: Gaussian) -> Result<Self> {
        record_keys(Self::KIND, keys, 2)?;
        let measured = Pose3::from_saved(&m.numbers)?;
        BetweenPose3::new(keys[0], keys[1], measured, noise)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::test_support::check_jacobians;
    use crate::geometry::Point3;

    #[test]
    fn pose2_jacobians_and_zero_error() {
        let a = Pose2::new(1.0, 2.0, 0.5);
        let b = Pose2::new(-1.0, 3.0, 3.1);
        let z = a.between(&b);
        let f = BetweenPose2::new(Key::pose(0), Key::pose(1), z, Gaussian::unit(3)).unwrap();
        let e = f.error(&[&Variable::from(a), &Variable::from(b)], None).unwrap();
        assert!(e.iter().all(|x| x.abs() < 1e-12));
        let f = BetweenPose2::new(Key::pose(0), Key::pose(1), Pose2::new(0.3, -0.2, 1.0), Gaussian::unit(3)).unwrap();
        check_jacobians(&f, &[Variable::from(a), Variable::from(b)]);
        // across the angle wrap: a at exactly pi
        let a = Pose2::new(0.0, 0.0, std::f64::consts::PI);
        check_jacobians(&f, &[Variable::from(a), Variable::from(Pose2::new(0.5, 0.1, -3.0))]);
    }

    #[test]
    fn pose3_jacobians() {
        let a = Pose3::new(Rot3::from_ypr(0.3, 0.2, -0.1), Point3::new(1.0, 2.0, 3.0));
        let b = Pose3::new(Rot3::from_ypr(1.3, -0.4, 0.6), Point3::new(-1.0, 0.5, 2.0));
        let z = Pose3::new(Rot3::from_ypr(0.9, -0.5, 0.8), Point3::new(-1.5, 0.3, -0.2));
        let f = BetweenPose3::new(Key::pose(0), Key::pose(1), z, Gaussian::unit(6)).unwrap();
        check_jacobians(&f, &[Variable::from(a), Variable::from(b)]);
    }
}
