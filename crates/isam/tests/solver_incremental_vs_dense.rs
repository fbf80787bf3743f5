//! Incremental iSAM against a dense oracle on random 2D / 3D SLAM problems: after every update
//! RᵀR = AᵀA, Rᵀd = Aᵀb for the rows A, b of `linear_system()` (and of the factors linearized
//! independently at the linearization point), and on solved steps the estimate equals
//! x⁰ ⊕ (AᵀA)⁻¹Aᵀb. Also: incremental vs batch after `finish()`, and a prefix of the bundled
//! datasets.

mod support;

use isam::geometry::Pose2;
use isam::solver::{optimize, BatchParams};
use isam::{Isam, IsamParams, Key, Variable};
use proptest::prelude::*;
use support::*;

const TOL_FACTOR: f64 = 1e-9;
const TOL_SOLUTION: f64 = 1e-8;
const REORDER: [usize; 6] = [0, 1, 2, 3, 7, 100];

/// Run a problem step by step, checking every invariant after every update.
fn run_checked(problem: &Problem, params: IsamParams) -> Result<Isam, String> {
    let mut isam = Isam::new(params).unwrap();
    let n = problem.steps.len();
    for (i, step) in problem.steps.iter().enumerate() {
        let stats = feed(&mut isam, step).map_err(|e| format!("step {i}: update failed: {e}"))?;
        // The independent rebuild of AᵀA is done on a few steps (and always on the last).
        let independent = i + 1 == n || i % 5 == 2 || stats.batch;
        check_all(&isam, stats.solved, independent, TOL_FACTOR, TOL_SOLUTION)
            .map_err(|e| format!("step {i} (batch {}, solved {}): {e}", stats.batch, stats.solved))?;
        if stats.batch {
            // A batch step relinearized at the previous estimate and solved.
            if !stats.solved {
                return Err(format!("step {i}: batch step without a solve"));
            }
        } else if stats.new_factors > 0 && stats.givens_rotations == 0 {
            return Err(format!("step {i}: {} new factors but no Givens rotations", stats.new_factors));
        }
    }
    Ok(isam)
}

fn params(reorder_idx: usize, solve_every: usize) -> IsamParams {
    IsamParams { solve_every, reorder_every: REORDER[reorder_idx], final_batch: true, keep_last_poses: 1, ..IsamParams::default() }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn incremental_2d_matches_dense(seed in any::<u64>(), poses in 5usize..40, reorder in 0usize..6, solve_every in 1usize..=3) {
        let opts = GenOptions { poses, three_d: false, ..GenOptions::default() };
        let problem = random_problem(seed, &opts);
        let r = run_checked(&problem, params(reorder, solve_every));
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn incremental_3d_matches_dense(seed in any::<u64>(), poses in 5usize..25, reorder in 0usize..6, solve_every in 1usize..=3) {
        let opts = GenOptions { poses, three_d: true, ..GenOptions::default() };
        let problem = random_problem(seed, &opts);
        let r = run_checked(&problem, params(reorder, solve_every));
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

/// Relative chi2 difference with a floor: an exactly determined problem has chi2 ≈ 0.
fn chi2_rel(inc: f64, batch: f64, rows: usize) -> f64 {
    (inc - batch) / (batch + 1e-6 * rows as f64)
}

fn incremental_then_batch(problem: &Problem, reorder_every: usize) -> (Isam, f64, isam::BatchResult) {
    let mut isam = Isam::new(IsamParams { solve_every: 1, reorder_every, final_batch: true, keep_last_poses: 1, ..IsamParams::default() }).unwrap();
    for step in &problem.steps {
        feed(&mut isam, step).unwrap();
    }
    let fin = isam.finish().unwrap().expect("final batch step");
    assert!(fin.batch && fin.solved);
    let one_step = isam.chi2().unwrap();
    // The final batch step is one Gauss-Newton iteration; iterate it to convergence so that the
    // comparison with a converged batch solve does not depend on how far one step gets.
    let mut inc = one_step;
    for _ in 0..20 {
        isam.batch_step().unwrap();
        let next = isam.chi2().unwrap();
        let done = (inc - next).abs() <= 1e-13 * inc.max(1e-300);
        inc = next;
        if done {
            break;
        }
    }
    // (an absolute floor: a noise-free problem ends at chi2 ~1e-25, where only rounding moves it)
    assert!(inc <= one_step * (1.0 + 1e-9) + 1e-18, "further batch steps increased chi2: {one_step} -> {inc}");
    let (graph, initial) = problem.graph_and_initial();
    let bp = BatchParams { max_iterations: 50, relative_tolerance: 1e-12, step_tolerance: 1e-12, ..BatchParams::default() };
    let batch = optimize(&graph, &initial, &bp).unwrap();
    (isam, inc, batch)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// After `finish()` (final batch step), iterated to convergence with further batch steps, the
    /// incremental chi2 matches a converged batch Gauss-Newton on the same graph when the problem is
    /// mildly nonlinear (small noise, initial values near the truth, prior as tight as the
    /// measurements).
    #[test]
    fn finish_matches_batch_gauss_newton(seed in any::<u64>(), poses in 5usize..40, reorder in 0usize..6, three_d in any::<bool>()) {
        let opts = GenOptions {
            poses: if three_d { poses.min(25) } else { poses },
            three_d,
            noise: 0.001,
            init_perturbation: 0.002,
            ..GenOptions::default()
        };
        let problem = random_problem(seed, &opts);
        let (isam, inc, batch) = incremental_then_batch(&problem, REORDER[reorder]);
        let check = check_all(&isam, true, true, TOL_FACTOR, TOL_SOLUTION);
        prop_assert!(check.is_ok(), "after finish: {}", check.unwrap_err());
        prop_assert!(batch.stats.converged, "batch did not converge: {:?}", batch.stats.chi2_history);
        let b = batch.stats.final_chi2;
        let rows = isam.graph().measurement_rows();
        // The batch chi2 agrees with chi2 of the batch values evaluated by the incremental graph.
        let b2 = isam.graph().chi2(&isam.graph().values_from(&batch.values).unwrap()).unwrap();
        prop_assert!((b - b2).abs() <= 1e-9 * (1.0 + b), "batch chi2 {} vs recomputed {}", b, b2);
        let rel = chi2_rel(inc, b, rows);
        prop_assert!(rel.abs() <= 1e-6, "incremental chi2 {} vs batch {} (rel {:e})", inc, b, rel);
        let d = values_distance(&isam.estimate(), &batch.values);
        prop_assert!(d < 1e-4, "estimate vs batch: {:e}", d);
    }
}

/// With more noise (more nonlinear) the incremental solution after `finish()` is at least not
/// much worse than batch (one Gauss-Newton step from the last estimate vs. convergence).
#[test]
fn finish_not_worse_than_batch_nonlinear() {
    for seed in 0..24u64 {
        let reorder = REORDER[(seed % 6) as usize];
        let opts = GenOptions {
            poses: 5 + (seed as usize * 7) % 35,
            three_d: seed % 2 == 0,
            noise: 0.005,
            init_perturbation: 0.01,
            ..GenOptions::default()
        };
        let problem = random_problem(seed, &opts);
        let (isam, inc, batch) = incremental_then_batch(&problem, reorder);
        let b = batch.stats.final_chi2;
        let rel = chi2_rel(inc, b, isam.graph().measurement_rows());
        assert!(rel <= 1e-3, "seed {seed} reorder {reorder}: incremental chi2 {inc} vs batch {b} (rel {rel:e})");
        // Both solutions improve on the initial values.
        assert!(inc < batch.stats.initial_chi2, "seed {seed}");
    }
}

/// The support module's generator and random problems are deterministic, and its normal samples
/// have mean 0 and variance 1.
#[test]
fn support_rng_and_generator_are_deterministic() {
    let a = random_problem(7, &GenOptions::default());
    let b = random_problem(7, &GenOptions::default());
    assert_eq!(a.num_measurements(), b.num_measurements());
    assert_eq!(values_distance(&a.truth, &b.truth), 0.0);
    let mut r = support::Rng::new(1);
    let v: Vec<f64> = r.normals(10000);
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
    assert!(mean.abs() < 0.05 && (var - 1.0).abs() < 0.05, "{mean} {var}");
}

/// The oracle can fail: a deliberately perturbed R (or d) is detected.
#[test]
fn oracle_detects_perturbed_r() {
    let problem = random_problem(3, &GenOptions { poses: 12, ..GenOptions::default() });
    let isam = run_checked(&problem, params(0, 1)).unwrap();
    let (a, b) = dense_system(&isam);
    let r = isam.sqrt_information();
    assert!(check_factor(r, &a, &b, TOL_FACTOR).is_ok());
    // Perturb one entry of R by a relative 1e-6 via a rebuilt SqrtInformation: the last entry of
    // the first scalar row of block row k.
    let dims: Vec<usize> = (0..r.len()).map(|p| r.block_dim(p)).collect();
    let k = r.len() / 2;
    let last = r.blocks().filter(|b| b.row_position() == k).last().unwrap();
    let (i, j) = (r.scalar_offset(k), r.scalar_offset(last.col_position()) + last.cols() - 1);
    let mut dense = r.to_dense();
    dense[(i, j)] += 1e-6 * dense[(i, i)].abs().max(1.0);
    let bad = isam::sparse::SqrtInformation::from_dense(&dense, &r.rhs_dense(), &dims).unwrap();
    assert!(check_factor(&bad, &a, &b, TOL_FACTOR).is_err(), "perturbed R not detected");
    let mut d = r.rhs_dense();
    d[i] += 1e-6;
    let bad = isam::sparse::SqrtInformation::from_dense(&r.to_dense(), &d, &dims).unwrap();
    assert!(check_factor(&bad, &a, &b, TOL_FACTOR).is_err(), "perturbed d not detected");
    // A perturbed A (one measurement dropped) is detected as well.
    let (a2, b2) = (a.rows(0, a.nrows() - 1).into_owned(), b.rows(0, b.nrows() - 1).into_owned());
    assert!(check_factor(r, &a2, &b2, TOL_FACTOR).is_err(), "dropped row not detected");
    // The solution check rejects a wrong estimate: a solver whose δ differs from the dense one.
    let (ata, atb) = normal_equations(&a, &b);
    let x = dense_solution(&ata, &atb).unwrap();
    let got = estimate_delta(&isam);
    assert!((&got - &x).amax() <= TOL_SOLUTION * (x.amax() + 1e-3));
    let mut x_bad = x.clone();
    x_bad[0] += 1e-5;
    assert!(values_distance(&retract_dense(&isam, &x_bad), &isam.estimate()) > TOL_SOLUTION * (x.amax() + 1e-3));
}

// ---------------------------------------------------------------------------------------------
// Prefixes of the bundled datasets.

fn run_dataset_prefix(name: &str, lines: usize) {
    let text = dataset_prefix(name, lines);
    let data = isam::io::read_str(&text, name, None).unwrap();
    let mut isam = Isam::new(IsamParams { reorder_every: 25, ..IsamParams::default() }).unwrap();
    let steps = data.steps();
    assert!(steps.len() > 50, "{name}: only {} steps", steps.len());
    for (i, range) in steps.iter().enumerate() {
        for entry in &data.entries[range.clone()] {
    
            let lookup = |k: Key| isam.graph().index_of(k).map(|_| isam.estimate_of(k).unwrap());
            if let Some((k, v)) = entry.initialize(&lookup) {
                isam.add_variable(k, v).unwrap();
            }
            isam.add_factor(entry.factor.clone()).unwrap();
        }
        let stats = isam.update().unwrap_or_else(|e| panic!("{name} step {i}: {e}"));
        let independent = i % 10 == 0 || i + 1 == steps.len();
        // A dense solve on every 25th step (O(n³)); the normal-equation residual otherwise.
        let dense_solve = i % 25 == 0 || i + 1 == steps.len();
        if let Err(e) = check_all_with(&isam, stats.solved, independent, dense_solve, TOL_FACTOR, TOL_SOLUTION) {
            panic!("{name} step {i} (batch {}): {e}", stats.batch);
        }
    }
    isam.finish().unwrap();
    check_all(&isam, true, true, TOL_FACTOR, TOL_SOLUTION).unwrap();
}

#[test]
fn manhattan_prefix_matches_dense() {
    run_dataset_prefix("manhattanOlson3500.txt", 400);
}

#[test]
fn victoria_park_prefix_matches_dense() {
    run_dataset_prefix("victoriaPark.txt", 600);
}

/// The same prefix parsed by hand (iSAM's Pose2 error convention converted as in the io module)
/// gives the same chi2 as the io reader's factors: a cross-check of the bundled-data setup.
#[test]
fn manhattan_prefix_hand_parsed_agrees_with_reader() {
    use isam::factors::BetweenPose2;
    use isam::noise::Gaussian;
    use nalgebra::DMatrix;
    let text = dataset_prefix("manhattanOlson3500.txt", 200);
    let data = isam::io::read_str(&text, "m", None).unwrap();
    let values = data.initial_values().unwrap();
    let mut from_reader = 0.0;
    for e in &data.entries {
        let f = e.factor.clone();
        let vars: Vec<&Variable> = f.keys().iter().map(|&k| values.at(k).unwrap()).collect();
        from_reader += isam::factors::chi2(f.as_ref(), &vars).unwrap();
    }
    let mut by_hand = 0.0;
    let mut count = 0;
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.first() != Some(&"ODOMETRY") && t.first() != Some(&"EDGE2") {
            continue;
        }
        let v: Vec<f64> = t[1..].iter().map(|s| s.parse().unwrap()).collect();
        let (i, j) = (v[0] as u64, v[1] as u64);
        let z = Pose2::new(v[2], v[3], v[4]);
        let up = &v[5..11];
        let s = DMatrix::from_row_slice(3, 3, &[up[0], up[1], up[2], 0.0, up[3], up[4], 0.0, 0.0, up[5]]);
        let (c, sn) = (v[4].cos(), v[4].sin());
        let a = DMatrix::from_row_slice(3, 3, &[c, -sn, 0.0, sn, c, 0.0, 0.0, 0.0, 1.0]);
        let noise = Gaussian::from_sqrt_information_any(&(s * a)).unwrap();
        let f = BetweenPose2::new(Key::pose(i), Key::pose(j), z, noise).unwrap();
        let vars = [values.at(Key::pose(i)).unwrap(), values.at(Key::pose(j)).unwrap()];
        by_hand += isam::factors::chi2(&f, &vars).unwrap();
        count += 1;
    }
    assert!(count > 100);
    // The reader's only extra entry is the gauge prior at the origin, which x0 satisfies exactly.
    assert!((from_reader - by_hand).abs() <= 1e-9 * (1.0 + by_hand), "reader {from_reader} vs by hand {by_hand}");
}
