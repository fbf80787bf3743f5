//! Table I of the paper (Section V-E): data association on a simulated dataset, one run per
//! association mode, timed and scored against the simulator's truth. The times include updating
//! the factorization, solving for all variables and the association, for every step, as in the
//! paper's table. Used by `examples/table1.rs` and `isam reproduce`.

use super::{run_incremental_with, IncrementalOptions};
use crate::association::{accuracy, Accuracy, AssociationParams, Mode};
use crate::error::Result;
use crate::key::Key;
use crate::simulation::{Simulation, Source};
use crate::solver::{IsamParams, UpdateStats};
use std::collections::HashMap;

/// One row of Table I.
#[derive(Clone, Debug, PartialEq)]
pub struct AssociationRow {
    /// The association mode.
    pub mode: Mode,
    /// Seconds of the whole run.
    pub total_seconds: f64,
    /// Mean seconds per step.
    pub mean_step_seconds: f64,
    /// Seconds of the slowest step.
    pub max_step_seconds: f64,
    /// The decisions scored against the truth.
    pub accuracy: Accuracy,
    /// Normalized chi2 of the final estimate.
    pub normalized_chi2: f64,
}

/// Run `sim` (read as iSAM text) incrementally with `mode`'s association and the default solver
/// parameters; `progress(step, total)` after every step.
pub fn association_row(sim: &Simulation, mode: Mode, mut progress: impl FnMut(&UpdateStats, usize)) -> Result<AssociationRow> {
    let dataset = crate::io::read_str(&sim.text, "simulated.txt", None)?;
    let truth: HashMap<usize, Option<Key>> = sim
        .truth
        .measurements
        .iter()
        .map(|m| (m.line, match m.source { Source::Landmark(j) => Some(Key::landmark(j)), Source::Spurious => None }))
        .collect();
    let options = IncrementalOptions { associate: Some(AssociationParams { mode, ..Default::default() }), ..Default::default() };
    let run = run_incremental_with(&dataset, &IsamParams::default(), options, |s, n| progress(s, n))?;
    let pairs: Vec<(Option<Key>, Option<Key>)> = run
        .association
        .as_ref()
        .map(|a| a.measurements().into_iter().map(|(line, _, ours)| (truth.get(&line).copied().flatten(), ours)).collect())
        .unwrap_or_default();
    let steps = &run.per_step;
    Ok(AssociationRow {
        mode,
        total_seconds: run.stats.total_seconds,
        mean_step_seconds: run.stats.total_seconds / steps.len().max(1) as f64,
        max_step_seconds: steps.iter().map(|s| s.seconds_total).fold(0.0, f64::max),
        accuracy: accuracy(&pairs),
        normalized_chi2: run.stats.normalized_chi2,
    })
}
