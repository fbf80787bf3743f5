//! Per-record faults that leave the rest of a file usable, and what the readers do about them
//! ([`BadRecords`]): refuse the file (the default), skip the record, or repair it.
//!
//! The faults ([`Fault`]):
//! - an information matrix that is not positive definite (iSAM text: a square-root information
//!   diagonal entry that is not positive) — *skip* drops the record, *repair* replaces the matrix Ω
//!   by the nearest positive-definite one ([`crate::noise::nearest_positive_definite`]: eigenvalues
//!   below 10⁻⁶ λ_max raised to it; for iSAM text Ω = SᵀS, so a negative diagonal of S is only a
//!   sign and is fixed without changing Ω);
//! - an information matrix with a non-finite entry (nan, inf) — dropped by *skip* and by *repair*
//!   (there is nothing to repair from);
//! - a vertex id given a second time — the later record is dropped by both (the first value is kept);
//! - an edge from a vertex to itself — dropped by both.
//!
//! The readers never print: what they did is the dataset's [`BadRecordReport`]
//! ([`super::Dataset::bad_records`]), which callers summarize ([`BadRecordReport::groups`]).

use crate::error::{Error, Result};

/// What a reader does with a record that has a [`Fault`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum BadRecords {
    /// Refuse the file, naming the file, the line and what is wrong (the default).
    #[default]
    Error,
    /// Drop the record and go on.
    Skip,
    /// Repair the record where that has a meaning (an information matrix that is not positive
    /// definite: the nearest positive-definite one), drop it otherwise.
    Repair,
}

impl BadRecords {
    /// "error", "skip" or "repair".
    pub fn name(self) -> &'static str {
        match self {
            BadRecords::Error => "error",
            BadRecords::Skip => "skip",
            BadRecords::Repair => "repair",
        }
    }
}

impl std::fmt::Display for BadRecords {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for BadRecords {
    type Err = Error;
    /// "error", "skip" or "repair" (case-insensitive).
    fn from_str(s: &str) -> Result<BadRecords> {
        match s.to_ascii_lowercase().as_str() {
            "error" => Ok(BadRecords::Error),
            "skip" => Ok(BadRecords::Skip),
            "repair" => Ok(BadRecords::Repair),
            _ => Err(Error::InvalidParameter {
                name: "bad_records",
                message: format!("unknown policy '{}'; expected error, skip or repair", super::lexer::shown(s)),
            }),
        }
    }
}

/// A per-record fault that [`BadRecords::Skip`] / [`BadRecords::Repair`] can get past.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Fault {
    /// The information matrix is not positive definite (iSAM text: a square-root information
    /// diagonal entry is not positive).
    NotPositiveDefinite,
    /// The information matrix has a non-finite entry.
    NonFiniteInformation,
    /// The vertex id was given before (the first value is kept).
    DuplicateVertex,
    /// An edge from a vertex to itself.
    SelfEdge,
}

impl Fault {
    /// What the records have, for messages: "an information matrix that is not positive definite"...
    pub fn describe(self) -> &'static str {
        match self {
            Fault::NotPositiveDefinite => "an information matrix that is not positive definite",
            Fault::NonFiniteInformation => "a non-finite entry in the information matrix",
            Fault::DuplicateVertex => "a vertex id given before (the first value is kept)",
            Fault::SelfEdge => "an edge from a vertex to itself",
        }
    }
}

/// What a reader did with a faulty record.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Action {
    /// The record was dropped.
    Skipped,
    /// The record's information matrix was replaced by the nearest positive-definite one.
    Repaired,
}

impl Action {
    /// "skipped" or "repaired".
    pub fn name(self) -> &'static str {
        match self {
            Action::Skipped => "skipped",
            Action::Repaired => "repaired",
        }
    }
}

/// One faulty record and what was done with it.
#[derive(Clone, Debug, PartialEq)]
pub struct BadRecord {
    /// The record's 1-based line.
    pub line: usize,
    /// What was wrong.
    pub fault: Fault,
    /// What was done.
    pub action: Action,
    /// The reader's message for it (what the [`BadRecords::Error`] policy would have refused with).
    pub message: String,
}

/// The faulty records of one kind and action, for a summary.
#[derive(Clone, Debug, PartialEq)]
pub struct BadRecordGroup {
    /// What was wrong.
    pub fault: Fault,
    /// What was done.
    pub action: Action,
    /// How many records.
    pub count: usize,
    /// Their first lines, at most [`BadRecordReport::SHOWN_LINES`], ascending.
    pub first_lines: Vec<usize>,
}

/// What a reader skipped and repaired (empty under [`BadRecords::Error`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BadRecordReport {
    /// The faulty records, in file order.
    pub records: Vec<BadRecord>,
}

impl BadRecordReport {
    /// Lines listed per group in [`BadRecordReport::groups`].
    pub const SHOWN_LINES: usize = 5;

    /// Records dropped.
    pub fn skipped(&self) -> usize {
        self.records.iter().filter(|r| r.action == Action::Skipped).count()
    }

    /// Records whose information matrix was repaired.
    pub fn repaired(&self) -> usize {
        self.records.iter().filter(|r| r.action == Action::Repaired).count()
    }

    /// Whether nothing was skipped or repaired.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// One group per kind of fault and action, in the order of [`Fault`], with its count and first lines.
    pub fn groups(&self) -> Vec<BadRecordGroup> {
        let mut groups: std::collections::BTreeMap<(Fault, Action), BadRecordGroup> = Default::default();
        for r in &self.records {
            let g = groups.entry((r.fault, r.action)).or_insert_with(|| BadRecordGroup {
                fault: r.fault,
                action: r.action,
                count: 0,
                first_lines: Vec::new(),
            });
            g.count += 1;
            if g.first_lines.len() < Self::SHOWN_LINES {
                g.first_lines.push(r.line);
            }
        }
        groups.into_values().collect()
    }

    /// Record a fault at `line`.
    pub(crate) fn note(&mut self, line: usize, fault: Fault, action: Action, message: String) {
        self.records.push(BadRecord { line, fault, action, message });
    }
}
