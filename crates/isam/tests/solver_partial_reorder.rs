//! Partial reordering steps (`IsamParams::partial_reorders`): the bottom of R reordered and
//! refactored without relinearizing. After every update, on random 2D and 3D problems, R is still
//! the square root of the system at the linearization point (RᵀR = AᵀA, Rᵀd = Aᵀb) and the
//! estimate is x⁰ ⊕ (AᵀA)⁻¹Aᵀb; a partial step leaves x⁰ as it was; on a bundled dataset it
//! removes fill-in, the final chi2 is that of the run without it to 0.05%, and a run resumed
//! from a checkpoint is the uninterrupted one bit for bit.

mod support;

use isam::runner::{run_incremental, run_incremental_with, IncrementalOptions};
use isam::{Isam, IsamParams};
use support::*;

/// Run `problem` step by step under `params`, checking the invariants after every update; returns
/// the solver and how many steps were partial reorderings.
fn run_checked(problem: &Problem, params: &IsamParams) -> (Isam, usize) {
    let mut isam = Isam::new(params.clone()).unwrap();
    let mut partial = 0;
    for (i, step) in problem.steps.iter().enumerate() {
        let before = isam.linearization_point();
        let stats = feed(&mut isam, step).unwrap_or_else(|e| panic!("step {i}: {e}"));
        // (with a propagation threshold the solution is approximate: R is checked, not δ)
        let exact = params.propagation_threshold == 0.0;
        check_all(&isam, stats.solved && exact, stats.partial_reorder || i % 4 == 1, 1e-9, 1e-8)
            .unwrap_or_else(|e| panic!("step {i} (partial {}, batch {}): {e}", stats.partial_reorder, stats.batch));
        if stats.partial_reorder {
            partial += 1;
            assert!(!stats.batch, "step {i}: a partial reordering is not a batch step");
            assert!(isam.batch_steps() > 0, "step {i}: a partial reordering before the first batch step (x⁰ the initial guess)");
            let after = isam.linearization_point();
            for (k, v) in before.iter() {
                assert_eq!(v.coordinates(), after.get(k).unwrap().coordinates(), "step {i}: a partial reordering moved x⁰ of {k}");
            }
        }
    }
    (isam, partial)
}

#[test]
fn partial_reorderings_keep_the_system_and_its_solution() {
    for (seed, three_d) in [(1, false), (2, false), (3, true), (4, false), (5, true)] {
        let problem = random_problem(seed, &GenOptions { poses: 45, three_d, loop_probability: 0.3, ..GenOptions::default() });
        for (reorder_every, partial_reorders, threshold) in [(6, 2, 0.0), (5, 1, 0.0), (7, 3, 1e-6)] {
            let params = IsamParams { reorder_every, partial_reorders, propagation_threshold: threshold, ..IsamParams::default() };
            let (isam, partial) = run_checked(&problem, &params);
            assert!(partial > 0, "seed {seed}: no partial reordering happened");
            assert_eq!(isam.counters().partial_reorders, partial, "seed {seed}");
            // every (partial_reorders + 1)-th scheduled reordering is a full batch step
            assert!(isam.batch_steps() >= partial / partial_reorders, "seed {seed}: {} batch steps, {partial} partial", isam.batch_steps());
        }
    }
}

#[test]
fn on_manhattan_partial_reorderings_remove_fill_in_and_keep_the_final_chi2() {
    let data = isam::io::read_str(&dataset_prefix("manhattanOlson3500.txt", 2500), "manhattan", None).unwrap();
    let base = IsamParams { reorder_every: 0, reorder_fill_factor: 1.5, ..IsamParams::default() };
    let with = IsamParams { partial_reorders: 3, ..base.clone() };
    let mut dropped = (0usize, 0usize);
    let mut last_nnz = 0usize;
    let partial_run = run_incremental(&data, &with, |stats, _| {
        // (past the first steps, where the step's own new rows outweigh the fill-in)
        if stats.partial_reorder && stats.step >= 100 {
            dropped.0 += 1;
            dropped.1 += (stats.nnz_r as f64 <= 0.8 * last_nnz as f64) as usize;
        }
        last_nnz = stats.nnz_r;
    })
    .unwrap();
    let batch_run = run_incremental(&data, &base, |_, _| {}).unwrap();
    assert!(dropped.0 >= 3, "{} partial reorderings", dropped.0);
    assert_eq!(dropped.1, dropped.0, "each partial reordering removes a fifth of R's entries or more");
    assert!(partial_run.stats.batch_steps < batch_run.stats.batch_steps, "fewer relinearizations");
    let (a, b) = (partial_run.stats.normalized_chi2, batch_run.stats.normalized_chi2);
    assert!((a - b).abs() <= 5e-4 * b, "final normalized chi2 {a} against {b}");
}

#[test]
fn a_run_with_partial_reorderings_resumes_bit_for_bit() {
    let data = isam::io::read_str(&dataset_prefix("manhattanOlson3500.txt", 1500), "manhattan", None).unwrap();
    let params = IsamParams { reorder_every: 0, reorder_fill_factor: 1.3, partial_reorders: 2, ..IsamParams::default() };
    let full = run_incremental(&data, &params, |_, _| {}).unwrap();
    assert!(full.solver.counters().partial_reorders > 0);
    let dir = std::env::temp_dir().join(format!("isam-partial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.ckpt");
    let _ = std::fs::remove_file(&path);
    // saved every 97 steps: the last one lies between partial reorderings
    let options = IncrementalOptions { checkpoint_every: 97, checkpoint: Some(path.clone()), ..IncrementalOptions::default() };
    run_incremental_with(&data, &params, options, |_, _| {}).unwrap();
    let mut resumed = Isam::load(&path).unwrap();
    let from = resumed.steps();
    assert!(from > 0 && from < data.steps().len());
    for range in data.steps().into_iter().skip(from) {
        for entry in &data.entries[range] {
            let lookup = |k| resumed.graph().index_of(k).map(|_| resumed.estimate_of(k).unwrap());
            if let Some((k, v)) = entry.initialize(&lookup) {
                resumed.add_variable(k, v).unwrap();
            }
            resumed.add_factor(entry.factor.clone()).unwrap();
        }
        resumed.update().unwrap();
    }
    resumed.finish().unwrap();
    assert_eq!(resumed.counters(), full.solver.counters());
    assert_eq!(resumed.sqrt_information(), full.solver.sqrt_information());
    assert_eq!(resumed.chi2().unwrap().to_bits(), full.solver.chi2().unwrap().to_bits());
    let _ = std::fs::remove_dir_all(&dir);
}

