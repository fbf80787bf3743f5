//! Prior factors: e(x) = local(p, x), the chart coordinates of x around the prior value p.
//!
//! Pose2: e = (R_p^T (t - t_p), wrap(θ - θ_p)), J = [[R_p^T R, 0], [0, 1]].
//! Pose3: e = (R_p^T (t - t_p), Log(R_p^T R)), J = [[R_p^T R, 0], [0, Jr^{-1}(e_ω)]].
//! Points: e = x - p, J = I.

use super::{check_noise_dim, kind_error, put, Factor, Measurement};
use crate::error::Result;
use crate::geometry::{LieGroup, Rot3};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::Variable;
use nalgebra::{Matrix3, Matrix6};

/// A prior on one variable of any built-in kind (the gauge of a SLAM problem, GPS, a fixed landmark).
#[derive(Clone, Debug)]
pub struct Prior {
    keys: [Key; 1],
    value: Variable,
    noise: Gaussian,
}

impl Prior {
    /// A prior at `value` with the given noise (its dimension must match the variable's).
    pub fn new(key: Key, value: impl Into<Variable>, noise: Gaussian) -> Result<Prior> {
        let value = value.into();
        check_noise_dim("Prior", &noise, value.dim())?;
        if !value.is_finite() {
            return Err(crate::Error::InvalidInput(format!("prior on {key} has a non-finite value")));
        }
        Ok(Prior { keys: [key], value, noise })
    }
    /// The prior value.
    pub fn value(&self) -> &Variable {
        &self.value
    }
}

impl Factor for Prior {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn noise(&self) -> &Gaussian {
        &self.noise
    }
    fn name(&self) -> &str {
        "Prior"
    }
    fn measurement(&self) -> Option<Measurement> {
        Some(Measurement::Prior(self.value.clone()))
    }
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let x = variables[0];
        match (&self.value, x) {
            (Variable::Pose2(p), Variable::Pose2(v)) => {
                let e = p.local(v);
                if let Some(j) = jacobians {
                    let r = (p.rotation.matrix().transpose() * v.rotation.matrix()).into_owned();
                    let mut m = Matrix3::identity();
                    m.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
                    put(&mut j[0], &m);
                }
                Ok(e)
            }
            (Variable::Pose3(p), Variable::Pose3(v)) => {
                let e = p.local(v);
                if let Some(j) = jacobians {
                    let rel = p.rotation.matrix().transpose() * v.rotation.matrix();
                    let w = nalgebra::Vector3::new(e[3], e[4], e[5]);
                    let mut m = Matrix6::zeros();
                    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rel);
                    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&Rot3::right_jacobian_inverse(&w));
                    put(&mut j[0], &m);
                }
                Ok(e)
            }
            (Variable::Point2(p), Variable::Point2(v)) => {
                if let Some(j) = jacobians {
                    put(&mut j[0], &nalgebra::Matrix2::identity());
                }
                Ok(vec![v.x - p.x, v.y - p.y])
            }
            (Variable::Point3(p), Variable::Point3(v)) => {
                if let Some(j) = jacobians {
                    put(&mut j[0], &Matrix3::identity());
                }
                Ok(vec![v.x - p.x, v.y - p.y, v.z - p.z])
            }
            _ => Err(kind_error("Prior", 0, self.value.kind(), x)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::test_support::check_jacobians;
    use crate::geometry::{Point2, Point3, Pose2, Pose3};

    #[test]
    fn jacobians() {
        let p2 = Pose2::new(1.0, -2.0, 3.0);
        let f = Prior::new(Key::pose(0), p2, Gaussian::unit(3)).unwrap();
        check_jacobians(&f, &[Variable::Pose2(Pose2::new(1.5, -1.0, -3.0))]);
        let r = Rot3::from_ypr(0.3, -0.5, 1.1);
        let p3 = Pose3::new(r, Point3::new(1.0, 2.0, 3.0));
        let f = Prior::new(Key::pose(0), p3, Gaussian::unit(6)).unwrap();
        let v = Pose3::new(Rot3::from_ypr(-0.2, 0.4, 0.9), Point3::new(0.0, 1.0, -1.0));
        check_jacobians(&f, &[Variable::Pose3(v)]);
        let f = Prior::new(Key::landmark(0), Point2::new(1.0, 2.0), Gaussian::unit(2)).unwrap();
        check_jacobians(&f, &[Variable::Point2(Point2::new(0.0, 3.0))]);
        let f = Prior::new(Key::landmark(0), Point3::new(1.0, 2.0, 3.0), Gaussian::unit(3)).unwrap();
        check_jacobians(&f, &[Variable::Point3(Point3::new(0.0, 3.0, 1.0))]);
    }

    #[test]
    fn wrong_kind_and_dimension_are_errors() {
        assert!(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::unit(2)).is_err());
        let f = Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::unit(3)).unwrap();
        let p = Variable::Point2(Point2::new(0.0, 0.0));
        assert!(f.error(&[&p], None).is_err());
    }
}
