//! Error behaviour of the incremental solver: an under-constrained system is reported as
//! `Error::UnderConstrained` naming the variable (no panic, no NaN in the estimate), and the solver
//! recovers once the missing information is added.

mod support;

use isam::factors::{Bearing2, BetweenPose2, Prior, RangeBearing2};
use isam::geometry::{Point2, Pose2};
use isam::noise::Gaussian;
use isam::{Error, Isam, IsamParams, Key};
use support::check_all;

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
            variables.iter().map(|k| k.to_string()).collect()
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
        // One Gauss-Newton step from the (rotated) initial values, then relinearize to convergence.
        let x3 = isam.estimate_of(Key::pose(3)).unwrap();
        assert!((x3.as_pose2().unwrap().x() - 3.0).abs() < 1e-2, "{x3:?}");
        for _ in 0..4 {
            isam.batch_step().unwrap();
        }
        let x3 = isam.estimate_of(Key::pose(3)).unwrap();
        assert!((x3.as_pose2().unwrap().x() - 3.0).abs() < 1e-9, "{x3:?}");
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

/// Feed a random problem without its prior; `one_update`: everything in one update, else one
/// update per step. Returns the solver and the outcome of each update ('u' under-constrained,
/// 'O' Ok, 'E' another error).
fn feed_gauge_free(seed: u64, one_update: bool, reorder_every: usize) -> (Isam, String, support::Meas) {
    use support::{random_problem, GenOptions, Meas};
    let three_d = seed % 2 == 1;
    let problem = random_problem(seed, &GenOptions { poses: 15, three_d, ..GenOptions::default() });
    let prior = problem.steps[0].measurements[0].clone();
    assert!(matches!(prior, Meas::Prior(..)));
    let mut isam = Isam::new(IsamParams { reorder_every, ..IsamParams::default() }).unwrap();
    let mut outcomes = String::new();
    let mut record = |r: isam::Result<isam::UpdateStats>, isam: &Isam| {
        outcomes.push(match r {
            Ok(_) => 'O',
            Err(Error::UnderConstrained { variables, .. }) => {
                assert!(!variables.is_empty());
                'u'
            }
            Err(_) => 'E',
        });
        assert_finite(isam);
    };
    for step in &problem.steps {
        for (k, v) in &step.variables {
            isam.add_variable(*k, v.clone()).unwrap();
        }
        for m in &step.measurements {
            if !matches!(m, Meas::Prior(..)) {
                isam.add_factor(m.factor()).unwrap();
            }
        }
        if !one_update {
            let r = isam.update();
            record(r, &isam);
        }
    }
    if one_update {
        let r = isam.update();
        record(r, &isam);
    }
    (isam, outcomes, prior)
}

/// Random 2D / 3D problems with the prior removed, fed in one update and step by step: every update
/// is under-constrained (the gauge is free; the pivots of R are rounding noise, not exact zeros), never
/// an Ok with a finite garbage solution.
///
/// Currently FAILS (bug in src, see the report): the Givens path accepts pivots of ~1e-14 (against
/// pivots of ~60 elsewhere) and returns Ok with |δ| ~ 1e14.
#[test]
fn random_gauge_free_problems_are_under_constrained() {
    let mut bad = Vec::new();
    for seed in 0..12u64 {
        for one_update in [true, false] {
            for reorder_every in [0, 3] {
                let (_, outcomes, _) = feed_gauge_free(seed, one_update, reorder_every);
                if outcomes.chars().any(|c| c != 'u') {
                    bad.push(format!("seed {seed} one_update {one_update} reorder_every {reorder_every}: {outcomes}"));
                }
            }
        }
    }
    assert!(bad.is_empty(), "gauge-free updates not reported as UnderConstrained ('O' = Ok):\n{}", bad.join("\n"));
}

/// Whatever the gauge-free updates returned, adding the prior afterwards gives a correct R and
/// estimate (on the Givens path the rows were all eliminated; nothing is lost by the error).
#[test]
fn gauge_free_problems_recover_after_adding_the_prior() {
    for seed in 0..12u64 {
        for one_update in [true, false] {
            let (mut isam, outcomes, prior) = feed_gauge_free(seed, one_update, 0);
            assert!(!outcomes.contains('E'), "seed {seed}: {outcomes}");
            isam.add_factor(prior.factor()).unwrap();
            let ctx = format!("seed {seed} one_update {one_update}");
            let stats = isam.update().unwrap_or_else(|e| panic!("{ctx}: after adding the prior: {e}"));
            assert!(stats.solved, "{ctx}");
            check_all(&isam, true, true, 1e-9, 1e-8).unwrap_or_else(|e| panic!("{ctx}: {e}"));
            assert_finite(&isam);
        }
    }
}
