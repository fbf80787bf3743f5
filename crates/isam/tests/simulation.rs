//! The simulator (`isam::simulation`): every scenario reads back as iSAM text with the expected
//! counts, its truth agrees with the file, seeds reproduce bytes, the spurious fraction is the one
//! asked for, the known-id loop solves near the truth at normalized chi2 ≈ 1, and Manhattan worlds
//! have Olson's loop-closure rate and scale to 100 000 poses.

use isam::evaluation::{trajectory_error, Alignment};
use isam::io::read_str;
use isam::runner::run_incremental;
use isam::simulation::{simulate, Scenario, SimulationParams, Simulation, Source, Truth};
use isam::{IsamParams, Key};
use std::collections::{HashMap, HashSet};
use std::time::Instant;

fn params(scenario: Scenario, poses: Option<usize>, seed: u64) -> SimulationParams {
    let mut p = SimulationParams::new(scenario);
    p.poses = poses;
    p.seed = seed;
    p
}

/// Read `sim` back and check it against its truth: pose and landmark counts, one truth line per
/// LANDMARK record with the same id (true ids) or a fresh id used once (spurious).
fn check_consistent(sim: &Simulation, expected_poses: usize) -> isam::io::Dataset {
    let dataset = read_str(&sim.text, "sim", None).expect("the simulated text reads back");
    assert_eq!(dataset.num_poses(), expected_poses);
    assert_eq!(sim.truth.poses.len(), expected_poses);
    let truth = Truth::parse(&sim.truth_text()).unwrap();
    assert_eq!(truth.measurements, sim.truth.measurements);
    let by_line: HashMap<usize, Source> = truth.measurements.iter().map(|m| (m.line, m.source)).collect();
    let mut landmark_lines = 0;
    let mut spurious_ids: HashSet<u64> = HashSet::new();
    let mut true_ids: HashSet<u64> = HashSet::new();
    for entry in &dataset.entries {
        let keys = entry.keys();
        if let [pose, landmark] = keys {
            if !landmark.is_landmark() {
                continue;
            }
            assert!(pose.is_pose());
            landmark_lines += 1;
            match by_line.get(&entry.line).unwrap_or_else(|| panic!("line {} has no truth", entry.line)) {
                Source::Landmark(j) => {
                    assert_eq!(landmark.index(), *j, "line {}", entry.line);
                    assert!((*j as usize) < truth.points.len());
                    true_ids.insert(*j);
                }
                Source::Spurious => {
                    assert!(landmark.index() as usize >= truth.points.len());
                    assert!(spurious_ids.insert(landmark.index()), "spurious id reused");
                }
            }
        }
    }
    assert_eq!(landmark_lines, truth.measurements.len());
    assert_eq!(dataset.num_landmarks(), true_ids.len() + spurious_ids.len());
    dataset
}

#[test]
fn every_scenario_reads_back_and_agrees_with_its_truth() {
    for (scenario, poses) in [
        (Scenario::Loop, None),
        (Scenario::Eight, None),
        (Scenario::Exploration, Some(2000)),
        (Scenario::Manhattan, None),
    ] {
        let p = params(scenario, poses, 7);
        let sim = simulate(&p).unwrap();
        let n = p.num_poses();
        let dataset = check_consistent(&sim, n);
        let truth = &sim.truth;
        assert_eq!(truth.points.len(), p.num_landmarks());
        let odometry = dataset.entries.iter().filter(|e| e.keys().iter().all(|k| k.is_pose()) && e.keys().len() == 2).count();
        assert_eq!(odometry, n - 1 + sim.loop_closures, "{scenario}");
        if scenario.has_landmarks() {
            // every true landmark is within sensor range of the path
            let seen: HashSet<u64> = truth
                .measurements
                .iter()
                .filter_map(|m| if let Source::Landmark(j) = m.source { Some(j) } else { None })
                .collect();
            assert_eq!(seen.len(), truth.points.len(), "{scenario}: unseen landmarks");
            let per_pose = truth.measurements.len() as f64 / n as f64;
            assert!((3.0..30.0).contains(&per_pose), "{scenario}: {per_pose} measurements per pose");
        } else {
            assert_eq!(truth.measurements.len(), 0);
            assert_eq!(dataset.num_landmarks(), 0);
        }
        eprintln!(
            "{scenario}: {n} poses, {} landmarks, {} landmark measurements ({} spurious), {} loop closures",
            truth.points.len(),
            truth.measurements.len(),
            truth.num_spurious(),
            sim.loop_closures
        );
    }
}

#[test]
fn defaults_are_the_papers_settings() {
    let loop_ = SimulationParams::new(Scenario::Loop);
    assert_eq!((loop_.num_poses(), loop_.num_landmarks(), loop_.spurious_fraction()), (500, 240, 0.03));
    let m = SimulationParams::new(Scenario::Manhattan);
    assert_eq!((m.num_poses(), m.num_landmarks(), m.spurious_fraction()), (3500, 0, 0.0));
    assert_eq!(SimulationParams::new(Scenario::Exploration).num_poses(), 10_000);
}

#[test]
fn seeds_reproduce_bytes() {
    for scenario in Scenario::ALL {
        let a = simulate(&params(scenario, Some(300), 11)).unwrap();
        let b = simulate(&params(scenario, Some(300), 11)).unwrap();
        let c = simulate(&params(scenario, Some(300), 12)).unwrap();
        assert_eq!(a.text, b.text, "{scenario}");
        assert_eq!(a.truth_text(), b.truth_text(), "{scenario}");
        assert_ne!(a.text, c.text, "{scenario}");
    }
}

#[test]
fn spurious_fraction_is_the_requested_one() {
    for seed in 0..5 {
        let sim = simulate(&params(Scenario::Loop, None, seed)).unwrap();
        let f = sim.truth.num_spurious() as f64 / sim.truth.measurements.len() as f64;
        assert!((0.02..=0.04).contains(&f), "seed {seed}: spurious fraction {f}");
    }
    let mut p = params(Scenario::Eight, None, 3);
    p.spurious = Some(0.2);
    let sim = simulate(&p).unwrap();
    let f = sim.truth.num_spurious() as f64 / sim.truth.measurements.len() as f64;
    assert!((0.17..=0.23).contains(&f), "spurious fraction {f}");
    p.spurious = Some(0.0);
    assert_eq!(simulate(&p).unwrap().truth.num_spurious(), 0);
}

#[test]
fn known_id_loop_solves_near_the_truth_at_normalized_chi2_one() {
    for seed in [1, 2] {
        let sim = simulate(&params(Scenario::Loop, None, seed)).unwrap();
        let dataset = read_str(&sim.text, "loop", None).unwrap();
        let run = run_incremental(&dataset, &IsamParams::default(), |_, _| {}).unwrap();
        let truth = sim.truth.values();
        let err = trajectory_error(&run.solver.estimate(), &truth, Alignment::None).unwrap();
        let mut landmark_sq = 0.0;
        let mut count = 0;
        for (j, p) in sim.truth.points.iter().enumerate() {
            let est = run.solver.estimate_of(Key::landmark(j as u64)).unwrap();
            landmark_sq += (est.as_point2().unwrap() - p).norm_squared();
            count += 1;
        }
        let landmark_rmse = (landmark_sq / count as f64).sqrt();
        let chi2 = run.stats.normalized_chi2;
        eprintln!(
            "loop seed {seed}: pose RMSE {:.3} m (max {:.3}), rotation RMSE {:.4} rad, landmark RMSE {landmark_rmse:.3} m, normalized chi2 {chi2:.4}",
            err.translation_rmse, err.translation_max, err.rotation_rmse
        );
        // the loop has radius 40 m
        assert!(err.translation_rmse < 1.0, "pose RMSE {}", err.translation_rmse);
        assert!(landmark_rmse < 1.0, "landmark RMSE {landmark_rmse}");
        assert!((0.7..1.5).contains(&chi2), "normalized chi2 {chi2}");
    }
}

#[test]
fn manhattan_has_olsons_loop_closure_rate() {
    for (poses, seed) in [(3500, 0), (3500, 1), (10_000, 2)] {
        let sim = simulate(&params(Scenario::Manhattan, Some(poses), seed)).unwrap();
        let rate = sim.loop_closures as f64 / poses as f64;
        eprintln!("manhattan {poses} seed {seed}: {} loop closures, {rate:.3} per pose", sim.loop_closures);
        assert!((0.4..0.8).contains(&rate), "{rate} loop closures per pose");
    }
}

#[test]
fn manhattan_100k_poses_in_seconds() {
    let t = Instant::now();
    let sim = simulate(&params(Scenario::Manhattan, Some(100_000), 5)).unwrap();
    let seconds = t.elapsed().as_secs_f64();
    let rate = sim.loop_closures as f64 / 100_000.0;
    eprintln!("manhattan 100000: generated in {seconds:.2} s, {} loop closures ({rate:.3} per pose), {} bytes", sim.loop_closures, sim.text.len());
    assert!((0.4..0.8).contains(&rate), "{rate}");
    assert!(seconds < 5.0, "{seconds} s");
    let t = Instant::now();
    let dataset = read_str(&sim.text, "m100k", None).unwrap();
    eprintln!("read back in {:.2} s", t.elapsed().as_secs_f64());
    assert_eq!(dataset.num_poses(), 100_000);
}
