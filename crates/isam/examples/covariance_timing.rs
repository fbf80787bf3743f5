//! Times covariance recovery (paper V-B to V-D) on the final R of incremental runs (defaults of
//! `isam::runner::run_incremental`), median of 5 repetitions, each on a fresh cache:
//!
//! - (a) the last pose's block column (eqs. 14-17);
//! - (b) the marginals of all poses (one bottom-up sweep of eqs. 22-23);
//! - (c) the joint marginal of the last pose with every landmark (datasets with landmarks), plain
//!   by block columns on the ancestor rows (the default for many keys) and by the entry recursion;
//! - the full inversion baseline of paper Table I (all n² entries of Σ, block column by block
//!   column), timed once; `--full-max-vars N` skips it above N variables (default: no limit).
//!
//! `--export DIR` also writes, per dataset, the linearized system R factors (`<name>_system.txt`,
//! see `isam::covariance::export_linear_system`), our marginals of all variables
//! (`<name>_ours_marginals.txt`: variable index, dim, row-major block), our joint marginal (c)
//! (`<name>_ours_joint.txt`: first line the variable indices, then the matrix rows) and our timings
//! (`<name>_ours_timings.json`), for `bench/gtsam_marginals.py`.
//!
//! `cargo run --release --example covariance_timing -- [--export DIR] [FILE...]`
//! (default files: datasets/manhattanOlson3500.txt datasets/victoriaPark.txt)

use isam::covariance;
use isam::Key;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn median_of<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::with_capacity(reps);
    let mut last = None;
    for _ in 0..reps {
        let t = Instant::now();
        let out = f();
        times.push(t.elapsed().as_secs_f64());
        last = Some(out);
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (times[reps / 2], last.unwrap())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut export: Option<PathBuf> = None;
    let mut full_max_vars = usize::MAX;
    let mut files: Vec<PathBuf> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--export" => export = Some(PathBuf::from(args.next().ok_or("--export needs a directory")?)),
            "--full-max-vars" => full_max_vars = args.next().ok_or("--full-max-vars needs a number")?.parse()?,
            _ => files.push(PathBuf::from(a)),
        }
    }
    if files.is_empty() {
        files = vec!["datasets/manhattanOlson3500.txt".into(), "datasets/victoriaPark.txt".into()];
    }
    if let Some(dir) = &export {
        std::fs::create_dir_all(dir)?;
    }
    for file in files {
        let dataset = isam::io::read(&file, None)?;
        let name = dataset.name();
        let t = Instant::now();
        let run = isam::runner::run_incremental(&dataset, &isam::IsamParams::default(), |_, _| {})?;
        let run_seconds = t.elapsed().as_secs_f64();
        let solver = &run.solver;
        let r = solver.sqrt_information();
        let graph = solver.graph();
        let poses: Vec<Key> = graph.keys().iter().copied().filter(|k| k.is_pose()).collect();
        let landmarks: Vec<Key> = graph.keys().iter().copied().filter(|k| k.is_landmark()).collect();
        println!(
            "{name}: {} poses, {} landmarks, n = {}, nnz(R) = {} (incremental run {:.2} s)",
            poses.len(),
            landmarks.len(),
            r.dim(),
            r.nnz(),
            run_seconds
        );
        // (a) last pose block column.
        let (ta, (last, column)) = median_of(5, || isam::covariance::Covariances::last_pose_column(solver).unwrap());
        println!("  (a) last pose {last} block column (eqs. 14-17): {:.3} ms", ta * 1e3);
        // (b) all pose marginals.
        let (tb, (pose_marginals, stats)) = median_of(5, || {
            let mut cov = isam::covariance::Covariances::of(solver).unwrap();
            cov.compute_all_rows();
            let m: Vec<_> = poses.iter().map(|&k| cov.marginal(k).unwrap()).collect();
            (m, cov.stats())
        });
        println!(
            "  (b) all {} pose marginals (one sweep, {} block rows, {} off-pattern blocks): {:.3} ms",
            pose_marginals.len(),
            stats.rows,
            stats.entries,
            tb * 1e3
        );
        // (c) joint marginal of the last pose with every landmark.
        let mut joint_keys = vec![last];
        joint_keys.extend(landmarks.iter().copied());
        let mut tc = None;
        if !landmarks.is_empty() {
            let (t, (joint, stats)) = median_of(5, || {
                let mut cov = isam::covariance::Covariances::of(solver).unwrap();
                let j = cov.joint_marginal(&joint_keys).unwrap();
                (j, cov.ancestor_rows(&joint_keys).unwrap())
            });
            let (tp, joint_primed) = median_of(5, || {
                let mut cov = isam::covariance::Covariances::of(solver).unwrap();
                cov.joint_marginal_recursive(&joint_keys).unwrap()
            });
            let diff = (&joint - &joint_primed).abs().max() / joint.abs().max();
            println!(
                "  (c) joint marginal of {last} with {} landmarks ({}x{}; block columns on {} ancestor rows): {:.3} ms; by the entry recursion: {:.3} ms (rel. diff {diff:.1e})",
                landmarks.len(),
                joint.nrows(),
                joint.ncols(),
                stats,
                t * 1e3,
                tp * 1e3
            );
            tc = Some((t, tp, joint));
        }
        // Full inversion baseline (paper Table I, "ML exact, full"), once.
        let mut tfull = None;
        if r.len() <= full_max_vars {
            let t = Instant::now();
            let full = covariance::full_inversion_marginals(r);
            let tf = t.elapsed().as_secs_f64();
            let cov = {
                let mut c = isam::covariance::Covariances::of(solver)?;
                c.all_marginals()
            };
            let err = full.iter().zip(&cov).map(|(a, b)| (a - b).abs().max() / b.abs().max()).fold(0.0f64, f64::max);
            println!("  full inversion (all n² entries, {} block columns): {:.3} s (max rel. diff to (b) {err:.1e})", r.len(), tf);
            tfull = Some(tf);
        } else {
            println!("  full inversion skipped ({} variables > --full-max-vars {full_max_vars})", r.len());
        }
        if let Some(dir) = &export {
            let base = |suffix: &str| dir.join(format!("{name}_{suffix}"));
            covariance::export_linear_system(&base("system.txt"), solver)?;
            let mut cov = isam::covariance::Covariances::of(solver)?;
            let all = cov.all_marginals();
            let mut w = std::io::BufWriter::new(std::fs::File::create(base("ours_marginals.txt"))?);
            for v in 0..r.len() {
                let m = &all[solver.ordering().position[v]];
                write!(w, "{v} {}", m.nrows())?;
                for i in 0..m.nrows() {
                    for j in 0..m.ncols() {
                        write!(w, " {}", m[(i, j)])?;
                    }
                }
                writeln!(w)?;
            }
            if let Some((_, _, joint)) = &tc {
                let mut w = std::io::BufWriter::new(std::fs::File::create(base("ours_joint.txt"))?);
                let idx: Vec<String> = joint_keys.iter().map(|&k| graph.index_of(k).unwrap().to_string()).collect();
                writeln!(w, "{}", idx.join(" "))?;
                for i in 0..joint.nrows() {
                    let row: Vec<String> = (0..joint.ncols()).map(|j| format!("{}", joint[(i, j)])).collect();
                    writeln!(w, "{}", row.join(" "))?;
                }
            }
            let json = format!(
                "{{\"dataset\": \"{name}\", \"n\": {}, \"nnz_r\": {}, \"poses\": {}, \"landmarks\": {}, \"last_pose_index\": {}, \"a_last_column_s\": {ta}, \"b_all_pose_marginals_s\": {tb}, \"c_joint_s\": {}, \"c_joint_recursive_s\": {}, \"full_inversion_s\": {}}}\n",
                r.dim(),
                r.nnz(),
                poses.len(),
                landmarks.len(),
                graph.index_of(last).unwrap(),
                tc.as_ref().map(|c| c.0.to_string()).unwrap_or("null".into()),
                tc.as_ref().map(|c| c.1.to_string()).unwrap_or("null".into()),
                tfull.map(|t| t.to_string()).unwrap_or("null".into()),
            );
            std::fs::write(base("ours_timings.json"), json)?;
            println!("  exported to {}", Path::new(dir).display());
        }
        let _ = column;
    }
    Ok(())
}
