//! The one error type of the library: every fallible public function returns [`Result`].
//!
//! Errors name what is wrong and, where it applies, where: the file and line of a dataset record,
//! the variables of an under-constrained system, the parameter that is out of range.

use crate::key::Key;
use std::path::PathBuf;

/// Everything that can go wrong in the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A dataset record could not be read.
    #[error("{}: line {line}: {message}", file.display())]
    Parse {
        /// The file being read (or `<input>` for in-memory text).
        file: PathBuf,
        /// The 1-based line number of the offending record (0 when the problem is the whole file).
        line: usize,
        /// What is wrong and what was expected.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A noise model, measurement or value that is not usable (non-finite, not positive definite...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A parameter out of its documented range.
    #[error("invalid parameter `{name}`: {message}")]
    InvalidParameter {
        /// The parameter's field name.
        name: &'static str,
        /// Why the value is rejected.
        message: String,
    },
    /// A key that is not (or already) in the problem.
    #[error("variable {key}: {message}")]
    Key {
        /// The variable's key (displayed as `x12` / `l5`).
        key: Key,
        /// What is wrong with it.
        message: String,
    },
    /// The linear system is rank deficient: the listed variables are not determined by the factors.
    #[error("under-constrained system: the variables {} are not determined by the measurements ({detail})", quoted(variables))]
    UnderConstrained {
        /// Keys of the variables involved (displayed as `x12` / `l5`).
        variables: Vec<Key>,
        /// What was detected (which pivot vanished, which component lacks a prior...).
        detail: String,
    },
    /// The numerical solution became non-finite.
    #[error("numerical failure: {0}")]
    Numerical(String),
}

impl Error {
    /// [`Error::Key`] for `key` with `message`.
    pub fn key(key: Key, message: impl Into<String>) -> Error {
        Error::Key { key, message: message.into() }
    }
}

/// `["x1", "l2"]`: keys as a quoted list, for messages.
fn quoted(keys: &[Key]) -> String {
    let items: Vec<String> = keys.iter().map(|k| format!("\"{k}\"")).collect();
    format!("[{}]", items.join(", "))
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
