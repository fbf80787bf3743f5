//! Diagnostic: how consistent are a dataset's landmark ids with its noise model? Runs iSAM with the
//! file's ids and, before each landmark measurement enters, computes its squared Mahalanobis
//! distance d² (paper eq. 12, exact marginals) to the landmark the file names. Prints quantiles of
//! d² and the fraction beyond the χ²(2) gates an ML association would use; the same for the loop
//! closures alone (re-observations after at least `--gap N` steps, default 50); and, at the end,
//! the chi2 of the odometry and the landmark factors of the final estimate (whether the solution
//! itself fits the noise model: if it does while closures are far beyond the gate, the data is
//! consistent locally but its drift is not, and no gate at the paper's confidences closes the
//! loops).
//!
//!     cargo run --release -p isam --example association_oracle -- datasets/victoriaPark.txt [--list] [--gap 50]
use isam::association::{distance, gate::chi_square_quantile};
use isam::covariance::Covariances;
use isam::{Isam, IsamParams};
use std::collections::HashMap;
use std::path::Path;

fn main() -> isam::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "datasets/victoriaPark.txt".into());
    let args: Vec<String> = std::env::args().collect();
    let list = args.iter().any(|a| a == "--list");
    let min_gap: usize = match args.iter().position(|a| a == "--gap").and_then(|i| args.get(i + 1)) {
        Some(g) => g.parse().map_err(|_| isam::Error::InvalidInput(format!("--gap: not a step count: {g}")))?,
        None => 50,
    };
    let mut last_seen: HashMap<isam::Key, usize> = HashMap::new();
    let mut closures = Vec::new();
    let dataset = isam::io::read(Path::new(&path), None)?;
    let mut solver = Isam::new(IsamParams::default())?;
    let mut d2s = Vec::new();
    for (step, range) in dataset.steps().into_iter().enumerate() {
        let mut landmark_entries = Vec::new();
        for entry in &dataset.entries[range] {
            let [pose, landmark] = entry.keys() else {
                add(&mut solver, entry)?;
                continue;
            };
            if landmark.is_landmark() && solver.graph().index_of(*landmark).is_some() {
                landmark_entries.push((*pose, *landmark, entry));
            } else {
                if landmark.is_landmark() {
                    last_seen.insert(*landmark, step);
                }
                add(&mut solver, entry)?;
            }
        }
        solver.incorporate()?;
        if !landmark_entries.is_empty() {
            let mut cov = Covariances::of(&solver)?;
            for (pose, landmark, entry) in &landmark_entries {
                let x = solver.estimate_of(*pose)?;
                let l = solver.estimate_of(*landmark)?;
                let joint = (cov.marginal(*landmark)?, cov.entry(*landmark, *pose)?);
                let sxx = cov.marginal(*pose)?;
                let d2 = distance(entry.factor.as_ref(), &x, &l, Some(&sxx), Some(&joint), 1.0)?;
                if list && d2 > 9.21 {
                    println!("{pose} {landmark} d2 {d2:.1}");
                }
                d2s.push(d2);
                if last_seen.insert(*landmark, step).is_some_and(|seen| step - seen >= min_gap) {
                    closures.push(d2);
                }
            }
        }
        for (_, _, entry) in landmark_entries {
            add(&mut solver, entry)?;
        }
        solver.update()?;
    }
    solver.finish()?;
    summarize("re-observations", &mut d2s)?;
    summarize(&format!("loop closures (after >= {min_gap} steps)"), &mut closures)?;
    // the final estimate's fit: chi2 per factor, odometry and landmarks apart
    let estimate = solver.estimate();
    let (mut odometry, mut landmarks) = ((0.0, 0usize, 0usize), (0.0, 0usize, 0usize));
    for entry in &dataset.entries {
        let values: Vec<isam::Variable> = entry.keys().iter().filter_map(|k| estimate.get(*k).cloned()).collect();
        let refs: Vec<&isam::Variable> = values.iter().collect();
        let chi2 = isam::factors::chi2(entry.factor.as_ref(), &refs)?;
        let sum = if matches!(entry.keys(), [_, l] if l.is_landmark()) { &mut landmarks } else { &mut odometry };
        *sum = (sum.0 + chi2, sum.1 + 1, sum.2 + entry.factor.dim());
    }
    for (name, (chi2, n, dof)) in [("odometry", odometry), ("landmarks", landmarks)] {
        println!("final estimate, {name}: chi2 {chi2:.1} over {n} factors, {:.3} per degree of freedom", chi2 / dof.max(1) as f64);
    }
    Ok(())
}

/// Quantiles of `d2s` and the fractions beyond the gates.
fn summarize(what: &str, d2s: &mut [f64]) -> isam::Result<()> {
    if d2s.is_empty() {
        println!("{what}: none");
        return Ok(());
    }
    d2s.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| d2s[((d2s.len() - 1) as f64 * p) as usize];
    println!("{what}: {}, d² median {:.2}, 90% {:.2}, 99% {:.2}, max {:.1}", d2s.len(), q(0.5), q(0.9), q(0.99), q(1.0));
    for conf in [0.99, 0.9999, 0.999999] {
        let g = chi_square_quantile(2, conf)?;
        let out = d2s.iter().filter(|&&d| d > g).count();
        println!("gate {conf}: threshold {g:.2}, {out} beyond ({:.2}%)", 100.0 * out as f64 / d2s.len() as f64);
    }
    Ok(())
}

fn add(solver: &mut Isam, entry: &isam::io::Entry) -> isam::Result<()> {
    for &key in entry.keys() {
        if solver.graph().index_of(key).is_none() {
            let lookup = |k| solver.estimate_of(k).ok();
            let (k, v) = entry.initialize(&lookup).expect("replayable");
            solver.add_variable(k, v)?;
        }
    }
    solver.add_factor(entry.factor.clone())?;
    Ok(())
}
