//! Removing factors and variables: after the removal (a batch step at the next update) the solver
//! converges to the same solution as a fresh solver that never had them.

use isam::factors::{BetweenPose2, PosePoint2, Prior};
use isam::geometry::{Point2, Pose2};
use isam::noise::Gaussian;
use isam::{Isam, IsamParams, Key};

mod support;

fn odo() -> Gaussian {
    Gaussian::from_sigmas(&[0.1, 0.1, 0.05]).unwrap()
}

/// A spiral with odometry, a few loop closures and landmarks; `skip` filters measurements out.
/// Returns the handles of the factors by a label.
fn build(isam: &mut Isam, wrong: bool, landmark7: bool) -> (Option<isam::FactorId>, usize) {
    let step = Pose2::new(1.0, 0.05, 0.3);
    let mut truth = vec![Pose2::new(0.0, 0.0, 0.0)];
    isam.add_variable(Key::pose(0), truth[0]).unwrap();
    isam.add_factor(Box::new(Prior::new(Key::pose(0), truth[0], Gaussian::isotropic(3, 0.01).unwrap()).unwrap())).unwrap();
    isam.update().unwrap();
    let mut wrong_id = None;
    let mut updates = 1;
    for i in 1..40u64 {
        let t = truth[i as usize - 1].compose(&step);
        truth.push(t);
        isam.add_variable(Key::pose(i), Pose2::new(t.x() + 0.1, t.y() - 0.1, t.theta() + 0.02)).unwrap();
        let z = Pose2::new(1.0 + 0.01 * ((i * 7) % 5) as f64, 0.05, 0.3 - 0.005 * ((i * 3) % 4) as f64);
        isam.add_factor(Box::new(BetweenPose2::new(Key::pose(i - 1), Key::pose(i), z, odo()).unwrap())).unwrap();
        if i >= 21 && i % 7 == 0 {
            let rel = truth[i as usize - 21].between(&t);
            isam.add_factor(Box::new(BetweenPose2::new(Key::pose(i - 21), Key::pose(i), rel, odo()).unwrap())).unwrap();
        }
        if i % 5 == 0 {
            let lk = Key::landmark(i / 5);
            let l = Point2::new(t.x() + 1.0, t.y() + 2.0);
            if !(lk == Key::landmark(7) && !landmark7) {
                isam.add_variable(lk, l + nalgebra::Vector2::new(0.2, -0.1)).unwrap();
                for j in [i, i - 1] {
                    let p = truth[j as usize];
                    let z = p.rotation.unrotate(&(l - p.translation));
                    isam.add_factor(Box::new(PosePoint2::new(Key::pose(j), lk, z, Gaussian::isotropic(2, 0.05).unwrap()).unwrap())).unwrap();
                }
            }
        }
        if wrong && i == 30 {
            let bad = Pose2::new(5.0, -3.0, 2.0);
            wrong_id = Some(isam.add_factor(Box::new(BetweenPose2::new(Key::pose(3), Key::pose(30), bad, odo()).unwrap())).unwrap());
        }
        isam.update().unwrap();
        updates += 1;
    }
    (wrong_id, updates)
}

fn converge(isam: &mut Isam) {
    for _ in 0..8 {
        isam.batch_step().unwrap();
    }
}

fn max_difference(a: &Isam, b: &Isam) -> f64 {
    support::values_distance(&a.estimate(), &b.estimate())
}

#[test]
fn removing_a_factor_matches_a_fresh_solve_without_it() {
    for reorder_every in [0, 10] {
        let params = IsamParams { reorder_every, ..IsamParams::default() };
        let mut with = Isam::new(params.clone()).unwrap();
        let (wrong, _) = build(&mut with, true, true);
        let wrong = wrong.unwrap();
        let chi2_with = with.chi2().unwrap();
        let n = with.graph().num_factors();
        with.remove_factor(wrong).unwrap();
        assert!(with.remove_factor(wrong).is_err(), "queued twice");
        let stats = with.update().unwrap();
        assert!(stats.batch, "the removal must be applied by a batch step");
        assert_eq!(with.graph().num_factors(), n - 1);
        assert!(!with.factor_ids().contains(&wrong));
        assert!(with.remove_factor(wrong).is_err(), "removed twice");
        converge(&mut with);
        let mut fresh = Isam::new(params).unwrap();
        build(&mut fresh, false, true);
        converge(&mut fresh);
        let diff = max_difference(&with, &fresh);
        eprintln!(
            "reorder_every {reorder_every}: chi2 with the wrong factor {chi2_with:.3}, after removing it {:.6}, fresh solve {:.6}, max difference {diff:.2e}",
            with.chi2().unwrap(),
            fresh.chi2().unwrap()
        );
        assert!(diff < 1e-8, "max difference {diff}");
        assert!((with.chi2().unwrap() - fresh.chi2().unwrap()).abs() < 1e-8);
        // the solver keeps going incrementally afterwards
        with.add_variable(Key::pose(100), Pose2::new(0.0, 0.0, 0.0)).unwrap();
        with.add_factor(Box::new(BetweenPose2::new(Key::pose(39), Key::pose(100), Pose2::new(1.0, 0.0, 0.0), odo()).unwrap())).unwrap();
        let s = with.update().unwrap();
        assert!(s.solved);
    }
}

#[test]
fn removing_a_variable_removes_its_factors_and_matches_a_fresh_solve() {
    let mut with = Isam::new(IsamParams::default()).unwrap();
    build(&mut with, false, true);
    let n = with.graph().num_factors();
    with.remove_variable(Key::landmark(7)).unwrap();
    assert!(with.remove_variable(Key::landmark(12345)).is_err());
    // removal queued together with new measurements in the same update
    with.update().unwrap();
    assert_eq!(with.graph().num_factors(), n - 2, "both measurements of l7 go");
    assert!(with.graph().index_of(Key::landmark(7)).is_none());
    assert!(with.estimate_of(Key::landmark(7)).is_err());
    converge(&mut with);
    let mut fresh = Isam::new(IsamParams::default()).unwrap();
    build(&mut fresh, false, false);
    converge(&mut fresh);
    let diff = max_difference(&with, &fresh);
    eprintln!("removing l7 and its 2 factors: chi2 {:.6} vs fresh {:.6}, max difference {diff:.2e}", with.chi2().unwrap(), fresh.chi2().unwrap());
    assert!(diff < 1e-8, "max difference {diff}");
}

#[test]
fn removing_the_only_prior_is_reported_as_under_constrained() {
    let mut isam = Isam::new(IsamParams::default()).unwrap();
    build(&mut isam, false, true);
    let prior = isam.factor_id(0).unwrap();
    isam.remove_factor(prior).unwrap();
    let e = isam.update().unwrap_err();
    assert!(matches!(e, isam::Error::UnderConstrained { .. }), "{e}");
    for (k, v) in isam.estimate().iter() {
        assert!(v.is_finite(), "{k}");
    }
    // and a new prior repairs it (the pending batch step is retried)
    isam.add_factor(Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::isotropic(3, 0.01).unwrap()).unwrap())).unwrap();
    assert!(isam.update().unwrap().batch);
}

/// An update that adds a pose and a factor and also applies a removal reports what was added, and
/// the graph loses exactly the removed factor.
#[test]
fn removal_in_the_same_update_keeps_the_added_counts() {
    let mut isam = Isam::new(IsamParams::default()).unwrap();
    let (wrong, _) = build(&mut isam, true, true);
    let factors_before = isam.graph().num_factors();
    let variables_before = isam.graph().num_variables();
    isam.remove_factor(wrong.unwrap()).unwrap();
    isam.add_variable(Key::pose(40), Pose2::new(0.0, 0.0, 0.0)).unwrap();
    let z = Pose2::new(1.0, 0.05, 0.3);
    isam.add_factor(Box::new(BetweenPose2::new(Key::pose(39), Key::pose(40), z, odo()).unwrap())).unwrap();
    let stats = isam.update().unwrap();
    assert!(stats.batch && stats.solved);
    assert_eq!((stats.new_variables, stats.new_factors), (1, 1));
    assert_eq!(isam.graph().num_factors(), factors_before);
    assert_eq!(isam.graph().num_variables(), variables_before + 1);
    assert!(!isam.factor_ids().contains(&wrong.unwrap()));
    assert!(!isam.has_pending_removals());
}
