//! When a batch step pays by the work of the steps (beyond the paper: its section IV-B reorders at a
//! fixed interval).
//!
//! Between batch steps, fill-in (paper IV-A) makes each incremental step dearer: its Givens
//! rotations (eqs. 10-11) run over longer rows, and its back-substitution (eq. 9) over more
//! entries. The *work* of a step counts that cost: the entries of R in the block rows its Givens
//! updates changed, plus the entries of R in the block rows its back-substitution recomputed.
//! [`StepWork`] keeps the mean work of the first [`WINDOW`] steps after a batch step (the
//! reference) and of the latest [`WINDOW`] steps; with [`super::IsamParams::reorder_cost_factor`]
//! = f, a batch step is due when the latest mean exceeds f times the reference.
//!
//! The work is counted, not timed: the same input gives the same batch steps, and so the same
//! result bit for bit, whatever else the machine is doing (a timed rule would make the result
//! depend on the load).

use std::collections::VecDeque;

/// Steps in the reference and in the latest window.
pub(crate) const WINDOW: usize = 20;

/// The work of the steps since the last batch step (module docs).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct StepWork {
    /// Summed work of the first steps after the last batch step (up to [`WINDOW`] of them).
    reference: u64,
    /// How many steps `reference` sums.
    reference_steps: usize,
    /// The work of the latest steps, oldest first (at most [`WINDOW`]).
    latest: VecDeque<u64>,
    /// The work of the step in progress so far (a step can be built in parts: `Isam::incorporate`).
    current: u64,
}

impl StepWork {
    /// A batch step was taken: the next steps set the new reference.
    pub(crate) fn restart(&mut self) {
        self.reference = 0;
        self.reference_steps = 0;
        self.latest.clear();
        self.current = 0;
    }

    /// `entries` more entries of R worked on by the step in progress.
    pub(crate) fn add(&mut self, entries: usize) {
        self.current = self.current.saturating_add(entries as u64);
    }

    /// The work of the step in progress so far.
    pub(crate) fn current(&self) -> u64 {
        self.current
    }

    /// The step in progress is complete (an incremental step): its work counts.
    pub(crate) fn finish_step(&mut self) {
        let work = std::mem::take(&mut self.current);
        self.record(work);
    }

    /// An incremental step of `work` entries.
    fn record(&mut self, work: u64) {
        if self.reference_steps < WINDOW {
            self.reference = self.reference.saturating_add(work);
            self.reference_steps += 1;
        }
        if self.latest.len() == WINDOW {
            self.latest.pop_front();
        }
        self.latest.push_back(work);
    }

    /// Whether each window holds at most [`WINDOW`] steps (the check of a loaded checkpoint).
    pub(crate) fn fits(&self) -> bool {
        self.reference_steps <= WINDOW && self.latest.len() <= WINDOW
    }

    /// Whether the mean work of the latest [`WINDOW`] steps exceeds `factor` times that of the
    /// first [`WINDOW`] after the last batch step (never before both windows are full; the two
    /// may overlap).
    pub(crate) fn has_grown(&self, factor: f64) -> bool {
        if self.reference_steps < WINDOW || self.latest.len() < WINDOW {
            return false;
        }
        let latest: u64 = self.latest.iter().fold(0u64, |sum, &w| sum.saturating_add(w));
        latest as f64 > factor * self.reference as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grows_only_past_the_factor_and_after_both_windows() {
        let mut work = StepWork::default();
        for _ in 0..WINDOW - 1 {
            work.record(100);
        }
        assert!(!work.has_grown(1.5), "the reference is not complete");
        work.record(100);
        assert!(!work.has_grown(1.5), "the latest steps cost what the first did");
        // the latest window's mean rises to 150 (not above 1.5x), then past it
        for _ in 0..WINDOW {
            work.record(150);
        }
        assert!(!work.has_grown(1.5), "exactly 1.5x is not above it");
        work.record(151);
        assert!(work.has_grown(1.5));
        assert!(!work.has_grown(2.0));
        // the reference is the first window, not a moving one
        for _ in 0..5 * WINDOW {
            work.record(1000);
        }
        assert!(work.has_grown(9.9) && !work.has_grown(10.0));
        work.restart();
        assert!(!work.has_grown(1.5), "a batch step starts a new reference");
        for _ in 0..WINDOW {
            work.record(1000);
        }
        assert!(!work.has_grown(1.5));
    }

    #[test]
    fn a_step_built_in_parts_counts_once() {
        let (mut parts, mut whole) = (StepWork::default(), StepWork::default());
        for step in 0..3 * WINDOW as u64 {
            parts.add(step as usize);
            parts.add(2 * step as usize);
            parts.finish_step();
            whole.add(3 * step as usize);
            whole.finish_step();
        }
        assert_eq!(parts, whole);
        whole.add(7);
        whole.restart();
        assert_eq!(whole, StepWork::default(), "a batch step drops the step in progress");
    }

    #[test]
    fn a_loaded_state_fits_only_with_windows_of_at_most_window_steps() {
        let mut work = StepWork::default();
        for _ in 0..3 * WINDOW {
            work.add(5);
            work.finish_step();
        }
        assert!(work.fits());
        let mut damaged = work.clone();
        damaged.latest.push_back(5);
        assert!(!damaged.fits());
        let mut damaged = work;
        damaged.reference_steps = WINDOW + 1;
        assert!(!damaged.fits());
    }

    #[test]
    fn a_reference_without_work_is_exceeded_by_any() {
        let mut work = StepWork::default();
        for _ in 0..WINDOW {
            work.record(0);
        }
        assert!(!work.has_grown(2.0));
        work.record(1);
        assert!(work.has_grown(2.0));
    }
}
