//! Keyword arguments ↔ the Rust parameter structs, one to one through their serde form: every field
//! of `IsamParams` / `BatchParams` is a keyword argument with the Rust default, an unknown keyword is
//! a `TypeError` naming it, and the struct's `validate()` decides the ranges.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList};
use serde::{de::DeserializeOwned, Serialize};
use serde_json::Value;

/// JSON → Python (ints stay ints, method names become their short form).
pub fn json_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => {
            if let Some(u) = n.as_u64() {
                u.into_pyobject(py)?.into_any()
            } else if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any()
            }
        }
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A serializable value as a Python object (dicts for structs). Non-finite floats become NaN.
pub fn to_py<'py, T: Serialize>(py: Python<'py>, t: &T) -> PyResult<Bound<'py, PyAny>> {
    let v =
        serde_json::to_value(t).map_err(|e| crate::errors::invalid(format!("internal: {e}")))?;
    json_to_py(py, &v)
}

/// The parameters as a Python dict (the method by its name, "gn" / "lm" / "dogleg", as serialized).
pub fn params_dict<'py, T: Serialize>(py: Python<'py>, p: &T) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(p).map_err(|e| crate::errors::invalid(format!("internal: {e}")))?;
    json_to_py(py, &v)
}

/// Parameters from keyword arguments over the defaults. `caller` names the function in errors.
pub fn from_kwargs<T: Serialize + DeserializeOwned + Default>(
    kwargs: Option<&Bound<'_, PyDict>>,
    caller: &str,
) -> PyResult<T> {
    let mut v = serde_json::to_value(T::default())
        .map_err(|e| crate::errors::invalid(format!("internal: {e}")))?;
    let Some(kwargs) = kwargs else {
        return serde_json::from_value(v)
            .map_err(|e| crate::errors::invalid(format!("internal: {e}")));
    };
    let map = v
        .as_object_mut()
        .ok_or_else(|| crate::errors::invalid("internal: parameters are not a struct"))?;
    for (k, val) in kwargs.iter() {
        let name: String = k.extract()?;
        let Some(slot) = map.get_mut(&name) else {
            let mut known: Vec<&String> = map.keys().collect();
            known.sort();
            let known: Vec<&str> = known.iter().map(|s| s.as_str()).collect();
            return Err(PyTypeError::new_err(format!(
                "{caller}() got an unexpected keyword argument '{name}' (parameters: {})",
                known.join(", ")
            )));
        };
        let type_err = |want: &str| {
            PyTypeError::new_err(format!(
                "{caller}(): parameter '{name}' must be {want}, got {}",
                val.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_else(|_| "?".into())
            ))
        };
        let new = match slot {
            Value::Bool(_) => Value::Bool(val.extract::<bool>().map_err(|_| type_err("a bool"))?),
            Value::Number(n) if n.is_u64() => {
                if val.is_instance_of::<PyBool>() {
                    return Err(type_err("a non-negative int"));
                }
                let i: i128 = val.extract().map_err(|_| type_err("a non-negative int"))?;
                if i < 0 || i > u64::MAX as i128 {
                    return Err(crate::errors::invalid_parameter(
                        &name,
                        format!("{caller}(): parameter '{name}' must be a non-negative int below 2**64, got {i}"),
                    ));
                }
                Value::from(i as u64)
            }
            Value::Number(_) => {
                if val.is_instance_of::<PyBool>() {
                    return Err(type_err("a number"));
                }
                let f: f64 = val.extract().map_err(|_| type_err("a number"))?;
                serde_json::Number::from_f64(f)
                    .map(Value::Number)
                    .ok_or_else(|| {
                        crate::errors::invalid_parameter(&name, format!("{caller}(): parameter '{name}' must be finite, got {f}"))
                    })?
            }
            Value::String(_) if name == "method" => {
                let s: String = val
                    .extract()
                    .map_err(|_| type_err("a str ('gn', 'lm' or 'dogleg')"))?;
                let m: isam::Method = s.parse().map_err(crate::errors::to_py)?;
                serde_json::to_value(m)
                    .map_err(|e| crate::errors::invalid(format!("internal: {e}")))?
            }
            Value::String(_) => Value::String(val.extract().map_err(|_| type_err("a str"))?),
            _ => return Err(type_err("a supported value")),
        };
        *slot = new;
    }
    serde_json::from_value(v.clone()).map_err(|e| {
        // name the keyword whose value the struct refuses (a string field with an unknown value)
        let defaults = serde_json::to_value(T::default()).unwrap_or(Value::Null);
        let culprit = v.as_object().and_then(|m| {
            m.iter().find_map(|(k, val)| {
                let mut one = defaults.clone();
                one.as_object_mut()?.insert(k.clone(), val.clone());
                serde_json::from_value::<T>(one).is_err().then(|| k.clone())
            })
        });
        let name = culprit.unwrap_or_else(|| "parameters".to_string());
        crate::errors::invalid_parameter(&name, format!("{caller}(): parameter '{name}': {e}"))
    })
}
