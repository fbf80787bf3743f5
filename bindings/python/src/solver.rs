//! `Isam` (the incremental solver), `optimize` and `BatchResult` (batch solves), and the sparsity
//! pattern of R.

use crate::convert::{
    dict_to_values, from_dmatrix, landmarks_array, poses_array, values_to_dict, variable,
    variable_to_py,
};
use crate::errors::IntoPyResult;
use crate::factors::extract;
use crate::params::{from_kwargs, params_dict, to_py};
use isam::covariance::Covariances;
use isam::sparse::{RBlock, SqrtInformation};
use isam::{BatchParams, IsamParams, Values};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// Block positions (row, col) of the nonzero blocks of R, upper triangle, diagonal included.
pub fn block_pattern(r: &SqrtInformation) -> (Vec<i64>, Vec<i64>) {
    r.blocks().map(|b| (b.row_position() as i64, b.col_position() as i64)).unzip()
}

/// Scalar (row, col) of every structural nonzero of R (upper triangle of the diagonal blocks and
/// the full off-diagonal blocks); as many as `nnz_r`. Scalar row by scalar row.
pub fn scalar_pattern(r: &SqrtInformation) -> (Vec<i64>, Vec<i64>) {
    let n = r.nnz();
    let (mut rows, mut cols) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let blocks: Vec<RBlock<'_>> = r.blocks().collect();
    for row in blocks.chunk_by(|a, b| a.row_position() == b.row_position()) {
        let o = r.scalar_offset(row[0].row_position());
        for i in 0..row[0].rows() {
            for (k, block) in row.iter().enumerate() {
                let oc = r.scalar_offset(block.col_position());
                for j in 0..block.cols() {
                    if k == 0 && j < i {
                        continue;
                    }
                    rows.push((o + i) as i64);
                    cols.push((oc + j) as i64);
                }
            }
        }
    }
    (rows, cols)
}

/// Dense R (n x n, row-major) and d (n).
pub fn dense(r: &SqrtInformation) -> (Vec<f64>, Vec<f64>, usize) {
    let n = r.dim();
    // to_dense() is column-major: its transpose's storage is R row-major
    let m = r.to_dense().transpose().as_slice().to_vec();
    (m, r.rhs_dense().as_slice().to_vec(), n)
}

fn pair<'py>(py: Python<'py>, (a, b): (Vec<i64>, Vec<i64>)) -> PyResult<Bound<'py, PyTuple>> {
    PyTuple::new(
        py,
        [a.into_pyarray(py).into_any(), b.into_pyarray(py).into_any()],
    )
}

fn dimension_of(values: &Values) -> usize {
    if values
        .iter()
        .any(|(_, v)| v.is::<isam::geometry::Pose3>() || v.is::<isam::geometry::Point3>())
    {
        3
    } else {
        2
    }
}

/// The incremental iSAM solver. Keyword arguments are the fields of the Rust `IsamParams`, with its
/// defaults (`Isam.default_params()`).
#[pyclass(module = "isam._isam")]
pub struct Isam {
    pub inner: isam::Isam,
}

#[pymethods]
impl Isam {
    #[new]
    #[pyo3(signature = (**params))]
    fn new(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: IsamParams = from_kwargs(params, "Isam")?;
        Ok(Isam {
            inner: isam::Isam::new(p).py()?,
        })
    }
    /// The defaults of every parameter, as a dict (the Rust `IsamParams::default()`).
    #[staticmethod]
    fn default_params<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        params_dict(py, &IsamParams::default())
    }
    /// This solver's parameters.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        params_dict(py, self.inner.params())
    }
    /// Add a variable with its initial value (Pose2, Pose3, or a point as an array of 2 or 3).
    fn add_variable(&mut self, key: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let k = crate::convert::key(key)?;
        self.inner.add_variable(k, variable(value)?).py()
    }
    /// Add a factor over variables already added; it enters R at the next update(). Returns the
    /// factor's id (for remove_factor).
    fn add_factor(&mut self, factor: &Bound<'_, PyAny>) -> PyResult<u64> {
        let f = extract(factor)?;
        self.inner.add_factor(f.boxed()).py().map(|id| id.0)
    }
    /// Add several factors (stops at the first error; the ones before it stay added). Returns their ids.
    fn add_factors(&mut self, factors: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
        let mut ids = Vec::new();
        for f in factors.try_iter()? {
            ids.push(self.add_factor(&f?)?);
        }
        Ok(ids)
    }
    /// Remove a factor by the id add_factor returned; takes effect by a batch step at the next update().
    fn remove_factor(&mut self, factor_id: u64) -> PyResult<()> {
        self.inner.remove_factor(isam::solver::FactorId(factor_id)).py()
    }
    /// Remove a variable and every factor on it; takes effect by a batch step at the next update().
    fn remove_variable(&mut self, key: &Bound<'_, PyAny>) -> PyResult<()> {
        let k = crate::convert::key(key)?;
        self.inner.remove_variable(k).py()
    }
    /// Save the complete solver state to `path` (versioned, written atomically).
    fn save(&self, path: std::path::PathBuf) -> PyResult<()> {
        self.inner.save(&path).py()
    }
    /// Load a solver saved by save().
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Isam> {
        Ok(Isam { inner: isam::Isam::load(&path).py()? })
    }
    /// The robust cost (equal to chi2() when no factor has a robust kernel).
    fn robust_chi2(&self) -> PyResult<f64> {
        self.inner.robust_chi2().py()
    }
    /// Process everything added since the last update as one step; returns its statistics
    /// (the Rust `UpdateStats` fields). Releases the GIL.
    fn update<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let inner = &mut self.inner;
        let stats = py.detach(|| inner.update()).py()?;
        to_py(py, &stats)
    }
    /// A batch step now (relinearize, reorder, refactor, solve); returns its statistics.
    fn batch_step<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let inner = &mut self.inner;
        let stats = py.detach(|| inner.batch_step()).py()?;
        to_py(py, &stats)
    }
    /// End of a run: the final batch step if `final_batch` (its statistics), else a pending solve (None).
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let inner = &mut self.inner;
        match py.detach(|| inner.finish()).py()? {
            Some(s) => to_py(py, &s),
            None => Ok(py.None().into_bound(py)),
        }
    }
    /// The current estimate: a dict key -> value (Pose2 / Pose3 / numpy point).
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        values_to_dict(py, &self.inner.estimate())
    }
    /// The current estimate of one variable.
    fn estimate_of<'py>(
        &self,
        py: Python<'py>,
        key: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let v = self.inner.estimate_of(crate::convert::key(key)?).py()?;
        variable_to_py(py, &v)
    }
    /// Current pose estimates in pose-id order: (N, 3) [x y theta] or (N, 7) [x y z qx qy qz qw].
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let e = self.inner.estimate();
        poses_array(py, &e, dimension_of(&e))
    }
    /// Current landmark estimates in landmark-id order: (M, 2) or (M, 3).
    fn landmarks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let e = self.inner.estimate();
        landmarks_array(py, &e, dimension_of(&e))
    }
    /// The linearization point of R and d, as a dict.
    fn linearization_point<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        values_to_dict(py, &self.inner.linearization_point())
    }
    /// chi2 = sum of squared whitened residuals at the current estimate.
    fn chi2(&self) -> PyResult<f64> {
        self.inner.chi2().py()
    }
    /// chi2 / (m - n) (NaN when m <= n).
    fn normalized_chi2(&self) -> PyResult<f64> {
        let g = self.inner.graph();
        let (m, n) = (g.measurement_rows(), g.dim());
        let c = self.inner.chi2().py()?;
        Ok(if m > n { c / (m - n) as f64 } else { f64::NAN })
    }
    /// Keys of all variables, in the order they were added.
    fn keys(&self) -> Vec<u64> {
        self.inner.graph().keys().iter().map(|k| k.0).collect()
    }
    /// Keys by position in R (the current elimination ordering).
    fn ordering(&self) -> Vec<u64> {
        let g = self.inner.graph();
        self.inner
            .ordering()
            .order
            .iter()
            .map(|&v| g.key(v).0)
            .collect()
    }
    #[getter]
    fn num_variables(&self) -> usize {
        self.inner.graph().num_variables()
    }
    #[getter]
    fn num_factors(&self) -> usize {
        self.inner.graph().num_factors()
    }
    /// Scalar dimension n of all variables.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.graph().dim()
    }
    /// Steps (updates) processed.
    #[getter]
    fn steps(&self) -> usize {
        self.inner.steps()
    }
    #[getter]
    fn batch_steps(&self) -> usize {
        self.inner.batch_steps()
    }
    #[getter]
    fn total_givens_rotations(&self) -> usize {
        self.inner.total_givens_rotations()
    }
    /// Solves that back-substituted only the new variables' rows (see `full_back_substitution`).
    #[getter]
    fn partial_solves(&self) -> usize {
        self.inner.partial_solves()
    }
    /// Structural nonzeros of R.
    #[getter]
    fn nnz_r(&self) -> usize {
        self.inner.sqrt_information().nnz()
    }
    /// (rows, cols) int arrays: block positions of the nonzero blocks of R (see ordering()).
    fn r_block_pattern<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        pair(py, block_pattern(self.inner.sqrt_information()))
    }
    /// (rows, cols) int arrays: scalar coordinates of R's structural nonzeros (len == nnz_r).
    fn r_nonzeros<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        pair(py, scalar_pattern(self.inner.sqrt_information()))
    }
    /// (R, d) as dense numpy arrays (n x n and n) in the current ordering. For small problems
    /// (n <= 5000; use r_nonzeros() for larger ones).
    fn r_dense<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let n_total = self.inner.sqrt_information().dim();
        if n_total > 5000 {
            return Err(crate::errors::InvalidInputError::new_err(format!(
                "r_dense: n = {n_total} would allocate {} MB; use r_nonzeros() or r_block_pattern() instead",
                n_total * n_total * 8 / 1_000_000
            )));
        }
        let (m, d, n) = dense(self.inner.sqrt_information());
        PyTuple::new(
            py,
            [
                crate::convert::array2(py, n, n, m)?,
                crate::convert::array1(py, d),
            ],
        )
    }
    /// The marginal covariance of one variable (d x d, its tangent order, at the linearization
    /// point; paper V-D exact recursion).
    fn marginal_covariance<'py>(
        &self,
        py: Python<'py>,
        key: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        let m = py.detach(|| Covariances::of(&self.inner).and_then(|mut c| c.marginal(k))).py()?;
        from_dmatrix(py, &m)
    }
    /// Marginal covariances of several variables (all when `keys` is None) as a dict key -> (d, d),
    /// sharing one recursion cache.
    #[pyo3(signature = (keys = None))]
    fn marginal_covariances<'py>(
        &self,
        py: Python<'py>,
        keys: Option<Vec<u64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let out: Vec<(u64, nalgebra::DMatrix<f64>)> = py
            .detach(|| -> isam::Result<_> {
                let mut c = Covariances::of(&self.inner)?;
                match keys {
                    Some(ks) => ks
                        .into_iter()
                        .map(|k| Ok((k, c.marginal(isam::Key(k))?)))
                        .collect(),
                    None => {
                        let all = c.all_marginals();
                        Ok(all
                            .into_iter()
                            .enumerate()
                            .map(|(p, m)| (c.key_at(p).0, m))
                            .collect())
                    }
                }
            })
            .py()?;
        let d = PyDict::new(py);
        for (k, m) in out {
            d.set_item(k, from_dmatrix(py, &m)?)?;
        }
        Ok(d)
    }
    /// The joint marginal covariance of `keys` (their blocks in the given order).
    fn joint_marginal_covariance<'py>(
        &self,
        py: Python<'py>,
        keys: Vec<u64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let ks: Vec<isam::Key> = keys.into_iter().map(isam::Key).collect();
        let m = py
            .detach(|| {
                Covariances::of(&self.inner)
                    .and_then(|mut c| c.joint_marginal(&ks))
            })
            .py()?;
        from_dmatrix(py, &m)
    }
    /// The cross-covariance block Σ_ab (d_a x d_b).
    fn covariance_block<'py>(
        &self,
        py: Python<'py>,
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (a, b) = (crate::convert::key(a)?, crate::convert::key(b)?);
        let m = py
            .detach(|| Covariances::of(&self.inner).and_then(|mut c| c.entry(a, b)))
            .py()?;
        from_dmatrix(py, &m)
    }
    fn __repr__(&self) -> String {
        format!(
            "Isam(variables={}, factors={}, steps={}, nnz_r={})",
            self.inner.graph().num_variables(),
            self.inner.graph().num_factors(),
            self.inner.steps(),
            self.inner.sqrt_information().nnz()
        )
    }
}

/// The outcome of `optimize`.
#[pyclass(module = "isam._isam", frozen)]
pub struct BatchResult {
    values: Values,
    stats: isam::solver::BatchStats,
    r: SqrtInformation,
    order: Vec<u64>,
}

#[pymethods]
impl BatchResult {
    /// The optimized values: dict key -> value.
    #[getter]
    fn values<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        values_to_dict(py, &self.values)
    }
    /// The optimizer's statistics (the Rust `BatchStats` fields).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.stats)
    }
    /// chi2 at the result.
    #[getter]
    fn chi2(&self) -> f64 {
        self.stats.final_chi2
    }
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        poses_array(py, &self.values, dimension_of(&self.values))
    }
    fn landmarks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        landmarks_array(py, &self.values, dimension_of(&self.values))
    }
    /// Keys by position in the last R.
    fn ordering(&self) -> Vec<u64> {
        self.order.clone()
    }
    fn r_block_pattern<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        pair(py, block_pattern(&self.r))
    }
    fn r_nonzeros<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        pair(py, scalar_pattern(&self.r))
    }
    fn __repr__(&self) -> String {
        format!(
            "BatchResult(variables={}, iterations={}, chi2={})",
            self.values.len(),
            self.stats.iterations,
            self.stats.final_chi2
        )
    }
}

/// The defaults of every batch parameter, as a dict (the Rust `BatchParams::default()`).
#[pyfunction]
pub fn default_batch_params<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
    params_dict(py, &BatchParams::default())
}

/// Batch optimization of `factors` from `initial` (dict key -> value; every key of every factor
/// must have one). Keyword arguments are the fields of the Rust `BatchParams`. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (factors, initial, **params))]
pub fn optimize(
    py: Python<'_>,
    factors: &Bound<'_, PyAny>,
    initial: &Bound<'_, PyAny>,
    params: Option<&Bound<'_, PyDict>>,
) -> PyResult<BatchResult> {
    let p: BatchParams = from_kwargs(params, "optimize")?;
    let values = dict_to_values(initial)?;
    let mut graph = isam::solver::FactorGraph::new();
    for (k, v) in values.iter() {
        graph.add_variable(k, v.kind()).py()?;
    }
    for f in factors.try_iter()? {
        graph.add_factor(extract(&f?)?.boxed()).py()?;
    }
    let result = py
        .detach(|| isam::solver::optimize(&graph, &values, &p))
        .py()?;
    let order = result
        .ordering
        .order
        .iter()
        .map(|&v| graph.key(v).0)
        .collect();
    Ok(BatchResult {
        values: result.values,
        stats: result.stats,
        r: result.sqrt_information,
        order,
    })
}

/// The conservative covariance estimate of a landmark newly observed from `pose` (paper eq. 18):
/// `pose_covariance` is the pose's marginal (3x3 / 6x6), `factor` a PosePoint2Factor or
/// PosePoint3Factor (its measurement and noise).
#[pyfunction]
pub fn conservative_landmark_covariance<'py>(
    py: Python<'py>,
    pose_covariance: &Bound<'_, PyAny>,
    pose: &Bound<'_, PyAny>,
    factor: &Bound<'_, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let cov = crate::convert::matrix(pose_covariance, "pose_covariance")?;
    let pose = variable(pose)?;
    let f = extract(factor)?;
    let out = isam::covariance::conservative_landmark_covariance(&cov, &pose, f.as_dyn()).py()?;
    from_dmatrix(py, &out)
}
