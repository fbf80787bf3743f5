//! Paper Table I on the simulated loop (paper V-E): execution time of NN, ML conservative, ML exact
//! and ML full data association, with the association accuracy against the simulator's truth.
//! The times include updating the factorization, solving for all variables and the association,
//! for every step ([`isam::runner::association_row`]).
//!
//!     cargo run --release -p isam --example table1 [-- --seed S] [--skip-full]
use isam::association::Mode;
use isam::runner::association_row;
use isam::simulation::{simulate, Scenario, SimulationParams};

fn main() -> isam::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let seed = args.iter().position(|a| a == "--seed").and_then(|i| args.get(i + 1)).and_then(|s| s.parse().ok()).unwrap_or(1);
    let skip_full = args.iter().any(|a| a == "--skip-full");
    let mut params = SimulationParams::new(Scenario::Loop);
    params.seed = seed;
    let sim = simulate(&params)?;
    println!("{} (seed {seed})\n", sim.description);
    println!("| mode | overall s | avg/step ms | max/step ms | correct | wrong | missed | spurious rejected | spurious accepted | landmarks (true) | normalized chi2 |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for mode in Mode::ALL {
        if skip_full && mode == Mode::MaximumLikelihoodFull {
            continue;
        }
        let row = association_row(&sim, mode, |_, _| {})?;
        let a = row.accuracy;
        println!(
            "| {} | {:.2} | {:.2} | {:.1} | {} | {} | {} | {} | {} | {} ({}) | {:.4} |",
            mode.name(),
            row.total_seconds,
            1e3 * row.mean_step_seconds,
            1e3 * row.max_step_seconds,
            a.correct,
            a.wrong,
            a.missed,
            a.spurious_rejected,
            a.spurious_accepted,
            a.landmarks_created,
            a.true_landmarks,
            row.normalized_chi2
        );
    }
    Ok(())
}
