//! Datasets: `load`, `Dataset`, `run` and `RunResult`.

use crate::convert::{landmarks_array, poses_array, values_to_dict};
use crate::errors::IntoPyResult;
use crate::factors::AnyFactor;
use crate::params::{from_kwargs, to_py};
use crate::solver::Isam;
use isam::io::Format;
use isam::runner::RunStats;
use isam::{BatchParams, IsamParams, UpdateStats, Values};
use numpy::IntoPyArray;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;

/// A dataset read from a file: measurements in replay order, the file's vertex values, the gauge.
#[pyclass(module = "isam._isam", frozen)]
pub struct Dataset {
    pub inner: isam::io::Dataset,
}

#[pymethods]
impl Dataset {
    /// The path the dataset was read from (the `name` given to `loads`).
    #[getter]
    fn path(&self) -> String {
        self.inner.path.display().to_string()
    }
    /// The file stem.
    #[getter]
    fn name(&self) -> String {
        self.inner.name()
    }
    /// "isam", "g2o" or "toro".
    #[getter]
    fn format(&self) -> &'static str {
        self.inner.format.name()
    }
    /// 2 or 3.
    #[getter]
    fn dimension(&self) -> usize {
        self.inner.dimension
    }
    /// Number of pose variables.
    #[getter]
    fn num_poses(&self) -> usize {
        self.inner.num_poses()
    }
    /// Number of landmark variables.
    #[getter]
    fn num_landmarks(&self) -> usize {
        self.inner.num_landmarks()
    }
    /// Number of measurements (entries), the gauge prior included.
    #[getter]
    fn num_entries(&self) -> usize {
        self.inner.entries.len()
    }
    /// Whether the file order was stably sorted by newest pose id for replay.
    #[getter]
    fn reordered(&self) -> bool {
        self.inner.reordered
    }
    /// Incremental steps as (start, end) entry ranges (a step per new pose).
    fn steps(&self) -> Vec<(usize, usize)> {
        self.inner
            .steps()
            .into_iter()
            .map(|r| (r.start, r.end))
            .collect()
    }
    /// Number of incremental steps.
    #[getter]
    fn num_steps(&self) -> usize {
        self.inner.steps().len()
    }
    /// Entries as (line, kind, keys): the 1-based source line (0 for the gauge prior), the
    /// measurement kind ("Prior", "BetweenPose2", ...) and the variable keys.
    fn entries(&self) -> Vec<(usize, String, Vec<u64>)> {
        self.inner
            .entries
            .iter()
            .map(|e| {
                (
                    e.line,
                    e.factor.name().to_string(),
                    e.keys().iter().map(|k| k.0).collect(),
                )
            })
            .collect()
    }
    /// The measurements as factor objects, in replay order.
    fn factors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for e in &self.inner.entries {
            l.append(
                AnyFactor(e.factor.clone()).into_py(py)?,
            )?;
        }
        Ok(l)
    }
    /// Initial values of every variable: vertices where the file has them, else dead reckoning.
    fn initial_values<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        values_to_dict(py, &self.inner.initial_values().py()?)
    }
    /// The file's VERTEX values (empty for iSAM text files).
    fn vertices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        values_to_dict(py, &self.inner.vertices)
    }
    fn __len__(&self) -> usize {
        self.inner.entries.len()
    }
    fn __repr__(&self) -> String {
        format!(
            "Dataset(name={:?}, format={}, dimension={}, poses={}, landmarks={}, entries={})",
            self.inner.name(),
            self.inner.format,
            self.inner.dimension,
            self.inner.num_poses(),
            self.inner.num_landmarks(),
            self.inner.entries.len()
        )
    }
}

fn parse_format(format: Option<&str>) -> PyResult<Option<Format>> {
    format.map(|f| f.parse::<Format>()).transpose().py()
}

/// Read a dataset (iSAM text, g2o or TORO; `format=None` detects it from the content).
#[pyfunction]
#[pyo3(signature = (path, format = None))]
pub fn load(py: Python<'_>, path: PathBuf, format: Option<&str>) -> PyResult<Dataset> {
    let format = parse_format(format)?;
    let inner = py.detach(|| isam::io::read(&path, format)).py()?;
    Ok(Dataset { inner })
}

/// Read a dataset from text; `name` stands for the path in errors.
#[pyfunction]
#[pyo3(signature = (text, name = "<input>", format = None))]
pub fn loads(text: &str, name: &str, format: Option<&str>) -> PyResult<Dataset> {
    let format = parse_format(format)?;
    Ok(Dataset {
        inner: isam::io::read_str(text, name, format).py()?,
    })
}

/// The outcome of `run`.
#[pyclass(module = "isam._isam", frozen)]
pub struct RunResult {
    stats: RunStats,
    per_step: Vec<UpdateStats>,
    batch: Option<isam::solver::BatchStats>,
    values: Values,
    dimension: usize,
    solver: Option<Py<Isam>>,
    /// With association: (line, measured id, decision, landmark or None) per landmark measurement.
    associations: Option<Vec<(usize, u64, &'static str, Option<u64>)>>,
}

impl RunResult {
    fn with_values<T>(&self, f: impl FnOnce(&Values) -> PyResult<T>) -> PyResult<T> {
        f(&self.values)
    }
}

#[pymethods]
impl RunResult {
    /// With `associate=`: one tuple per landmark measurement in arrival order, `(line, measured,
    /// decision, landmark)`: its line in the file, the file's landmark key (ignored by the
    /// association), the decision when it arrived ("landmark", "confirmed", "tentative",
    /// "rejected") and the landmark key it went to (None when rejected). None without association.
    fn associations(&self) -> Option<Vec<(usize, u64, &'static str, Option<u64>)>> {
        self.associations.clone()
    }
    /// Summary statistics: a dict with the keys of the CLI's `--stats` JSON (Rust `RunStats`).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.stats)
    }
    /// Per-step statistics of an incremental run as a dict of numpy arrays, one entry per step
    /// (the final batch step last), keyed by the Rust `UpdateStats` fields. Empty arrays in batch runs.
    #[getter]
    fn per_step<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let s = &self.per_step;
        // one numpy column per field; counts as int64
        macro_rules! col {
            ($name:ident $(as $t:ty)?) => {
                d.set_item(
                    stringify!($name),
                    s.iter()
                        .map(|x| x.$name $(as $t)?)
                        .collect::<Vec<_>>()
                        .into_pyarray(py),
                )?
            };
        }
        // Keep in sync with isam::UpdateStats (the test suite compares the keys with Isam.update()).
        col!(step as i64);
        col!(batch);
        col!(solved);
        col!(solved_rows as i64);
        col!(givens_rotations as i64);
        col!(work as i64);
        col!(nnz_r as i64);
        col!(new_variables as i64);
        col!(new_factors as i64);
        col!(seconds_linearize);
        col!(seconds_givens);
        col!(seconds_ordering);
        col!(seconds_factor);
        col!(seconds_solve);
        col!(seconds_total);
        Ok(d)
    }
    /// The batch optimizer's statistics (Rust `BatchStats`), None for incremental runs.
    #[getter]
    fn batch_stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match &self.batch {
            Some(b) => to_py(py, b),
            None => Ok(py.None().into_bound(py)),
        }
    }
    /// "incremental" or "batch".
    #[getter]
    fn mode(&self) -> String {
        self.stats.mode.name().to_string()
    }
    /// 2 or 3.
    #[getter]
    fn dimension(&self) -> usize {
        self.dimension
    }
    /// The solver at the end of an incremental run (R, ordering, estimate...); None for batch runs.
    #[getter]
    fn solver(&self, py: Python<'_>) -> Option<Py<Isam>> {
        self.solver.as_ref().map(|s| s.clone_ref(py))
    }
    /// The result: dict key -> value.
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        values_to_dict(py, &self.values)
    }
    /// The result of one variable, of any kind.
    fn estimate_of<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        crate::convert::variable_to_py(py, self.values.at(k).py()?)
    }
    /// The result of a Pose2 variable (`KindError`, a `TypeError`, for another kind).
    fn estimate_pose2<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Pose2"))
    }
    /// The result of a Pose3 variable (`KindError`, a `TypeError`, for another kind).
    fn estimate_pose3<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Pose3"))
    }
    /// The result of a Point2 variable as a numpy array (2,) (`KindError`, a `TypeError`, for another kind).
    fn estimate_point2<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Point2"))
    }
    /// The result of a Point3 variable as a numpy array (3,) (`KindError`, a `TypeError`, for another kind).
    fn estimate_point3<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Point3"))
    }
    /// Poses in pose-id order: (N, 3) [x y theta] in 2D, (N, 7) [x y z qx qy qz qw] in 3D.
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        poses_array(py, &self.values, self.dimension)
    }
    /// Landmarks in landmark-id order: (M, 2) or (M, 3).
    fn landmarks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        landmarks_array(py, &self.values, self.dimension)
    }
    fn __repr__(&self) -> String {
        format!(
            "RunResult(dataset={:?}, mode={}, poses={}, landmarks={}, chi2={}, seconds={:.3})",
            self.stats.dataset,
            self.stats.mode,
            self.stats.poses,
            self.stats.landmarks,
            self.stats.chi2,
            self.stats.total_seconds
        )
    }
}

/// Run a dataset as the CLI's `isam run` does: incrementally (one step per new pose, keyword
/// arguments = `IsamParams` fields) or with `batch=True` from its initial values (keyword arguments
/// = `BatchParams` fields, `method` "gn", "lm" or "dogleg"). `path` may be a loaded `Dataset`.
/// `associate` ("nn", "ml", "ml-exact", "ml-full") ignores the file's landmark ids and associates
/// online (incremental runs), with the chi-square `gate` and `covariance_scale` as in `isam run`.
/// `method="dogleg"` without `batch` runs the incremental dog leg (RISE). `init` ("odometry",
/// "file", "chordal", "incremental") chooses where a batch run starts, as `isam run --init`.
/// Releases the GIL.
#[pyfunction]
#[pyo3(signature = (path, batch = false, method = "gn", format = None, associate = None, gate = 0.99, covariance_scale = 1.0, init = None, **params))]
#[allow(clippy::too_many_arguments)]
pub fn run(
    py: Python<'_>,
    path: &Bound<'_, PyAny>,
    batch: bool,
    method: &str,
    format: Option<&str>,
    associate: Option<&str>,
    gate: f64,
    covariance_scale: f64,
    init: Option<&str>,
    params: Option<&Bound<'_, PyDict>>,
) -> PyResult<RunResult> {
    let mut read_seconds = 0.0;
    let owned: Option<isam::io::Dataset>;
    let dataset: &isam::io::Dataset = if let Ok(d) = path.cast::<Dataset>() {
        owned = None;
        let _ = &owned;
        &d.get().inner
    } else {
        let p: PathBuf = path
            .extract()
            .map_err(|_| PyTypeError::new_err("path must be a str, os.PathLike or isam.Dataset"))?;
        let format = parse_format(format)?;
        let t = std::time::Instant::now();
        owned = Some(py.detach(|| isam::io::read(&p, format)).py()?);
        read_seconds = t.elapsed().as_secs_f64();
        owned.as_ref().expect("just read")
    };
    let dimension = dataset.dimension;
    let associate = associate
        .map(|name| -> PyResult<isam::association::AssociationParams> {
            isam::association::AssociationParams::with_gate(name.parse().py()?, gate, covariance_scale).py()
        })
        .transpose()?;
    if batch && associate.is_some() {
        return Err(crate::errors::invalid("associate= needs an incremental run (batch=False)"));
    }
    // the keyword arguments with `method`, for either parameter struct
    let kw = PyDict::new(py);
    if let Some(p) = params {
        kw.update(p.as_mapping())?;
    }
    kw.set_item("method", method)?;
    if batch {
        let p: BatchParams = from_kwargs(Some(&kw), "run")?;
        let init: Option<isam::runner::Initialization> = init.map(|s| s.parse()).transpose().py()?;
        let mut r = py.detach(|| isam::runner::run_batch_from(dataset, &p, init)).py()?;
        r.stats.read_seconds = read_seconds;
        Ok(RunResult {
            stats: r.stats,
            per_step: Vec::new(),
            batch: Some(r.batch),
            values: r.values,
            dimension,
            solver: None,
            associations: None,
        })
    } else {
        if init.is_some() {
            return Err(crate::errors::invalid_parameter("init", "init= chooses where a batch run starts: it needs batch=True".to_string()));
        }
        let p: IsamParams = from_kwargs(Some(&kw), "run")?;
        let options = isam::runner::IncrementalOptions { associate, ..Default::default() };
        let mut r = py
            .detach(|| isam::runner::run_incremental_with(dataset, &p, options, |_, _| {}))
            .py()?;
        let associations = r.association.as_ref().map(|a| {
            a.decisions.iter().map(|&(line, measured, d)| (line, measured.0, d.name(), d.landmark().map(|k| k.0))).collect()
        });
        r.stats.read_seconds = read_seconds;
        let values = r.solver.estimate();
        let solver = Py::new(py, Isam::wrap(r.solver))?;
        Ok(RunResult {
            stats: r.stats,
            per_step: r.per_step,
            batch: None,
            values,
            dimension,
            solver: Some(solver),
            associations,
        })
    }
}
