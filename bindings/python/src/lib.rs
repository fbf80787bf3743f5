//! Python bindings of the `isam` crate: `import isam`.
//!
//! A thin layer: every class wraps a library type, every error becomes an exception of the
//! package ([`errors`]), parameters are keyword arguments mirroring the Rust structs ([`params`]),
//! and the long-running calls (`Isam.update`, `run`, `optimize`, `load`) release the GIL.
//!
//! - [`geometry`] — `Pose2`, `Pose3` (points are numpy arrays)
//! - [`noise`] — `Gaussian`
//! - [`factors`] — `Factor` and its subclasses
//! - [`custom`] — `CustomFactor` (factors written in Python) and its name registry
//! - [`solver`] — `Isam`, `optimize`, `BatchResult`
//! - [`dataset`] — `load`, `loads`, `Dataset`, `run`, `RunResult`

use pyo3::prelude::*;

/// jemalloc for the solver's allocations (reorderings and batch steps free and rebuild R's rows
/// and the linearization: many small vectors, ~15% of a run with the system allocator), as in the
/// CLI (`crates/isam-cli/src/main.rs` says why not mimalloc). It allocates only the extension's
/// Rust memory (the build is prefixed: Python's own malloc is untouched), and is built without
/// initial-exec TLS, which a library loaded by `dlopen` may not have.
#[cfg(not(target_env = "msvc"))]
#[global_allocator]
static GLOBAL: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

/// mimalloc under MSVC, where jemalloc does not build (without `no_thp`: that would turn
/// transparent huge pages off for the user's whole Python process).
#[cfg(target_env = "msvc")]
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod convert;
mod custom;
mod dataset;
mod errors;
mod factors;
mod geometry;
mod noise;
mod params;
mod solver;
mod stream;

/// The key of pose `index` (`x<index>`), as an int.
#[pyfunction]
#[pyo3(name = "X")]
fn key_x(index: &Bound<'_, PyAny>) -> PyResult<u64> {
    symbol("x", index)
}

/// The key of landmark `index` (`l<index>`), as an int.
#[pyfunction]
#[pyo3(name = "L")]
fn key_l(index: &Bound<'_, PyAny>) -> PyResult<u64> {
    symbol("l", index)
}

/// The key of a character and an index (< 2**56), as GTSAM's `symbol('x', 3)`.
#[pyfunction]
fn symbol(character: &str, index: &Bound<'_, PyAny>) -> PyResult<u64> {
    let index = convert::count(index, "symbol index").map_err(|e| {
        if e.is_instance_of::<pyo3::exceptions::PyValueError>(index.py()) {
            errors::invalid(format!("symbol index must be an int in [0, 2**56), got {index}"))
        } else {
            e
        }
    })?;
    let b = character.as_bytes();
    if b.len() != 1 || !b[0].is_ascii_graphic() {
        return Err(errors::invalid(format!(
            "symbol character must be one printable ASCII character, got {character:?}"
        )));
    }
    if index >= 1u64 << 56 {
        return Err(errors::invalid(format!(
            "symbol index must be below 2**56, got {index}"
        )));
    }
    Ok(isam::Key::symbol(b[0], index).0)
}

/// A key's name: "x12", "l5".
#[pyfunction]
fn key_name(key: &Bound<'_, PyAny>) -> PyResult<String> {
    Ok(convert::key(key)?.to_string())
}

/// A key's character ("x", "l", ...).
#[pyfunction]
fn key_char(key: &Bound<'_, PyAny>) -> PyResult<String> {
    Ok((convert::key(key)?.character() as char).to_string())
}

/// A key's index.
#[pyfunction]
fn key_index(key: &Bound<'_, PyAny>) -> PyResult<u64> {
    Ok(convert::key(key)?.index())
}

/// Let the numeric kernels use up to `threads` threads (1 or 2): the batch factorizations of
/// large problems split their elimination tree over two, and the batch linearizations of graphs
/// of 1000 factors or more (custom Python factors excepted: they hold the interpreter lock) split
/// the factors. The results are the same bit for bit.
#[pyfunction]
fn set_threads(threads: i64) -> PyResult<()> {
    if !(1..=2).contains(&threads) {
        return Err(pyo3::exceptions::PyValueError::new_err(format!("threads must be 1 or 2, got {threads}")));
    }
    isam::sparse::parallel::set_threads(threads as usize);
    Ok(())
}

/// The number of threads the numeric kernels use (see `set_threads`; an environment variable
/// ISAM_THREADS that is not a positive integer is ignored, with a warning at import).
#[pyfunction]
fn threads() -> usize {
    isam::sparse::parallel::threads()
}

#[pymodule]
fn _isam(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<geometry::Pose2>()?;
    m.add_class::<geometry::Pose3>()?;
    m.add_class::<noise::Gaussian>()?;
    m.add_class::<factors::Factor>()?;
    m.add_class::<factors::PriorFactor>()?;
    m.add_class::<factors::BetweenFactorPose2>()?;
    m.add_class::<factors::BetweenFactorPose3>()?;
    m.add_class::<factors::PosePoint2Factor>()?;
    m.add_class::<factors::PosePoint3Factor>()?;
    m.add_class::<factors::RangeBearingFactor2>()?;
    m.add_class::<factors::BearingFactor2>()?;
    m.add_class::<custom::CustomFactor>()?;
    custom::register_kind()?;
    m.add_function(wrap_pyfunction!(custom::register_custom_factor, m)?)?;
    m.add_function(wrap_pyfunction!(custom::registered_custom_factors, m)?)?;
    m.add_class::<solver::Isam>()?;
    m.add_class::<solver::BatchResult>()?;
    m.add_class::<dataset::Dataset>()?;
    m.add_class::<dataset::RunResult>()?;
    m.add_class::<stream::Stream>()?;
    m.add_function(wrap_pyfunction!(key_x, m)?)?;
    m.add_function(wrap_pyfunction!(key_l, m)?)?;
    m.add_function(wrap_pyfunction!(symbol, m)?)?;
    m.add_function(wrap_pyfunction!(key_name, m)?)?;
    m.add_function(wrap_pyfunction!(key_char, m)?)?;
    m.add_function(wrap_pyfunction!(key_index, m)?)?;
    m.add_function(wrap_pyfunction!(set_threads, m)?)?;
    m.add_function(wrap_pyfunction!(threads, m)?)?;
    m.add_function(wrap_pyfunction!(solver::optimize, m)?)?;
    m.add_function(wrap_pyfunction!(solver::default_batch_params, m)?)?;
    m.add_function(wrap_pyfunction!(
        solver::conservative_landmark_covariance,
        m
    )?)?;
    m.add_function(wrap_pyfunction!(dataset::load, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::loads, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::run, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    if let Err(e) = isam::sparse::parallel::threads_from_environment() {
        let py = m.py();
        PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyRuntimeWarning>(), &std::ffi::CString::new(format!("{e}; ignored")).unwrap_or_default(), 1)?;
    }
    Ok(())
}
