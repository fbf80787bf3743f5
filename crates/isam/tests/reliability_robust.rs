//! Robust costs against a wrong loop closure: Manhattan 3500 with one false EDGE2 between poses 100
//! and 3000 (a made-up relative pose, the dataset's normal noise). The plain solution is ruined
//! (chi2 and trajectory error against ground truth); the robust ones are not.

use isam::evaluation::{trajectory_error, Alignment};
use isam::factors::RobustKernel;
use isam::io;
use isam::runner::{ground_truth, run_incremental_with, IncrementalOptions};
use isam::IsamParams;
use std::path::Path;

fn root() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets")
}

/// The dataset text with the wrong loop closure inserted right after the line that introduces pose
/// 3000 (so it arrives in that step).
fn with_wrong_closure() -> String {
    let text = std::fs::read_to_string(root().join("manhattanOlson3500.txt")).unwrap();
    let mut out = String::new();
    let mut done = false;
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        let t: Vec<&str> = line.split_whitespace().collect();
        if !done && t.len() > 2 && t[2] == "3000" {
            out.push_str("EDGE2 100 3000 8.0 -6.0 1.2 44.72135955 0 0 44.72135955 0 44.72135955\n");
            done = true;
        }
    }
    assert!(done);
    out
}

#[test]
fn wrong_loop_closure_ruins_plain_not_robust() {
    let truth = ground_truth(&root().join("groundtruth/manhattanOlson3500_groundtruth.txt")).unwrap();
    let clean = io::read(&root().join("manhattanOlson3500.txt"), None).unwrap();
    let bad = io::read_str(&with_wrong_closure(), "manhattanOlson3500+outlier", None).unwrap();
    let params = IsamParams::default();
    let run = |d: &io::Dataset, robust: Option<RobustKernel>| {
        let r = run_incremental_with(d, &params, IncrementalOptions { robust, ..IncrementalOptions::default() }, |_, _| {}).unwrap();
        let ate = trajectory_error(&r.solver.estimate(), &truth, Alignment::None).unwrap();
        (r.stats.chi2, r.stats.robust_chi2, ate.translation_rmse)
    };
    let (chi2_clean, _, ate_clean) = run(&clean, None);
    let (chi2_plain, _, ate_plain) = run(&bad, None);
    eprintln!("clean, plain:          chi2 {chi2_clean:.1}, ATE {ate_clean:.4} m");
    eprintln!("with outlier, plain:   chi2 {chi2_plain:.1}, ATE {ate_plain:.4} m");
    assert!(chi2_plain > 3.0 * chi2_clean, "the wrong closure should ruin the plain solution: chi2 {chi2_plain} vs {chi2_clean}");
    assert!(ate_plain > 3.0 * ate_clean, "ATE {ate_plain} vs {ate_clean}");
    let (chi2, robust, ate) = run(&bad, Some(RobustKernel::Cauchy(1.0)));
    let robust = robust.unwrap();
    eprintln!("with outlier, cauchy(1):  chi2 {chi2:.1} (robust cost {robust:.1}), ATE {ate:.4} m");
    assert!(ate < 1.5 * ate_clean, "Cauchy: ATE {ate} vs clean {ate_clean}");
    assert!(robust < 2.0 * chi2_clean, "robust cost {robust} vs clean chi2 {chi2_clean}");
    // Huber and pseudo-Huber grow linearly: they bound the outlier's influence but do not reject it,
    // and with weights frozen between relinearizations they are reported, not asserted.
    for kernel in [RobustKernel::Huber(3.0), RobustKernel::PseudoHuber(3.0)] {
        let r = run_incremental_with(&bad, &params, IncrementalOptions { robust: Some(kernel), ..IncrementalOptions::default() }, |_, _| {});
        match r {
            Ok(r) => {
                let ate = trajectory_error(&r.solver.estimate(), &truth, Alignment::None).unwrap().translation_rmse;
                eprintln!("with outlier, {kernel}: chi2 {:.1} (robust cost {:.1}), ATE {ate:.4} m", r.stats.chi2, r.stats.robust_chi2.unwrap());
                assert!(r.stats.chi2.is_finite() && ate.is_finite());
            }
            Err(e) => eprintln!("with outlier, {kernel}: error (reported, not NaN): {e}"),
        }
    }
}
