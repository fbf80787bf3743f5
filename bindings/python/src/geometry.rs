//! `Pose2` and `Pose3`. Points are numpy arrays (see [`crate::convert`]).

use crate::convert::{array1, array2, matrix, vector};
use crate::errors::invalid;
use isam::geometry::{LieGroup, Point2, Point3, Rot3};
use nalgebra::{Matrix3, Vector3, Vector6};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// A number for a `repr`: at most 9 decimals, trailing zeros dropped, `-0` and values below
/// 5e-10 in magnitude printed as `0` (`1`, `0.5`, `-2.25`, `1234.56789`).
pub fn short(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    if v.abs() >= 1e15 {
        return format!("{v:e}");
    }
    let s = format!("{v:.9}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" || s.is_empty() {
        "0".to_string()
    } else {
        s.to_string()
    }
}

fn finite(vals: &[f64], what: &str) -> PyResult<()> {
    if vals.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(invalid(format!("{what} must be finite, got {vals:?}")))
    }
}

/// A planar pose (x, y, theta): a rigid transform from body to world coordinates.
#[pyclass(module = "isam._isam", frozen, eq, from_py_object)]
#[derive(Clone, PartialEq)]
pub struct Pose2 {
    pub inner: isam::geometry::Pose2,
}

#[pymethods]
impl Pose2 {
    #[new]
    #[pyo3(signature = (x = 0.0, y = 0.0, theta = 0.0))]
    fn new(x: f64, y: f64, theta: f64) -> PyResult<Self> {
        finite(&[x, y, theta], "Pose2")?;
        Ok(Pose2 {
            inner: isam::geometry::Pose2::new(x, y, theta),
        })
    }
    /// From a 3x3 homogeneous matrix [[R, t], [0, 1]] (R is re-orthonormalized through its angle).
    #[staticmethod]
    fn from_matrix(m: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m = matrix(m, "Pose2.from_matrix")?;
        if m.shape() != (3, 3) {
            return Err(invalid(format!(
                "Pose2.from_matrix: expected a 3x3 matrix, got {}x{}",
                m.nrows(),
                m.ncols()
            )));
        }
        finite(m.as_slice(), "Pose2.from_matrix")?;
        let r = nalgebra::Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
        let err = (r.transpose() * r - nalgebra::Matrix2::identity()).abs().max();
        if err > 1e-6 || r.determinant() < 0.0 || (m[(2, 0)], m[(2, 1)], m[(2, 2)]) != (0.0, 0.0, 1.0) {
            return Err(invalid(format!(
                "Pose2.from_matrix: not a rigid transform (the rotation block is not a rotation, error {err:.1e}, or the last row is not [0, 0, 1])"
            )));
        }
        Pose2::new(m[(0, 2)], m[(1, 2)], m[(1, 0)].atan2(m[(0, 0)]))
    }
    /// From [x, y, theta].
    #[staticmethod]
    fn from_array(a: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = vector(a, Some(3), "Pose2.from_array")?;
        Pose2::new(v[0], v[1], v[2])
    }
    /// The exponential map of a tangent vector [vx, vy, omega].
    #[staticmethod]
    fn exp(xi: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = vector(xi, Some(3), "Pose2.exp")?;
        finite(&v, "Pose2.exp")?;
        let inner = isam::geometry::Pose2::exp(&Vector3::new(v[0], v[1], v[2]));
        finite(&isam::Manifold::to_saved(&inner), "Pose2.exp (the result overflows)")?;
        Ok(Pose2 { inner })
    }
    /// The x coordinate of the position (world frame).
    #[getter]
    fn x(&self) -> f64 {
        self.inner.x()
    }
    /// The y coordinate of the position (world frame).
    #[getter]
    fn y(&self) -> f64 {
        self.inner.y()
    }
    /// Heading in (-pi, pi].
    #[getter]
    fn theta(&self) -> f64 {
        self.inner.theta()
    }
    /// The position as a numpy array (2,).
    fn translation<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, vec![self.inner.x(), self.inner.y()])
    }
    /// The 2x2 rotation matrix.
    fn rotation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let r = self.inner.rotation.matrix();
        array2(py, 2, 2, vec![r[(0, 0)], r[(0, 1)], r[(1, 0)], r[(1, 1)]])
    }
    /// The 3x3 homogeneous matrix.
    fn matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.inner.matrix();
        array2(py, 3, 3, (0..9).map(|k| m[(k / 3, k % 3)]).collect())
    }
    /// [x, y, theta] as a numpy array.
    fn to_array<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, vec![self.inner.x(), self.inner.y(), self.inner.theta()])
    }
    /// self * other.
    fn compose(&self, other: &Pose2) -> Pose2 {
        Pose2 {
            inner: self.inner.compose(&other.inner),
        }
    }
    /// self^-1 * other: other in the frame of self.
    fn between(&self, other: &Pose2) -> Pose2 {
        Pose2 {
            inner: self.inner.between(&other.inner),
        }
    }
    /// self^-1: the world frame seen from this pose.
    fn inverse(&self) -> Pose2 {
        Pose2 {
            inner: self.inner.inverse(),
        }
    }
    /// A point (2,) in body coordinates to world coordinates.
    fn transform_from<'py>(
        &self,
        py: Python<'py>,
        point: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = vector(point, Some(2), "Pose2.transform_from")?;
        let q = self.inner.transform_from(&Point2::new(p[0], p[1]));
        Ok(array1(py, vec![q.x, q.y]))
    }
    /// A point (2,) in world coordinates to body coordinates.
    fn transform_to<'py>(
        &self,
        py: Python<'py>,
        point: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = vector(point, Some(2), "Pose2.transform_to")?;
        let q = self.inner.transform_to(&Point2::new(p[0], p[1]));
        Ok(array1(py, vec![q.x, q.y]))
    }
    /// (bearing, range) of a point (2,) seen from this pose.
    fn bearing_range_to(&self, point: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        let p = vector(point, Some(2), "Pose2.bearing_range_to")?;
        Ok(self.inner.bearing_range_to(&Point2::new(p[0], p[1])))
    }
    /// The logarithm map [vx, vy, omega].
    fn log<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.inner.log().iter().copied().collect())
    }
    /// self ⊕ delta, the solver's chart (tangent order x, y, theta, body frame): exactly
    /// self * Pose2(delta[0], delta[1], delta[2]), i.e. translation t + R (dx, dy) and heading
    /// theta + dtheta. This is not self * Pose2.exp(delta) (GTSAM's Pose2 retract); the two agree to
    /// first order in delta, so Jacobians and covariances are the same at delta = 0.
    fn retract(&self, delta: &Bound<'_, PyAny>) -> PyResult<Pose2> {
        let d = vector(delta, Some(3), "Pose2.retract")?;
        finite(&d, "Pose2.retract")?;
        Ok(Pose2 {
            inner: self.inner.retract(&d),
        })
    }
    /// The chart coordinates of other around self (inverse of retract): [Rᵀ (t_o - t), wrap(theta_o - theta)],
    /// i.e. self.between(other) as [x, y, theta] (not its Logmap).
    fn local<'py>(&self, py: Python<'py>, other: &Pose2) -> Bound<'py, PyAny> {
        array1(py, LieGroup::local(&self.inner, &other.inner))
    }
    /// Whether both poses agree to `tol` in x, y and theta (angle difference wrapped).
    #[pyo3(signature = (other, tol = 1e-9))]
    fn equals(&self, other: &Pose2, tol: f64) -> bool {
        let d = LieGroup::local(&self.inner, &other.inner);
        (self.inner.x() - other.inner.x()).abs() <= tol
            && (self.inner.y() - other.inner.y()).abs() <= tol
            && d[2].abs() <= tol
    }
    fn __mul__(&self, other: &Pose2) -> Pose2 {
        self.compose(other)
    }
    fn __repr__(&self) -> String {
        format!(
            "Pose2(x={}, y={}, theta={})",
            short(self.inner.x()),
            short(self.inner.y()),
            short(self.inner.theta())
        )
    }
    fn __getnewargs__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, [self.inner.x(), self.inner.y(), self.inner.theta()])
    }
}

fn rot3_from(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Rot3> {
    let m = matrix(obj, what)?;
    if m.shape() != (3, 3) {
        return Err(invalid(format!(
            "{what}: expected a 3x3 rotation matrix, got {}x{}",
            m.nrows(),
            m.ncols()
        )));
    }
    finite(m.as_slice(), what)?;
    let m3 = Matrix3::from_fn(|i, j| m[(i, j)]);
    let err = (m3.transpose() * m3 - Matrix3::identity()).abs().max();
    if err > 1e-6 || m3.determinant() <= 0.0 {
        return Err(invalid(format!(
            "{what}: not a rotation matrix (|RᵀR - I| = {err:.3e}, det = {:.6})",
            m3.determinant()
        )));
    }
    Ok(Rot3::from_matrix(m3))
}

/// A pose in space: rotation R (3x3) and translation t (3,). Tangent order [v; omega]
/// (translation first, then rotation; GTSAM's is [omega; v]), perturbed on the right:
/// x ⊕ [v; omega] = x * Pose3(Exp(omega), v) = (R Exp(omega), t + R v).
#[pyclass(module = "isam._isam", frozen, eq, from_py_object)]
#[derive(Clone, PartialEq)]
pub struct Pose3 {
    pub inner: isam::geometry::Pose3,
}

#[pymethods]
impl Pose3 {
    /// From a 3x3 rotation matrix (default identity) and a translation (default zero).
    #[new]
    #[pyo3(signature = (rotation = None, translation = None))]
    fn new(
        rotation: Option<&Bound<'_, PyAny>>,
        translation: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let r = match rotation {
            Some(r) => rot3_from(r, "Pose3 rotation")?,
            None => Rot3::IDENTITY,
        };
        let t = match translation {
            Some(t) => vector(t, Some(3), "Pose3 translation")?,
            None => vec![0.0; 3],
        };
        finite(&t, "Pose3 translation")?;
        Ok(Pose3 {
            inner: isam::geometry::Pose3::new(r, Point3::new(t[0], t[1], t[2])),
        })
    }
    /// From a quaternion [qx, qy, qz, qw] (Hamilton, normalized here) and a translation.
    #[staticmethod]
    #[pyo3(signature = (quaternion, translation = None))]
    fn from_quaternion(
        quaternion: &Bound<'_, PyAny>,
        translation: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let q = vector(quaternion, Some(4), "Pose3.from_quaternion")?;
        let r = Rot3::from_quaternion(q[0], q[1], q[2], q[3]).ok_or_else(|| {
            invalid(format!(
                "Pose3.from_quaternion: quaternion {q:?} has zero or non-finite norm"
            ))
        })?;
        let t = match translation {
            Some(t) => vector(t, Some(3), "Pose3 translation")?,
            None => vec![0.0; 3],
        };
        finite(&t, "Pose3 translation")?;
        Ok(Pose3 {
            inner: isam::geometry::Pose3::new(r, Point3::new(t[0], t[1], t[2])),
        })
    }
    /// From yaw, pitch, roll (R = Rz(yaw) Ry(pitch) Rx(roll)) and x, y, z.
    #[staticmethod]
    #[pyo3(signature = (yaw, pitch, roll, x = 0.0, y = 0.0, z = 0.0))]
    fn from_ypr(yaw: f64, pitch: f64, roll: f64, x: f64, y: f64, z: f64) -> PyResult<Self> {
        finite(&[yaw, pitch, roll, x, y, z], "Pose3.from_ypr")?;
        Ok(Pose3 {
            inner: isam::geometry::Pose3::new(
                Rot3::from_ypr(yaw, pitch, roll),
                Point3::new(x, y, z),
            ),
        })
    }
    /// From a 4x4 homogeneous matrix.
    #[staticmethod]
    fn from_matrix(m: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m = matrix(m, "Pose3.from_matrix")?;
        if m.shape() != (4, 4) {
            return Err(invalid(format!(
                "Pose3.from_matrix: expected a 4x4 matrix, got {}x{}",
                m.nrows(),
                m.ncols()
            )));
        }
        finite(m.as_slice(), "Pose3.from_matrix")?;
        let py = m.view((0, 0), (3, 3)).into_owned();
        let r = Matrix3::from_fn(|i, j| py[(i, j)]);
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > 1e-6 || r.determinant() <= 0.0 {
            return Err(invalid(format!("Pose3.from_matrix: the upper-left 3x3 block is not a rotation (|RᵀR - I| = {err:.3e})")));
        }
        Ok(Pose3 {
            inner: isam::geometry::Pose3::new(
                Rot3::from_matrix(r),
                Point3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
            ),
        })
    }
    /// From [x, y, z, qx, qy, qz, qw] (the row format of `poses()` in 3D).
    #[staticmethod]
    fn from_array(a: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = vector(a, Some(7), "Pose3.from_array")?;
        let r = Rot3::from_quaternion(v[3], v[4], v[5], v[6]).ok_or_else(|| {
            invalid(format!(
                "Pose3.from_array: quaternion {:?} has zero or non-finite norm",
                &v[3..]
            ))
        })?;
        finite(&v[..3], "Pose3 translation")?;
        Ok(Pose3 {
            inner: isam::geometry::Pose3::new(r, Point3::new(v[0], v[1], v[2])),
        })
    }
    /// The exponential map of a tangent vector [vx, vy, vz, wx, wy, wz].
    #[staticmethod]
    fn exp(xi: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = vector(xi, Some(6), "Pose3.exp")?;
        finite(&v, "Pose3.exp")?;
        let inner = isam::geometry::Pose3::exp(&Vector6::from_column_slice(&v));
        finite(&isam::Manifold::to_saved(&inner), "Pose3.exp (the result overflows)")?;
        Ok(Pose3 { inner })
    }
    /// The x coordinate of the translation (world frame).
    #[getter]
    fn x(&self) -> f64 {
        self.inner.translation.x
    }
    /// The y coordinate of the translation (world frame).
    #[getter]
    fn y(&self) -> f64 {
        self.inner.translation.y
    }
    /// The z coordinate of the translation (world frame).
    #[getter]
    fn z(&self) -> f64 {
        self.inner.translation.z
    }
    /// The translation as a numpy array (3,).
    fn translation<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let t = self.inner.translation;
        array1(py, vec![t.x, t.y, t.z])
    }
    /// The 3x3 rotation matrix.
    fn rotation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let r = self.inner.rotation.matrix();
        array2(py, 3, 3, (0..9).map(|k| r[(k / 3, k % 3)]).collect())
    }
    /// [qx, qy, qz, qw] with qw >= 0.
    fn quaternion<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.inner.rotation.quaternion().to_vec())
    }
    /// (yaw, pitch, roll).
    fn ypr(&self) -> (f64, f64, f64) {
        self.inner.rotation.ypr()
    }
    /// The 4x4 homogeneous matrix.
    fn matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.inner.matrix();
        array2(py, 4, 4, (0..16).map(|k| m[(k / 4, k % 4)]).collect())
    }
    /// [x, y, z, qx, qy, qz, qw].
    fn to_array<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let t = self.inner.translation;
        let q = self.inner.rotation.quaternion();
        array1(py, vec![t.x, t.y, t.z, q[0], q[1], q[2], q[3]])
    }
    /// self * other.
    fn compose(&self, other: &Pose3) -> Pose3 {
        Pose3 {
            inner: self.inner.compose(&other.inner),
        }
    }
    /// self^-1 * other: other in the frame of self.
    fn between(&self, other: &Pose3) -> Pose3 {
        Pose3 {
            inner: self.inner.between(&other.inner),
        }
    }
    /// self^-1: the world frame seen from this pose.
    fn inverse(&self) -> Pose3 {
        Pose3 {
            inner: self.inner.inverse(),
        }
    }
    /// A point (3,) in body coordinates to world coordinates.
    fn transform_from<'py>(
        &self,
        py: Python<'py>,
        point: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = vector(point, Some(3), "Pose3.transform_from")?;
        let q = self.inner.transform_from(&Point3::new(p[0], p[1], p[2]));
        Ok(array1(py, vec![q.x, q.y, q.z]))
    }
    /// A point (3,) in world coordinates to body coordinates.
    fn transform_to<'py>(
        &self,
        py: Python<'py>,
        point: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = vector(point, Some(3), "Pose3.transform_to")?;
        let q = self.inner.transform_to(&Point3::new(p[0], p[1], p[2]));
        Ok(array1(py, vec![q.x, q.y, q.z]))
    }
    /// The logarithm map [v; omega].
    fn log<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.inner.log().iter().copied().collect())
    }
    /// self ⊕ delta, the solver's chart, for delta = [v; omega] (translation first): exactly
    /// self * Pose3(Exp(omega), v) = (R Exp(omega), t + R v). This is not self * Pose3.exp(delta)
    /// (GTSAM's Expmap retract, whose tangent order is [omega; v]); the two agree to first order.
    fn retract(&self, delta: &Bound<'_, PyAny>) -> PyResult<Pose3> {
        let d = vector(delta, Some(6), "Pose3.retract")?;
        finite(&d, "Pose3.retract")?;
        Ok(Pose3 {
            inner: self.inner.retract(&d),
        })
    }
    /// The chart coordinates of other around self (inverse of retract): [Rᵀ (t_o - t); Log(Rᵀ R_o)].
    fn local<'py>(&self, py: Python<'py>, other: &Pose3) -> Bound<'py, PyAny> {
        array1(py, LieGroup::local(&self.inner, &other.inner))
    }
    /// Whether the poses agree to `tol` (translation and rotation-vector difference).
    #[pyo3(signature = (other, tol = 1e-9))]
    fn equals(&self, other: &Pose3, tol: f64) -> bool {
        LieGroup::local(&self.inner, &other.inner)
            .iter()
            .all(|v| v.abs() <= tol)
    }
    fn __mul__(&self, other: &Pose3) -> Pose3 {
        self.compose(other)
    }
    fn __repr__(&self) -> String {
        let t = self.inner.translation;
        let q = self.inner.rotation.quaternion();
        format!(
            "Pose3(x={}, y={}, z={}, qx={}, qy={}, qz={}, qw={})",
            short(t.x),
            short(t.y),
            short(t.z),
            short(q[0]),
            short(q[1]),
            short(q[2]),
            short(q[3])
        )
    }
}
