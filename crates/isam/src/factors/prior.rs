//! Prior factors: e(x) = local(p, x), the chart coordinates of x around the prior value p.
//!
//! J = d local(p, x ⊕ δ)/dδ is the variable kind's [`Manifold::local_jacobian`], so a prior works
//! on every kind, built-in or not:
//! Pose2: e = (R_p^T (t - t_p), wrap(θ - θ_p)), J = [[R_p^T R, 0], [0, 1]].
//! Pose3: e = (R_p^T (t - t_p), Log(R_p^T R)), J = [[R_p^T R, 0], [0, Jr^{-1}(e_ω)]].
//! Points: e = x - p, J = I.

use super::{check_noise_dim, record_keys, record_value, Factor, MeasurementRecord, SaveFactor};
use crate::error::{Error, Result};
use crate::key::Key;
use crate::noise::Gaussian;
#[cfg(doc)]
use crate::values::Manifold;
use crate::values::Variable;

/// A prior on one variable of any kind (the gauge of a SLAM problem, GPS, a fixed landmark).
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
        Self::KIND
    }
    /// The prior's value.
    fn initial_value(&self, key: Key, _known: &dyn Fn(Key) -> Option<Variable>) -> Option<Variable> {
        (key == self.keys[0]).then(|| self.value.clone())
    }
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let x = variables.first().ok_or_else(|| Error::InvalidInput("factor Prior: no variable given".into()))?;
        if x.kind() != self.value.kind() {
            return Err(Error::InvalidInput(format!(
                "factor Prior: variable 0 must be a {}, got a {}",
                self.value.kind().name(),
                x.kind().name()
            )));
        }
        let e = self.value.local(x)?;
        if let Some(j) = jacobians {
            j[0].copy_from_slice(&self.value.local_jacobian(x)?);
        }
        Ok(e)
    }
}

impl SaveFactor for Prior {
    const KIND: &'static str = "Prior";
    /// The prior value.
    fn measurement(&self) -> MeasurementRecord {
        MeasurementRecord { numbers: Vec::new(), value: Some(self.value.clone()) }
    }
    fn from_measurement(keys: &[Key], m: &MeasurementRecord, noise: Gaussian) -> Result<Self> {
        record_keys(Self::KIND, keys, 1)?;
        Prior::new(keys[0], record_value(Self::KIND, m)?.clone(), noise)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::test_support::check_jacobians;
    use crate::geometry::{Point2, Point3, Pose2, Pose3, Rot3};

    #[test]
    fn jacobians() {
        let p2 = Pose2::new(1.0, -2.0, 3.0);
        let f = Prior::new(Key::pose(0), p2, Gaussian::unit(3)).unwrap();
        check_jacobians(&f, &[Variable::from(Pose2::new(1.5, -1.0, -3.0))]);
        let r = Rot3::from_ypr(0.3, -0.5, 1.1);
        let p3 = Pose3::new(r, Point3::new(1.0, 2.0, 3.0));
        let f = Prior::new(Key::pose(0), p3, Gaussian::unit(6)).unwrap();
        let v = Pose3::new(Rot3::from_ypr(-0.2, 0.4, 0.9), Point3::new(0.0, 1.0, -1.0));
        check_jacobians(&f, &[Variable::from(v)]);
        let f = Prior::new(Key::landmark(0), Point2::new(1.0, 2.0), Gaussian::unit(2)).unwrap();
        check_jacobians(&f, &[Variable::from(Point2::new(0.0, 3.0))]);
        let f = Prior::new(Key::landmark(0), Point3::new(1.0, 2.0, 3.0), Gaussian::unit(3)).unwrap();
        check_jacobians(&f, &[Variable::from(Point3::new(0.0, 3.0, 1.0))]);
    }

    #[test]
    fn wrong_kind_and_dimension_are_errors() {
        assert!(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::unit(2)).is_err());
        let f = Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::unit(3)).unwrap();
        let p = Variable::from(Point2::new(0.0, 0.0));
        assert!(f.error(&[&p], None).is_err());
    }
}
