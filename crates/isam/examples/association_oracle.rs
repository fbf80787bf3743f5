//! Diagnostic: how consistent are a dataset's landmark ids with its noise model? Runs iSAM with the
//! file's ids and, before each landmark measurement enters, computes its squared Mahalanobis
//! distance d² (paper eq. 12, exact marginals) to the landmark the file names. Prints quantiles of
//! d² and the fraction beyond the χ²(2) gates an ML association would use.
//!
//!     cargo run --release -p isam --example association_oracle -- datasets/victoriaPark.txt
use isam::association::{distance, gate::chi_square_quantile};
use isam::covariance::Covariances;
use isam::{Isam, IsamParams};
use std::path::Path;

fn main() -> isam::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "datasets/victoriaPark.txt".into());
    let list = std::env::args().any(|a| a == "--list");
    let dataset = isam::io::read(Path::new(&path), None)?;
    let mut solver = Isam::new(IsamParams::default())?;
    let mut d2s = Vec::new();
    for range in dataset.steps() {
        let mut landmark_entries = Vec::new();
        for entry in &dataset.entries[range] {
            let [pose, landmark] = entry.keys() else {
                add(&mut solver, entry)?;
                continue;
            };
            if landmark.is_landmark() && solver.graph().index_of(*landmark).is_some() {
                landmark_entries.push((*pose, *landmark, entry));
            } else {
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
            }
        }
        for (_, _, entry) in landmark_entries {
            add(&mut solver, entry)?;
        }
        solver.update()?;
    }
    d2s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let q = |p: f64| d2s[((d2s.len() - 1) as f64 * p) as usize];
    println!("{} re-observations: d² median {:.2}, 90% {:.2}, 99% {:.2}, max {:.1}", d2s.len(), q(0.5), q(0.9), q(0.99), q(1.0));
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
