//! `Isam` (the incremental solver), `optimize` and `BatchResult` (batch solves), and the sparsity
//! pattern of R.

use crate::convert::{
    dict_to_values, from_dmatrix, landmarks_array, poses_array, values_to_dict, variable,
    variable_to_py,
};
use crate::errors::{invalid, new_err, Class, IntoPyResult};
use crate::factors::extract;
use crate::params::{from_kwargs, params_dict, to_py};
use isam::covariance::Covariances;
use isam::sparse::{RBlock, SqrtInformation};
use isam::ordering::Ordering;
use isam::solver::FactorGraph;
use isam::{BatchParams, IsamParams, Key, Values};
use std::sync::{Mutex, MutexGuard, OnceLock, TryLockError};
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

/// R and its ordering for `graph` linearized at `values`: every factor linearized there, block
/// COLAMD, block Cholesky of AᵀA (the solver's batch factorization). What the covariances "at the
/// estimate" are computed from; costs one batch factorization of the whole problem.
pub fn relinearized(graph: &FactorGraph, values: &Values) -> isam::Result<(SqrtInformation, Ordering)> {
    let x = graph.values_from(values)?;
    let ordering = isam::ordering::colamd(graph.num_variables(), graph.patterns(), &[])?;
    let mut system = Vec::with_capacity(graph.num_factors());
    for f in 0..graph.num_factors() {
        let positions: Vec<usize> = graph.factor_variables(f).iter().map(|&v| ordering.position[v]).collect();
        system.push((positions, graph.linearize(f, &x)?));
    }
    let dims = graph.dims_by_position(&ordering.order);
    let r = SqrtInformation::cholesky(&dims, &system).map_err(|p| {
        graph.under_constrained(
            ordering.order[p.position],
            format!("pivot {} of its block is {:e} in the Cholesky factorization at the estimate", p.row, p.pivot),
        )
    })?;
    Ok((r, ordering))
}

/// The marginal queries shared by `Isam` and `BatchResult`, on one set of covariances.
enum Query {
    Marginal(Key),
    Marginals(Option<Vec<Key>>),
    Joint(Vec<Key>),
    Block(Key, Key),
}

enum Answer {
    One(nalgebra::DMatrix<f64>),
    Many(Vec<(u64, nalgebra::DMatrix<f64>)>),
}

fn answer(c: &mut Covariances<'_>, q: Query) -> isam::Result<Answer> {
    Ok(match q {
        Query::Marginal(k) => Answer::One(c.marginal(k)?),
        Query::Joint(ks) => Answer::One(c.joint_marginal(&ks)?),
        Query::Block(a, b) => Answer::One(c.entry(a, b)?),
        Query::Marginals(Some(ks)) => Answer::Many(ks.into_iter().map(|k| Ok((k.0, c.marginal(k)?))).collect::<isam::Result<_>>()?),
        Query::Marginals(None) => {
            let all = c.all_marginals();
            Answer::Many(all.into_iter().enumerate().map(|(p, m)| (c.key_at(p).0, m)).collect())
        }
    })
}

fn answer_to_py<'py>(py: Python<'py>, a: Answer) -> PyResult<Bound<'py, PyAny>> {
    match a {
        Answer::One(m) => from_dmatrix(py, &m),
        Answer::Many(items) => {
            let d = PyDict::new(py);
            for (k, m) in items {
                d.set_item(k, from_dmatrix(py, &m)?)?;
            }
            Ok(d.into_any())
        }
    }
}

fn optional_keys(keys: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<Key>>> {
    keys.filter(|k| !k.is_none()).map(crate::convert::keys).transpose()
}

/// The value of `key` in `values` as a `Pose2`, `Pose3`, `Point2` or `Point3` (`kind`), or a
/// `KindError` naming the kind it has.
pub fn typed_value<'py>(py: Python<'py>, values: &Values, key: Key, kind: &str) -> PyResult<Bound<'py, PyAny>> {
    let v = values.at(key).py()?;
    let got = v.kind().name();
    if got != kind {
        let accessor = format!("estimate_{}", got.to_lowercase());
        return Err(new_err(
            Class::Kind,
            format!("variable {key} is a {got}, not a {kind} (use {accessor}, or estimate_of for any kind)"),
        ));
    }
    variable_to_py(py, v)
}


/// The incremental iSAM solver. Keyword arguments are the fields of the Rust `IsamParams`, with its
/// defaults (`Isam.default_params()`): `solve_every`, `reorder_every`, `final_batch`,
/// `keep_last_poses`, `full_back_substitution`.
///
/// One solver serves one thread at a time: a call while another call on the same solver is running
/// (from another thread, or from a custom factor's callback during `update()`) raises `IsamError`
/// saying so, instead of waiting or corrupting state.
#[pyclass(module = "isam._isam", frozen)]
pub struct Isam {
    inner: Mutex<isam::Isam>,
}

impl Isam {
    /// A Python solver around a Rust one.
    pub fn wrap(inner: isam::Isam) -> Isam {
        Isam { inner: Mutex::new(inner) }
    }
    /// The solver, or an error when another call holds it.
    pub fn lock(&self) -> PyResult<MutexGuard<'_, isam::Isam>> {
        match self.inner.try_lock() {
            Ok(g) => Ok(g),
            Err(TryLockError::Poisoned(p)) => Ok(p.into_inner()),
            Err(TryLockError::WouldBlock) => Err(PyErr::new::<crate::errors::IsamError, _>(
                "this Isam solver is busy: another call on it is running (from another thread, or a custom factor's \
                 callback is calling back into the solver that is evaluating it); an Isam is not shareable across \
                 threads while a call runs: use one solver per thread, or guard it with a threading.Lock",
            )),
        }
    }
    fn with_estimate<T>(&self, f: impl FnOnce(&Values) -> PyResult<T>) -> PyResult<T> {
        let values = self.lock()?.estimate();
        f(&values)
    }
    fn covariances<'py>(&self, py: Python<'py>, q: Query, relinearize: bool) -> PyResult<Bound<'py, PyAny>> {
        let g = self.lock()?;
        let solver: &isam::Isam = &g;
        let a = py
            .detach(|| -> isam::Result<Answer> {
                if relinearize {
                    if solver.has_pending_removals() {
                        return Err(isam::Error::InvalidInput(
                            "relinearize=True: factor or variable removals are pending; call update() first".into(),
                        ));
                    }
                    let graph = solver.graph();
                    let (r, ordering) = relinearized(graph, &solver.estimate())?;
                    let mut c = Covariances::new(&r, &ordering, graph.keys())?;
                    answer(&mut c, q)
                } else {
                    answer(&mut Covariances::of(solver)?, q)
                }
            })
            .py()?;
        answer_to_py(py, a)
    }
}

#[pymethods]
impl Isam {
    #[new]
    #[pyo3(signature = (**params))]
    #[pyo3(text_signature = "(*, solve_every=1, reorder_every=100, final_batch=True, keep_last_poses=1, full_back_substitution=False, method='gn', trust_region_initial=1.0, reject_worse_relinearizations=True, reorder_fill_factor=0.0, reorder_cost_factor=0.0, propagation_threshold=0.0, partial_reorders=0)")]
    fn new(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: IsamParams = from_kwargs(params, "Isam")?;
        Ok(Isam::wrap(isam::Isam::new(p).py()?))
    }
    /// The defaults of every parameter, as a dict (the Rust `IsamParams::default()`).
    #[staticmethod]
    fn default_params<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        params_dict(py, &IsamParams::default())
    }
    /// This solver's parameters, as a dict (the keyword arguments it was built with, over the defaults).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        params_dict(py, self.lock()?.params())
    }
    /// Add a variable with its initial value (Pose2, Pose3, or a point as an array of 2 or 3).
    fn add_variable(&self, key: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let k = crate::convert::key(key)?;
        let v = variable(value)?;
        self.lock()?.add_variable(k, v).py()
    }
    /// Add a factor over variables already added; it enters R at the next update(). Returns the
    /// factor's id (for remove_factor).
    fn add_factor(&self, factor: &Bound<'_, PyAny>) -> PyResult<u64> {
        let f = extract(factor)?;
        self.lock()?.add_factor(f.boxed()).py().map(|id| id.0)
    }
    /// Add several factors (stops at the first error; the ones before it stay added). Returns their ids.
    fn add_factors(&self, factors: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
        let mut ids = Vec::new();
        for f in factors.try_iter()? {
            ids.push(self.add_factor(&f?)?);
        }
        Ok(ids)
    }
    /// Remove a factor by the id add_factor returned; takes effect by a batch step at the next update().
    fn remove_factor(&self, factor_id: &Bound<'_, PyAny>) -> PyResult<()> {
        let id = crate::convert::count(factor_id, "factor_id")?;
        self.lock()?.remove_factor(isam::solver::FactorId(id)).py()
    }
    /// Remove a variable and every factor on it; takes effect by a batch step at the next update().
    fn remove_variable(&self, key: &Bound<'_, PyAny>) -> PyResult<()> {
        let k = crate::convert::key(key)?;
        self.lock()?.remove_variable(k).py()
    }
    /// Save the complete solver state to `path` (versioned, written atomically). A solver holding a
    /// CustomFactor without a registered name is refused (nothing is written), naming the factor.
    fn save(&self, path: std::path::PathBuf) -> PyResult<()> {
        let g = self.lock()?;
        let unsaveable = crate::custom::unsaveable_factors(g.graph().factors().iter().map(|f| f.as_ref()));
        if !unsaveable.is_empty() {
            return Err(invalid(format!(
                "cannot save this solver: {} {} Python functions that a checkpoint cannot store ({}); give each a name \
                 (CustomFactor(..., name='...') or isam.register_custom_factor) so that Isam.load can resolve it",
                unsaveable.len(),
                if unsaveable.len() == 1 { "custom factor calls" } else { "custom factors call" },
                unsaveable.iter().take(5).cloned().collect::<Vec<_>>().join("; ")
                    + if unsaveable.len() > 5 { "; ..." } else { "" }
            )));
        }
        g.save(&path).py()
    }
    /// Load a solver saved by save(). Custom factors in the checkpoint are resolved by their
    /// registered names (register them first with isam.register_custom_factor).
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Isam> {
        Ok(Isam::wrap(isam::Isam::load(&path).py()?))
    }
    /// The robust cost (equal to chi2() when no factor has a robust kernel).
    fn robust_chi2(&self) -> PyResult<f64> {
        self.lock()?.robust_chi2().py()
    }
    /// Process everything added since the last update as one step; returns its statistics
    /// (the Rust `UpdateStats` fields). Releases the GIL.
    fn update<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut g = self.lock()?;
        let inner: &mut isam::Isam = &mut g;
        let stats = py.detach(|| inner.update()).py()?;
        to_py(py, &stats)
    }
    /// A batch step now (relinearize, reorder, refactor, solve); returns its statistics.
    fn batch_step<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut g = self.lock()?;
        let inner: &mut isam::Isam = &mut g;
        let stats = py.detach(|| inner.batch_step()).py()?;
        to_py(py, &stats)
    }
    /// End of a run: the final batch step if `final_batch` (its statistics), else a pending solve (None).
    fn finish<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut g = self.lock()?;
        let inner: &mut isam::Isam = &mut g;
        match py.detach(|| inner.finish()).py()? {
            Some(s) => to_py(py, &s),
            None => Ok(py.None().into_bound(py)),
        }
    }
    /// The current estimate: a dict key -> value (Pose2 / Pose3 / numpy point).
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let values = self.lock()?.estimate();
        values_to_dict(py, &values)
    }
    /// The current estimate of one variable, of any kind (Pose2 | Pose3 | numpy array); the typed
    /// estimate_pose2 / estimate_pose3 / estimate_point2 / estimate_point3 give static types.
    fn estimate_of<'py>(
        &self,
        py: Python<'py>,
        key: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        let v = self.lock()?.estimate_of(k).py()?;
        variable_to_py(py, &v)
    }
    /// The current estimate of a Pose2 variable (`KindError`, a `TypeError`, for another kind).
    fn estimate_pose2<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_estimate(|values| crate::solver::typed_value(py, values, k, "Pose2"))
    }
    /// The current estimate of a Pose3 variable (`KindError`, a `TypeError`, for another kind).
    fn estimate_pose3<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_estimate(|values| crate::solver::typed_value(py, values, k, "Pose3"))
    }
    /// The current estimate of a Point2 variable as a numpy array (2,) (`KindError`, a `TypeError`, for another kind).
    fn estimate_point2<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_estimate(|values| crate::solver::typed_value(py, values, k, "Point2"))
    }
    /// The current estimate of a Point3 variable as a numpy array (3,) (`KindError`, a `TypeError`, for another kind).
    fn estimate_point3<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_estimate(|values| crate::solver::typed_value(py, values, k, "Point3"))
    }
    /// Current pose estimates in pose-id order: (N, 3) [x y theta] or (N, 7) [x y z qx qy qz qw].
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let e = self.lock()?.estimate();
        poses_array(py, &e, dimension_of(&e))
    }
    /// Current landmark estimates in landmark-id order: (M, 2) or (M, 3).
    fn landmarks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let e = self.lock()?.estimate();
        landmarks_array(py, &e, dimension_of(&e))
    }
    /// The linearization point of R and d, as a dict.
    fn linearization_point<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let values = self.lock()?.linearization_point();
        values_to_dict(py, &values)
    }
    /// chi2 = sum of squared whitened residuals at the current estimate.
    fn chi2(&self) -> PyResult<f64> {
        self.lock()?.chi2().py()
    }
    /// chi2 / (m - n) (NaN when m <= n).
    fn normalized_chi2(&self) -> PyResult<f64> {
        let g = self.lock()?;
        let (m, n) = (g.graph().measurement_rows(), g.graph().dim());
        let c = g.chi2().py()?;
        Ok(if m > n { c / (m - n) as f64 } else { f64::NAN })
    }
    /// Keys of all variables, in the order they were added.
    fn keys(&self) -> PyResult<Vec<u64>> {
        Ok(self.lock()?.graph().keys().iter().map(|k| k.0).collect())
    }
    /// Keys by position in R (the current elimination ordering).
    fn ordering(&self) -> PyResult<Vec<u64>> {
        let s = self.lock()?;
        let g = s.graph();
        Ok(s.ordering().order.iter().map(|&v| g.key(v).0).collect())
    }
    /// Number of variables added (the solver's graph).
    #[getter]
    fn num_variables(&self) -> PyResult<usize> {
        Ok(self.lock()?.graph().num_variables())
    }
    /// Number of factors added (removed ones excluded once an update applied the removal).
    #[getter]
    fn num_factors(&self) -> PyResult<usize> {
        Ok(self.lock()?.graph().num_factors())
    }
    /// Scalar dimension n of all variables.
    #[getter]
    fn dim(&self) -> PyResult<usize> {
        Ok(self.lock()?.graph().dim())
    }
    /// Steps (updates) processed.
    #[getter]
    fn steps(&self) -> PyResult<usize> {
        Ok(self.lock()?.steps())
    }
    /// Batch steps (relinearize, reorder, refactor) done so far, periodic and final ones included.
    #[getter]
    fn batch_steps(&self) -> PyResult<usize> {
        Ok(self.lock()?.batch_steps())
    }
    /// Givens rotations applied to R by all incremental updates so far.
    #[getter]
    fn total_givens_rotations(&self) -> PyResult<usize> {
        Ok(self.lock()?.total_givens_rotations())
    }
    /// Solves that back-substituted only the new variables' rows (see `full_back_substitution`).
    #[getter]
    fn partial_solves(&self) -> PyResult<usize> {
        Ok(self.lock()?.partial_solves())
    }
    /// Structural nonzeros of R.
    #[getter]
    fn nnz_r(&self) -> PyResult<usize> {
        Ok(self.lock()?.sqrt_information().nnz())
    }
    /// (rows, cols) int arrays: block positions of the nonzero blocks of R (see ordering()).
    fn r_block_pattern<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let p = block_pattern(self.lock()?.sqrt_information());
        pair(py, p)
    }
    /// (rows, cols) int arrays: scalar coordinates of R's structural nonzeros (len == nnz_r).
    fn r_nonzeros<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let p = scalar_pattern(self.lock()?.sqrt_information());
        pair(py, p)
    }
    /// (R, d) as dense numpy arrays (n x n and n) in the current ordering. For small problems
    /// (n <= 5000; use r_nonzeros() for larger ones).
    fn r_dense<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let g = self.lock()?;
        let n_total = g.sqrt_information().dim();
        if n_total > 5000 {
            return Err(invalid(format!(
                "r_dense: n = {n_total} would allocate {} MB; use r_nonzeros() or r_block_pattern() instead",
                n_total * n_total * 8 / 1_000_000
            )));
        }
        let (m, d, n) = dense(g.sqrt_information());
        drop(g);
        PyTuple::new(
            py,
            [
                crate::convert::array2(py, n, n, m)?,
                crate::convert::array1(py, d),
            ],
        )
    }
    /// The marginal covariance of one variable (d x d, in its tangent order: Pose2 x y theta, Pose3
    /// [v; omega], body frame).
    ///
    /// `relinearize=False` (default): from the solver's R (paper V-D exact recursion, cheap), i.e.
    /// at R's linearization point (`linearization_point()`), which trails the estimate between batch
    /// steps. `relinearize=True`: at `estimate()`: every factor added so far is linearized at the
    /// current estimate and the whole system is factored anew (the cost of one batch step), then
    /// the same recursion runs on that R.
    #[pyo3(signature = (key, relinearize = false))]
    fn marginal_covariance<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>, relinearize: bool) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.covariances(py, Query::Marginal(k), relinearize)
    }
    /// Marginal covariances of several variables (all when `keys` is None) as a dict key -> (d, d),
    /// sharing one recursion cache (and, with `relinearize=True`, one factorization at the
    /// estimate; see marginal_covariance).
    #[pyo3(signature = (keys = None, relinearize = false))]
    fn marginal_covariances<'py>(&self, py: Python<'py>, keys: Option<&Bound<'_, PyAny>>, relinearize: bool) -> PyResult<Bound<'py, PyAny>> {
        let ks = optional_keys(keys)?;
        self.covariances(py, Query::Marginals(ks), relinearize)
    }
    /// The joint marginal covariance of `keys` (their blocks in the given order); `relinearize` as
    /// in marginal_covariance.
    #[pyo3(signature = (keys, relinearize = false))]
    fn joint_marginal_covariance<'py>(&self, py: Python<'py>, keys: &Bound<'_, PyAny>, relinearize: bool) -> PyResult<Bound<'py, PyAny>> {
        let ks = crate::convert::keys(keys)?;
        self.covariances(py, Query::Joint(ks), relinearize)
    }
    /// The cross-covariance block Σ_ab (d_a x d_b); `relinearize` as in marginal_covariance.
    #[pyo3(signature = (a, b, relinearize = false))]
    fn covariance_block<'py>(&self, py: Python<'py>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>, relinearize: bool) -> PyResult<Bound<'py, PyAny>> {
        let (a, b) = (crate::convert::key(a)?, crate::convert::key(b)?);
        self.covariances(py, Query::Block(a, b), relinearize)
    }
    fn __repr__(&self) -> String {
        match self.lock() {
            Ok(g) => format!(
                "Isam(variables={}, factors={}, steps={}, nnz_r={})",
                g.graph().num_variables(),
                g.graph().num_factors(),
                g.steps(),
                g.sqrt_information().nnz()
            ),
            Err(_) => "Isam(<busy>)".to_string(),
        }
    }
}

/// The outcome of `optimize`: values, statistics, the last R, and marginal covariances at the result.
#[pyclass(module = "isam._isam", frozen)]
pub struct BatchResult {
    values: Values,
    stats: isam::solver::BatchStats,
    r: SqrtInformation,
    order: Vec<u64>,
    graph: FactorGraph,
    /// R at the result values (for the covariances), computed at the first query.
    at_result: OnceLock<(SqrtInformation, Ordering)>,
}

impl BatchResult {
    fn with_values<T>(&self, f: impl FnOnce(&Values) -> PyResult<T>) -> PyResult<T> {
        f(&self.values)
    }
    fn covariances<'py>(&self, py: Python<'py>, q: Query) -> PyResult<Bound<'py, PyAny>> {
        let a = py
            .detach(|| -> isam::Result<Answer> {
                if self.at_result.get().is_none() {
                    let computed = relinearized(&self.graph, &self.values)?;
                    let _ = self.at_result.set(computed);
                }
                let (r, ordering) = self.at_result.get().expect("just set");
                answer(&mut Covariances::new(r, ordering, self.graph.keys())?, q)
            })
            .py()?;
        answer_to_py(py, a)
    }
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
    /// The optimized value of one variable, of any kind.
    fn estimate_of<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        variable_to_py(py, self.values.at(k).py()?)
    }
    /// The optimized value of a Pose2 variable (`KindError`, a `TypeError`, for another kind).
    fn estimate_pose2<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Pose2"))
    }
    /// The optimized value of a Pose3 variable (`KindError`, a `TypeError`, for another kind).
    fn estimate_pose3<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Pose3"))
    }
    /// The optimized value of a Point2 variable as a numpy array (2,) (`KindError`, a `TypeError`, for another kind).
    fn estimate_point2<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Point2"))
    }
    /// The optimized value of a Point3 variable as a numpy array (3,) (`KindError`, a `TypeError`, for another kind).
    fn estimate_point3<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.with_values(|values| crate::solver::typed_value(py, values, k, "Point3"))
    }
    /// Optimized poses in pose-id order: (N, 3) [x y theta] or (N, 7) [x y z qx qy qz qw].
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        poses_array(py, &self.values, dimension_of(&self.values))
    }
    /// Optimized landmarks in landmark-id order: (M, 2) or (M, 3).
    fn landmarks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        landmarks_array(py, &self.values, dimension_of(&self.values))
    }
    /// Keys by position in the last R.
    fn ordering(&self) -> Vec<u64> {
        self.order.clone()
    }
    /// (rows, cols) int arrays: block positions of the nonzero blocks of the last R.
    fn r_block_pattern<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        pair(py, block_pattern(&self.r))
    }
    /// (rows, cols) int arrays: scalar coordinates of the last R's structural nonzeros.
    fn r_nonzeros<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        pair(py, scalar_pattern(&self.r))
    }
    /// The marginal covariance of one variable at the result values (tangent order as
    /// Isam.marginal_covariance): every factor is linearized at the result and factored once, at
    /// the first covariance query of this result (the cost of one batch iteration); later queries
    /// reuse that R.
    fn marginal_covariance<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = crate::convert::key(key)?;
        self.covariances(py, Query::Marginal(k))
    }
    /// Marginal covariances at the result of several variables (all when `keys` is None), as a
    /// dict key -> (d, d).
    #[pyo3(signature = (keys = None))]
    fn marginal_covariances<'py>(&self, py: Python<'py>, keys: Option<&Bound<'_, PyAny>>) -> PyResult<Bound<'py, PyAny>> {
        let ks = optional_keys(keys)?;
        self.covariances(py, Query::Marginals(ks))
    }
    /// The joint marginal covariance of `keys` at the result (their blocks in the given order).
    fn joint_marginal_covariance<'py>(&self, py: Python<'py>, keys: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let ks = crate::convert::keys(keys)?;
        self.covariances(py, Query::Joint(ks))
    }
    /// The cross-covariance block Σ_ab at the result (d_a x d_b).
    fn covariance_block<'py>(&self, py: Python<'py>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (a, b) = (crate::convert::key(a)?, crate::convert::key(b)?);
        self.covariances(py, Query::Block(a, b))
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
/// must have one). Keyword arguments are the fields of the Rust `BatchParams`
/// (`default_batch_params()`). Releases the GIL.
#[pyfunction]
#[pyo3(signature = (factors, initial, **params))]
#[pyo3(text_signature = "(factors, initial, *, method='gn', max_iterations=100, relative_tolerance=1e-06, absolute_tolerance=1e-12, step_tolerance=1e-09, lambda_initial=1e-05, lambda_factor=2.0, lambda_max=10000000000.0, trust_region_initial=1.0, keep_last_poses=1, factorization='Cholesky')")]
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
        graph,
        at_result: OnceLock::new(),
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
