//! One incremental step at a time: what `isam run` does per step and `isam stream` per arriving
//! step. A step is the dataset entries of one new pose ([`crate::io::Dataset::steps`]); its new
//! variables are initialized by dead reckoning ([`crate::io::Entry::initialize`]), its factors added
//! (wrapped in a robust kernel if asked), and one [`Isam::update`] solves. With data association
//! the step's landmark measurements are not added by their file ids: the new pose enters R first
//! ([`Isam::incorporate`]), the [`Associator`] decides each observing pose's frame, and the update
//! completes the step.

use super::{at_line, AssociationRun};
use crate::association::{AssociationParams, Associator, Decision};
use crate::error::{Error, Result};
use crate::factors::{Factor, Robust, RobustKernel};
use crate::io::Entry;
use crate::key::Key;
use crate::solver::{Isam, UpdateStats};
use crate::values::Values;
use std::path::Path;
use std::time::Instant;

/// What one step did.
#[derive(Clone, Debug, Default)]
pub struct StepOutcome {
    /// The solver's statistics of the step (with association: both parts of it).
    pub stats: UpdateStats,
    /// Seconds deciding the step's associations (within `stats.seconds_total`).
    pub association_seconds: f64,
    /// With association: per landmark measurement of the step, its line, the file's landmark key
    /// and the decision.
    pub decisions: Vec<(usize, Key, Decision)>,
}

/// An incremental run fed step by step (see the module docs).
#[derive(Debug)]
pub struct OnlineRun {
    solver: Isam,
    associator: Option<Associator>,
    robust: Option<RobustKernel>,
    association: AssociationRun,
}

impl OnlineRun {
    /// A run continuing `solver` (new or loaded), associating with `associate` if given, and
    /// wrapping every measurement but priors in `robust` if given.
    pub fn new(solver: Isam, associate: Option<AssociationParams>, robust: Option<RobustKernel>) -> Result<OnlineRun> {
        if let Some(kernel) = &robust {
            kernel.validate()?;
        }
        let associator = associate.map(Associator::new).transpose()?;
        Ok(OnlineRun { solver, associator, robust, association: AssociationRun::default() })
    }

    /// The solver.
    pub fn solver(&self) -> &Isam {
        &self.solver
    }

    /// The associator, for the association module's tests.
    #[cfg(test)]
    pub(crate) fn associator_mut(&mut self) -> Option<&mut Associator> {
        self.associator.as_mut()
    }

    /// With association: what it did so far.
    pub fn association(&self) -> Option<&AssociationRun> {
        self.associator.as_ref().map(|_| &self.association)
    }

    /// Process one step's `entries`; `vertices` are initial values where dead reckoning does not
    /// determine a variable, and `file` names the source in errors.
    pub fn step(&mut self, entries: &[Entry], vertices: &Values, file: &Path) -> Result<StepOutcome> {
        let t0 = Instant::now();
        let mut outcome = StepOutcome::default();
        // landmark measurements of the step, with association: (line, pose, the file's landmark, factor)
        let mut observations: Vec<(usize, Key, Key, Box<dyn Factor>)> = Vec::new();
        for entry in entries {
            if self.associator.is_some() {
                if let [pose, landmark] = entry.keys() {
                    if landmark.is_landmark() {
                        observations.push((entry.line, *pose, *landmark, self.robust_factor(entry)?));
                        continue;
                    }
                }
            }
            self.add_entry(entry, vertices, file)?;
        }
        let part = match self.associator.is_some() {
            // the new pose into R first (its block column), then the frame's measurements
            true => Some(self.solver.incorporate()?),
            false => None,
        };
        self.associate(observations, &mut outcome, file)?;
        let mut stats = self.solver.update()?;
        if let Some(part) = &part {
            stats.include_part(part);
        }
        if let (true, Some(associator)) = (stats.batch, self.associator.as_mut()) {
            let t = Instant::now();
            associator.refresh(&self.solver)?;
            outcome.association_seconds += t.elapsed().as_secs_f64();
        }
        stats.seconds_total = t0.elapsed().as_secs_f64();
        outcome.stats = stats;
        Ok(outcome)
    }

    /// End of the run: with association, unconfirmed tentative landmarks are dropped and removed
    /// (by the final batch step, or by a batch step of their own without one). The solver's
    /// `finish` is the caller's.
    pub fn finish(mut self) -> Result<(Isam, Option<AssociationRun>)> {
        let Some(mut associator) = self.associator.take() else { return Ok((self.solver, None)) };
        let removed = associator.finish(&mut self.solver)?;
        if !removed.is_empty() && !self.solver.params().final_batch {
            self.solver.batch_step()?;
        }
        self.association.stats = associator.stats();
        self.association.landmarks = associator.landmarks().collect();
        Ok((self.solver, Some(self.association)))
    }

    fn robust_factor(&self, entry: &Entry) -> Result<Box<dyn Factor>> {
        let factor = entry.factor.clone();
        Ok(match (self.robust, entry.is_prior()) {
            (Some(kernel), false) => Box::new(Robust::new(factor, kernel)?),
            _ => factor,
        })
    }

    /// Add an entry by its file ids: unknown variables by dead reckoning (or `vertices`), then the factor.
    fn add_entry(&mut self, entry: &Entry, vertices: &Values, file: &Path) -> Result<()> {
        for &key in entry.keys() {
            if self.solver.graph().index_of(key).is_some() {
                continue;
            }
            let solver = &self.solver;
            let lookup = |k: Key| solver.estimate_of(k).ok();
            let value = match entry.initialize(&lookup) {
                Some((k, v)) if k == key => Some(v),
                _ => vertices.get(key).cloned(),
            };
            let value = value.ok_or_else(|| {
                at_line(
                    file,
                    entry.line,
                    Error::Key { key, message: "cannot be initialized: no vertex value and the measurement does not determine it".into() },
                )
            })?;
            self.solver.add_variable(key, value).map_err(|e| at_line(file, entry.line, e))?;
        }
        let factor = self.robust_factor(entry)?;
        self.solver.add_factor(factor).map_err(|e| at_line(file, entry.line, e))?;
        Ok(())
    }

    /// One frame per observing pose (normally the step's new pose).
    fn associate(&mut self, observations: Vec<(usize, Key, Key, Box<dyn Factor>)>, outcome: &mut StepOutcome, file: &Path) -> Result<()> {
        let Some(associator) = self.associator.as_mut() else { return Ok(()) };
        // frames in order of their pose's first measurement: (pose, (line, file's landmark) each, factors)
        let mut frames: Vec<(Key, Vec<(usize, Key)>, Vec<Box<dyn Factor>>)> = Vec::new();
        for (line, pose, file_key, factor) in observations {
            let i = match frames.iter().position(|f| f.0 == pose) {
                Some(i) => i,
                None => {
                    frames.push((pose, Vec::new(), Vec::new()));
                    frames.len() - 1
                }
            };
            frames[i].1.push((line, file_key));
            frames[i].2.push(factor);
        }
        for (pose, origins, measurements) in frames {
            if self.solver.graph().index_of(pose).is_none() {
                return Err(at_line(
                    file,
                    origins[0].0,
                    Error::InvalidInput(format!(
                        "a landmark measurement from pose {pose}, which no earlier record introduced: measurements must arrive in time order (odometry to a pose before what it observes)"
                    )),
                ));
            }
            let decided = associator.associate(&mut self.solver, pose, &measurements).map_err(|e| at_line(file, origins[0].0, e))?;
            outcome.association_seconds += decided.seconds;
            for (&(line, file_key), &decision) in origins.iter().zip(&decided.decisions) {
                self.association.decisions.push((line, file_key, decision));
                outcome.decisions.push((line, file_key, decision));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pre_gate_changes_no_decision_and_skips_candidates() {
        use crate::simulation::{simulate, Scenario, SimulationParams};
        let mut params = SimulationParams::new(Scenario::Loop);
        (params.seed, params.poses, params.landmarks) = (3, Some(150), Some(60));
        let sim = simulate(&params).unwrap();
        let dataset = crate::io::read_str(&sim.text, "loop.txt", None).unwrap();
        let run = |pregate: bool| {
            let mut online = OnlineRun::new(Isam::new(crate::IsamParams::default()).unwrap(), Some(crate::association::AssociationParams::default()), None).unwrap();
            online.associator_mut().unwrap().pregate = pregate;
            let mut decisions = Vec::new();
            for range in dataset.steps() {
                let outcome = online.step(&dataset.entries[range], &dataset.vertices, &dataset.path).unwrap();
                decisions.extend(outcome.decisions);
            }
            let scored = online.associator_mut().unwrap().candidates_scored;
            (decisions, scored)
        };
        let ((with, scored), (without, all)) = (run(true), run(false));
        assert_eq!(with.len(), without.len());
        if let Some(i) = (0..with.len()).find(|&i| with[i] != without[i]) {
            panic!("measurement {i}: {:?} with the pre-gate, {:?} without", with[i], without[i]);
        }
        assert!(with.iter().filter(|d| matches!(d.2, crate::association::Decision::Landmark(_))).count() > with.len() / 2, "too few associations to compare");
        // every candidate scored without the pre-gate; with it, most are skipped
        assert_eq!(all.0, all.1);
        assert_eq!(scored.0, all.0);
        assert!(scored.1 * 4 < scored.0, "the pre-gate scored {} of {} candidates", scored.1, scored.0);
    }
}
