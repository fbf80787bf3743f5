//! Hard problems (issue 13): Manhattan 3500 with heavy orientation noise, as
//! `bench/heavy_noise.py` makes it. The incremental dog leg (RISE) and the batch solves from a
//! chordal start against Gauss-Newton; the former false under-constrained error; the dog leg's R is
//! Gauss-Newton's; stop reasons that say what stopped a batch solve.

mod support;

use isam::factors::{BetweenPose2, Prior};
use isam::geometry::Pose2;
use isam::noise::Gaussian;
use isam::runner::{run_batch_from, run_incremental, Initialization};
use isam::solver::StopReason;
use isam::testing::Rng;
use isam::{BatchParams, Error, Isam, IsamParams, Key, Method};
use std::path::PathBuf;

/// Manhattan with every relative orientation perturbed by N(0, σ) and its θ square-root
/// information set to 1/sqrt(σ² + 1/44.72²), written to a temporary file.
fn heavy_noise(sigma: f64, seed: u64) -> PathBuf {
    let text = std::fs::read_to_string(support::datasets_dir().join("manhattanOlson3500.txt")).unwrap();
    let mut rng = Rng::new(seed);
    let sqrt_information = 1.0 / (sigma * sigma + 1.0 / (44.72135955f64 * 44.72135955)).sqrt();
    let mut out = String::new();
    for line in text.lines() {
        let mut tokens: Vec<String> = line.split_whitespace().map(String::from).collect();
        if tokens.len() == 12 && tokens[0] == "ODOMETRY" {
            let theta: f64 = tokens[5].parse::<f64>().unwrap() + sigma * rng.normal();
            tokens[5] = format!("{:?}", theta.sin().atan2(theta.cos()));
            tokens[11] = format!("{sqrt_information:?}");
        }
        out.push_str(&tokens.join(" "));
        out.push('\n');
    }
    let path = std::env::temp_dir().join(format!("isam-heavy-noise-{}-{sigma}-{seed}.txt", std::process::id()));
    std::fs::write(&path, out).unwrap();
    path
}

fn read(path: &PathBuf) -> isam::io::Dataset {
    isam::io::read(path, None).unwrap()
}

#[test]
fn heavy_orientation_noise_no_false_under_constrained_error_and_the_dog_leg_survives() {
    let path = heavy_noise(0.3, 1);
    let dataset = read(&path);
    // Gauss-Newton diverges on this file. Its iterate once made pivots of R negligible against
    // their (huge) columns, and the solver stopped with "under-constrained: x…" although odometry
    // ties every pose to the previous one. Now such pivots are checked against the structure and
    // the solve goes on: whatever Gauss-Newton ends with, it is not that error.
    let gn = run_incremental(&dataset, &IsamParams::default(), |_, _| {});
    let ill_scaled = match &gn {
        Ok(run) => run.solver.counters().ill_scaled_solves + run.solver.counters().rejected_relinearizations,
        Err(Error::UnderConstrained { variables, detail }) => panic!("false under-constrained error on {variables:?}: {detail}"),
        Err(_) => 1, // a numerical failure of the diverged iterate (non-finite), not a false diagnosis
    };
    assert!(ill_scaled > 0, "the file no longer reproduces the ill-scaled iterate: {gn:?}");

    let dogleg = run_incremental(&dataset, &IsamParams { method: Method::DogLeg, ..IsamParams::default() }, |_, _| {}).unwrap();
    let normalized = dogleg.stats.normalized_chi2;
    assert!(normalized.is_finite() && normalized < 10.0, "incremental dog leg ends at normalized chi2 {normalized}");
    if let Ok(gn) = &gn {
        assert!(dogleg.stats.chi2 < gn.stats.chi2, "dog leg {} vs Gauss-Newton {}", dogleg.stats.chi2, gn.stats.chi2);
    }
    assert!(dogleg.stats.rejected_steps > 0, "a trust region that never rejects a step does nothing");

    // Batch from a chordal start ends lower than from dead reckoning, and both say why they stopped.
    let lm = BatchParams { method: Method::LevenbergMarquardt, ..BatchParams::default() };
    let from_odometry = run_batch_from(&dataset, &lm, Some(Initialization::Odometry)).unwrap();
    let dogleg_batch = BatchParams { method: Method::DogLeg, ..BatchParams::default() };
    let from_chordal = run_batch_from(&dataset, &dogleg_batch, Some(Initialization::Chordal)).unwrap();
    assert!(from_chordal.stats.initial_chi2.unwrap() < 0.05 * from_odometry.stats.initial_chi2.unwrap(), "chordal starts far lower");
    assert!(from_chordal.stats.chi2 < from_odometry.stats.chi2);
    // On this file neither reaches the minimum the σ = 0.3 files of docs/convergence.md reach
    // (normalized chi2 about 0.98): the batch dog leg stops at its iteration limit near 2.8, and
    // where the incremental dog leg ends (1.7 to 3.4) changes with the rounding of the batch
    // steps. The batch step from chordal stays in that range.
    assert!(from_chordal.stats.chi2 <= dogleg.stats.chi2 * 2.0, "batch from chordal {} vs incremental dog leg {}", from_chordal.stats.chi2, dogleg.stats.chi2);
    let reason = from_chordal.stats.stop_reason.unwrap();
    assert_eq!(from_chordal.stats.converged, reason.is_convergence(), "{reason:?}");
    assert!(matches!(reason, StopReason::RelativeDecrease | StopReason::MaxIterations), "{reason:?}");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn gauss_newton_from_a_poor_start_says_it_did_not_converge() {
    let path = heavy_noise(0.3, 2);
    let dataset = read(&path);
    let gn = BatchParams { method: Method::GaussNewton, max_iterations: 15, ..BatchParams::default() };
    match run_batch_from(&dataset, &gn, Some(Initialization::Odometry)) {
        Ok(run) => {
            assert!(!run.stats.converged, "Gauss-Newton from dead reckoning on σ = 0.3 is not converged after 15 steps");
            assert_eq!(run.stats.stop_reason, Some(StopReason::MaxIterations));
        }
        Err(e) => assert!(matches!(e, Error::Numerical(_)), "{e}"),
    }
    let _ = std::fs::remove_file(&path);
}

/// The same variables and factors, with fixed initial values, into two solvers: the dog leg
/// changes where the estimate goes, not R (the same Givens updates of the same rows).
#[test]
fn the_dog_leg_keeps_the_gauss_newton_r_and_never_raises_the_cost() {
    let mut rng = Rng::new(11);
    let params = IsamParams { reorder_every: 0, final_batch: false, ..IsamParams::default() };
    let mut gn = Isam::new(params.clone()).unwrap();
    let mut dl = Isam::new(IsamParams { method: Method::DogLeg, trust_region_initial: 0.05, ..params }).unwrap();
    let noise = Gaussian::from_sigmas(&[0.05, 0.05, 0.3]).unwrap();
    let mut truth = vec![Pose2::new(0.0, 0.0, 0.0)];
    let mut moved_differently = false;
    for s in [&mut gn, &mut dl] {
        s.add_variable(Key::pose(0), truth[0]).unwrap();
        s.add_factor(Box::new(Prior::new(Key::pose(0), truth[0], Gaussian::isotropic(3, 0.01).unwrap()).unwrap())).unwrap();
        s.update().unwrap();
    }
    for i in 1..120u64 {
        let step = Pose2::new(1.0, 0.0, if i % 10 == 0 { 1.2 } else { 0.05 });
        truth.push(truth[i as usize - 1].compose(&step));
        let noisy = |rng: &mut Rng, z: Pose2| Pose2::new(z.x() + 0.05 * rng.normal(), z.y() + 0.05 * rng.normal(), z.theta() + 0.3 * rng.normal());
        let odometry = noisy(&mut rng, step);
        let start = Pose2::new(i as f64, 0.0, 0.0);
        let closure = (i > 30 && i % 7 == 0).then(|| {
            let j = rng.below(i as usize - 20) as u64;
            (j, noisy(&mut rng, truth[j as usize].between(&truth[i as usize])))
        });
        for s in [&mut gn, &mut dl] {
            s.add_variable(Key::pose(i), start).unwrap();
            s.add_factor(Box::new(BetweenPose2::new(Key::pose(i - 1), Key::pose(i), odometry, noise.clone()).unwrap())).unwrap();
            if let Some((j, z)) = closure {
                s.add_factor(Box::new(BetweenPose2::new(Key::pose(j), Key::pose(i), z, noise.clone()).unwrap())).unwrap();
            }
        }
        // the dog leg's cost over the old factors never rises (a step is taken only if it lowers it)
        let before = dl.chi2().unwrap();
        let stats = dl.update().unwrap();
        gn.update().unwrap();
        let after = dl.chi2().unwrap();
        assert!(after <= before * (1.0 + 1e-12), "step {i}: cost {before} -> {after} ({stats:?})");
        moved_differently |= gn.estimate_of(Key::pose(i)).unwrap() != dl.estimate_of(Key::pose(i)).unwrap();
        let (a, b) = (gn.sqrt_information(), dl.sqrt_information());
        assert_eq!(a.nnz(), b.nnz(), "step {i}");
        for (x, y) in a.blocks().zip(b.blocks()) {
            assert_eq!((x.row_position(), x.col_position()), (y.row_position(), y.col_position()));
            for r in 0..x.rows() {
                assert_eq!(x.row(r), y.row(r), "step {i}: R differs");
            }
        }
    }
    assert!(moved_differently, "the trust region never changed a step");
    let (chi2_gn, chi2_dl) = (gn.chi2().unwrap(), dl.chi2().unwrap());
    assert!(chi2_dl.is_finite() && chi2_gn.is_finite());
}

#[test]
fn a_dog_leg_checkpoint_resumes_bit_for_bit() {
    let dataset = read(&support::datasets_dir().join("manhattanOlson3500.txt"));
    let params = IsamParams { method: Method::DogLeg, ..IsamParams::default() };
    let whole = run_incremental(&dataset, &params, |_, _| {}).unwrap();
    // stop after 1234 steps, save, load, continue
    let steps = dataset.steps();
    let mut solver = Isam::new(params).unwrap();
    let mut online = isam::runner::OnlineRun::new(solver, None, None).unwrap();
    for range in steps.iter().take(1234) {
        online.step(&dataset.entries[range.clone()], &dataset.vertices, &dataset.path).unwrap();
    }
    let (s, _) = online.finish().unwrap();
    solver = Isam::from_checkpoint_bytes(&s.to_checkpoint_bytes().unwrap()).unwrap();
    let resumed = isam::runner::run_incremental_with(
        &dataset,
        &IsamParams::default(),
        isam::runner::IncrementalOptions { resume: Some(solver), ..Default::default() },
        |_, _| {},
    )
    .unwrap();
    assert_eq!(resumed.stats.chi2.to_bits(), whole.stats.chi2.to_bits(), "{} vs {}", resumed.stats.chi2, whole.stats.chi2);
    assert!(whole.stats.normalized_chi2 < 1.04, "Manhattan by dog leg: {}", whole.stats.normalized_chi2);
}

#[test]
fn incremental_levenberg_marquardt_is_refused_with_a_reason() {
    let e = Isam::new(IsamParams { method: Method::LevenbergMarquardt, ..IsamParams::default() }).unwrap_err();
    assert!(e.to_string().contains("dogleg") && e.to_string().contains("batch"), "{e}");
}

/// Reordering when it pays (issue 14): with the fixed interval off, a batch step whenever nnz(R)/n
/// has grown by the factor since the last one. The estimate stays within 0.05 % of the fixed
/// schedule's, and the fill never passes the factor at a step's start.
#[test]
fn reordering_when_the_fill_has_grown() {
    let dataset = read(&support::datasets_dir().join("manhattanOlson3500.txt"));
    let fixed = run_incremental(&dataset, &IsamParams::default(), |_, _| {}).unwrap();
    let params = IsamParams { reorder_every: 0, reorder_fill_factor: 1.5, ..IsamParams::default() };
    let adaptive = run_incremental(&dataset, &params, |_, _| {}).unwrap();
    let batch_steps: Vec<usize> = adaptive.per_step.iter().enumerate().filter(|(_, s)| s.batch).map(|(i, _)| i).collect();
    assert!(batch_steps.len() > 5, "the fill triggered batch steps: {batch_steps:?}");
    assert!(batch_steps.iter().any(|i| i % 100 != 0), "off the fixed schedule: {batch_steps:?}");
    // far fewer than one per step: the reference moves with each batch step
    assert!(batch_steps.len() < 100, "{} batch steps", batch_steps.len());
    let (a, b) = (adaptive.stats.chi2, fixed.stats.chi2);
    assert!((a - b).abs() <= 5e-4 * b, "adaptive {a} vs fixed {b}");
    // a zero factor is off; factors at or below 1 are refused
    for bad in [1.0, 0.5, f64::NAN, -2.0] {
        let e = Isam::new(IsamParams { reorder_fill_factor: bad, ..IsamParams::default() }).unwrap_err();
        assert!(e.to_string().contains("reorder_fill_factor"), "{e}");
    }
}

/// Reordering when the work has grown (issue 14): with the fixed interval off, a batch step whenever
/// the mean work of the latest 20 steps (the entries of R each step's Givens updates and
/// back-substitution worked on, as each step reports it) exceeds the factor times the mean of the
/// first 20 after the last batch step. The rule, recomputed here from the reported work, says yes
/// at exactly the steps that were batch steps; the estimate stays within 0.05 % of the fixed
/// schedule's; the work is a count, so a second run takes the same steps bit for bit.
#[test]
fn reordering_when_the_work_has_grown() {
    const WINDOW: usize = 20;
    let dataset = read(&support::datasets_dir().join("manhattanOlson3500.txt"));
    let fixed = run_incremental(&dataset, &IsamParams::default(), |_, _| {}).unwrap();
    let factor = 2.0;
    let params = IsamParams { reorder_every: 0, reorder_cost_factor: factor, ..IsamParams::default() };
    let adaptive = run_incremental(&dataset, &params, |_, _| {}).unwrap();
    let steps = &adaptive.per_step[..adaptive.per_step.len() - 1]; // the last is the final batch step
    let (mut reference, mut latest) = (Vec::new(), std::collections::VecDeque::new());
    let mut batch_steps = Vec::new();
    for (i, s) in steps.iter().enumerate() {
        let due = reference.len() == WINDOW && latest.len() == WINDOW && latest.iter().sum::<usize>() as f64 > factor * reference.iter().sum::<usize>() as f64;
        assert!(!s.relinearization_rejected, "step {i}: no relinearization is rejected on Manhattan");
        if i > 0 {
            assert_eq!(s.batch, due, "step {i}: batch step {} but the rule says {due}", s.batch);
        }
        if s.batch {
            batch_steps.push(i);
            assert_eq!(s.work, 0, "step {i}: a batch step reports no incremental work");
            reference.clear();
            latest.clear();
        } else {
            assert!(s.work > 0, "step {i}: every incremental step rotates new rows into R");
            if reference.len() < WINDOW {
                reference.push(s.work);
            }
            if latest.len() == WINDOW {
                latest.pop_front();
            }
            latest.push_back(s.work);
        }
    }
    assert!(batch_steps.len() > 5, "the work triggered batch steps: {batch_steps:?}");
    assert!(batch_steps.iter().any(|i| i % 100 != 0), "off the fixed schedule: {batch_steps:?}");
    assert!(batch_steps.len() < 100, "{} batch steps", batch_steps.len());
    let (a, b) = (adaptive.stats.chi2, fixed.stats.chi2);
    assert!((a - b).abs() <= 5e-4 * b, "adaptive {a} vs fixed {b}");
    let again = run_incremental(&dataset, &params, |_, _| {}).unwrap();
    assert_eq!(again.stats.chi2.to_bits(), adaptive.stats.chi2.to_bits(), "the same batch steps, the same result");
    for bad in [1.0, 0.5, f64::NAN, f64::INFINITY, -2.0] {
        let e = Isam::new(IsamParams { reorder_cost_factor: bad, ..IsamParams::default() }).unwrap_err();
        assert!(e.to_string().contains("reorder_cost_factor"), "{e}");
    }
}
