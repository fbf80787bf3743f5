//! The package's exception classes and the mapping from [`isam::Error`].
//!
//! `IsamError` is the base of all; each variant of the Rust error enum has its own subclass, with the
//! variant's fields as attributes (`ParseError.file` / `.line`, `UnderConstrainedError.variables`...).

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    isam,
    IsamError,
    PyException,
    "Base class of every error raised by isam."
);
create_exception!(isam, ParseError, IsamError, "A dataset record could not be read; `.file` and `.line` (1-based, 0 for the whole file) say where, `.message` what.");
create_exception!(
    isam,
    FileError,
    IsamError,
    "Reading or writing a file failed; `.path` names it."
);
create_exception!(isam, InvalidInputError, IsamError, "A noise model, measurement or value that is not usable (non-finite, not positive definite, wrong size...).");
create_exception!(
    isam,
    InvalidParameterError,
    IsamError,
    "A solver parameter out of its documented range; `.name` is the parameter."
);
create_exception!(
    isam,
    VariableError,
    IsamError,
    "A key that is not (or already) a variable of the problem; `.key` is its name (`x12`, `l5`)."
);
create_exception!(isam, UnderConstrainedError, IsamError, "The linear system is rank deficient; `.variables` lists the undetermined variables (`x12`, `l5`), `.detail` what was detected.");
create_exception!(
    isam,
    NumericalError,
    IsamError,
    "The numerical solution became non-finite."
);

fn with_attrs<T: pyo3::PyTypeInfo>(
    py: Python<'_>,
    message: String,
    attrs: &[(&str, Py<PyAny>)],
) -> PyErr {
    let err = PyErr::new::<T, _>(message);
    let value = err.value(py);
    for (name, v) in attrs {
        // Setting an attribute on a fresh exception instance cannot fail in practice; ignore if it does.
        let _ = value.setattr(*name, v.bind(py));
    }
    err
}

/// Convert a library error to the matching Python exception.
pub fn to_py(e: isam::Error) -> PyErr {
    let message = e.to_string();
    Python::attach(|py| {
        let obj = |v: Bound<'_, PyAny>| v.unbind();
        match e {
            isam::Error::Parse {
                file,
                line,
                message: m,
            } => with_attrs::<ParseError>(
                py,
                message,
                &[
                    (
                        "file",
                        obj(file
                            .display()
                            .to_string()
                            .into_pyobject(py)
                            .expect("str")
                            .into_any()),
                    ),
                    ("line", obj(line.into_pyobject(py).expect("int").into_any())),
                    ("message", obj(m.into_pyobject(py).expect("str").into_any())),
                ],
            ),
            isam::Error::Io { path, source } => with_attrs::<FileError>(
                py,
                message,
                &[
                    (
                        "path",
                        obj(path
                            .display()
                            .to_string()
                            .into_pyobject(py)
                            .expect("str")
                            .into_any()),
                    ),
                    (
                        "errno",
                        obj(source
                            .raw_os_error()
                            .into_pyobject(py)
                            .expect("int")
                            .into_any()),
                    ),
                ],
            ),
            isam::Error::InvalidInput(_) => PyErr::new::<InvalidInputError, _>(message),
            isam::Error::InvalidParameter { name, .. } => with_attrs::<InvalidParameterError>(
                py,
                message,
                &[("name", obj(name.into_pyobject(py).expect("str").into_any()))],
            ),
            isam::Error::Key { key, .. } => with_attrs::<VariableError>(
                py,
                message,
                &[("key", obj(key.to_string().into_pyobject(py).expect("str").into_any()))],
            ),
            isam::Error::UnderConstrained { variables, detail } => {
                with_attrs::<UnderConstrainedError>(
                    py,
                    message,
                    &[
                        (
                            "variables",
                            obj(variables.iter().map(|k| k.to_string()).collect::<Vec<_>>().into_pyobject(py).expect("list").into_any()),
                        ),
                        (
                            "detail",
                            obj(detail.into_pyobject(py).expect("str").into_any()),
                        ),
                    ],
                )
            }
            isam::Error::Numerical(_) => PyErr::new::<NumericalError, _>(message),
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

/// An `InvalidInputError` with a message.
pub fn invalid(message: impl Into<String>) -> PyErr {
    PyErr::new::<InvalidInputError, _>(message.into())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("IsamError", py.get_type::<IsamError>())?;
    m.add("ParseError", py.get_type::<ParseError>())?;
    m.add("FileError", py.get_type::<FileError>())?;
    m.add("InvalidInputError", py.get_type::<InvalidInputError>())?;
    m.add(
        "InvalidParameterError",
        py.get_type::<InvalidParameterError>(),
    )?;
    m.add("VariableError", py.get_type::<VariableError>())?;
    m.add(
        "UnderConstrainedError",
        py.get_type::<UnderConstrainedError>(),
    )?;
    m.add("NumericalError", py.get_type::<NumericalError>())?;
    Ok(())
}
