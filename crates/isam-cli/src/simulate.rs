//! `isam simulate`: write a simulated dataset (iSAM text) and its ground truth (`FILE.truth`), see
//! `isam::simulation` for the scenarios, the noise model and the truth format.

use clap::{Args, ValueEnum};
use isam::simulation::{simulate, Scenario, SimulationParams};
use std::path::{Path, PathBuf};

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum ScenarioArg {
    /// A 500-pose loop with 240 landmarks (Table I).
    Loop,
    /// An 8-loop traversed twice, with landmarks (Fig. 5).
    Eight,
    /// A linear exploration task with landmarks (Fig. 4).
    Exploration,
    /// A Manhattan-world pose graph with loop closures, no landmarks.
    Manhattan,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
pub enum MeasurementArg {
    /// Landmark position (x, y) in the frame of the pose (iSAM's LANDMARK record).
    Cartesian,
    /// Range and bearing: not available (the iSAM text format has no record for it).
    RangeBearing,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// The scenario.
    #[arg(value_enum)]
    scenario: ScenarioArg,
    /// Number of poses (default: loop 500, eight 800, exploration 10000, manhattan 3500).
    #[arg(long, value_name = "N")]
    poses: Option<usize>,
    /// Number of landmarks (default: loop 240, eight 200, exploration poses/2; manhattan has none).
    #[arg(long, value_name = "L")]
    landmarks: Option<usize>,
    /// Fraction of the landmark measurements replaced by random ones (default 0.03; not for manhattan).
    #[arg(long, value_name = "FRACTION")]
    spurious: Option<f64>,
    /// Seed of the random draws: the same arguments give the same bytes.
    #[arg(long, default_value_t = 0, value_name = "S")]
    seed: u64,
    /// Landmark measurement model.
    #[arg(long, value_enum, default_value = "cartesian")]
    measurement: MeasurementArg,
    /// The dataset file to write; the ground truth goes to FILE.truth.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// No summary on stdout.
    #[arg(long, short)]
    quiet: bool,
}

/// `FILE.truth` next to `FILE`.
pub fn truth_path(out: &Path) -> PathBuf {
    let mut name = out.as_os_str().to_os_string();
    name.push(".truth");
    PathBuf::from(name)
}

pub fn run(args: SimulateArgs) -> Result<(), String> {
    let scenario = match args.scenario {
        ScenarioArg::Loop => Scenario::Loop,
        ScenarioArg::Eight => Scenario::Eight,
        ScenarioArg::Exploration => Scenario::Exploration,
        ScenarioArg::Manhattan => Scenario::Manhattan,
    };
    if args.measurement == MeasurementArg::RangeBearing {
        return Err("--measurement range-bearing is not available: the iSAM text format (and our reader) has no range-bearing record; use cartesian".into());
    }
    if scenario == Scenario::Manhattan {
        if args.landmarks.is_some() {
            return Err("--landmarks: the manhattan scenario is a pose graph without landmarks".into());
        }
        if args.spurious.is_some() {
            return Err("--spurious: the manhattan scenario has no landmark measurements".into());
        }
    }
    let mut params = SimulationParams::new(scenario);
    params.poses = args.poses;
    params.landmarks = args.landmarks;
    params.spurious = args.spurious;
    params.seed = args.seed;
    let sim = simulate(&params).map_err(|e| e.to_string())?;
    let truth = truth_path(&args.out);
    isam::files::write_atomically(&args.out, sim.text.as_bytes()).map_err(|e| e.to_string())?;
    isam::files::write_atomically(&truth, sim.truth_text().as_bytes()).map_err(|e| e.to_string())?;
    if !args.quiet {
        println!(
            "{}: {} poses, {} landmarks, {} landmark measurements ({} spurious), {} loop closures; truth in {}",
            args.out.display(),
            sim.truth.poses.len(),
            sim.truth.points.len(),
            sim.truth.measurements.len(),
            sim.truth.num_spurious(),
            sim.loop_closures,
            truth.display()
        );
    }
    Ok(())
}
