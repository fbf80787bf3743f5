//! Paper Table I on the simulated loop (paper V-E): execution time of NN, ML conservative, ML exact
//! and ML full data association, with the association accuracy against the simulator's truth.
//! The times include updating the factorization, solving for all variables and the association,
//! for every step.
//!
//!     cargo run --release -p isam --example table1 [-- --seed S] [--skip-full]
use isam::association::{accuracy, AssociationParams, Mode};
use isam::runner::{run_incremental_with, IncrementalOptions};
use isam::simulation::{simulate, Scenario, SimulationParams, Source};
use isam::{IsamParams, Key};
use std::collections::HashMap;

fn main() -> isam::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let seed = args.iter().position(|a| a == "--seed").and_then(|i| args.get(i + 1)).and_then(|s| s.parse().ok()).unwrap_or(1);
    let skip_full = args.iter().any(|a| a == "--skip-full");
    let mut params = SimulationParams::new(Scenario::Loop);
    params.seed = seed;
    let sim = simulate(&params)?;
    let dataset = isam::io::read_str(&sim.text, "loop.txt", None)?;
    let truth: HashMap<usize, Option<Key>> = sim
        .truth
        .measurements
        .iter()
        .map(|m| (m.line, match m.source { Source::Landmark(j) => Some(Key::landmark(j)), Source::Spurious => None }))
        .collect();
    println!("{} (seed {seed})\n", sim.description);
    println!("| mode | overall s | avg/step ms | max/step ms | correct | wrong | missed | spurious rejected | spurious accepted | landmarks (true) | normalized chi2 |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for mode in Mode::ALL {
        if skip_full && mode == Mode::MaximumLikelihoodFull {
            continue;
        }
        let options = IncrementalOptions { associate: Some(AssociationParams { mode, ..Default::default() }), ..Default::default() };
        let run = run_incremental_with(&dataset, &IsamParams::default(), options, |_, _| {})?;
        let association = run.association.as_ref().expect("associated");
        let pairs: Vec<(Option<Key>, Option<Key>)> = association.measurements().into_iter().map(|(line, _, ours)| (truth[&line], ours)).collect();
        let a = accuracy(&pairs);
        let steps = &run.per_step;
        let max = steps.iter().map(|s| s.seconds_total).fold(0.0, f64::max);
        println!(
            "| {} | {:.2} | {:.2} | {:.1} | {} | {} | {} | {} | {} | {} ({}) | {:.4} |",
            mode.name(),
            run.stats.total_seconds,
            1e3 * run.stats.total_seconds / steps.len() as f64,
            1e3 * max,
            a.correct,
            a.wrong,
            a.missed,
            a.spurious_rejected,
            a.spurious_accepted,
            a.landmarks_created,
            a.true_landmarks,
            run.stats.normalized_chi2
        );
    }
    Ok(())
}
