//! A factor defined outside the crate, through the public `Factor` trait only: a GPS-like position
//! measurement of a planar pose, e = t - z, with Jacobian [R, 0] for right perturbations
//! (t ⊕ δ = t + R δ_v). It is checked against numerical differentiation and then drives both the
//! incremental and the batch solver on a problem that has no other anchor.

use isam::factors::{BetweenPose2, Factor};
use isam::geometry::testing::numerical_jacobian_vec;
use isam::geometry::{Point2, Pose2};
use isam::noise::Gaussian;
use isam::solver::{optimize, FactorGraph};
use isam::{BatchParams, Isam, IsamParams, Key, Values, Variable, VariableKind};
use nalgebra::DVector;

#[derive(Clone, Debug)]
struct PositionFix {
    keys: [Key; 1],
    measured: Point2,
    noise: Gaussian,
}

impl Factor for PositionFix {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn noise(&self) -> &Gaussian {
        &self.noise
    }
    fn name(&self) -> &str {
        "PositionFix"
    }
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> isam::Result<Vec<f64>> {
        let pose = variables[0]
            .as_pose2()
            .ok_or_else(|| isam::Error::InvalidInput("PositionFix needs a Pose2".into()))?;
        if let Some(j) = jacobians {
            let r = pose.rotation.matrix();
            // row-major 2 x 3: [R | 0]
            j[0].copy_from_slice(&[r[(0, 0)], r[(0, 1)], 0.0, r[(1, 0)], r[(1, 1)], 0.0]);
        }
        Ok(vec![pose.x() - self.measured.x, pose.y() - self.measured.y])
    }
}

fn fix(i: u64, x: f64, y: f64) -> Box<dyn Factor> {
    Box::new(PositionFix { keys: [Key::pose(i)], measured: Point2::new(x, y), noise: Gaussian::from_sigmas(&[0.5, 0.5]).unwrap() })
}

/// A circle of poses: ground truth, odometry, GPS fixes with small deterministic offsets.
fn truth(i: u64) -> Pose2 {
    let a = i as f64 * 0.2;
    Pose2::new(10.0 * a.cos(), 10.0 * a.sin(), a + std::f64::consts::FRAC_PI_2)
}

#[test]
fn analytic_jacobian_matches_numerical() {
    let f = PositionFix { keys: [Key::pose(0)], measured: Point2::new(1.0, 2.0), noise: Gaussian::unit(2) };
    for pose in [Pose2::new(0.3, -1.0, 0.7), Pose2::new(-2.0, 5.0, std::f64::consts::PI)] {
        let v = Variable::new(pose);
        let mut j = vec![vec![0.0; 6]];
        f.error(&[&v], Some(&mut j)).unwrap();
        let numeric = numerical_jacobian_vec(|p: &Pose2| DVector::from_vec(f.error(&[&Variable::new(*p)], None).unwrap()), &pose);
        for r in 0..2 {
            for c in 0..3 {
                assert!((numeric[(r, c)] - j[0][r * 3 + c]).abs() < 1e-7, "({r},{c}): {} vs {}", numeric[(r, c)], j[0][r * 3 + c]);
            }
        }
    }
}

#[test]
fn user_factor_anchors_incremental_and_batch_solves() {
    let n = 40u64;
    let odometry_noise = Gaussian::from_sigmas(&[0.05, 0.05, 0.01]).unwrap();
    let offset = |i: u64| (0.1 * ((i * 7 % 5) as f64 - 2.0), 0.1 * ((i * 3 % 5) as f64 - 2.0));
    let mut solver = Isam::new(IsamParams { reorder_every: 10, ..Default::default() }).unwrap();
    let mut graph = FactorGraph::new();
    let mut initial = Values::new();
    for i in 0..n {
        let guess = truth(i).retract_vec(&nalgebra::Vector3::new(0.3, -0.2, 0.05));
        solver.add_variable(Key::pose(i), guess).unwrap();
        graph.add_variable(Key::pose(i), VariableKind::of::<Pose2>()).unwrap();
        initial.insert(Key::pose(i), guess).unwrap();
        let (dx, dy) = offset(i);
        let t = truth(i);
        solver.add_factor(fix(i, t.x() + dx, t.y() + dy)).unwrap();
        graph.add_factor(fix(i, t.x() + dx, t.y() + dy)).unwrap();
        if i > 0 {
            let z = truth(i - 1).between(&truth(i));
            let between = || Box::new(BetweenPose2::new(Key::pose(i - 1), Key::pose(i), z, odometry_noise.clone()).unwrap());
            solver.add_factor(between()).unwrap();
            graph.add_factor(between()).unwrap();
        }
        if i == 0 {
            // one position fix leaves the heading free: the solver says so, naming the pose
            let err = solver.update().unwrap_err().to_string();
            assert!(err.contains("x0"), "{err}");
            continue;
        }
        solver.update().expect("two position fixes and odometry anchor the problem (no prior needed)");
    }
    solver.finish().unwrap();
    let batch = optimize(&graph, &initial, &BatchParams::default()).unwrap();
    assert!(batch.stats.converged);
    let incremental = solver.estimate();
    for i in 0..n {
        let a = incremental.at(Key::pose(i)).unwrap().as_pose2().unwrap().clone();
        let b = batch.values.at(Key::pose(i)).unwrap().as_pose2().unwrap().clone();
        let t = truth(i);
        // the final batch step is one Gauss-Newton iteration; the batch solve runs to convergence
        assert!((a.x() - b.x()).abs() < 1e-4 && (a.y() - b.y()).abs() < 1e-4, "pose {i}: {a:?} vs {b:?}");
        // accurate: odometry is exact, GPS offsets average out
        assert!((a.x() - t.x()).hypot(a.y() - t.y()) < 0.2, "pose {i} far from the truth: {a:?} vs {t:?}");
    }
    assert!((solver.chi2().unwrap() - batch.stats.final_chi2).abs() < 1e-4 * batch.stats.final_chi2.max(1.0));
}

#[test]
fn user_factor_on_the_wrong_variable_kind_is_an_error() {
    let mut solver = Isam::new(IsamParams::default()).unwrap();
    solver.add_variable(Key::landmark(0), Point2::new(0.0, 0.0)).unwrap();
    let err = solver.add_factor(Box::new(PositionFix { keys: [Key::landmark(0)], measured: Point2::new(1.0, 1.0), noise: Gaussian::unit(2) }));
    assert!(err.unwrap_err().to_string().contains("PositionFix needs a Pose2"));
}
