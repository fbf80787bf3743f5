//! A variable kind and a factor defined outside the crate, through the public API only, next to
//! poses: an unknown odometry scale s (1-D) and a factor on (pose a, pose b, s) measuring the
//! distance between the poses in the odometer's units, e = ||t_b − t_a|| − s·d.
//!
//! The test solves them in batch and incrementally (each against a dense solve of the same system),
//! checks the scale's marginal covariance against a dense inverse, saves a checkpoint mid-run and
//! continues it bit-identically, and writes the graph to a file that reads back.

mod support;

use isam::covariance::Covariances;
use isam::factors::{self, BetweenPose2, Factor, MeasurementRecord, Prior, SaveFactor};
use isam::geometry::Pose2;
use isam::noise::Gaussian;
use isam::solver::{optimize, FactorGraph};
use isam::{registry, BatchParams, Isam, IsamParams, Key, Manifold, Method, Result, Values, Variable, VariableKind};
use nalgebra::{DMatrix, DVector};
use support::Rng;

/// An odometry scale: a 1-D vector space.
#[derive(Clone, Debug, PartialEq)]
struct Scale(f64);

impl Manifold for Scale {
    const KIND: &'static str = "test.Scale";
    const DIM: usize = 1;
    fn retract(&self, delta: &[f64]) -> Self {
        Scale(self.0 + delta[0])
    }
    fn local(&self, other: &Self) -> Vec<f64> {
        vec![other.0 - self.0]
    }
    fn to_saved(&self) -> Vec<f64> {
        vec![self.0]
    }
    fn from_saved(numbers: &[f64]) -> Result<Self> {
        match numbers {
            [s] if s.is_finite() => Ok(Scale(*s)),
            _ => Err(isam::Error::InvalidInput(format!("a Scale is one finite number, got {numbers:?}"))),
        }
    }
}

/// The distance between two planar poses in odometer units: e = ||t_b − t_a|| − s·d.
#[derive(Clone, Debug)]
struct ScaledDistance {
    keys: [Key; 3],
    units: f64,
    noise: Gaussian,
}

impl Factor for ScaledDistance {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn noise(&self) -> &Gaussian {
        &self.noise
    }
    fn name(&self) -> &str {
        Self::KIND
    }
    fn error(&self, v: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        let a = v[0].expect::<Pose2>("ScaledDistance's first variable")?;
        let b = v[1].expect::<Pose2>("ScaledDistance's second variable")?;
        let s = v[2].expect::<Scale>("ScaledDistance's third variable")?;
        let t = b.translation - a.translation;
        let dist = t.norm();
        if let Some(j) = jacobians {
            // right perturbations: t_a + R_a δ_a, t_b + R_b δ_b
            let u = t / dist;
            let ua = -(a.rotation.matrix().transpose() * u);
            let ub = b.rotation.matrix().transpose() * u;
            j[0].copy_from_slice(&[ua.x, ua.y, 0.0]);
            j[1].copy_from_slice(&[ub.x, ub.y, 0.0]);
            j[2].copy_from_slice(&[-self.units]);
        }
        Ok(vec![dist - s.0 * self.units])
    }
}

impl SaveFactor for ScaledDistance {
    const KIND: &'static str = "test.ScaledDistance";
    fn measurement(&self) -> MeasurementRecord {
        MeasurementRecord { numbers: vec![self.units], value: None }
    }
    fn from_measurement(keys: &[Key], m: &MeasurementRecord, noise: Gaussian) -> Result<Self> {
        match (keys, m.numbers.as_slice()) {
            (&[a, b, s], &[units]) => Ok(ScaledDistance { keys: [a, b, s], units, noise }),
            _ => Err(isam::Error::InvalidInput("a ScaledDistance has 3 keys and 1 number".into())),
        }
    }
}

const SCALE: Key = Key::symbol(b's', 0);
const TRUE_SCALE: f64 = 1.25;

/// One step of the problem: the variables it adds (with initial values) and its factors.
struct Step {
    variables: Vec<(Key, Variable)>,
    factors: Vec<Box<dyn Factor>>,
}

/// A 30-pose trajectory with odometry, a weak prior on the scale, and scaled distances to earlier
/// poses (so s is observed next to the poses).
fn problem(seed: u64) -> Vec<Step> {
    let mut rng = Rng::new(seed);
    let mut truth = vec![Pose2::new(0.0, 0.0, 0.0)];
    let mut guess = truth.clone();
    let odometry = Gaussian::from_sigmas(&[0.05, 0.05, 0.02]).unwrap();
    let mut steps = vec![Step {
        variables: vec![(Key::pose(0), truth[0].into()), (SCALE, Scale(1.0).into())],
        factors: vec![
            Box::new(Prior::new(Key::pose(0), truth[0], Gaussian::isotropic(3, 0.01).unwrap()).unwrap()),
            Box::new(Prior::new(SCALE, Scale(1.0), Gaussian::isotropic(1, 1.0).unwrap()).unwrap()),
        ],
    }];
    for i in 1..30u64 {
        let motion = Pose2::new(1.0, 0.0, if i % 7 == 0 { 1.2 } else { 0.15 });
        let next = truth[i as usize - 1].compose(&motion);
        let z = motion.retract(&[rng.normal() * 0.05, rng.normal() * 0.05, rng.normal() * 0.02]);
        guess.push(guess[i as usize - 1].compose(&z));
        truth.push(next);
        let mut factors: Vec<Box<dyn Factor>> =
            vec![Box::new(BetweenPose2::new(Key::pose(i - 1), Key::pose(i), z, odometry.clone()).unwrap())];
        for j in [i.saturating_sub(3), i / 2] {
            if j + 1 < i {
                let d = (truth[i as usize].translation - truth[j as usize].translation).norm();
                let units = (d + rng.normal() * 0.02) / TRUE_SCALE;
                let noise = Gaussian::isotropic(1, 0.02).unwrap();
                factors.push(Box::new(ScaledDistance { keys: [Key::pose(j), Key::pose(i), SCALE], units, noise }));
            }
        }
        steps.push(Step { variables: vec![(Key::pose(i), guess[i as usize].into())], factors });
    }
    steps
}

fn register() {
    registry::register_variable::<Scale>().unwrap();
    registry::register_factor::<ScaledDistance>().unwrap();
}

fn feed(solver: &mut Isam, step: Step) {
    for (k, v) in step.variables {
        solver.add_variable(k, v).unwrap();
    }
    for f in step.factors {
        solver.add_factor(f).unwrap();
    }
    solver.update().unwrap();
}

/// After a solve, the solver's estimate is x⁰ ⊕ δ with δ the dense least-squares solution of the
/// solver's own A, b (built from its linearizations, solved by nalgebra).
fn check_against_dense(solver: &Isam, tol: f64) {
    let (a, b) = support::dense_system(solver);
    let (ata, atb) = support::normal_equations(&a, &b);
    let delta = support::dense_solution(&ata, &atb).expect("AᵀA positive definite");
    let dense = support::retract_dense(solver, &delta);
    let dist = support::values_distance(&dense, &solver.estimate());
    assert!(dist < tol, "step {}: estimate differs from the dense solve by {dist:e}", solver.steps());
}

#[test]
fn a_user_variable_solves_incrementally_like_a_dense_solve_and_has_its_exact_marginal() {
    register();
    let mut solver = Isam::new(IsamParams { reorder_every: 10, ..Default::default() }).unwrap();
    for step in problem(7) {
        feed(&mut solver, step);
        check_against_dense(&solver, 1e-9);
    }
    let s = solver.estimate().typed::<Scale>(SCALE).unwrap().0;
    assert!((s - TRUE_SCALE).abs() < 0.05, "scale {s}");
    assert_eq!(solver.graph().kind(solver.graph().index_of(SCALE).unwrap()), VariableKind::of::<Scale>());

    // the scale's marginal against the dense inverse of AᵀA at the same linearization point
    let (a, b) = support::dense_system(&solver);
    let (ata, _) = support::normal_equations(&a, &b);
    let sigma = support::dense_covariance(&ata).unwrap();
    let v = solver.graph().index_of(SCALE).unwrap();
    let o = solver.sqrt_information().scalar_offset(solver.ordering().position[v]);
    let marginal = Covariances::of(&solver).unwrap().marginal(SCALE).unwrap();
    assert_eq!(marginal.shape(), (1, 1));
    let rel = (marginal[(0, 0)] - sigma[(o, o)]).abs() / sigma[(o, o)];
    assert!(rel < 1e-9, "marginal {} vs dense {} (rel {rel:e})", marginal[(0, 0)], sigma[(o, o)]);
}

/// Gauss-Newton on the dense system built from the factors directly, to convergence.
fn dense_gauss_newton(graph: &FactorGraph, initial: &Values) -> Values {
    let keys = graph.keys().to_vec();
    let offsets: Vec<usize> = (0..=keys.len()).map(|v| (0..v).map(|u| graph.kind(u).dim()).sum()).collect();
    let n = offsets[keys.len()];
    let mut x: Vec<Variable> = keys.iter().map(|&k| initial.at(k).unwrap().clone()).collect();
    for _ in 0..50 {
        let m = graph.measurement_rows();
        let (mut a, mut b) = (DMatrix::<f64>::zeros(m, n), DVector::<f64>::zeros(m));
        let mut row = 0;
        for f in 0..graph.num_factors() {
            let vars: Vec<&Variable> = graph.factor_variables(f).iter().map(|&v| &x[v]).collect();
            let lin = factors::linearize(graph.factor(f), &vars).unwrap();
            for (block, &v) in lin.blocks.iter().zip(graph.factor_variables(f)) {
                let d = graph.kind(v).dim();
                for r in 0..lin.rows {
                    for c in 0..d {
                        a[(row + r, offsets[v] + c)] = block[r * d + c];
                    }
                }
            }
            for r in 0..lin.rows {
                b[row + r] = lin.rhs[r];
            }
            row += lin.rows;
        }
        let (ata, atb) = support::normal_equations(&a, &b);
        let delta = support::dense_solution(&ata, &atb).expect("full rank");
        x = x.iter().enumerate().map(|(v, xv)| xv.retract(&delta.as_slice()[offsets[v]..offsets[v + 1]])).collect();
        if delta.amax() < 1e-13 {
            break;
        }
    }
    keys.iter().zip(x).fold(Values::new(), |mut out, (&k, v)| {
        out.insert(k, v).unwrap();
        out
    })
}

#[test]
fn a_user_variable_solves_in_batch_like_dense_gauss_newton() {
    register();
    let mut graph = FactorGraph::new();
    let mut initial = Values::new();
    for step in problem(11) {
        for (k, v) in step.variables {
            graph.add_variable(k, v.kind()).unwrap();
            initial.insert(k, v).unwrap();
        }
        for f in step.factors {
            graph.add_factor(f).unwrap();
        }
    }
    let dense = dense_gauss_newton(&graph, &initial);
    for method in [Method::GaussNewton, Method::LevenbergMarquardt] {
        let params =
            BatchParams { method, max_iterations: 100, relative_tolerance: 1e-14, step_tolerance: 1e-14, ..Default::default() };
        let result = optimize(&graph, &initial, &params).unwrap();
        let dist = support::values_distance(&dense, &result.values);
        assert!(dist < 1e-7, "{method:?}: batch differs from dense Gauss-Newton by {dist:e}");
    }
    assert!((dense.typed::<Scale>(SCALE).unwrap().0 - TRUE_SCALE).abs() < 0.05);
}

#[test]
fn a_checkpoint_with_a_user_variable_continues_bit_for_bit() {
    register();
    let params = IsamParams { reorder_every: 7, ..Default::default() };
    let mut whole = Isam::new(params.clone()).unwrap();
    for step in problem(3) {
        feed(&mut whole, step);
    }
    whole.finish().unwrap();

    let mut first = Isam::new(params).unwrap();
    let mut steps = problem(3).into_iter();
    for step in steps.by_ref().take(12) {
        feed(&mut first, step);
    }
    let bytes = first.to_checkpoint_bytes().unwrap();
    assert!(String::from_utf8_lossy(&bytes).contains("test.ScaledDistance"));
    let mut resumed = Isam::from_checkpoint_bytes(&bytes).unwrap();
    assert_eq!(resumed.to_checkpoint_bytes().unwrap(), bytes, "a loaded checkpoint saves to the same bytes");
    for step in steps {
        feed(&mut resumed, step);
    }
    resumed.finish().unwrap();
    assert_eq!(resumed.chi2().unwrap().to_bits(), whole.chi2().unwrap().to_bits());
    for (k, v) in whole.estimate().iter() {
        assert_eq!(resumed.estimate().at(k).unwrap().to_saved(), v.to_saved(), "{k}");
    }
    assert_eq!(resumed.to_checkpoint_bytes().unwrap(), whole.to_checkpoint_bytes().unwrap());
}

#[test]
fn the_graph_with_a_user_variable_is_written_and_reads_back() {
    register();
    let mut solver = Isam::new(IsamParams::default()).unwrap();
    for step in problem(5) {
        feed(&mut solver, step);
    }
    let dir = std::env::temp_dir().join(format!("isam-custom-variable-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("graph.json");
    let estimate = solver.estimate();
    isam::io::write_graph(&path, solver.graph().factors(), &estimate).unwrap();
    let back = isam::io::read_graph(&path).unwrap();
    assert_eq!(back.values.len(), estimate.len());
    for (k, v) in estimate.iter() {
        assert_eq!(back.values.at(k).unwrap(), v, "{k}");
    }
    assert_eq!(back.factors.len(), solver.graph().num_factors());
    // the same factors: the same saved form and the same cost at the estimate
    let mut chi2 = 0.0;
    for (f, g) in back.factors.iter().zip(solver.graph().factors()) {
        assert_eq!(registry::save_factor(f.as_ref()).unwrap(), registry::save_factor(g.as_ref()).unwrap());
        let vars: Vec<&Variable> = f.keys().iter().map(|&k| back.values.at(k).unwrap()).collect();
        chi2 += factors::chi2(f.as_ref(), &vars).unwrap();
    }
    let expected = solver.chi2().unwrap();
    assert!((chi2 - expected).abs() <= 1e-12 * expected.max(1.0), "{chi2} vs {expected}");
    // g2o cannot hold the kind, and says which
    let e = isam::io::write_g2o(&dir.join("graph.g2o"), solver.graph().factors(), &estimate).unwrap_err();
    assert!(e.to_string().contains("test.Scale"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
