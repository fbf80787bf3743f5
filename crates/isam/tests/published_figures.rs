//! The figures the issues and the paper quote, reproduced on the bundled datasets: batch and
//! incremental chi2 against iSAM 1.7 (Kaess's reference implementation) and paper VI-B.

use isam::io;
use isam::runner::{run_batch, run_incremental};
use isam::{BatchParams, IsamParams, Method};

mod support;
use support::dataset;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn manhattan_batch_gn_and_lm_reach_isam17_optimum() {
    let d = dataset("manhattanOlson3500.txt");
    for method in [Method::GaussNewton, Method::LevenbergMarquardt, Method::DogLeg] {
        let run = run_batch(&d, &BatchParams { method, ..Default::default() }).unwrap();
        assert_eq!(run.stats.measurement_rows, 5599 * 3);
        assert_eq!((run.stats.variables, run.stats.unknowns), (3500, 3500 * 3));
        // iSAM 1.7 batch: chi2 6532.74, normalized 1.03744 (paper VI-B: 1.0375 at convergence)
        assert!(rel(run.stats.normalized_chi2, 1.03744) < 2e-4, "{method:?}: {}", run.stats.normalized_chi2);
        assert!(rel(run.stats.chi2, 6532.74) < 2e-4, "{method:?}: {}", run.stats.chi2);
    }
}

#[test]
fn city_trees_batch_chi2() {
    let run = run_batch(&dataset("cityTrees10000.txt"), &BatchParams::default()).unwrap();
    assert!(rel(run.stats.chi2, 8668.93) < 5e-4, "{}", run.stats.chi2);
}

#[test]
fn spheres_batch_within_one_percent_of_isam17() {
    let run = run_batch(&dataset("sphere400.txt"), &BatchParams::default()).unwrap();
    assert!(rel(run.stats.normalized_chi2, 1.01406) < 1e-2, "{}", run.stats.normalized_chi2);
    let run = run_batch(&dataset("sphere2500.txt"), &BatchParams::default()).unwrap();
    assert!(rel(run.stats.chi2, 14642.4) < 1e-2, "{}", run.stats.chi2);
    let truth = isam::runner::ground_truth(&support::datasets_dir().join("groundtruth/sphere2500_groundtruth.txt")).unwrap();
    let err = isam::evaluation::trajectory_error(&run.values, &truth, isam::evaluation::Alignment::None).unwrap();
    assert_eq!(err.poses, 2500);
    // dead reckoning is far worse than the optimum
    let init = d_initial("sphere2500.txt");
    let err0 = isam::evaluation::trajectory_error(&init, &truth, isam::evaluation::Alignment::None).unwrap();
    assert!(err.translation_rmse < 0.5 * err0.translation_rmse, "{} vs dead reckoning {}", err.translation_rmse, err0.translation_rmse);
}

fn d_initial(name: &str) -> isam::Values {
    dataset(name).initial_values().unwrap()
}

#[test]
fn victoria_park_lm_and_dogleg_do_not_diverge() {
    let d = dataset("victoriaPark.txt");
    for method in [Method::LevenbergMarquardt, Method::DogLeg] {
        let run = run_batch(&d, &BatchParams { method, ..Default::default() }).unwrap();
        let s = &run.stats;
        let initial = s.initial_chi2.expect("batch runs have an initial chi2");
        assert!(s.chi2.is_finite() && s.chi2 < initial, "{method:?}: {} from {initial}", s.chi2);
        // every accepted step decreases chi2
        assert!(run.batch.chi2_history.windows(2).all(|w| w[1] <= w[0]), "{method:?}");
    }
}

#[test]
fn incremental_defaults_match_isam17() {
    // iSAM 1.7 with its defaults (solve every step, batch step every 100, final batch step):
    // normalized chi2, and nnz(R) after the final step (Manhattan 189 219, Victoria Park 228 297,
    // city trees 331 908).
    for (name, want, nnz) in [
        ("manhattanOlson3500.txt", 1.03744, 189_219.0),
        ("victoriaPark.txt", 0.886204, 228_297.0),
        ("cityTrees10000.txt", 0.998035, 331_908.0),
    ] {
        let run = run_incremental(&dataset(name), &IsamParams::default(), |_, _| {}).unwrap();
        assert!(run.stats.normalized_chi2 <= want * (1.0 + 5e-4), "{name}: {} vs {want}", run.stats.normalized_chi2);
        assert!(rel(run.stats.normalized_chi2, want) < 5e-3, "{name}: {}", run.stats.normalized_chi2);
        assert!(rel(run.stats.nnz_r as f64, nnz) < 0.1, "{name}: nnz {} vs {nnz}", run.stats.nnz_r);
        assert_eq!(run.stats.steps, run.stats.poses);
    }
    for (name, want) in [("sphere400.txt", 1.01406), ("sphere2500.txt", 0.996084)] {
        let run = run_incremental(&dataset(name), &IsamParams::default(), |_, _| {}).unwrap();
        assert!(rel(run.stats.normalized_chi2, want) < 1e-2, "{name}: {}", run.stats.normalized_chi2);
    }
}

#[test]
fn isam_text_and_its_g2o_conversion_give_the_same_chi2() {
    let d = dataset("manhattanOlson3500.txt");
    let initial = d.initial_values().unwrap();
    let run = run_batch(&d, &BatchParams::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("isam_fig_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("manhattan.g2o");
    io::write_g2o(&path, &d.factors(), &run.values).unwrap();
    let back = io::read(&path, None).unwrap();
    assert_eq!(back.format, io::Format::G2o);
    // same problem: chi2 of the optimum evaluated in both
    let chi2_text = chi2_of(&d, &run.values);
    let chi2_g2o = chi2_of(&back, &back.vertices);
    assert!(rel(chi2_g2o, chi2_text) < 1e-9, "{chi2_g2o} vs {chi2_text}");
    // and the batch solve from the g2o file's vertices ends where the text one did
    let run2 = run_batch(&back, &BatchParams::default()).unwrap();
    assert!(rel(run2.stats.chi2, run.stats.chi2) < 1e-9, "{} vs {}", run2.stats.chi2, run.stats.chi2);
    let _ = initial;
    std::fs::remove_dir_all(&dir).ok();
}

/// chi2 of the non-prior factors (the g2o file carries its own gauge).
fn chi2_of(d: &io::Dataset, values: &isam::Values) -> f64 {
    let mut total = 0.0;
    for e in &d.entries {
        if e.is_prior() {
            continue;
        }
        let f = e.factor.clone();
        let vars: Vec<isam::Variable> = f.keys().iter().map(|k| values.at(*k).unwrap().clone()).collect();
        let refs: Vec<&isam::Variable> = vars.iter().collect();
        total += isam::factors::chi2(f.as_ref(), &refs).unwrap();
    }
    total
}
