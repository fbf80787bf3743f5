//! Error behaviour of the incremental solver: an under-constrained system is reported as
//! `Error::UnderConstrained` naming the variable (no panic, no NaN in the estimate), and the solver
//! recovers once the missing information is added.

mod solver_oracle;

use isam::factors::{Bearing2, BetweenPose2, Prior, RangeBearing2};
use isam::geometry::{Point2, Pose2};
use isam::noise::Gaussian;
use isam::{Error, Isam, IsamParams, Key};
use solver_oracle::check_all;

fn odo() -> Gaussian {
    Gaussian::from_sigmas(&[0.1, 0.1, 0.05]).unwrap()
}

fn assert_finite(isam: &Isam) {
    for (k, v) in isam.estimate().iter() {
        assert!(v.is_finite(), "estimate of {k} is not finite: {v:?}");
    }
}

fn under_constrained_variables(r: isam::Result<isam::UpdateStats>) -> Vec<String> {
    match r {
        Err(Error::UnderConstrained { variables, detail }) => {
            assert!(!variables.is_empty(), "no variable named ({detail})");
            variables
        }
        other => panic!("expected Error::UnderConstrained, got {other:?}"),
    }
}

fn chain_without_prior(isam: &mut Isam, n: u64) {
    isam.add_variable(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
    for i in 1..n {
        isam.add_variable(Key::pose(i), Pose2::new(i as f64 * 0.9, 0.1, 0.05)).unwrap();
        isam.add_factor(Box::new(BetweenPose2::new(Key::pose(i - 1), Key::pose(i), Pose2::new(1.0, 0.0, 0.0), odo()).unwrap()))
            .unwrap();
    }
}

#[test]
fn gauge_free_chain_is_under_constrained_then_recovers_with_a_prior() {
    for reorder_every in [0, 1, 100] {
        let mut isam = Isam::new(IsamParams { reorder_every, ..IsamParams::default() }).unwrap();
        chain_without_prior(&mut isam, 4);
        let r = isam.update();
        let vars = under_constrained_variables(r);
        let known: Vec<String> = (0..4).map(|i| Key::pose(i).to_string()).collect();
        assert!(vars.iter().all(|v| known.contains(v)), "reorder_every {reorder_every}: names {vars:?}");
        assert_finite(&isam);
        // Adding the missing prior makes the next update succeed, with a correct R.
        isam.add_factor(Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::isotropic(3, 0.01).unwrap()).unwrap()))
            .unwrap();
        let stats = isam.update().unwrap_or_else(|e| panic!("reorder_every {reorder_every}: after adding the prior: {e}"));
        assert!(stats.solved);
        check_all(&isam, true, true, 1e-9, 1e-8).unwrap();
        let x3 = isam.estimate_of(Key::pose(3)).unwrap();
        assert!((x3.as_pose2().unwrap().x() - 3.0).abs() < 1e-6, "{x3:?}");
        assert_finite(&isam);
    }
}

#[test]
fn gauge_free_single_step_batch_is_under_constrained() {
    // The first update of an unanchored problem: also through batch_step().
    let mut isam = Isam::new(IsamParams::default()).unwrap();
    chain_without_prior(&mut isam, 3);
    let vars = under_constrained_variables(isam.batch_step());
    assert!(vars[0].starts_with('x'), "{vars:?}");
    assert_finite(&isam);
}

fn anchored_with_bearing_only_landmark(isam: &mut Isam) {
    isam.add_variable(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
    isam.add_factor(Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::isotropic(3, 0.01).unwrap()).unwrap()))
        .unwrap();
    isam.update().unwrap();
    isam.add_variable(Key::pose(1), Pose2::new(1.0, 0.0, 0.0)).unwrap();
    isam.add_factor(Box::new(BetweenPose2::new(Key::pose(0), Key::pose(1), Pose2::new(1.0, 0.0, 0.0), odo()).unwrap())).unwrap();
    isam.add_variable(Key::landmark(7), Point2::new(3.0, 2.0)).unwrap();
    isam.add_factor(Box::new(Bearing2::new(Key::pose(1), Key::landmark(7), (2.0f64).atan2(2.0), Gaussian::isotropic(1, 0.01).unwrap()).unwrap()))
        .unwrap();
}

#[test]
fn bearing_only_landmark_seen_once_is_under_constrained_then_recovers() {
    for reorder_every in [0, 1, 100] {
        let mut isam = Isam::new(IsamParams { reorder_every, ..IsamParams::default() }).unwrap();
        anchored_with_bearing_only_landmark(&mut isam);
        let vars = under_constrained_variables(isam.update());
        assert!(vars.contains(&"l7".to_string()), "reorder_every {reorder_every}: the landmark is not named: {vars:?}");
        assert_finite(&isam);
        // A range-bearing measurement of the landmark from the same pose fixes it.
        isam.add_factor(Box::new(
            RangeBearing2::new(Key::pose(1), Key::landmark(7), (2.0f64).atan2(2.0), 8f64.sqrt(), Gaussian::isotropic(2, 0.01).unwrap()).unwrap(),
        ))
        .unwrap();
        isam.update().unwrap_or_else(|e| panic!("reorder_every {reorder_every}: after the range measurement: {e}"));
        check_all(&isam, true, true, 1e-9, 1e-8).unwrap();
        let l = isam.estimate_of(Key::landmark(7)).unwrap();
        let l = l.as_point2().unwrap();
        assert!((l.x - 3.0).abs() < 1e-3 && (l.y - 2.0).abs() < 1e-3, "{l:?}");
    }
}

#[test]
fn bearing_only_landmark_from_two_poses_is_constrained() {
    let mut isam = Isam::new(IsamParams::default()).unwrap();
    anchored_with_bearing_only_landmark(&mut isam);
    // A second bearing from another (non-collinear) pose triangulates the landmark.
    isam.add_variable(Key::pose(2), Pose2::new(2.0, 0.0, 0.0)).unwrap();
    isam.add_factor(Box::new(BetweenPose2::new(Key::pose(1), Key::pose(2), Pose2::new(1.0, 0.0, 0.0), odo()).unwrap())).unwrap();
    isam.add_factor(Box::new(Bearing2::new(Key::pose(2), Key::landmark(7), (2.0f64).atan2(1.0), Gaussian::isotropic(1, 0.01).unwrap()).unwrap()))
        .unwrap();
    isam.update().unwrap();
    check_all(&isam, true, true, 1e-9, 1e-8).unwrap();
    assert_finite(&isam);
}
