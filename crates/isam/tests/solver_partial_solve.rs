//! The solve of only the new variables' rows (`IsamParams::full_back_substitution` false, the
//! default) against iSAM 1.7's full back-substitution, side by side on prefixes of the bundled
//! datasets: after every step both estimates agree to rounding, the shortcut is taken exactly on the
//! steps whose new rows are as many as their new unknowns, and on the other steps the older
//! variables do move (so skipping them there would be caught).

use isam::{Isam, IsamParams, Key, UpdateStats};

mod support;

fn dataset_prefix(name: &str, lines: usize) -> isam::io::Dataset {
    isam::io::read_str(&support::dataset_prefix(name, lines), name, None).unwrap()
}

/// Add one step's variables and factors, then update.
fn feed(isam: &mut Isam, data: &isam::io::Dataset, range: std::ops::Range<usize>) -> (UpdateStats, usize, usize) {
    let (mut rows, mut dims) = (0, 0);
    for entry in &data.entries[range] {

        let lookup = |k: Key| isam.graph().index_of(k).map(|_| isam.estimate_of(k).unwrap());
        if let Some((k, v)) = entry.initialize(&lookup) {
            dims += v.dim();
            isam.add_variable(k, v).unwrap();
        }
        let factor = entry.factor.clone();
        rows += factor.noise().dim();
        isam.add_factor(factor).unwrap();
    }
    (isam.update().unwrap(), rows, dims)
}

use support::{max_moved as moved, values_distance as distance};

/// `tolerance`: on the estimates, absolute (rounding differences are amplified by the
/// relinearizations of the batch steps, most on the badly conditioned Victoria Park).
fn compare(name: &str, lines: usize, tolerance: f64, min_partial: usize) {
    let data = dataset_prefix(name, lines);
    let mut shortcut = Isam::new(IsamParams { reorder_every: 50, ..IsamParams::default() }).unwrap();
    let mut full = Isam::new(IsamParams { reorder_every: 50, full_back_substitution: true, ..IsamParams::default() }).unwrap();
    let (mut partial_steps, mut moving_full_steps, mut full_steps) = (0, 0, 0);
    let mut worst = 0.0f64;
    for (i, range) in data.steps().into_iter().enumerate() {
        let before = shortcut.estimate();
        let (a, rows, dims) = feed(&mut shortcut, &data, range.clone());
        let (b, _, _) = feed(&mut full, &data, range);
        let n = shortcut.sqrt_information().len();
        assert_eq!(b.solved_rows, full.sqrt_information().len(), "{name} step {i}: the full solve skipped rows");
        // (nothing is solved before the first step)
        if a.batch || before.is_empty() {
            assert_eq!(a.solved_rows, n, "{name} step {i}: a batch or first step solved only {} of {n} rows", a.solved_rows);
        } else if rows != dims {
            // the rows whose inputs changed (tests/solver_changed_rows.rs): at least the new ones
            assert!(a.solved_rows <= n && a.solved_rows >= n - before.len(), "{name} step {i}: {} of {n} rows solved", a.solved_rows);
            full_steps += 1;
            if moved(&before, &shortcut.estimate()) > 1e-6 {
                moving_full_steps += 1;
            }
        } else {
            assert_eq!(a.solved_rows, n - before.len(), "{name} step {i}: not only the new variables' rows solved");
            partial_steps += 1;
        }
        // The two solutions are the same up to rounding, after every step.
        let d = distance(&shortcut.estimate(), &full.estimate());
        worst = worst.max(d);
        assert!(d <= tolerance, "{name} step {i}: estimates differ by {d:e}");
    }
    assert!(partial_steps >= min_partial, "{name}: only {partial_steps} steps took the shortcut");
    // (the count includes the changed-only solves that skipped rows)
    assert!(shortcut.partial_solves() >= partial_steps, "{name}: the solver's count");
    assert_eq!(full.partial_solves(), 0, "{name}: the full solver's count");
    assert!(moving_full_steps * 2 > full_steps, "{name}: older variables moved on only {moving_full_steps} of {full_steps} non-absorbing steps");
    shortcut.finish().unwrap();
    full.finish().unwrap();
    let (ca, cb) = (shortcut.chi2().unwrap(), full.chi2().unwrap());
    assert!((ca - cb).abs() <= 1e-9 * cb, "{name}: chi2 {ca} against {cb}");
    eprintln!("{name}: {partial_steps} shortcut steps, {full_steps} full, largest difference {worst:e}");
}

#[test]
fn manhattan_shortcut_equals_full_back_substitution() {
    compare("manhattanOlson3500.txt", 1500, 1e-9, 500);
}

#[test]
fn victoria_park_shortcut_equals_full_back_substitution() {
    compare("victoriaPark.txt", 2000, 1e-7, 300);
}

#[test]
fn city_trees_shortcut_equals_full_back_substitution() {
    compare("cityTrees10000.txt", 2000, 1e-9, 800);
}

#[test]
fn sphere400_shortcut_equals_full_back_substitution() {
    compare("sphere400.txt", 800, 1e-9, 15);
}

/// With `solve_every` > 1 the shortcut covers every step since the last solve, and one
/// non-absorbing step among them forces the full solve.
#[test]
fn shortcut_accumulates_over_unsolved_steps() {
    let data = dataset_prefix("manhattanOlson3500.txt", 800);
    let params = IsamParams { solve_every: 3, reorder_every: 0, final_batch: false, ..IsamParams::default() };
    let mut shortcut = Isam::new(params.clone()).unwrap();
    let mut full = Isam::new(IsamParams { full_back_substitution: true, ..params }).unwrap();
    // nothing is solved before the first solve
    let mut since_solve_absorbed = false;
    let (mut partial, mut full_solves) = (0, 0);
    for (i, range) in data.steps().into_iter().enumerate() {
        let (a, rows, dims) = feed(&mut shortcut, &data, range.clone());
        feed(&mut full, &data, range);
        since_solve_absorbed &= rows == dims;
        if a.solved {
            let n = shortcut.sqrt_information().len();
            if since_solve_absorbed {
                assert!(a.solved_rows < n, "step {i}");
                partial += 1;
            } else {
                // the changed rows only (tests/solver_changed_rows.rs), which after a solve-free
                // stretch are nearly all
                assert!(a.solved_rows <= n, "step {i}");
                full_solves += 1;
            }
            since_solve_absorbed = true;
            let d = distance(&shortcut.estimate(), &full.estimate());
            assert!(d <= 1e-9, "step {i}: estimates differ by {d:e}");
        } else {
            assert_eq!(a.solved_rows, 0);
        }
    }
    assert!(partial > 5, "only {partial} shortcut solves");
    assert!(full_solves > 5, "only {full_solves} full solves");
}

/// A checkpoint taken between solves, while only part of δ is current, resumes to the same bits as
/// the uninterrupted run (the solved positions and the count are saved).
#[test]
fn checkpoint_between_solves_resumes_bit_for_bit() {
    let data = dataset_prefix("manhattanOlson3500.txt", 700);
    let params = IsamParams { solve_every: 3, reorder_every: 40, final_batch: true, ..IsamParams::default() };
    let steps = data.steps();
    let mut whole = Isam::new(params.clone()).unwrap();
    let mut resumed: Option<Isam> = None;
    let mut saved_unsolved = 0;
    for (i, range) in steps.iter().enumerate() {
        let (stats, _, _) = feed(&mut whole, &data, range.clone());
        if let Some(r) = resumed.as_mut() {
            feed(r, &data, range.clone());
        } else if i > 100 && !stats.solved && saved_unsolved < 1 {
            // a step without a solve: the next solve covers it
            let bytes = whole.to_checkpoint_bytes().unwrap();
            resumed = Some(Isam::from_checkpoint_bytes(&bytes).unwrap());
            saved_unsolved += 1;
        }
    }
    let mut resumed = resumed.expect("no unsolved step to save at");
    whole.finish().unwrap();
    resumed.finish().unwrap();
    assert_eq!(whole.partial_solves(), resumed.partial_solves());
    assert!(whole.partial_solves() > 0);
    for (k, v) in whole.estimate().iter() {
        let w = resumed.estimate_of(k).unwrap();
        assert_eq!(format!("{v:?}"), format!("{w:?}"), "{k}");
    }
}
