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

/// Any Rust factor, built-in or not: what a Python factor object holds.
#[derive(Clone, Debug)]
pub struct AnyFactor(pub Box<dyn f::Factor>);

/// The initializer of the factor subclass `subclass` over the base [`Factor`] holding `inner`.
pub(crate) fn with_base<T: pyo3::PyClass<BaseType = Factor>>(inner: impl f::Factor, subclass: T) -> PyClassInitializer<T> {
    PyClassInitializer::from(Factor { inner: AnyFactor(Box::new(inner)) }).add_subclass(subclass)
}

impl AnyFactor {
    pub fn as_dyn(&self) -> &dyn f::Factor {
        self.0.as_ref()
    }
    pub fn boxed(&self) -> Box<dyn f::Factor> {
        self.0.clone()
    }
    /// A Python object of the subclass of the factor's type (the base class `Factor` for a type
    /// without one, such as a robust wrapper or a user factor).
    pub fn into_py(self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let plain = self.0.as_ref();
        let base = PyClassInitializer::from(Factor { inner: self.clone() });
        Ok(if f::downcast::<f::Prior>(plain).is_some() {
            Py::new(py, base.add_subclass(PriorFactor))?.into_any()
        } else if f::downcast::<f::BetweenPose2>(plain).is_some() {
            Py::new(py, base.add_subclass(BetweenFactorPose2))?.into_any()
        } else if f::downcast::<f::BetweenPose3>(plain).is_some() {
            Py::new(py, base.add_subclass(BetweenFactorPose3))?.into_any()
        } else if f::downcast::<f::PosePoint2>(plain).is_some() {
            Py::new(py, base.add_subclass(PosePoint2Factor))?.into_any()
        } else if f::downcast::<f::PosePoint3>(plain).is_some() {
            Py::new(py, base.add_subclass(PosePoint3Factor))?.into_any()
        } else if f::downcast::<f::RangeBearing2>(plain).is_some() {
            Py::new(py, base.add_subclass(RangeBearingFactor2))?.into_any()
        } else if f::downcast::<f::Bearing2>(plain).is_some() {
            Py::new(py, base.add_subclass(BearingFactor2))?.into_any()
        } else if crate::custom::measured_of(plain).is_some() {
            crate::custom::into_py(py, base)?
        } else {
            Py::new(py, base)?.into_any()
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
    /// The noise model (a Gaussian of dimension `dim`).
    #[getter]
    fn noise(&self) -> Gaussian {
        Gaussian {
            inner: self.inner.as_dyn().noise().clone(),
        }
    }
    /// The measurement: a value for priors and between factors, a point (array) for pose-point
    /// factors, (bearing, range) for RangeBearingFactor2, the bearing for BearingFactor2, the
    /// `measured` array for a CustomFactor.
    #[getter]
    fn measured<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let plain = self.inner.as_dyn();
        let plain = plain.inner().unwrap_or(plain);
        Ok(if let Some(x) = f::downcast::<f::Prior>(plain) {
            variable_to_py(py, x.value())?
        } else if let Some(x) = f::downcast::<f::BetweenPose2>(plain) {
            variable_to_py(py, &Variable::new(*x.measured()))?
        } else if let Some(x) = f::downcast::<f::BetweenPose3>(plain) {
            variable_to_py(py, &Variable::new(*x.measured()))?
        } else if let Some(x) = f::downcast::<f::PosePoint2>(plain) {
            variable_to_py(py, &Variable::new(*x.measured()))?
        } else if let Some(x) = f::downcast::<f::PosePoint3>(plain) {
            variable_to_py(py, &Variable::new(*x.measured()))?
        } else if let Some(x) = f::downcast::<f::RangeBearing2>(plain) {
            (x.bearing(), x.range()).into_pyobject(py)?.into_any()
        } else if let Some(x) = f::downcast::<f::Bearing2>(plain) {
            x.bearing().into_pyobject(py)?.into_any()
        } else if let Some(m) = crate::custom::measured_of(plain) {
            array1(py, m.to_vec())
        } else {
            // any other kind: its saved measurement numbers, if it can be saved
            match isam::registry::save_factor(plain) {
                Ok(saved) => array1(py, saved.measurement),
                Err(_) => py.None().into_bound(py),
            }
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
        Ok(array1(py, isam::factors::evaluate(self.inner.as_dyn(), &refs, None).py()?))
    }
    /// The whitened error S (h(x) - z).
    fn whitened_error<'py>(
        &self,
        py: Python<'py>,
        values: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let vars = self.gather(values)?;
        let refs: Vec<&Variable> = vars.iter().collect();
        let mut e = isam::factors::evaluate(self.inner.as_dyn(), &refs, None).py()?;
        self.inner.as_dyn().noise().whiten_in_place(&mut e);
        Ok(array1(py, e))
    }
    /// The unwhitened Jacobians d error / d δ_k at `values`, one (dim, d_k) array per key, for right
    /// perturbations x_k ⊕ δ_k in the solver's chart (`retract`); what the solver linearizes with
    /// (numerical for a CustomFactor without jacobian_fn).
    fn jacobians<'py>(&self, py: Python<'py>, values: &Bound<'_, PyAny>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        let vars = self.gather(values)?;
        let refs: Vec<&Variable> = vars.iter().collect();
        let rows = self.inner.as_dyn().dim();
        let mut blocks: Vec<Vec<f64>> = refs.iter().map(|v| vec![0.0; rows * v.dim()]).collect();
        isam::factors::evaluate(self.inner.as_dyn(), &refs, Some(&mut blocks)).py()?;
        blocks
            .into_iter()
            .zip(&refs)
            .map(|(b, v)| crate::convert::array2(py, rows, v.dim(), b))
            .collect()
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
        Ok(with_base(f, PriorFactor))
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
        Ok(with_base(f, BetweenFactorPose2))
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
        Ok(with_base(f, BetweenFactorPose3))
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
        Ok(with_base(f, PosePoint2Factor))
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
        Ok(with_base(f, PosePoint3Factor))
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
        Ok(with_base(f, RangeBearingFactor2))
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
        Ok(with_base(f, BearingFactor2))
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
