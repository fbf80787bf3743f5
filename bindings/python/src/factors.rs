//! Factors: `Factor` (the base class) and one subclass per built-in measurement model.

use crate::convert::{array1, key, variable, variable_to_py, vector};
use crate::errors::{invalid, IntoPyResult};
use crate::geometry::{Pose2, Pose3};
use crate::noise::Gaussian;
use isam::factors::{self as f};
use isam::geometry::{Point2, Point3};
use isam::Variable;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3::PyClassInitializer;

/// One built-in factor.
#[derive(Clone, Debug)]
pub enum AnyFactor {
    Prior(f::Prior),
    BetweenPose2(f::BetweenPose2),
    BetweenPose3(f::BetweenPose3),
    PosePoint2(f::PosePoint2),
    PosePoint3(f::PosePoint3),
    RangeBearing2(f::RangeBearing2),
    Bearing2(f::Bearing2),
}

/// The initializer of the factor subclass `subclass` over the base [`Factor`] holding `inner`.
fn with_base<T: pyo3::PyClass<BaseType = Factor>>(inner: AnyFactor, subclass: T) -> PyClassInitializer<T> {
    PyClassInitializer::from(Factor { inner }).add_subclass(subclass)
}

impl AnyFactor {
    pub fn as_dyn(&self) -> &dyn isam::factors::Factor {
        match self {
            AnyFactor::Prior(x) => x,
            AnyFactor::BetweenPose2(x) => x,
            AnyFactor::BetweenPose3(x) => x,
            AnyFactor::PosePoint2(x) => x,
            AnyFactor::PosePoint3(x) => x,
            AnyFactor::RangeBearing2(x) => x,
            AnyFactor::Bearing2(x) => x,
        }
    }
    pub fn boxed(&self) -> Box<dyn isam::factors::Factor> {
        match self {
            AnyFactor::Prior(x) => Box::new(x.clone()),
            AnyFactor::BetweenPose2(x) => Box::new(x.clone()),
            AnyFactor::BetweenPose3(x) => Box::new(x.clone()),
            AnyFactor::PosePoint2(x) => Box::new(x.clone()),
            AnyFactor::PosePoint3(x) => Box::new(x.clone()),
            AnyFactor::RangeBearing2(x) => Box::new(x.clone()),
            AnyFactor::Bearing2(x) => Box::new(x.clone()),
        }
    }
    /// A Python object of the matching subclass.
    pub fn into_py(self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let base = PyClassInitializer::from(Factor {
            inner: self.clone(),
        });
        Ok(match self {
            AnyFactor::Prior(_) => Py::new(py, base.add_subclass(PriorFactor))?.into_any(),
            AnyFactor::BetweenPose2(_) => {
                Py::new(py, base.add_subclass(BetweenFactorPose2))?.into_any()
            }
            AnyFactor::BetweenPose3(_) => {
                Py::new(py, base.add_subclass(BetweenFactorPose3))?.into_any()
            }
            AnyFactor::PosePoint2(_) => {
                Py::new(py, base.add_subclass(PosePoint2Factor))?.into_any()
            }
            AnyFactor::PosePoint3(_) => {
                Py::new(py, base.add_subclass(PosePoint3Factor))?.into_any()
            }
            AnyFactor::RangeBearing2(_) => {
                Py::new(py, base.add_subclass(RangeBearingFactor2))?.into_any()
            }
            AnyFactor::Bearing2(_) => Py::new(py, base.add_subclass(BearingFactor2))?.into_any(),
        })
    }
    /// From a dataset measurement's factor (the kinds a dataset produces).
    pub fn from_measurement(m: &isam::io::DatasetMeasurement) -> isam::Result<AnyFactor> {
        use isam::io::DatasetMeasurement as D;
        Ok(match m {
            D::Prior { key, value, noise } => {
                AnyFactor::Prior(f::Prior::new(*key, value.clone(), noise.clone())?)
            }
            D::BetweenPose2 {
                from,
                to,
                measured,
                noise,
            } => {
                AnyFactor::BetweenPose2(f::BetweenPose2::new(*from, *to, *measured, noise.clone())?)
            }
            D::BetweenPose3 {
                from,
                to,
                measured,
                noise,
            } => {
                AnyFactor::BetweenPose3(f::BetweenPose3::new(*from, *to, *measured, noise.clone())?)
            }
            D::PosePoint2 {
                pose,
                landmark,
                measured,
                noise,
            } => AnyFactor::PosePoint2(f::PosePoint2::new(
                *pose,
                *landmark,
                *measured,
                noise.clone(),
            )?),
            D::PosePoint3 {
                pose,
                landmark,
                measured,
                noise,
            } => AnyFactor::PosePoint3(f::PosePoint3::new(
                *pose,
                *landmark,
                *measured,
                noise.clone(),
            )?),
        })
    }
}

/// The base class of all factors: a measurement model over `keys` with a `noise` model.
#[pyclass(module = "isam._isam", subclass, frozen)]
pub struct Factor {
    pub inner: AnyFactor,
}

impl Factor {
    fn gather(&self, values: &Bound<'_, PyAny>) -> PyResult<Vec<Variable>> {
        let d = values
            .cast::<PyDict>()
            .map_err(|_| PyTypeError::new_err("values must be a dict mapping keys to values"))?;
        self.inner
            .as_dyn()
            .keys()
            .iter()
            .map(|k| {
                let v = d.get_item(k.0)?.ok_or_else(|| {
                    crate::errors::to_py(isam::Error::Key { key: *k,
                        message: "has no value in the given values".into(),
                    })
                })?;
                variable(&v)
            })
            .collect()
    }
}

#[pymethods]
impl Factor {
    /// The keys of the variables, in the factor's order.
    #[getter]
    fn keys(&self) -> Vec<u64> {
        self.inner.as_dyn().keys().iter().map(|k| k.0).collect()
    }
    /// Number of scalar measurement rows.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.as_dyn().dim()
    }
    /// The Rust factor's name ("Prior", "BetweenPose2", ...).
    #[getter]
    fn name(&self) -> String {
        self.inner.as_dyn().name().to_string()
    }
    #[getter]
    fn noise(&self) -> Gaussian {
        Gaussian {
            inner: self.inner.as_dyn().noise().clone(),
        }
    }
    /// The measurement: a value for priors and between factors, a point (array) for pose-point
    /// factors, (bearing, range) for RangeBearingFactor2, the bearing for BearingFactor2.
    #[getter]
    fn measured<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match &self.inner {
            AnyFactor::Prior(x) => variable_to_py(py, x.value())?,
            AnyFactor::BetweenPose2(x) => variable_to_py(py, &Variable::new(*x.measured()))?,
            AnyFactor::BetweenPose3(x) => variable_to_py(py, &Variable::new(*x.measured()))?,
            AnyFactor::PosePoint2(x) => variable_to_py(py, &Variable::new(*x.measured()))?,
            AnyFactor::PosePoint3(x) => variable_to_py(py, &Variable::new(*x.measured()))?,
            AnyFactor::RangeBearing2(x) => (x.bearing(), x.range()).into_pyobject(py)?.into_any(),
            AnyFactor::Bearing2(x) => x.bearing().into_pyobject(py)?.into_any(),
        })
    }
    /// The unwhitened error h(x) - z at `values` (a dict holding every key of the factor).
    fn error<'py>(
        &self,
        py: Python<'py>,
        values: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let vars = self.gather(values)?;
        let refs: Vec<&Variable> = vars.iter().collect();
        Ok(array1(py, self.inner.as_dyn().error(&refs, None).py()?))
    }
    /// The whitened error S (h(x) - z).
    fn whitened_error<'py>(
        &self,
        py: Python<'py>,
        values: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let vars = self.gather(values)?;
        let refs: Vec<&Variable> = vars.iter().collect();
        let mut e = self.inner.as_dyn().error(&refs, None).py()?;
        self.inner.as_dyn().noise().whiten_in_place(&mut e);
        Ok(array1(py, e))
    }
    /// ||S (h(x) - z)||².
    fn chi2(&self, values: &Bound<'_, PyAny>) -> PyResult<f64> {
        let vars = self.gather(values)?;
        let refs: Vec<&Variable> = vars.iter().collect();
        isam::factors::chi2(self.inner.as_dyn(), &refs).py()
    }
    fn __repr__(&self) -> String {
        let keys: Vec<String> = self
            .inner
            .as_dyn()
            .keys()
            .iter()
            .map(|k| k.to_string())
            .collect();
        format!("{}({})", self.inner.as_dyn().name(), keys.join(", "))
    }
}

fn noise_of(noise: &Gaussian) -> isam::noise::Gaussian {
    noise.inner.clone()
}

/// A prior on one variable of any kind: error local(value, x).
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct PriorFactor;

#[pymethods]
impl PriorFactor {
    #[new]
    fn new(
        key: &Bound<'_, PyAny>,
        value: &Bound<'_, PyAny>,
        noise: &Gaussian,
    ) -> PyResult<PyClassInitializer<Self>> {
        let f = f::Prior::new(crate::convert::key(key)?, variable(value)?, noise_of(noise)).py()?;
        Ok(with_base(AnyFactor::Prior(f), PriorFactor))
    }
}

/// The relative pose of `key2` in the frame of `key1` (planar).
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct BetweenFactorPose2;

#[pymethods]
impl BetweenFactorPose2 {
    #[new]
    fn new(
        key1: &Bound<'_, PyAny>,
        key2: &Bound<'_, PyAny>,
        measured: &Pose2,
        noise: &Gaussian,
    ) -> PyResult<PyClassInitializer<Self>> {
        let f =
            f::BetweenPose2::new(key(key1)?, key(key2)?, measured.inner, noise_of(noise)).py()?;
        Ok(with_base(AnyFactor::BetweenPose2(f), BetweenFactorPose2))
    }
}

/// The relative pose of `key2` in the frame of `key1` (3D; noise on [v; omega]).
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct BetweenFactorPose3;

#[pymethods]
impl BetweenFactorPose3 {
    #[new]
    fn new(
        key1: &Bound<'_, PyAny>,
        key2: &Bound<'_, PyAny>,
        measured: &Pose3,
        noise: &Gaussian,
    ) -> PyResult<PyClassInitializer<Self>> {
        let f =
            f::BetweenPose3::new(key(key1)?, key(key2)?, measured.inner, noise_of(noise)).py()?;
        Ok(with_base(AnyFactor::BetweenPose3(f), BetweenFactorPose3))
    }
}

/// A landmark's position (2,) in the frame of a planar pose (Cartesian measurement).
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct PosePoint2Factor;

#[pymethods]
impl PosePoint2Factor {
    #[new]
    fn new(
        pose_key: &Bound<'_, PyAny>,
        point_key: &Bound<'_, PyAny>,
        measured: &Bound<'_, PyAny>,
        noise: &Gaussian,
    ) -> PyResult<PyClassInitializer<Self>> {
        let m = vector(measured, Some(2), "PosePoint2Factor measured")?;
        if !m.iter().all(|v| v.is_finite()) {
            return Err(invalid(format!(
                "PosePoint2Factor: measurement {m:?} is not finite"
            )));
        }
        let f = f::PosePoint2::new(
            key(pose_key)?,
            key(point_key)?,
            Point2::new(m[0], m[1]),
            noise_of(noise),
        )
        .py()?;
        Ok(with_base(AnyFactor::PosePoint2(f), PosePoint2Factor))
    }
}

/// A landmark's position (3,) in the frame of a 3D pose.
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct PosePoint3Factor;

#[pymethods]
impl PosePoint3Factor {
    #[new]
    fn new(
        pose_key: &Bound<'_, PyAny>,
        point_key: &Bound<'_, PyAny>,
        measured: &Bound<'_, PyAny>,
        noise: &Gaussian,
    ) -> PyResult<PyClassInitializer<Self>> {
        let m = vector(measured, Some(3), "PosePoint3Factor measured")?;
        if !m.iter().all(|v| v.is_finite()) {
            return Err(invalid(format!(
                "PosePoint3Factor: measurement {m:?} is not finite"
            )));
        }
        let f = f::PosePoint3::new(
            key(pose_key)?,
            key(point_key)?,
            Point3::new(m[0], m[1], m[2]),
            noise_of(noise),
        )
        .py()?;
        Ok(with_base(AnyFactor::PosePoint3(f), PosePoint3Factor))
    }
}

/// Bearing (radians, robot frame) and range to a planar landmark; noise on [bearing, range].
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct RangeBearingFactor2;

#[pymethods]
impl RangeBearingFactor2 {
    #[new]
    fn new(
        pose_key: &Bound<'_, PyAny>,
        point_key: &Bound<'_, PyAny>,
        bearing: f64,
        range: f64,
        noise: &Gaussian,
    ) -> PyResult<PyClassInitializer<Self>> {
        let f = f::RangeBearing2::new(
            key(pose_key)?,
            key(point_key)?,
            bearing,
            range,
            noise_of(noise),
        )
        .py()?;
        Ok(with_base(AnyFactor::RangeBearing2(f), RangeBearingFactor2))
    }
}

/// Bearing only (radians, robot frame) to a planar landmark; 1-D noise.
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct BearingFactor2;

#[pymethods]
impl BearingFactor2 {
    #[new]
    fn new(
        pose_key: &Bound<'_, PyAny>,
        point_key: &Bound<'_, PyAny>,
        bearing: f64,
        noise: &Gaussian,
    ) -> PyResult<PyClassInitializer<Self>> {
        let f = f::Bearing2::new(key(pose_key)?, key(point_key)?, bearing, noise_of(noise)).py()?;
        Ok(with_base(AnyFactor::Bearing2(f), BearingFactor2))
    }
}

/// Extract any factor object's Rust factor.
pub fn extract(obj: &Bound<'_, PyAny>) -> PyResult<AnyFactor> {
    let f = obj.cast::<Factor>().map_err(|_| {
        PyTypeError::new_err(format!(
            "expected an isam factor (PriorFactor, BetweenFactorPose2, ...), got {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        ))
    })?;
    Ok(f.get().inner.clone())
}
