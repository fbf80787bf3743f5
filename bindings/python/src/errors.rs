//! The package's exception classes and the mapping from [`isam::Error`].
//!
//! `IsamError` is the base of all; each variant of the Rust error enum has its own subclass, with the
//! variant's fields as attributes (`ParseError.file` / `.line`, `UnderConstrainedError.variables`...).
//! Each subclass also derives from the matching built-in exception, so that code written for plain
//! Python (or ported from GTSAM) catches them: `VariableError` is a `KeyError`, `FileError` an
//! `OSError`, `InvalidInputError` / `InvalidParameterError` / `ParseError` are `ValueError`s,
//! `NumericalError` an `ArithmeticError`, `UnderConstrainedError` a `RuntimeError`, `KindError` a
//! `TypeError`.
//!
//! An exception raised inside a Python callback of a `CustomFactor` while the solver runs is kept
//! ([`stash_callback_error`]) and re-raised, as itself, when the Rust error it caused reaches
//! Python ([`to_py`]), with a note naming the factor.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use std::cell::RefCell;

create_exception!(
    isam,
    IsamError,
    PyException,
    "Base class of every error raised by isam."
);

/// The subclasses of `IsamError`: name, built-in base, docstring.
const CLASSES: [(&str, &str, &str); 8] = [
    ("ParseError", "ValueError", "A dataset record could not be read; `.file` and `.line` (1-based, 0 for the whole file) say where, `.message` what. Also a ValueError."),
    ("FileError", "OSError", "Reading or writing a file failed; `.path` names it, `.errno` is the OS error number (or None). Also an OSError."),
    ("InvalidInputError", "ValueError", "A noise model, measurement, value or array that is not usable (non-finite, not positive definite, wrong shape or size...). Also a ValueError."),
    ("InvalidParameterError", "ValueError", "A parameter out of its documented range; `.name` is the parameter. Also a ValueError."),
    ("VariableError", "KeyError", "A key that is not (or already) a variable of the problem; `.key` is its name (`x12`, `l5`). Also a KeyError."),
    ("UnderConstrainedError", "RuntimeError", "The linear system is rank deficient; `.variables` lists the undetermined variables (`x12`, `l5`), `.detail` what was detected. Also a RuntimeError."),
    ("NumericalError", "ArithmeticError", "The numerical solution became non-finite. Also an ArithmeticError."),
    ("KindError", "TypeError", "A variable of another kind than the call expects (estimate_pose2 of a Pose3...). Also a TypeError."),
];

/// One exception class of the package.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// `ParseError`
    Parse = 0,
    /// `FileError`
    File = 1,
    /// `InvalidInputError`
    InvalidInput = 2,
    /// `InvalidParameterError`
    InvalidParameter = 3,
    /// `VariableError`
    Variable = 4,
    /// `UnderConstrainedError`
    UnderConstrained = 5,
    /// `NumericalError`
    Numerical = 6,
    /// `KindError`
    Kind = 7,
}

static TYPES: PyOnceLock<Vec<Py<PyType>>> = PyOnceLock::new();

fn types(py: Python<'_>) -> &Vec<Py<PyType>> {
    TYPES.get_or_init(py, || {
        let builtins = py.import("builtins").expect("builtins");
        let type_ = builtins.getattr("type").expect("type");
        let base_exception_str = builtins.getattr("BaseException").and_then(|b| b.getattr("__str__")).expect("BaseException.__str__");
        CLASSES
            .iter()
            .map(|(name, builtin, doc)| {
                let bases = PyTuple::new(py, [py.get_type::<IsamError>().into_any(), builtins.getattr(*builtin).expect("built-in exception")]).expect("tuple");
                let dict = PyDict::new(py);
                dict.set_item("__doc__", *doc).expect("dict");
                dict.set_item("__module__", "isam").expect("dict");
                if *builtin == "KeyError" {
                    // KeyError's str() quotes its message ("'variable x1: ...'"); print it plainly
                    dict.set_item("__str__", &base_exception_str).expect("dict");
                }
                type_.call1((*name, bases, dict)).expect("exception class").cast_into::<PyType>().expect("a type").unbind()
            })
            .collect()
    })
}

/// An exception of `class` with `message`.
pub fn new_err(class: Class, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| PyErr::from_type(types(py)[class as usize].bind(py).clone(), message))
}

fn with_attrs(py: Python<'_>, class: Class, message: String, attrs: &[(&str, Bound<'_, PyAny>)]) -> PyErr {
    let err = new_err(class, message);
    let value = err.value(py);
    for (name, v) in attrs {
        // Setting an attribute on a fresh exception instance cannot fail in practice; ignore if it does.
        let _ = value.setattr(*name, v);
    }
    err
}

thread_local! {
    /// The exception a custom factor's callback raised, with the message of the Rust error that
    /// carries it out of the solver.
    static PENDING: RefCell<Option<(String, PyErr)>> = const { RefCell::new(None) };
}

/// Keep `err` (raised by a callback, or a more precise error than the Rust one that will carry it
/// out of the solver) until the Rust error whose message contains `message` reaches [`to_py`].
pub fn stash_callback_error(message: &str, err: PyErr) {
    PENDING.with(|p| *p.borrow_mut() = Some((message.to_string(), err)));
}

fn take_callback_error(message: &str) -> Option<PyErr> {
    PENDING.with(|p| {
        let mut slot = p.borrow_mut();
        match slot.as_ref() {
            Some((m, _)) if message.contains(m.as_str()) => slot.take().map(|(_, e)| e),
            _ => None,
        }
    })
}

/// Convert a library error to the matching Python exception (the exception a custom factor's
/// callback raised, when that is what caused it).
pub fn to_py(e: isam::Error) -> PyErr {
    let message = e.to_string();
    if let Some(err) = take_callback_error(&message) {
        return err;
    }
    Python::attach(|py| {
        let s = |v: String| v.into_pyobject(py).expect("str").into_any();
        match e {
            isam::Error::Parse { file, line, message: m } => with_attrs(
                py,
                Class::Parse,
                message,
                &[
                    ("file", s(file.display().to_string())),
                    ("line", line.into_pyobject(py).expect("int").into_any()),
                    ("message", s(m)),
                ],
            ),
            isam::Error::Io { path, source } => with_attrs(
                py,
                Class::File,
                message,
                &[
                    // `.errno` only: with OSError's `filename` / `strerror` set, str() would be
                    // OSError's "[Errno n] ...: 'path'" instead of the library's message
                    ("path", s(path.display().to_string())),
                    ("errno", source.raw_os_error().into_pyobject(py).expect("int").into_any()),
                ],
            ),
            isam::Error::InvalidInput(_) => new_err(Class::InvalidInput, message),
            isam::Error::InvalidParameter { name, .. } => invalid_parameter(name, message),
            isam::Error::Key { key, .. } => with_attrs(py, Class::Variable, message, &[("key", s(key.to_string()))]),
            isam::Error::UnderConstrained { variables, detail } => with_attrs(
                py,
                Class::UnderConstrained,
                message,
                &[
                    (
                        "variables",
                        variables.iter().map(|k| k.to_string()).collect::<Vec<_>>().into_pyobject(py).expect("list").into_any(),
                    ),
                    ("detail", s(detail)),
                ],
            ),
            isam::Error::Numerical(_) => new_err(Class::Numerical, message),
            #[allow(unreachable_patterns)]
            _ => PyErr::new::<IsamError, _>(message),
        }
    })
}

/// `Result<T, isam::Error>` → `PyResult<T>`.
pub trait IntoPyResult<T> {
    /// Map the error with [`to_py`].
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for isam::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

/// An `InvalidInputError` (a `ValueError`) with a message.
pub fn invalid(message: impl Into<String>) -> PyErr {
    new_err(Class::InvalidInput, message)
}

/// An `InvalidParameterError` (a `ValueError`) for parameter `name`, with `.name` set.
pub fn invalid_parameter(name: &str, message: impl Into<String>) -> PyErr {
    Python::attach(|py| {
        with_attrs(py, Class::InvalidParameter, message.into(), &[("name", name.into_pyobject(py).expect("str").into_any())])
    })
}

/// Add the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("IsamError", py.get_type::<IsamError>())?;
    for ((name, _, _), ty) in CLASSES.iter().zip(types(py)) {
        m.add(*name, ty.bind(py))?;
    }
    Ok(())
}
