//! The back-substitution of what changed (`IsamParams::propagation_threshold`) against a full
//! back-substitution at every step (`full_back_substitution`), side by side:
//! - exact (threshold 0, the default): the estimates agree to 1e-9 after every step, on random 2D
//!   and 3D problems and on prefixes of two bundled datasets, while fewer rows are solved;
//! - approximate (threshold > 0): fewer rows still, the error after each step is measured and
//!   bounded, and the final batch step brings the chi2 back to the full run's.

use isam::{Isam, IsamParams, Key};

mod support;
use support::{feed, random_problem, values_distance, GenOptions};

fn dataset_prefix(name: &str, lines: usize) -> isam::io::Dataset {
    isam::io::read_str(&support::dataset_prefix(name, lines), name, None).unwrap()
}

/// One dataset step into the solver, then update.
fn feed_dataset(isam: &mut Isam, data: &isam::io::Dataset, range: std::ops::Range<usize>) -> isam::UpdateStats {
    for entry in &data.entries[range] {
        let lookup = |k: Key| isam.graph().index_of(k).map(|_| isam.estimate_of(k).unwrap());
        if let Some((k, v)) = entry.initialize(&lookup) {
            isam.add_variable(k, v).unwrap();
        }
        isam.add_factor(entry.factor.clone()).unwrap();
    }
    isam.update().unwrap()
}

/// What a side-by-side run measured.
struct Comparison {
    /// Largest difference of the estimates after any step.
    worst: f64,
    /// Rows solved by the changed-only solver and by the full one.
    rows: (usize, usize),
    /// Final chi2 of both.
    chi2: (f64, f64),
}

fn params(threshold: f64, full: bool) -> IsamParams {
    IsamParams { reorder_every: 50, propagation_threshold: threshold, full_back_substitution: full, ..IsamParams::default() }
}

fn compare_dataset(name: &str, lines: usize, threshold: f64) -> Comparison {
    let data = dataset_prefix(name, lines);
    let mut changed = Isam::new(params(threshold, false)).unwrap();
    let mut full = Isam::new(params(0.0, true)).unwrap();
    let mut worst = 0.0f64;
    for range in data.steps() {
        feed_dataset(&mut changed, &data, range.clone());
        feed_dataset(&mut full, &data, range);
        worst = worst.max(values_distance(&changed.estimate(), &full.estimate()));
    }
    finish(changed, full, worst)
}

fn compare_random(seed: u64, three_d: bool, threshold: f64) -> Comparison {
    let problem = random_problem(seed, &GenOptions { poses: 60, three_d, loop_probability: 0.3, ..GenOptions::default() });
    let mut changed = Isam::new(IsamParams { reorder_every: 25, ..params(threshold, false) }).unwrap();
    let mut full = Isam::new(IsamParams { reorder_every: 25, ..params(0.0, true) }).unwrap();
    let mut worst = 0.0f64;
    for step in &problem.steps {
        feed(&mut changed, step).unwrap();
        feed(&mut full, step).unwrap();
        worst = worst.max(values_distance(&changed.estimate(), &full.estimate()));
    }
    finish(changed, full, worst)
}

fn finish(mut changed: Isam, mut full: Isam, worst: f64) -> Comparison {
    changed.finish().unwrap();
    full.finish().unwrap();
    Comparison {
        worst,
        rows: (changed.counters().solved_rows, full.counters().solved_rows),
        chi2: (changed.chi2().unwrap(), full.chi2().unwrap()),
    }
}

#[test]
fn exact_mode_equals_full_back_substitution_on_random_problems() {
    let mut saved = 0;
    for seed in 0..12 {
        let c = compare_random(seed, seed % 3 == 0, 0.0);
        assert!(c.worst <= 1e-9, "seed {seed}: estimates differ by {:e}", c.worst);
        assert!(c.rows.0 <= c.rows.1, "seed {seed}: {} rows against {}", c.rows.0, c.rows.1);
        saved += c.rows.1 - c.rows.0;
    }
    assert!(saved > 0, "the changed-only solve never skipped a row");
}

#[test]
fn exact_mode_equals_full_back_substitution_on_manhattan() {
    let c = compare_dataset("manhattanOlson3500.txt", 2500, 0.0);
    assert!(c.worst <= 1e-9, "estimates differ by {:e}", c.worst);
    // a full solve every step against the shortcut and the changed rows: fewer than half the rows
    assert!(2 * c.rows.0 < c.rows.1, "{} rows against {}", c.rows.0, c.rows.1);
    assert!((c.chi2.0 - c.chi2.1).abs() <= 1e-9 * c.chi2.1, "chi2 {} against {}", c.chi2.0, c.chi2.1);
}

#[test]
fn exact_mode_equals_full_back_substitution_on_city_trees() {
    let c = compare_dataset("cityTrees10000.txt", 3000, 0.0);
    assert!(c.worst <= 1e-9, "estimates differ by {:e}", c.worst);
    assert!(c.rows.0 < c.rows.1, "{} rows against {}", c.rows.0, c.rows.1);
    assert!((c.chi2.0 - c.chi2.1).abs() <= 1e-9 * c.chi2.1, "chi2 {} against {}", c.chi2.0, c.chi2.1);
}

/// The threshold trades accuracy between batch steps for rows: measured on Manhattan, each
/// threshold solves fewer rows than the exact mode and stays within a small multiple of itself of
/// the full solution after every step; the final batch step restores the chi2.
#[test]
fn threshold_solves_fewer_rows_within_a_bounded_error() {
    let exact = compare_dataset("manhattanOlson3500.txt", 2500, 0.0);
    let mut previous_rows = exact.rows.0;
    for threshold in [1e-8, 1e-6, 1e-4, 1e-3] {
        let c = compare_dataset("manhattanOlson3500.txt", 2500, threshold);
        eprintln!("threshold {threshold:e}: {} rows (exact {}, full {}), worst difference {:e}", c.rows.0, exact.rows.0, c.rows.1, c.worst);
        assert!(c.rows.0 < previous_rows, "threshold {threshold:e}: {} rows, not fewer than {previous_rows}", c.rows.0);
        assert!(c.worst <= 1e3 * threshold, "threshold {threshold:e}: estimates differ by {:e}", c.worst);
        assert!((c.chi2.0 - c.chi2.1).abs() <= 1e-6 * c.chi2.1, "threshold {threshold:e}: chi2 {} against {}", c.chi2.0, c.chi2.1);
        previous_rows = c.rows.0;
    }
}

/// A checkpoint saves what changed since the last solve: resumed between solves, the run solves the
/// same rows and ends at the same bits as one that never stopped.
#[test]
fn checkpoint_keeps_the_changed_rows() {
    let data = dataset_prefix("manhattanOlson3500.txt", 900);
    let p = IsamParams { solve_every: 4, reorder_every: 60, propagation_threshold: 1e-6, ..IsamParams::default() };
    let mut whole = Isam::new(p).unwrap();
    let mut resumed: Option<Isam> = None;
    for (i, range) in data.steps().into_iter().enumerate() {
        let stats = feed_dataset(&mut whole, &data, range.clone());
        match resumed.as_mut() {
            Some(r) => {
                feed_dataset(r, &data, range);
            }
            None if i > 300 && !stats.solved => resumed = Some(Isam::from_checkpoint_bytes(&whole.to_checkpoint_bytes().unwrap()).unwrap()),
            None => {}
        }
    }
    let mut resumed = resumed.expect("no step without a solve");
    assert_eq!(whole.counters().solved_rows, resumed.counters().solved_rows);
    whole.finish().unwrap();
    resumed.finish().unwrap();
    assert_eq!(whole.chi2().unwrap().to_bits(), resumed.chi2().unwrap().to_bits());
}

/// A checkpoint saves the steps' work since the last batch step
/// (`IsamParams::reorder_cost_factor`): resumed between batch steps, the run takes its batch steps
/// at the same steps and ends at the same bits as one that never stopped.
#[test]
fn checkpoint_keeps_the_work_schedule() {
    let data = dataset_prefix("manhattanOlson3500.txt", 2500);
    let p = IsamParams { reorder_every: 0, reorder_cost_factor: 1.5, ..IsamParams::default() };
    let mut whole = Isam::new(p).unwrap();
    let mut resumed: Option<Isam> = None;
    let (mut batches_whole, mut batches_resumed) = (Vec::new(), Vec::new());
    let mut since_batch = 0;
    for (i, range) in data.steps().into_iter().enumerate() {
        let stats = feed_dataset(&mut whole, &data, range.clone());
        since_batch = if stats.batch { 0 } else { since_batch + 1 };
        if stats.batch {
            batches_whole.push(i);
        }
        match resumed.as_mut() {
            Some(r) => {
                if feed_dataset(r, &data, range).batch {
                    batches_resumed.push(i);
                }
            }
            // with both windows of work part full
            None if i > 300 && since_batch == 25 => resumed = Some(Isam::from_checkpoint_bytes(&whole.to_checkpoint_bytes().unwrap()).unwrap()),
            None => {}
        }
    }
    let mut resumed = resumed.expect("no step 25 steps after a batch step");
    let first_after = batches_whole.iter().position(|&i| i > 300 + 25).expect("batch steps after the checkpoint");
    assert!(batches_whole.len() - first_after >= 2, "batch steps after the checkpoint: {batches_whole:?}");
    assert_eq!(batches_resumed, batches_whole[batches_whole.len() - batches_resumed.len()..]);
    assert!(batches_resumed.len() >= 2, "{batches_resumed:?}");
    whole.finish().unwrap();
    resumed.finish().unwrap();
    assert_eq!(whole.chi2().unwrap().to_bits(), resumed.chi2().unwrap().to_bits());
}
