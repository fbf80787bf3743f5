//! `CustomFactor`: a factor whose error (and optionally Jacobians) is a Python function, and the
//! registry of named custom factors that checkpoints resolve on load.
//!
//! The Rust side is [`PyFactor`], an ordinary [`isam::factors::Factor`]: the solvers call it like any
//! built-in factor, and it takes the GIL for the duration of each callback (the solver releases it
//! while it runs). Without a `jacobian_fn`, the Jacobians are central differences in the solver's
//! tangent convention: column j of J_k is (e(x_k ⊕ h e_j) - e(x_k ⊕ -h e_j)) / 2h with ⊕ the
//! variable kind's retract ([`NUMERICAL_STEP`] = h).
//!
//! A Python exception raised by a callback is stashed ([`crate::errors::stash_callback_error`]) and
//! re-raised when the solver's error reaches Python, with a note naming the factor.
//!
//! Saving: [`PyFactor`] is registered with the core registry under the kind `CustomFactor`; its
//! saved measurement is the registered name (as byte values) followed by `measured`. A factor without
//! a registered name is refused by `Isam.save` before anything is written (see
//! [`unsaveable_factors`]); loading looks the name up in this module's registry and fails, naming
//! it, when the process has not registered it.

use crate::convert::{variable_to_py, vector};
use crate::errors::{invalid, IntoPyResult};
use crate::factors::{with_base, Factor};
use crate::noise::Gaussian;
use isam::factors::{self as f, MeasurementRecord, SaveFactor};
use isam::{Key, Variable};
use isam::factors::Factor as _;
use numpy::PyArrayMethods;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyList;
use pyo3::PyClassInitializer;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// The step h of the numerical Jacobians (central differences in the tangent space).
pub const NUMERICAL_STEP: f64 = 1e-5;

/// The Python functions of a custom factor.
struct Callbacks {
    error_fn: Py<PyAny>,
    jacobian_fn: Option<Py<PyAny>>,
}

/// A factor evaluated by Python callbacks (the Rust side of `isam.CustomFactor`).
#[derive(Clone)]
pub struct PyFactor {
    keys: Vec<Key>,
    noise: isam::noise::Gaussian,
    measured: Vec<f64>,
    /// `measured` as a read-only numpy array, passed to every callback.
    measured_py: Arc<Py<PyAny>>,
    callbacks: Arc<Callbacks>,
    /// The registered name, if any: what makes the factor saveable.
    registered: Option<String>,
    /// For messages: the registered name, else the error function's qualified name.
    label: String,
}

impl std::fmt::Debug for PyFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CustomFactor({:?} on {:?})", self.label, self.keys)
    }
}

fn registry() -> &'static Mutex<HashMap<String, Arc<Callbacks>>> {
    static REGISTRY: OnceLock<Mutex<HashMap<String, Arc<Callbacks>>>> = OnceLock::new();
    REGISTRY.get_or_init(|| Mutex::new(HashMap::new()))
}

fn lookup(name: &str) -> Option<Arc<Callbacks>> {
    registry().lock().unwrap_or_else(|e| e.into_inner()).get(name).cloned()
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into())
}

fn check_callable(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<()> {
    if obj.is_callable() {
        Ok(())
    } else {
        Err(PyTypeError::new_err(format!("{what} must be callable, got {}", type_name(obj))))
    }
}

fn keys_string(keys: &[Key]) -> String {
    keys.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(", ")
}

impl PyFactor {
    /// Where the factor is, for messages: `CustomFactor 'gps' on x3`.
    pub fn describe(&self) -> String {
        format!("CustomFactor '{}' on {}", self.label, keys_string(&self.keys))
    }
    /// The measurement numbers given at construction.
    pub fn measured(&self) -> &[f64] {
        &self.measured
    }

    fn build(
        py: Python<'_>,
        keys: Vec<Key>,
        noise: isam::noise::Gaussian,
        measured: Vec<f64>,
        callbacks: Arc<Callbacks>,
        registered: Option<String>,
    ) -> PyResult<PyFactor> {
        if keys.is_empty() {
            return Err(invalid("CustomFactor: keys must name at least one variable"));
        }
        for (i, k) in keys.iter().enumerate() {
            if keys[..i].contains(k) {
                return Err(invalid(format!("CustomFactor: key {k} is listed twice")));
            }
        }
        if let Some(x) = measured.iter().find(|x| !x.is_finite()) {
            return Err(invalid(format!("CustomFactor: measured must be finite, got {x}")));
        }
        let label = match &registered {
            Some(n) => n.clone(),
            None => callbacks
                .error_fn
                .bind(py)
                .getattr("__qualname__")
                .and_then(|n| n.extract::<String>())
                .unwrap_or_else(|_| "<callable>".into()),
        };
        let arr = numpy::PyArray1::from_vec(py, measured.clone());
        arr.readwrite().make_nonwriteable();
        Ok(PyFactor {
            keys,
            noise,
            measured,
            measured_py: Arc::new(arr.into_any().unbind()),
            callbacks,
            registered,
            label,
        })
    }

    /// Call `error_fn(values, measured)` and check its result: `dim` finite numbers.
    fn call_error(&self, py: Python<'_>, values: &Bound<'_, PyList>) -> Result<Vec<f64>, CallbackFailure> {
        let out = self
            .callbacks
            .error_fn
            .bind(py)
            .call1((values, self.measured_py.bind(py)))
            .map_err(|e| CallbackFailure::Raised("error_fn", e))?;
        let e = vector(&out, None, "error_fn's result").map_err(|_| {
            CallbackFailure::Invalid(format!(
                "error_fn must return a 1-D array of {} numbers (the noise model's dimension), got {}",
                self.dim(),
                describe_value(&out)
            ))
        })?;
        if e.len() != self.dim() {
            return Err(CallbackFailure::Invalid(format!(
                "error_fn returned {} numbers but the noise model has dimension {}",
                e.len(),
                self.dim()
            )));
        }
        if let Some(x) = e.iter().find(|x| !x.is_finite()) {
            return Err(CallbackFailure::Invalid(format!("error_fn returned a non-finite error ({x}) in {e:?}")));
        }
        Ok(e)
    }

    /// The analytic Jacobians of `jacobian_fn(values, measured)`: one (dim, d_k) array per key.
    fn call_jacobians(
        &self,
        py: Python<'_>,
        jacobian_fn: &Py<PyAny>,
        values: &Bound<'_, PyList>,
        variables: &[&Variable],
        out: &mut [Vec<f64>],
    ) -> Result<(), CallbackFailure> {
        let result = jacobian_fn
            .bind(py)
            .call1((values, self.measured_py.bind(py)))
            .map_err(|e| CallbackFailure::Raised("jacobian_fn", e))?;
        let wrong = |detail: String| {
            CallbackFailure::Invalid(format!(
                "jacobian_fn must return a sequence of {} arrays, one per key, array k of shape ({}, dim of variable k): {detail}",
                self.keys.len(),
                self.dim()
            ))
        };
        let items: Vec<Bound<'_, PyAny>> = match result.try_iter() {
            Ok(it) => it.collect::<PyResult<_>>().map_err(|e| CallbackFailure::Raised("jacobian_fn", e))?,
            Err(_) => return Err(wrong(format!("got {}", type_name(&result)))),
        };
        if items.len() != self.keys.len() {
            return Err(wrong(format!("got {} items", items.len())));
        }
        for (k, (item, v)) in items.iter().zip(variables).enumerate() {
            let m = crate::convert::matrix(item, "jacobian").map_err(|_| wrong(format!("item {k} is {}", describe_value(item))))?;
            if m.shape() != (self.dim(), v.dim()) {
                return Err(wrong(format!("item {k} has shape ({}, {})", m.nrows(), m.ncols())));
            }
            if m.iter().any(|x| !x.is_finite()) {
                return Err(CallbackFailure::Invalid(format!("jacobian_fn returned a non-finite entry in the Jacobian of {}", self.keys[k])));
            }
            let block = &mut out[k];
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    block[i * m.ncols() + j] = m[(i, j)];
                }
            }
        }
        Ok(())
    }

    fn evaluate(&self, py: Python<'_>, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>, CallbackFailure> {
        if variables.len() != self.keys.len() {
            return Err(CallbackFailure::Invalid(format!("got {} variables for {} keys", variables.len(), self.keys.len())));
        }
        let objects: Vec<Bound<'_, PyAny>> =
            variables.iter().map(|v| variable_to_py(py, v)).collect::<PyResult<_>>().map_err(|e| CallbackFailure::Raised("conversion", e))?;
        let values = PyList::new(py, &objects).map_err(|e| CallbackFailure::Raised("conversion", e))?;
        let e = self.call_error(py, &values)?;
        let Some(jacobians) = jacobians else { return Ok(e) };
        if let Some(jacobian_fn) = &self.callbacks.jacobian_fn {
            self.call_jacobians(py, jacobian_fn, &values, variables, jacobians)?;
            return Ok(e);
        }
        // central differences through each variable kind's retract
        let rows = self.dim();
        let h = NUMERICAL_STEP;
        for (k, v) in variables.iter().enumerate() {
            let d = v.dim();
            let mut delta = vec![0.0; d];
            for j in 0..d {
                delta[j] = h;
                let plus = variable_to_py(py, &v.retract(&delta)).map_err(|e| CallbackFailure::Raised("conversion", e))?;
                values.set_item(k, plus).map_err(|e| CallbackFailure::Raised("conversion", e))?;
                let ep = self.call_error(py, &values)?;
                delta[j] = -h;
                let minus = variable_to_py(py, &v.retract(&delta)).map_err(|e| CallbackFailure::Raised("conversion", e))?;
                values.set_item(k, minus).map_err(|e| CallbackFailure::Raised("conversion", e))?;
                let em = self.call_error(py, &values)?;
                delta[j] = 0.0;
                for i in 0..rows {
                    jacobians[k][i * d + j] = (ep[i] - em[i]) / (2.0 * h);
                }
            }
            values.set_item(k, &objects[k]).map_err(|e| CallbackFailure::Raised("conversion", e))?;
        }
        Ok(e)
    }
}

/// How a callback failed.
enum CallbackFailure {
    /// It raised (which callback, the exception).
    Raised(&'static str, PyErr),
    /// It returned something unusable.
    Invalid(String),
}

fn describe_value(obj: &Bound<'_, PyAny>) -> String {
    match obj.getattr("shape").and_then(|s| s.extract::<Vec<usize>>()) {
        Ok(shape) => format!("an array of shape {shape:?}"),
        Err(_) => format!("a {}", type_name(obj)),
    }
}

impl f::Factor for PyFactor {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn noise(&self) -> &isam::noise::Gaussian {
        &self.noise
    }
    fn name(&self) -> &str {
        Self::KIND
    }
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> isam::Result<Vec<f64>> {
        Python::attach(|py| match self.evaluate(py, variables, jacobians) {
            Ok(e) => Ok(e),
            Err(CallbackFailure::Invalid(m)) => Err(isam::Error::InvalidInput(format!("{}: {m}", self.describe()))),
            Err(CallbackFailure::Raised(which, err)) => {
                let message = format!("{}: {which} raised {}", self.describe(), err.value(py).repr().map(|r| r.to_string()).unwrap_or_default());
                add_note(py, &err, format!("raised in {} of {}", which, self.describe()));
                crate::errors::stash_callback_error(&message, err);
                Err(isam::Error::InvalidInput(message))
            }
        })
    }
    fn linearizes_concurrently(&self) -> bool {
        // the callbacks hold the interpreter lock: two threads would only take turns
        false
    }
}

/// Add `note` to the exception's `__notes__` (`BaseException.add_note` on Python >= 3.11; the
/// attribute itself before, where tracebacks do not show it but it can be read).
fn add_note(py: Python<'_>, err: &PyErr, note: String) {
    let value = err.value(py);
    if value.call_method1("add_note", (note.clone(),)).is_ok() {
        return;
    }
    let notes = value.getattr("__notes__").ok().and_then(|n| n.cast_into::<PyList>().ok());
    match notes {
        Some(list) => {
            let _ = list.append(note);
        }
        None => {
            let _ = PyList::new(py, [note]).and_then(|l| value.setattr("__notes__", l));
        }
    }
}

impl SaveFactor for PyFactor {
    const KIND: &'static str = "CustomFactor";
    fn measurement(&self) -> MeasurementRecord {
        let name = self.registered.as_deref().unwrap_or("");
        let mut numbers = Vec::with_capacity(1 + name.len() + self.measured.len());
        numbers.push(name.len() as f64);
        numbers.extend(name.bytes().map(f64::from));
        numbers.extend_from_slice(&self.measured);
        MeasurementRecord { numbers, value: None }
    }
    fn from_measurement(keys: &[Key], m: &MeasurementRecord, noise: isam::noise::Gaussian) -> isam::Result<Self> {
        let bad = || isam::Error::InvalidInput("a saved CustomFactor has a malformed name".into());
        let n = *m.numbers.first().ok_or_else(bad)?;
        if !(n >= 1.0 && n.fract() == 0.0 && (n as usize) < m.numbers.len()) {
            return Err(isam::Error::InvalidInput(format!(
                "a CustomFactor on {} was saved without a registered name and cannot be loaded",
                keys_string(keys)
            )));
        }
        let n = n as usize;
        let bytes: Vec<u8> = m.numbers[1..=n]
            .iter()
            .map(|&b| if (0.0..=255.0).contains(&b) && b.fract() == 0.0 { Ok(b as u8) } else { Err(bad()) })
            .collect::<isam::Result<_>>()?;
        let name = String::from_utf8(bytes).map_err(|_| bad())?;
        let Some(callbacks) = lookup(&name) else {
            let message = format!(
                "the checkpoint holds CustomFactor '{name}' on {}, but no function is registered under that name in this process: call isam.register_custom_factor('{name}', error_fn, jacobian_fn) before Isam.load",
                keys_string(keys)
            );
            // raised as this InvalidInputError, not as the damaged-checkpoint error that carries it out
            crate::errors::stash_callback_error(&message, invalid(message.clone()));
            return Err(isam::Error::InvalidInput(message));
        };
        Python::attach(|py| PyFactor::build(py, keys.to_vec(), noise, m.numbers[n + 1..].to_vec(), callbacks, Some(name)))
            .map_err(|e| isam::Error::InvalidInput(format!("CustomFactor: {e}")))
    }
}

/// The custom factors among `factors` that cannot be saved (no registered name), described.
pub fn unsaveable_factors<'a>(factors: impl Iterator<Item = &'a dyn f::Factor>) -> Vec<String> {
    factors
        .filter_map(|fac| {
            let plain = fac.inner().unwrap_or(fac);
            f::downcast::<PyFactor>(plain).filter(|p| p.registered.is_none()).map(|p| p.describe())
        })
        .collect()
}

/// Register the Rust kind with the core registry (once, at module import).
pub fn register_kind() -> PyResult<()> {
    isam::registry::register_factor::<PyFactor>().py()
}

/// A factor whose error is a Python function: GTSAM's `CustomFactor`, usable in `optimize` and
/// in `Isam` alike.
///
/// `error_fn(values, measured)` receives the factor's variables as a list in key order (`Pose2`,
/// `Pose3`, numpy arrays for points, as `Isam.estimate_of` returns them) and `measured` (the
/// read-only numpy array given here, empty by default), and returns the unwhitened error: a numpy
/// vector of the noise model's dimension. `jacobian_fn(values, measured)`, if given, returns one
/// array per key, of shape (dim, tangent dim of that variable): d error / d δ for right perturbations
/// x ⊕ δ (`Pose2.retract` / `Pose3.retract`). Without it the Jacobians are central differences
/// through the variables' `retract` (step 1e-5).
///
/// With `name`, the functions are registered under that name (as `register_custom_factor`), which
/// makes a solver holding the factor saveable: `Isam.load` in another process resolves the name to
/// the functions registered there. With `name` and no `error_fn`, the registered functions are used.
/// A solver holding an unnamed custom factor refuses `save`, naming the factor.
///
/// An exception raised by a callback propagates out of `update()` / `optimize()` as itself, with a
/// note naming the factor; a result of the wrong shape or non-finite raises `InvalidInputError`.
#[pyclass(module = "isam._isam", extends = Factor, frozen)]
pub struct CustomFactor;

#[pymethods]
impl CustomFactor {
    #[new]
    #[pyo3(signature = (keys, noise, error_fn = None, jacobian_fn = None, *, measured = None, name = None))]
    #[pyo3(text_signature = "(keys, noise, error_fn=None, jacobian_fn=None, *, measured=None, name=None)")]
    fn new(
        py: Python<'_>,
        keys: &Bound<'_, PyAny>,
        noise: &Gaussian,
        error_fn: Option<&Bound<'_, PyAny>>,
        jacobian_fn: Option<&Bound<'_, PyAny>>,
        measured: Option<&Bound<'_, PyAny>>,
        name: Option<String>,
    ) -> PyResult<PyClassInitializer<Self>> {
        let keys = crate::convert::keys(keys)?;
        let measured = match measured {
            Some(m) => vector(m, None, "CustomFactor measured")?,
            None => Vec::new(),
        };
        let callbacks = match (error_fn, &name) {
            (Some(e), _) => {
                check_callable(e, "CustomFactor error_fn")?;
                if let Some(j) = jacobian_fn {
                    check_callable(j, "CustomFactor jacobian_fn")?;
                }
                let cb = Arc::new(Callbacks { error_fn: e.clone().unbind(), jacobian_fn: jacobian_fn.map(|j| j.clone().unbind()) });
                match &name {
                    Some(n) => register(py, n, cb)?,
                    None => cb,
                }
            }
            (None, Some(n)) => {
                if jacobian_fn.is_some() {
                    return Err(invalid("CustomFactor: jacobian_fn without error_fn; give both, or only name= of a registered factor"));
                }
                lookup(n).ok_or_else(|| {
                    invalid(format!("CustomFactor: no custom factor is registered under the name '{n}' (isam.register_custom_factor) and no error_fn is given"))
                })?
            }
            (None, None) => return Err(PyTypeError::new_err("CustomFactor() needs error_fn, or name= of a registered custom factor")),
        };
        let factor = PyFactor::build(py, keys, noise.inner.clone(), measured, callbacks, name)?;
        Ok(with_base(factor, CustomFactor))
    }
    /// The name the functions are registered under (what a checkpoint stores), or None.
    #[getter]
    fn registered_name(slf: PyRef<'_, Self>) -> Option<String> {
        py_factor(slf.as_super()).and_then(|p| p.registered.clone())
    }
    /// The name in messages: the registered name, else the error function's qualified name.
    #[getter]
    fn label(slf: PyRef<'_, Self>) -> String {
        py_factor(slf.as_super()).map(|p| p.label.clone()).unwrap_or_default()
    }
    /// The error function.
    #[getter]
    fn error_fn(slf: PyRef<'_, Self>, py: Python<'_>) -> Option<Py<PyAny>> {
        py_factor(slf.as_super()).map(|p| p.callbacks.error_fn.clone_ref(py))
    }
    /// The Jacobian function, or None (numerical Jacobians).
    #[getter]
    fn jacobian_fn(slf: PyRef<'_, Self>, py: Python<'_>) -> Option<Py<PyAny>> {
        py_factor(slf.as_super()).and_then(|p| p.callbacks.jacobian_fn.as_ref().map(|j| j.clone_ref(py)))
    }
    fn __repr__(slf: PyRef<'_, Self>) -> String {
        py_factor(slf.as_super()).map(|p| format!("CustomFactor({:?}, keys=[{}], dim={})", p.label, keys_string(&p.keys), p.noise.dim())).unwrap_or_default()
    }
}

fn py_factor(base: &Factor) -> Option<&PyFactor> {
    f::downcast::<PyFactor>(base.inner.as_dyn())
}

fn register(py: Python<'_>, name: &str, cb: Arc<Callbacks>) -> PyResult<Arc<Callbacks>> {
    if name.is_empty() || name.len() > 200 {
        return Err(invalid(format!("a custom factor name must have 1 to 200 characters, got {}", name.len())));
    }
    let mut map = registry().lock().unwrap_or_else(|e| e.into_inner());
    if let Some(old) = map.get(name) {
        let same = old.error_fn.bind(py).is(cb.error_fn.bind(py))
            && match (&old.jacobian_fn, &cb.jacobian_fn) {
                (None, None) => true,
                (Some(a), Some(b)) => a.bind(py).is(b.bind(py)),
                _ => false,
            };
        if same {
            return Ok(old.clone());
        }
    }
    map.insert(name.to_string(), cb.clone());
    Ok(cb)
}

/// Register `error_fn` (and `jacobian_fn`) under `name`: `CustomFactor(keys, noise, name=name,
/// measured=...)` then uses them, and `Isam.load` resolves checkpoints holding factors of that name.
/// Registering a name again replaces its functions (for factors created or loaded afterwards).
#[pyfunction]
#[pyo3(signature = (name, error_fn, jacobian_fn = None))]
pub fn register_custom_factor(py: Python<'_>, name: &str, error_fn: &Bound<'_, PyAny>, jacobian_fn: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
    check_callable(error_fn, "register_custom_factor error_fn")?;
    if let Some(j) = jacobian_fn {
        check_callable(j, "register_custom_factor jacobian_fn")?;
    }
    register(py, name, Arc::new(Callbacks { error_fn: error_fn.clone().unbind(), jacobian_fn: jacobian_fn.map(|j| j.clone().unbind()) }))?;
    Ok(())
}

/// The names registered with `register_custom_factor` (or `CustomFactor(name=...)`), sorted.
#[pyfunction]
pub fn registered_custom_factors() -> Vec<String> {
    let mut names: Vec<String> = registry().lock().unwrap_or_else(|e| e.into_inner()).keys().cloned().collect();
    names.sort();
    names
}

/// A custom factor's Python class instance for [`crate::factors::AnyFactor::into_py`].
pub fn into_py(py: Python<'_>, base: PyClassInitializer<Factor>) -> PyResult<Py<PyAny>> {
    Ok(Py::new(py, base.add_subclass(CustomFactor))?.into_any())
}

/// Whether `factor` is a custom factor, and its measured numbers.
pub fn measured_of(factor: &dyn f::Factor) -> Option<&[f64]> {
    f::downcast::<PyFactor>(factor).map(|p| p.measured())
}
