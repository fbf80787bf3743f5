//! Conversions between Python objects and the library's values.
//!
//! Points are plain numpy arrays of shape (2,) / (3,) (anything array-like is accepted on input);
//! poses are the `Pose2` / `Pose3` classes.

use crate::errors::invalid;
use crate::geometry::{Pose2, Pose3};
use isam::geometry::{Point2, Point3};
use isam::{Values, Variable};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLike1, PyArrayLike2, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Why `obj` is not an array of `ndim` dimensions: an `InvalidInputError` (a `ValueError`) when it
/// is numbers of another shape, a `TypeError` when it is not numbers at all.
fn not_an_array(obj: &Bound<'_, PyAny>, ndim: usize, what: &str) -> PyErr {
    let type_name = obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
    let shape = obj
        .py()
        .import("numpy")
        .and_then(|np| np.call_method1("asarray", (obj, "float64")))
        .and_then(|a| a.getattr("shape"))
        .and_then(|s| s.extract::<Vec<usize>>());
    match shape {
        Ok(shape) => invalid(format!(
            "{what}: expected a {ndim}-D array of numbers, got shape {}",
            shape_string(&shape)
        )),
        Err(_) => PyTypeError::new_err(format!(
            "{what}: expected a {ndim}-D array-like of numbers, got {type_name}"
        )),
    }
}

fn shape_string(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// A float vector from any array-like; `want` checks the length. A wrong shape or length is an
/// `InvalidInputError` (a `ValueError`), something that is not numbers a `TypeError`.
pub fn vector(obj: &Bound<'_, PyAny>, want: Option<usize>, what: &str) -> PyResult<Vec<f64>> {
    let arr: PyArrayLike1<'_, f64, AllowTypeChange> =
        obj.extract().map_err(|_| not_an_array(obj, 1, what))?;
    let v: Vec<f64> = arr.as_array().iter().copied().collect();
    if let Some(n) = want {
        if v.len() != n {
            return Err(invalid(format!(
                "{what}: expected {n} numbers (shape ({n},)), got {}",
                v.len()
            )));
        }
    }
    Ok(v)
}

/// A float matrix (row-major values, rows, cols) from any 2-D array-like (errors as [`vector`]).
pub fn matrix(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<nalgebra::DMatrix<f64>> {
    let arr: PyArrayLike2<'_, f64, AllowTypeChange> =
        obj.extract().map_err(|_| not_an_array(obj, 2, what))?;
    let shape = arr.shape();
    let (r, c) = (shape[0], shape[1]);
    let a = arr.as_array();
    Ok(nalgebra::DMatrix::from_fn(r, c, |i, j| a[[i, j]]))
}

/// A 2-D numpy array from row-major data.
pub fn array2<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let a = numpy::ndarray::Array2::from_shape_vec((rows, cols), data)
        .map_err(|e| invalid(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py).into_any())
}

/// A 1-D numpy array.
pub fn array1<'py>(py: Python<'py>, data: Vec<f64>) -> Bound<'py, PyAny> {
    data.into_pyarray(py).into_any()
}

/// A numpy array from a nalgebra matrix.
pub fn from_dmatrix<'py>(
    py: Python<'py>,
    m: &nalgebra::DMatrix<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut data = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            data.push(m[(i, j)]);
        }
    }
    array2(py, m.nrows(), m.ncols(), data)
}

/// A variable value from Python: `Pose2`, `Pose3`, or an array-like of 2 (Point2) or 3 (Point3) numbers.
pub fn variable(obj: &Bound<'_, PyAny>) -> PyResult<Variable> {
    if let Ok(p) = obj.cast::<Pose2>() {
        return Ok(Variable::new(p.get().inner));
    }
    if let Ok(p) = obj.cast::<Pose3>() {
        return Ok(Variable::new(p.get().inner));
    }
    let v = vector(obj, None, "value").map_err(|e| {
        if e.is_instance_of::<PyTypeError>(obj.py()) {
            PyTypeError::new_err(format!(
                "a value must be a Pose2, a Pose3 or an array-like of 2 or 3 numbers (a point), got {}",
                obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into())
            ))
        } else {
            e
        }
    })?;
    let value = match v.len() {
        2 => Variable::new(Point2::new(v[0], v[1])),
        3 => Variable::new(Point3::new(v[0], v[1], v[2])),
        n => {
            return Err(invalid(format!(
                "a point must have 2 or 3 coordinates, got {n}"
            )))
        }
    };
    if !value.is_finite() {
        return Err(invalid(format!("point {v:?} is not finite")));
    }
    Ok(value)
}

/// A variable value as a Python object (`Pose2`, `Pose3`, or a numpy array for points).
pub fn variable_to_py<'py>(py: Python<'py>, v: &Variable) -> PyResult<Bound<'py, PyAny>> {
    // poses as their classes; points, and any other kind, as an array of plain coordinates
    Ok(if let Some(p) = v.as_pose2() {
        Bound::new(py, Pose2 { inner: *p })?.into_any()
    } else if let Some(p) = v.as_pose3() {
        Bound::new(py, Pose3 { inner: *p })?.into_any()
    } else {
        array1(py, v.coordinates())
    })
}

/// A dict key (int) → value from [`Values`].
pub fn values_to_dict<'py>(py: Python<'py>, values: &Values) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in values.iter() {
        d.set_item(k.0, variable_to_py(py, v)?)?;
    }
    Ok(d)
}

/// [`Values`] from a mapping key → value.
pub fn dict_to_values(obj: &Bound<'_, PyAny>) -> PyResult<Values> {
    let d = obj
        .cast::<PyDict>()
        .map_err(|_| PyTypeError::new_err("values must be a dict mapping keys (int) to values"))?;
    let mut values = Values::new();
    for (k, v) in d.iter() {
        let key = key(&k)?;
        values
            .insert(key, variable(&v)?)
            .map_err(crate::errors::to_py)?;
    }
    Ok(values)
}

/// Poses in pose-id order as rows: (N, 3) [x y theta] or (N, 7) [x y z qx qy qz qw]; `dim` (2/3)
/// gives the width when there are no poses.
pub fn poses_array<'py>(
    py: Python<'py>,
    values: &Values,
    dim: usize,
) -> PyResult<Bound<'py, PyAny>> {
    keyed_rows(
        py,
        values,
        |k| k.is_pose(),
        if dim == 3 { 7 } else { 3 },
        "poses",
    )
}

/// Landmarks in landmark-id order as rows: (M, 2) or (M, 3).
pub fn landmarks_array<'py>(
    py: Python<'py>,
    values: &Values,
    dim: usize,
) -> PyResult<Bound<'py, PyAny>> {
    keyed_rows(py, values, |k| k.is_landmark(), dim, "landmarks")
}

fn keyed_rows<'py>(
    py: Python<'py>,
    values: &Values,
    keep: impl Fn(isam::Key) -> bool,
    default_width: usize,
    what: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let mut items: Vec<(isam::Key, &Variable)> = values.iter().filter(|(k, _)| keep(*k)).collect();
    items.sort_by_key(|(k, _)| k.index());
    let width = items
        .first()
        .map(|(_, v)| v.coordinates().len())
        .unwrap_or(default_width);
    let mut data = Vec::with_capacity(items.len() * width);
    for (k, v) in &items {
        let c = v.coordinates();
        if c.len() != width {
            return Err(invalid(format!(
                "{what} mix kinds: {k} is a {}",
                v.kind().name()
            )));
        }
        data.extend_from_slice(&c);
    }
    array2(py, items.len(), width, data)
}

/// A key from a Python int: a `TypeError` for anything else, an `InvalidInputError` (a
/// `ValueError`) for a negative int or one of 2**64 or more.
pub fn key(obj: &Bound<'_, PyAny>) -> PyResult<isam::Key> {
    if let Ok(k) = obj.extract::<u64>() {
        return Ok(isam::Key(k));
    }
    if obj.is_instance_of::<pyo3::types::PyInt>() {
        return Err(invalid(format!(
            "a key must be an int in [0, 2**64), got {obj} (see isam.X, isam.L, isam.symbol)"
        )));
    }
    Err(PyTypeError::new_err(format!(
        "a key must be a non-negative int (see isam.X, isam.L, isam.symbol), got {}",
        obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into())
    )))
}

/// A non-negative int below 2**64 (a size, an index, an id) named `what` in errors: a `TypeError`
/// for a non-integer, an `InvalidInputError` (a `ValueError`) for a negative or too large one,
/// instead of Python's `OverflowError`.
pub fn count(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<u64> {
    let int = if obj.is_instance_of::<pyo3::types::PyInt>() {
        obj.clone()
    } else if let Ok(i) = obj.call_method0("__index__") {
        i // numpy integers
    } else {
        return Err(PyTypeError::new_err(format!(
            "{what} must be an int, got {}",
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into())
        )));
    };
    int.extract::<u64>().map_err(|_| invalid(format!("{what} must be an int in [0, 2**64), got {int}")))
}

/// Keys from any iterable of ints (a list, a tuple, a range, a numpy array...).
pub fn keys(obj: &Bound<'_, PyAny>) -> PyResult<Vec<isam::Key>> {
    if obj.is_instance_of::<pyo3::types::PyString>() {
        return Err(PyTypeError::new_err("keys must be a sequence of ints, got a str"));
    }
    let iter = obj.try_iter().map_err(|_| {
        PyTypeError::new_err(format!(
            "keys must be a sequence of ints, got {}",
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into())
        ))
    })?;
    iter.map(|k| {
        let k = k?;
        // numpy integers are accepted through __index__
        match k.extract::<u64>() {
            Ok(v) => Ok(isam::Key(v)),
            Err(_) => match k.call_method0("__index__").and_then(|i| i.extract::<u64>()) {
                Ok(v) => Ok(isam::Key(v)),
                Err(_) => key(&k),
            },
        }
    })
    .collect()
}
