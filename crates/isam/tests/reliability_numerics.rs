//! Numerical safety of the incremental solver: non-finite values refused at the boundary, an
//! under-constrained disconnected component named, a pose at exactly π and odometry loops whose
//! headings wrap around ±π, and no silent NaN.

use isam::factors::{BetweenPose2, Prior};
use isam::geometry::{Point2, Pose2};
use isam::noise::Gaussian;
use isam::{Error, Isam, IsamParams, Key};
use nalgebra::DMatrix;
use std::f64::consts::PI;

fn odo() -> Gaussian {
    Gaussian::from_sigmas(&[0.05, 0.05, 0.02]).unwrap()
}

fn prior(key: Key, p: Pose2) -> Box<Prior> {
    Box::new(Prior::new(key, p, Gaussian::isotropic(3, 0.01).unwrap()).unwrap())
}

fn between(a: u64, b: u64, z: Pose2) -> Box<BetweenPose2> {
    Box::new(BetweenPose2::new(Key::pose(a), Key::pose(b), z, odo()).unwrap())
}

fn assert_finite(isam: &Isam) {
    for (k, v) in isam.estimate().iter() {
        assert!(v.is_finite(), "estimate of {k} is not finite: {v:?}");
    }
}

#[test]
fn non_finite_values_are_refused_at_the_boundary() {
    let mut isam = Isam::new(IsamParams::default()).unwrap();
    // add_variable
    let e = isam.add_variable(Key::pose(0), Pose2::new(f64::NAN, 0.0, 0.0)).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    let e = isam.add_variable(Key::landmark(0), Point2::new(0.0, f64::INFINITY)).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    // noise models
    assert!(Gaussian::from_sigmas(&[0.1, f64::NAN, 0.1]).is_err());
    assert!(Gaussian::from_sigmas(&[0.1, f64::INFINITY, 0.1]).is_err());
    assert!(Gaussian::from_sigmas(&[0.1, 0.0, 0.1]).is_err());
    assert!(Gaussian::from_covariance(&DMatrix::from_element(2, 2, f64::NAN)).is_err());
    assert!(Gaussian::from_information(&DMatrix::from_diagonal_element(3, 3, f64::INFINITY)).is_err());
    // factor values
    assert!(Prior::new(Key::pose(0), Pose2::new(0.0, f64::INFINITY, 0.0), Gaussian::unit(3)).is_err());
    assert!(isam::factors::RangeBearing2::new(Key::pose(0), Key::landmark(0), f64::NAN, 1.0, Gaussian::unit(2)).is_err());
    // a measurement whose linearization is non-finite is refused by add_factor, nothing is added
    isam.add_variable(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
    isam.add_variable(Key::pose(1), Pose2::new(1.0, 0.0, 0.0)).unwrap();
    let huge = Box::new(BetweenPose2::new(Key::pose(0), Key::pose(1), Pose2::new(1e308, -1e308, 0.0), Gaussian::isotropic(3, 1e-300).unwrap()).unwrap());
    let e = isam.add_factor(huge).unwrap_err();
    assert!(matches!(e, Error::Numerical(_)), "{e}");
    assert_eq!(isam.graph().num_factors(), 0);
    isam.add_factor(prior(Key::pose(0), Pose2::new(0.0, 0.0, 0.0))).unwrap();
    isam.add_factor(between(0, 1, Pose2::new(1.0, 0.0, 0.0))).unwrap();
    isam.update().unwrap();
    assert_finite(&isam);
}

/// Two separate chains, only the first anchored by a prior: the error names the variables of the
/// second chain and none of the first.
#[test]
fn disconnected_component_without_prior_is_named() {
    for reorder_every in [0, 1, 100] {
        let mut isam = Isam::new(IsamParams { reorder_every, ..IsamParams::default() }).unwrap();
        for i in 0..5u64 {
            isam.add_variable(Key::pose(i), Pose2::new(i as f64, 0.0, 0.0)).unwrap();
            isam.add_variable(Key::pose(100 + i as u64), Pose2::new(i as f64, 5.0, 0.0)).unwrap();
        }
        isam.add_factor(prior(Key::pose(0), Pose2::new(0.0, 0.0, 0.0))).unwrap();
        for i in 1..5u64 {
            isam.add_factor(between(i - 1, i, Pose2::new(1.0, 0.0, 0.0))).unwrap();
            isam.add_factor(between(99 + i, 100 + i, Pose2::new(1.0, 0.0, 0.0))).unwrap();
        }
        // first update; on the batch path also an explicit batch step
        for r in [isam.update(), isam.batch_step()] {
            match r {
                Err(Error::UnderConstrained { variables, detail }) => {
                    assert!(!variables.is_empty(), "{detail}");
                    assert!(variables.iter().all(|v| v.to_string().starts_with("x10")), "reorder_every {reorder_every}: {variables:?} ({detail})");
                    for i in 0..5 {
                        assert!(variables.contains(&Key::pose(100 + i as u64)), "x10{i} not named: {variables:?}");
                    }
                    eprintln!("reorder_every {reorder_every}: {}", Error::UnderConstrained { variables, detail });
                }
                other => panic!("reorder_every {reorder_every}: expected UnderConstrained, got {other:?}"),
            }
            assert_finite(&isam);
        }
        // anchoring the second chain fixes it
        isam.add_factor(prior(Key::pose(100), Pose2::new(0.0, 5.0, 0.0))).unwrap();
        isam.update().unwrap();
        assert_finite(&isam);
        let x = isam.estimate_of(Key::pose(104)).unwrap();
        assert!((x.as_pose2().unwrap().x() - 4.0).abs() < 1e-6, "{x:?}");
    }
}

/// A square loop driven counter-clockwise many times: headings pass through ±π at every lap, the
/// first pose is initialised at exactly π, and the loop closes back to it.
#[test]
fn angle_wrap_around_and_pose_at_pi() {
    for reorder_every in [0, 5, 100] {
        let mut isam = Isam::new(IsamParams { reorder_every, ..IsamParams::default() }).unwrap();
        let start = Pose2::new(0.0, 0.0, PI);
        isam.add_variable(Key::pose(0), start).unwrap();
        isam.add_factor(prior(Key::pose(0), start)).unwrap();
        isam.update().unwrap();
        let step = Pose2::new(1.0, 0.0, PI / 2.0);
        let laps = 3;
        let mut truth = vec![start];
        for i in 1..=(4 * laps) as u64 {
            let t = truth[i as usize - 1].compose(&step);
            truth.push(t);
            // noisy initial values, with headings given outside (-π, π] on purpose
            let init = Pose2::new(t.x() + 0.05, t.y() - 0.05, t.theta() + 0.03 + if i % 2 == 0 { 2.0 * PI } else { -2.0 * PI });
            isam.add_variable(Key::pose(i), init).unwrap();
            isam.add_factor(between(i - 1, i, step)).unwrap();
            if i >= 4 {
                // loop closure to the pose one lap back: identity relative pose, across the wrap
                isam.add_factor(between(i - 4, i, Pose2::new(0.0, 0.0, 0.0))).unwrap();
            }
            isam.update().unwrap_or_else(|e| panic!("reorder_every {reorder_every}, step {i}: {e}"));
            assert_finite(&isam);
        }
        for _ in 0..3 {
            isam.batch_step().unwrap();
        }
        for (i, t) in truth.iter().enumerate() {
            let x = isam.estimate_of(Key::pose(i as u64)).unwrap();
            let x = x.as_pose2().unwrap();
            let dtheta = isam::geometry::wrap_angle(x.theta() - t.theta());
            assert!((x.x() - t.x()).abs() < 1e-6 && (x.y() - t.y()).abs() < 1e-6 && dtheta.abs() < 1e-6, "reorder_every {reorder_every}: pose {i}: {x:?} vs {t:?}");
            assert!(x.theta() > -PI && x.theta() <= PI);
        }
        let chi2 = isam.chi2().unwrap();
        assert!(chi2 < 1e-8, "chi2 {chi2}");
    }
}

/// Odometry with headings alternating just below π and just above −π (the robot turning around
/// every step): a small residual, not 2π, and a finite, converged solution.
#[test]
fn odometry_near_plus_minus_pi() {
    let mut isam = Isam::new(IsamParams { reorder_every: 4, ..IsamParams::default() }).unwrap();
    isam.add_variable(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
    isam.add_factor(prior(Key::pose(0), Pose2::new(0.0, 0.0, 0.0))).unwrap();
    let eps = 1e-9;
    let mut truth = Pose2::new(0.0, 0.0, 0.0);
    for i in 1..=20u64 {
        let z = Pose2::new(0.5, 0.0, if i % 2 == 0 { PI - eps } else { -PI + eps });
        truth = truth.compose(&z);
        isam.add_variable(Key::pose(i), Pose2::new(truth.x(), truth.y(), -truth.theta())).unwrap();
        isam.add_factor(between(i - 1, i, z)).unwrap();
        isam.update().unwrap();
        assert_finite(&isam);
    }
    for _ in 0..5 {
        isam.batch_step().unwrap();
    }
    let x = isam.estimate_of(Key::pose(20)).unwrap();
    let x = x.as_pose2().unwrap();
    assert!((x.x() - truth.x()).abs() < 1e-6 && (x.y() - truth.y()).abs() < 1e-6, "{x:?} vs {truth:?}");
    assert!(isam.chi2().unwrap() < 1e-8);
}

/// A diverging problem (absurd measurement with absurd confidence) ends in an error or a finite
/// estimate, never a silent NaN.
#[test]
fn divergence_is_an_error_not_a_nan() {
    let mut isam = Isam::new(IsamParams { reorder_every: 1, ..IsamParams::default() }).unwrap();
    isam.add_variable(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
    isam.add_factor(prior(Key::pose(0), Pose2::new(0.0, 0.0, 0.0))).unwrap();
    isam.add_variable(Key::pose(1), Pose2::new(1.0, 0.0, 0.0)).unwrap();
    let z = Pose2::new(1e200, 1e200, 1.0);
    let f = BetweenPose2::new(Key::pose(0), Key::pose(1), z, Gaussian::isotropic(3, 1e-100).unwrap());
    if let Ok(f) = f {
        if isam.add_factor(Box::new(f)).is_ok() {
            for _ in 0..5 {
                match isam.update() {
                    Ok(_) => assert_finite(&isam),
                    Err(e) => {
                        eprintln!("divergence reported: {e}");
                        assert_finite(&isam);
                        break;
                    }
                }
            }
        }
    }
    match isam.chi2() {
        Ok(c) => assert!(c.is_finite()),
        Err(e) => {
            assert!(matches!(e, Error::Numerical(_)), "{e}");
            eprintln!("chi2: {e}");
        }
    }
}
