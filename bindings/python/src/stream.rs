//! `Stream`: online iSAM fed record by record (the library's `RecordStream`, as `isam stream`).

use crate::convert::{from_dmatrix, variable_to_py};
use crate::errors::IntoPyResult;
use crate::params::from_kwargs;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::Mutex;

/// Online iSAM: `push(line)` records (iSAM text by default) as they arrive; each returns the steps
/// it completed, as dicts `{"step", "pose", "estimate", "covariance" (with covariance=True),
/// "associations" (with associate=...), "seconds"}`. A step completes when a record introduces a new
/// pose, or on `end_step()`; `finish()` ends the input (final batch step) and returns the last
/// step's dict (or None) and a summary dict. Keyword arguments are `IsamParams` fields.
#[pyclass(module = "isam._isam")]
pub struct Stream {
    inner: Mutex<Option<isam::runner::RecordStream>>,
    lines: usize,
    associating: bool,
}

fn report_to_py<'py>(py: Python<'py>, r: &isam::runner::StepReport, associating: bool) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", r.step)?;
    d.set_item("pose", r.pose.map(|k| k.0))?;
    match &r.estimate {
        Some(v) => d.set_item("estimate", variable_to_py(py, v)?)?,
        None => d.set_item("estimate", py.None())?,
    }
    if let Some(m) = &r.covariance {
        d.set_item("covariance", from_dmatrix(py, m)?)?;
    }
    if associating {
        let l = PyList::empty(py);
        for &(line, measured, decision) in &r.decisions {
            l.append((line, measured.0, decision.name(), decision.landmark().map(|k| k.0)))?;
        }
        d.set_item("associations", l)?;
    }
    d.set_item("seconds", r.seconds)?;
    Ok(d)
}

impl Stream {
    fn with<T>(&self, f: impl FnOnce(&mut isam::runner::RecordStream) -> isam::Result<T>) -> PyResult<T> {
        let mut guard = self.inner.lock().map_err(|_| crate::errors::invalid("the stream is poisoned by an earlier panic"))?;
        let stream = guard.as_mut().ok_or_else(|| crate::errors::invalid("the stream is finished"))?;
        f(stream).py()
    }
}

#[pymethods]
impl Stream {
    #[new]
    #[pyo3(signature = (associate = None, gate = 0.99, covariance_scale = 1.0, covariance = false, format = "isam", **params))]
    fn new(
        associate: Option<&str>,
        gate: f64,
        covariance_scale: f64,
        covariance: bool,
        format: &str,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Stream> {
        let format: isam::io::Format = format.parse().py()?;
        let associate = associate
            .map(|name| -> PyResult<isam::association::AssociationParams> {
                isam::association::AssociationParams::with_gate(name.parse().py()?, gate, covariance_scale).py()
            })
            .transpose()?;
        let associating = associate.is_some();
        let p: isam::IsamParams = from_kwargs(params, "Stream")?;
        let solver = isam::Isam::new(p).py()?;
        let inner = isam::runner::RecordStream::new(solver, format, associate, covariance).py()?;
        Ok(Stream { inner: Mutex::new(Some(inner)), lines: 0, associating })
    }
    /// Feed one line (a record, or empty to end the step); returns the completed steps' dicts.
    fn push<'py>(&mut self, py: Python<'py>, line: &str) -> PyResult<Bound<'py, PyList>> {
        self.lines += 1;
        let n = self.lines;
        let reports = self.with(|s| s.push_line(line, n))?;
        let out = PyList::empty(py);
        for r in &reports {
            out.append(report_to_py(py, r, self.associating)?)?;
        }
        Ok(out)
    }
    /// End the pending step now; its dict, or None when nothing is pending.
    fn end_step<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let report = self.with(|s| s.end_step())?;
        report.map(|r| report_to_py(py, &r, self.associating)).transpose()
    }
    /// The current estimate (dict key -> value).
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let values = self.with(|s| Ok(s.solver().estimate()))?;
        crate::convert::values_to_dict(py, &values)
    }
    /// End of input: the last step's dict (or None) and `{"steps", "chi2", "landmarks"}` after the
    /// final batch step. The stream cannot be used afterwards.
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<(Option<Bound<'py, PyDict>>, Bound<'py, PyDict>)> {
        let stream = self
            .inner
            .lock()
            .map_err(|_| crate::errors::invalid("the stream is poisoned by an earlier panic"))?
            .take()
            .ok_or_else(|| crate::errors::invalid("the stream is finished"))?;
        let (last, end) = stream.finish().py()?;
        let last = last.map(|r| report_to_py(py, &r, self.associating)).transpose()?;
        let summary = PyDict::new(py);
        summary.set_item("steps", end.steps)?;
        summary.set_item("chi2", end.solver.chi2().py()?)?;
        summary.set_item("landmarks", end.landmarks)?;
        Ok((last, summary))
    }
}
