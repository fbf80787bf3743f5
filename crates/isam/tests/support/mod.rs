//! Shared support of the integration tests: pulled in with `mod support;` by each test file that
//! needs it. As a directory module (`tests/support/mod.rs`) it is not a test target of its own, and
//! it holds no `#[test]` functions, so nothing in here runs more than once.
//!
//! - [`Rng`]: the one seeded random generator ([`isam::testing::Rng`], SplitMix64), so that
//!   proptest only draws seeds and every random test is reproducible from its seed.
//! - The dense oracle: the solver's linear system A, b rebuilt densely ([`dense_system`],
//!   [`NormalEquations`]), the least-squares solution by a dense solve of AᵀA x = Aᵀb
//!   ([`dense_solution`]), the dense covariance (AᵀA)⁻¹ ([`dense_covariance`]), and the checks of
//!   the paper's invariants (eq. 7-9): RᵀR = AᵀA, Rᵀd = Aᵀb, and R⁻¹d equals the dense solution
//!   ([`check_factor`], [`check_all`]).
//! - Random SLAM problems ([`random_problem`]) and [`feed`], to drive `Isam` step by step.
//!
//! Variables are built with `.into()` and read with `as_pose2()` etc., not through `Variable`'s
//! representation.

#![allow(dead_code)]

use isam::factors::{linearize, Linearization};
use isam::sparse::SqrtInformation;
use isam::{Isam, Values, Variable};
use nalgebra::{DMatrix, DVector};

/// The one seeded random generator, shared with the library's own unit tests.
pub use isam::testing::Rng;

/// Dense A (m x n, columns by position scalar offsets) and b from the solver's `linear_system()`.
pub fn dense_system(isam: &Isam) -> (DMatrix<f64>, DVector<f64>) {
    let r = isam.sqrt_information();
    let sys = isam.linear_system().expect("linear_system");
    dense_from_linearizations(r, sys.iter().map(|(p, l)| (p.as_slice(), l)))
}

/// Dense A, b from (positions, linearization) pairs; positions index `r`'s block layout.
pub fn dense_from_linearizations<'a>(
    r: &SqrtInformation,
    sys: impl Iterator<Item = (&'a [usize], &'a Linearization)> + Clone,
) -> (DMatrix<f64>, DVector<f64>) {
    let n = r.dim();
    let m: usize = sys.clone().map(|(_, l)| l.rows).sum();
    let mut a = DMatrix::zeros(m, n);
    let mut b = DVector::zeros(m);
    let mut row = 0;
    for (positions, lin) in sys {
        assert_eq!(positions.len(), lin.blocks.len());
        for (&p, block) in positions.iter().zip(&lin.blocks) {
            let d = r.block_dim(p);
            let o = r.scalar_offset(p);
            assert_eq!(block.len(), lin.rows * d, "block size");
            for i in 0..lin.rows {
                for c in 0..d {
                    a[(row + i, o + c)] += block[i * d + c];
                }
            }
        }
        for i in 0..lin.rows {
            b[row + i] = lin.rhs[i];
        }
        row += lin.rows;
    }
    (a, b)
}

/// AᵀA, Aᵀb, ||A||_F, ||b|| straight from (positions, linearization) pairs (block-sparse).
pub fn normal_equations_from<'a>(
    r: &SqrtInformation,
    sys: impl Iterator<Item = (&'a [usize], &'a Linearization)>,
) -> NormalEquations {
    let n = r.dim();
    let mut ata = DMatrix::zeros(n, n);
    let mut atb = DVector::zeros(n);
    let (mut a2, mut b2) = (0.0, 0.0);
    for (positions, lin) in sys {
        let m = lin.rows;
        b2 += lin.rhs.iter().map(|x| x * x).sum::<f64>();
        for (bk, &pk) in lin.blocks.iter().zip(positions) {
            let (dk, ok) = (r.block_dim(pk), r.scalar_offset(pk));
            assert_eq!(bk.len(), m * dk, "block size");
            a2 += bk.iter().map(|x| x * x).sum::<f64>();
            for i in 0..m {
                for c in 0..dk {
                    atb[ok + c] += bk[i * dk + c] * lin.rhs[i];
                }
            }
            for (bl, &pl) in lin.blocks.iter().zip(positions) {
                let (dl, ol) = (r.block_dim(pl), r.scalar_offset(pl));
                for i in 0..m {
                    for c in 0..dk {
                        let x = bk[i * dk + c];
                        if x == 0.0 {
                            continue;
                        }
                        for e in 0..dl {
                            ata[(ok + c, ol + e)] += x * bl[i * dl + e];
                        }
                    }
                }
            }
        }
    }
    NormalEquations { ata, atb, a_fro: a2.sqrt(), b_norm: b2.sqrt() }
}

/// AᵀA, Aᵀb with ||A||_F and ||b|| (for the error scales).
#[derive(Clone, Debug)]
pub struct NormalEquations {
    pub ata: DMatrix<f64>,
    pub atb: DVector<f64>,
    pub a_fro: f64,
    pub b_norm: f64,
}

/// The normal equations of the solver's `linear_system()`.
pub fn system_normal_equations(isam: &Isam) -> NormalEquations {
    let sys = isam.linear_system().expect("linear_system");
    normal_equations_from(isam.sqrt_information(), sys.iter().map(|(p, l)| (p.as_slice(), l)))
}

/// RᵀR and Rᵀd from R's block rows (the strictly lower part of diagonal blocks is ignored, as in
/// `to_dense`).
pub fn r_normal_equations_sparse(r: &SqrtInformation) -> (DMatrix<f64>, DVector<f64>) {
    let n = r.dim();
    let mut rtr = DMatrix::zeros(n, n);
    let mut rtd = DVector::zeros(n);
    let mut idx: Vec<(usize, f64)> = Vec::new();
    let d = r.rhs_dense();
    let blocks: Vec<_> = r.blocks().collect();
    for row in blocks.chunk_by(|a, b| a.row_position() == b.row_position()) {
        let base = r.scalar_offset(row[0].row_position());
        for i in 0..row[0].rows() {
            idx.clear();
            for (b, block) in row.iter().enumerate() {
                let ps = r.scalar_offset(block.col_position());
                for c in 0..block.cols() {
                    if b == 0 && c < i {
                        continue;
                    }
                    let v = block.row(i)[c];
                    if v != 0.0 {
                        idx.push((ps + c, v));
                    }
                }
            }
            for &(j, v) in &idx {
                rtd[j] += v * d[base + i];
                for &(k, w) in &idx {
                    rtr[(j, k)] += v * w;
                }
            }
        }
    }
    (rtr, rtd)
}

/// AᵀA and Aᵀb, exploiting the sparsity of A's rows.
pub fn normal_equations(a: &DMatrix<f64>, b: &DVector<f64>) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.ncols();
    let mut ata = DMatrix::zeros(n, n);
    let mut atb = DVector::zeros(n);
    let mut nz = Vec::new();
    for i in 0..a.nrows() {
        nz.clear();
        for j in 0..n {
            if a[(i, j)] != 0.0 {
                nz.push(j);
            }
        }
        for &j in &nz {
            let aij = a[(i, j)];
            atb[j] += aij * b[i];
            for &k in &nz {
                ata[(j, k)] += aij * a[(i, k)];
            }
        }
    }
    (ata, atb)
}

/// The same on R, d: RᵀR and Rᵀd.
pub fn r_normal_equations(r: &DMatrix<f64>, d: &DVector<f64>) -> (DMatrix<f64>, DVector<f64>) {
    normal_equations(r, d)
}

/// AᵀA, Aᵀb built independently of `linear_system()`: every factor of the graph linearized here at
/// `linearization_point()` with `isam::factors::linearize`, placed by `ordering().position`.
pub fn independent_normal_equations(isam: &Isam) -> NormalEquations {
    let graph = isam.graph();
    let x0 = isam.linearization_point();
    let r = isam.sqrt_information();
    let mut lins = Vec::new();
    // Factors already in R are all factors of the graph once update() has run.
    for f in 0..graph.num_factors() {
        let factor = graph.factor(f);
        let vars: Vec<&Variable> = factor.keys().iter().map(|&k| x0.at(k).unwrap()).collect();
        let lin = linearize(factor, &vars).unwrap();
        let positions: Vec<usize> = factor
            .keys()
            .iter()
            .map(|&k| isam.ordering().position[graph.index_of(k).unwrap()])
            .collect();
        lins.push((positions, lin));
    }
    normal_equations_from(r, lins.iter().map(|(p, l)| (p.as_slice(), l)))
}

/// ||RᵀR − AᵀA||_F / ||AᵀA||_F and ||Rᵀd − Aᵀb|| / (||Aᵀb|| + ||A||_F ||b||).
pub fn factor_errors(r: &SqrtInformation, ata: &DMatrix<f64>, atb: &DVector<f64>, a_fro: f64, b_norm: f64) -> (f64, f64) {
    let (rtr, rtd) = r_normal_equations_sparse(r);
    let e1 = (&rtr - ata).norm() / ata.norm().max(f64::MIN_POSITIVE);
    let e2 = (&rtd - atb).norm() / (atb.norm() + a_fro * b_norm).max(f64::MIN_POSITIVE);
    (e1, e2)
}

/// Check RᵀR = AᵀA and Rᵀd = Aᵀb to `tol` (relative) for a dense A, b.
pub fn check_factor(r: &SqrtInformation, a: &DMatrix<f64>, b: &DVector<f64>, tol: f64) -> Result<(), String> {
    let (ata, atb) = normal_equations(a, b);
    check_factor_ne(r, &NormalEquations { ata, atb, a_fro: a.norm(), b_norm: b.norm() }, tol)
}

/// Check RᵀR = AᵀA and Rᵀd = Aᵀb to `tol` (relative); Err describes the violation.
pub fn check_factor_ne(r: &SqrtInformation, ne: &NormalEquations, tol: f64) -> Result<(), String> {
    if r.dim() != ne.ata.ncols() {
        return Err(format!("R has dimension {} but A has {} columns", r.dim(), ne.ata.ncols()));
    }
    let blocks: Vec<_> = r.blocks().collect();
    for row in blocks.chunk_by(|a, b| a.row_position() == b.row_position()) {
        let k = row[0].row_position();
        let cols: Vec<usize> = row.iter().map(|b| b.col_position()).collect();
        if cols[0] != k || cols.windows(2).any(|w| w[0] >= w[1]) {
            return Err(format!("block row {k} has columns {cols:?}: not upper triangular / not ascending"));
        }
        if row.iter().any(|b| (0..b.rows()).any(|i| b.row(i).iter().any(|v| !v.is_finite()))) {
            return Err(format!("block row {k} of R has non-finite entries"));
        }
    }
    if r.rhs_dense().iter().any(|v| !v.is_finite()) {
        return Err("d has non-finite entries".to_string());
    }
    let (e1, e2) = factor_errors(r, &ne.ata, &ne.atb, ne.a_fro, ne.b_norm);
    if !(e1 <= tol) {
        return Err(format!("||RᵀR − AᵀA|| / ||AᵀA|| = {e1:e} > {tol:e}"));
    }
    if !(e2 <= tol) {
        return Err(format!("||Rᵀd − Aᵀb|| relative = {e2:e} > {tol:e}"));
    }
    Ok(())
}

/// Dense least-squares solution (AᵀA x = Aᵀb by Cholesky), in position order.
pub fn dense_solution(ata: &DMatrix<f64>, atb: &DVector<f64>) -> Option<DVector<f64>> {
    let chol = nalgebra::Cholesky::new(ata.clone())?;
    Some(chol.solve(atb))
}

/// The dense covariance Σ = (AᵀA)⁻¹ (inverse by Cholesky), in position order; None when AᵀA is not
/// positive definite. With AᵀA = RᵀR this is also the reference for (RᵀR)⁻¹.
pub fn dense_covariance(ata: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    Some(nalgebra::Cholesky::new(ata.clone())?.inverse())
}

/// The solver's δ recovered from its estimate: local(x⁰, estimate) per variable, in position order.
pub fn estimate_delta(isam: &Isam) -> DVector<f64> {
    let graph = isam.graph();
    let x0 = isam.linearization_point();
    let est = isam.estimate();
    let r = isam.sqrt_information();
    let mut out = DVector::zeros(r.dim());
    for v in 0..graph.num_variables() {
        let k = graph.key(v);
        let p = isam.ordering().position[v];
        let o = r.scalar_offset(p);
        let local = x0.at(k).unwrap().local(est.at(k).unwrap()).unwrap();
        for (c, x) in local.iter().enumerate() {
            out[o + c] = *x;
        }
    }
    out
}

/// x⁰ ⊕ δ for δ in position order.
pub fn retract_dense(isam: &Isam, delta: &DVector<f64>) -> Values {
    let graph = isam.graph();
    let x0 = isam.linearization_point();
    let r = isam.sqrt_information();
    let mut out = Values::new();
    for v in 0..graph.num_variables() {
        let k = graph.key(v);
        let value = x0.at(k).unwrap();
        let o = r.scalar_offset(isam.ordering().position[v]);
        out.insert(k, value.retract(delta.as_slice()[o..o + value.dim()].as_ref())).unwrap();
    }
    out
}

/// max over the variables of `before` of |local(before_k, after_k)|∞ (`after` may hold more).
pub fn max_moved(before: &Values, after: &Values) -> f64 {
    let mut worst = 0.0f64;
    for (k, va) in before.iter() {
        let vb = after.at(k).unwrap_or_else(|_| panic!("{k} missing"));
        for x in va.local(vb).unwrap() {
            worst = worst.max(x.abs());
        }
    }
    worst
}

/// max over variables of |local(a_k, b_k)|∞; `a` and `b` hold the same variables.
pub fn values_distance(a: &Values, b: &Values) -> f64 {
    assert_eq!(a.len(), b.len());
    max_moved(a, b)
}

/// All invariants after one update. `solved`: compare the estimate with the dense solution too.
/// `independent`: also rebuild AᵀA from the factors directly.
pub fn check_all(isam: &Isam, solved: bool, independent: bool, tol_factor: f64, tol_solution: f64) -> Result<(), String> {
    check_all_with(isam, solved, independent, true, tol_factor, tol_solution)
}

/// As [`check_all`]; with `dense_solve` false a solved step is checked by the residual of the
/// normal equations, ||AᵀA δ − Aᵀb|| <= tol (||AᵀA|| ||δ|| + ||Aᵀb||), instead of a dense solve.
pub fn check_all_with(
    isam: &Isam,
    solved: bool,
    independent: bool,
    dense_solve: bool,
    tol_factor: f64,
    tol_solution: f64,
) -> Result<(), String> {
    let r = isam.sqrt_information();
    let counted: usize =
        r.blocks().map(|b| if b.row_position() == b.col_position() { b.rows() * (b.rows() + 1) / 2 } else { b.rows() * b.cols() }).sum();
    if r.nnz() != counted {
        return Err(format!("nnz(R) is {} but its rows hold {counted}", r.nnz()));
    }
    let ne = system_normal_equations(isam);
    check_factor_ne(r, &ne, tol_factor)?;
    let (ata, atb) = (&ne.ata, &ne.atb);
    if independent {
        let ne2 = independent_normal_equations(isam);
        let e = (&ne2.ata - ata).norm() / ata.norm().max(f64::MIN_POSITIVE);
        let e2 = (&ne2.atb - atb).norm() / (atb.norm() + ne.a_fro * ne.b_norm).max(f64::MIN_POSITIVE);
        if !(e <= 1e-13 && e2 <= 1e-13) {
            return Err(format!("linear_system() differs from the factors linearized at linearization_point(): {e:e} {e2:e}"));
        }
        check_factor_ne(isam.sqrt_information(), &ne2, tol_factor)
            .map_err(|e| format!("vs AᵀA built independently from the factors: {e}"))?;
    }
    if solved && !dense_solve {
        let got = estimate_delta(isam);
        let res = (ata * &got - atb).norm();
        // δ is recovered through x⁰ ⊕ δ, so it is only known to about ε·|x⁰| absolutely.
        let xscale = isam.linearization_point().iter().flat_map(|(_, v)| v.coordinates()).fold(1.0f64, |m, c| m.max(c.abs()));
        let floor = 1e-13 * xscale * (got.len() as f64).sqrt();
        let bound = tol_factor * (ata.norm() * got.norm() + atb.norm()) + ata.norm() * floor;
        if !(res <= bound) {
            return Err(format!("normal-equation residual of the estimate {res:e} > {bound:e}"));
        }
        return Ok(());
    }
    if solved {
        let x = dense_solution(ata, atb).ok_or("AᵀA is not positive definite")?;
        let got = estimate_delta(isam);
        let err = (&got - &x).amax();
        let scale = x.amax();
        if !(err <= tol_solution * (scale + 1e-3)) {
            return Err(format!(
                "estimate differs from x⁰ ⊕ dense solution: max |δ_isam − δ_dense| = {err:e} (|δ| = {scale:e})"
            ));
        }
        let dense_est = retract_dense(isam, &x);
        let dist = values_distance(&dense_est, &isam.estimate());
        if !(dist <= tol_solution * (scale + 1e-3)) {
            return Err(format!("estimate vs x⁰ ⊕ dense solution: {dist:e}"));
        }
        if isam.estimate().iter().any(|(_, v)| !v.is_finite()) {
            return Err("non-finite estimate".into());
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The bundled datasets.

/// The repository's `datasets/` directory.
pub fn datasets_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets")
}

/// A bundled dataset, read with the format detected from its name and contents.
pub fn dataset(name: &str) -> isam::io::Dataset {
    let path = datasets_dir().join(name);
    isam::io::read(&path, None).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The first `lines` lines of a bundled dataset's text.
pub fn dataset_prefix(name: &str, lines: usize) -> String {
    let path = datasets_dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().take(lines).collect::<Vec<_>>().join("\n")
}

// ---------------------------------------------------------------------------------------------
// Random SLAM problems.

use isam::factors::{Bearing2, BetweenPose2, BetweenPose3, Factor, PosePoint2, PosePoint3, Prior, RangeBearing2};
use isam::geometry::{LieGroup, Point2, Point3, Pose2, Pose3};
use isam::noise::Gaussian;
use isam::solver::FactorGraph;
use isam::Key;

/// A measurement, so that factors can be built twice (incremental and batch).
#[derive(Clone, Debug)]
pub enum Meas {
    Prior(Key, Variable, Gaussian),
    Between2(Key, Key, Pose2, Gaussian),
    Between3(Key, Key, Pose3, Gaussian),
    PosePoint2(Key, Key, Point2, Gaussian),
    RangeBearing2(Key, Key, f64, f64, Gaussian),
    Bearing2(Key, Key, f64, Gaussian),
    PosePoint3(Key, Key, Point3, Gaussian),
}

impl Meas {
    pub fn factor(&self) -> Box<dyn Factor> {
        match self.clone() {
            Meas::Prior(k, v, n) => Box::new(Prior::new(k, v, n).unwrap()),
            Meas::Between2(a, b, z, n) => Box::new(BetweenPose2::new(a, b, z, n).unwrap()),
            Meas::Between3(a, b, z, n) => Box::new(BetweenPose3::new(a, b, z, n).unwrap()),
            Meas::PosePoint2(a, l, z, n) => Box::new(PosePoint2::new(a, l, z, n).unwrap()),
            Meas::RangeBearing2(a, l, br, r, n) => Box::new(RangeBearing2::new(a, l, br, r, n).unwrap()),
            Meas::Bearing2(a, l, br, n) => Box::new(Bearing2::new(a, l, br, n).unwrap()),
            Meas::PosePoint3(a, l, z, n) => Box::new(PosePoint3::new(a, l, z, n).unwrap()),
        }
    }
}

/// One incremental step: new variables (initial values) and new measurements.
#[derive(Clone, Debug, Default)]
pub struct Step {
    pub variables: Vec<(Key, Variable)>,
    pub measurements: Vec<Meas>,
}

#[derive(Clone, Debug, Default)]
pub struct Problem {
    pub steps: Vec<Step>,
    pub truth: Values,
}

impl Problem {
    pub fn graph_and_initial(&self) -> (FactorGraph, Values) {
        let mut g = FactorGraph::new();
        let mut init = Values::new();
        for s in &self.steps {
            for (k, v) in &s.variables {
                g.add_variable(*k, v.kind()).unwrap();
                init.insert(*k, v.clone()).unwrap();
            }
            for m in &s.measurements {
                g.add_factor(m.factor()).unwrap();
            }
        }
        (g, init)
    }
    pub fn num_measurements(&self) -> usize {
        self.steps.iter().map(|s| s.measurements.len()).sum()
    }
}

/// A random well-conditioned noise model of dimension `n` with scale `sigma`: half of the time a
/// full covariance (random SPD via `Gaussian::from_covariance`), else diagonal. Returns the model
/// and a Cholesky factor L of its covariance (to sample noise as L·n).
pub fn random_noise(rng: &mut Rng, n: usize, sigma: f64) -> (Gaussian, DMatrix<f64>) {
    let cov = if rng.chance(0.5) {
        let m = DMatrix::from_fn(n, n, |_, _| rng.normal() * 0.5);
        let diag = DMatrix::from_diagonal(&DVector::from_fn(n, |_, _| rng.uniform(0.5, 1.5)));
        (&m * m.transpose() + diag) * (sigma * sigma)
    } else {
        DMatrix::from_diagonal(&DVector::from_fn(n, |_, _| (sigma * rng.uniform(0.5, 2.0)).powi(2)))
    };
    let g = Gaussian::from_covariance(&cov).unwrap();
    let l = nalgebra::Cholesky::new(cov).unwrap().l();
    (g, l)
}

fn sample(rng: &mut Rng, l: &DMatrix<f64>) -> Vec<f64> {
    let z = DVector::from_vec(rng.normals(l.nrows()));
    (l * z).as_slice().to_vec()
}

/// Options of the random problem generator.
#[derive(Clone, Debug)]
pub struct GenOptions {
    pub poses: usize,
    pub three_d: bool,
    /// Measurement noise scale (sigma of odometry translation etc.).
    pub noise: f64,
    /// Scale of the initial-value perturbation from ground truth.
    pub init_perturbation: f64,
    pub loop_probability: f64,
    pub new_landmark_probability: f64,
    /// Initialize poses by composing the odometry onto the previous initial pose and landmarks from
    /// their first measurement (as a SLAM front end does), instead of perturbing the ground truth.
    pub dead_reckoning: bool,
}

impl Default for GenOptions {
    fn default() -> Self {
        GenOptions { poses: 20, three_d: false, noise: 0.05, init_perturbation: 0.05, loop_probability: 0.2, new_landmark_probability: 0.5, dead_reckoning: false }
    }
}

/// A random SLAM problem: pose chain with odometry, loop closures, landmarks seen from nearby poses.
pub fn random_problem(seed: u64, opts: &GenOptions) -> Problem {
    let mut rng = Rng::new(seed);
    let mut p = Problem::default();
    let s = opts.noise;
    let ip = opts.init_perturbation;
    if !opts.three_d {
        let mut poses: Vec<Pose2> = Vec::new();
        let mut inits: Vec<Pose2> = Vec::new();
        let mut landmarks: Vec<Point2> = Vec::new();
        for i in 0..opts.poses {
            let mut step = Step::default();
            let key = Key::pose(i as u64);
            let truth = if i == 0 {
                Pose2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0))
            } else {
                poses[i - 1].compose(&Pose2::new(rng.uniform(0.7, 1.3), rng.uniform(-0.2, 0.2), rng.uniform(-0.5, 0.5)))
            };
            poses.push(truth);
            p.truth.insert(key, truth).unwrap();
            let mut init = truth.retract(&[rng.normal() * ip, rng.normal() * ip, rng.normal() * ip * 0.5]);
            if i == 0 {
                let (n, l) = random_noise(&mut rng, 3, s.min(0.01));
                let z = truth.retract(&sample(&mut rng, &l));
                step.measurements.push(Meas::Prior(key, z.into(), n));
            } else {
                let between = |rng: &mut Rng, j: usize, step: &mut Step| {
                    let (n, l) = random_noise(rng, 3, s);
                    let z = poses[j].between(&truth).retract(&sample(rng, &l));
                    step.measurements.push(Meas::Between2(Key::pose(j as u64), key, z, n));
                    z
                };
                let z = between(&mut rng, i - 1, &mut step);
                if opts.dead_reckoning {
                    init = inits[i - 1].compose(&z);
                }
                if i > 3 && rng.chance(opts.loop_probability) {
                    let j = rng.below(i - 2);
                    between(&mut rng, j, &mut step);
                }
            }
            inits.push(init);
            step.variables.insert(0, (key, init.into()));
            // Observe existing nearby landmarks; maybe create a new one.
            let observe = |rng: &mut Rng, l: usize, lm: &Point2, step: &mut Step| -> Point2 {
                let lk = Key::landmark(l as u64);
                let q = truth.transform_to(lm);
                if rng.chance(0.5) || q.norm() < 0.5 {
                    let (n, lc) = random_noise(rng, 2, s);
                    let e = sample(rng, &lc);
                    let z = Point2::new(q.x + e[0], q.y + e[1]);
                    step.measurements.push(Meas::PosePoint2(key, lk, z, n));
                    z
                } else {
                    let (n, lc) = random_noise(rng, 2, s * 0.5);
                    let e = sample(rng, &lc);
                    let (bearing, range) = (q.y.atan2(q.x) + e[0], q.norm() + e[1]);
                    step.measurements.push(Meas::RangeBearing2(key, lk, bearing, range, n));
                    Point2::new(range * bearing.cos(), range * bearing.sin())
                }
            };
            for (l, lm) in landmarks.clone().iter().enumerate() {
                if (lm - truth.translation).norm() < 3.5 && rng.chance(0.7) {
                    observe(&mut rng, l, lm, &mut step);
                }
            }
            if rng.chance(opts.new_landmark_probability) {
                let l = landmarks.len();
                let lm = truth.transform_from(&Point2::new(rng.uniform(0.8, 3.0), rng.uniform(-2.0, 2.0)));
                landmarks.push(lm);
                let lk = Key::landmark(l as u64);
                p.truth.insert(lk, lm).unwrap();
                let mut init = Point2::new(lm.x + rng.normal() * ip, lm.y + rng.normal() * ip);
                let z = observe(&mut rng, l, &lm, &mut step);
                if opts.dead_reckoning {
                    init = inits[i].transform_from(&z);
                }
                step.variables.push((lk, init.into()));
            }
            p.steps.push(step);
        }
    } else {
        let mut poses: Vec<Pose3> = Vec::new();
        let mut inits: Vec<Pose3> = Vec::new();
        let mut landmarks: Vec<Point3> = Vec::new();
        for i in 0..opts.poses {
            let mut step = Step::default();
            let key = Key::pose(i as u64);
            let truth = if i == 0 {
                Pose3::IDENTITY.retract(&[rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)])
            } else {
                let d = Pose3::IDENTITY.retract(&[rng.uniform(0.7, 1.3), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.4, 0.4)]);
                poses[i - 1].compose(&d)
            };
            poses.push(truth);
            p.truth.insert(key, truth).unwrap();
            let pert: Vec<f64> = (0..6).map(|c| rng.normal() * ip * if c < 3 { 1.0 } else { 0.5 }).collect();
            let mut init = truth.retract(&pert);
            if i == 0 {
                let (n, l) = random_noise(&mut rng, 6, s.min(0.01));
                let z = truth.retract(&sample(&mut rng, &l));
                step.measurements.push(Meas::Prior(key, z.into(), n));
            } else {
                let between = |rng: &mut Rng, j: usize, step: &mut Step| {
                    let (n, l) = random_noise(rng, 6, s);
                    let z = poses[j].between(&truth).retract(&sample(rng, &l));
                    step.measurements.push(Meas::Between3(Key::pose(j as u64), key, z, n));
                    z
                };
                let z = between(&mut rng, i - 1, &mut step);
                if opts.dead_reckoning {
                    init = inits[i - 1].compose(&z);
                }
                if i > 3 && rng.chance(opts.loop_probability) {
                    let j = rng.below(i - 2);
                    between(&mut rng, j, &mut step);
                }
            }
            inits.push(init);
            step.variables.insert(0, (key, init.into()));
            let observe = |rng: &mut Rng, l: usize, lm: &Point3, step: &mut Step| -> Point3 {
                let q = truth.transform_to(lm);
                let (n, lc) = random_noise(rng, 3, s);
                let e = sample(rng, &lc);
                let z = Point3::new(q.x + e[0], q.y + e[1], q.z + e[2]);
                step.measurements.push(Meas::PosePoint3(key, Key::landmark(l as u64), z, n));
                z
            };
            for (l, lm) in landmarks.clone().iter().enumerate() {
                if (lm - truth.translation).norm() < 3.5 && rng.chance(0.7) {
                    observe(&mut rng, l, lm, &mut step);
                }
            }
            if rng.chance(opts.new_landmark_probability) {
                let l = landmarks.len();
                let lm = truth.transform_from(&Point3::new(rng.uniform(0.8, 3.0), rng.uniform(-2.0, 2.0), rng.uniform(-1.0, 1.0)));
                landmarks.push(lm);
                let lk = Key::landmark(l as u64);
                p.truth.insert(lk, lm).unwrap();
                let mut init = Point3::new(lm.x + rng.normal() * ip, lm.y + rng.normal() * ip, lm.z + rng.normal() * ip);
                let z = observe(&mut rng, l, &lm, &mut step);
                if opts.dead_reckoning {
                    init = inits[i].transform_from(&z);
                }
                step.variables.push((lk, init.into()));
            }
            p.steps.push(step);
        }
    }
    p
}

/// Feed one step of a problem to the solver (variables, then factors) and update.
pub fn feed(isam: &mut Isam, step: &Step) -> isam::Result<isam::UpdateStats> {
    for (k, v) in &step.variables {
        isam.add_variable(*k, v.clone())?;
    }
    for m in &step.measurements {
        isam.add_factor(m.factor())?;
    }
    isam.update()
}
