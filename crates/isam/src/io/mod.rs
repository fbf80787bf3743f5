//! Datasets: readers for the iSAM text, g2o and TORO formats, a g2o writer and trajectory writers.
//!
//! [`read`] / [`read_str`] produce a [`Dataset`]: measurements in replay order (see [`dataset`]),
//! the file's vertex values, and a gauge prior. The format is detected from the content by
//! [`detect_format`] unless given. Every problem in a file is an [`crate::Error::Parse`] naming the
//! file and the 1-based line; readers never panic. [`read_with`] / [`read_str_with`] can instead
//! skip or repair the faulty records that leave the rest of a file usable ([`bad_records`]), and
//! report what they did in [`Dataset::bad_records`].
//!
//! Keys: pose ids map to [`Key::pose`](crate::key::Key::pose), landmark ids (iSAM `LANDMARK`'s second
//! id, g2o `VERTEX_XY` / `EDGE_SE2_XY`'s second id, `VERTEX_TRACKXYZ`) to
//! [`Key::landmark`](crate::key::Key::landmark).
//!
//! - [`isam_text`]: `ODOMETRY`, `EDGE2`, `LANDMARK`, `EDGE3` (square-root information).
//! - [`g2o`]: `VERTEX_SE2`, `EDGE_SE2`, `VERTEX_XY`, `EDGE_SE2_XY`, `VERTEX_SE3:QUAT`,
//!   `EDGE_SE3:QUAT`, `VERTEX_TRACKXYZ`, `EDGE_SE3_TRACKXYZ`, `FIX` (information).
//! - [`toro`]: `VERTEX2`, `EDGE2`, `VERTEX3`, `EDGE3` (information).
//! - [`writers`]: g2o output; [`graph`]: graph files holding every registered kind (read and
//!   write); [`trajectory`]: TUM and KITTI trajectories.

pub mod bad_records;
pub mod dataset;
pub mod g2o;
pub mod graph;
pub mod isam_text;
mod lexer;
pub mod toro;
pub mod trajectory;
pub mod writers;

pub use bad_records::{Action, BadRecord, BadRecordGroup, BadRecordReport, BadRecords, Fault};
pub use dataset::{gauge_entry, Dataset, Entry};
pub use trajectory::{write_kitti, write_kitti_to, write_tum, write_tum_to};
pub use graph::{read_graph, write_graph, Graph};
pub use writers::{write_g2o, write_g2o_to};

use crate::error::{Error, Result};
use std::path::Path;

/// A dataset file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// iSAM 1.7 text: measurements with square-root information, no vertices.
    Isam,
    /// g2o: vertices and edges with information matrices.
    G2o,
    /// TORO: `VERTEX2`/`EDGE2` (and 3D) with information in TORO's order.
    Toro,
}

impl Format {
    /// The lower-case name: "isam", "g2o" or "toro".
    pub fn name(self) -> &'static str {
        match self {
            Format::Isam => "isam",
            Format::G2o => "g2o",
            Format::Toro => "toro",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Format {
    type Err = Error;
    /// "isam" (or "txt"), "g2o", "toro" (or "graph"), case-insensitive.
    fn from_str(s: &str) -> Result<Format> {
        match s.to_ascii_lowercase().as_str() {
            "isam" | "txt" => Ok(Format::Isam),
            "g2o" => Ok(Format::G2o),
            "toro" | "graph" => Ok(Format::Toro),
            _ => Err(Error::InvalidParameter {
                name: "format",
                message: format!("unknown format '{s}'; expected isam, g2o or toro"),
            }),
        }
    }
}

const G2O_NAMES: &[&str] = &[
    "VERTEX_SE2",
    "EDGE_SE2",
    "VERTEX_XY",
    "EDGE_SE2_XY",
    "VERTEX_SE3:QUAT",
    "EDGE_SE3:QUAT",
    "VERTEX_TRACKXYZ",
    "EDGE_SE3_TRACKXYZ",
    "FIX",
    "PARAMS_SE3OFFSET",
];

/// The format of a text from its content: the first record name decides (`ODOMETRY`, `EDGE2`,
/// `Constraint2`, `LANDMARK`, `EDGE3` → iSAM; g2o names → g2o; `VERTEX2` / `VERTEX3` → TORO). As
/// iSAM and TORO share `EDGE2` / `EDGE3`, a file with a `VERTEX2` or `VERTEX3` record anywhere is
/// TORO. `None` for an empty text or an unknown first record.
pub fn detect_format(text: &str) -> Option<Format> {
    let (_, first, _) = lexer::records(text).next()?;
    if G2O_NAMES.contains(&first) {
        return Some(Format::G2o);
    }
    if first == "VERTEX2" || first == "VERTEX3" {
        return Some(Format::Toro);
    }
    if isam_text::RECORDS.contains(&first) {
        let toro = lexer::records(text).any(|(_, name, _)| name == "VERTEX2" || name == "VERTEX3");
        return Some(if toro { Format::Toro } else { Format::Isam });
    }
    None
}

/// The records of one line of text as they arrive (for streams): its entries, in the line's order,
/// with their line set to `line`, and its vertex values. Nothing is sorted, validated for replay
/// or added (no gauge prior; see [`read`] for whole files). An empty or comment line gives nothing.
pub fn parse_line(text: &str, format: Format, file: &Path, line: usize) -> Result<(Vec<Entry>, crate::values::Values)> {
    parse_line_with(text, format, file, line, BadRecords::Error).map(|(entries, vertices, _)| (entries, vertices))
}

/// [`parse_line`] under a [`BadRecords`] policy: also what was skipped or repaired (its lines set
/// to `line`).
pub fn parse_line_with(
    text: &str,
    format: Format,
    file: &Path,
    line: usize,
    policy: BadRecords,
) -> Result<(Vec<Entry>, crate::values::Values, BadRecordReport)> {
    let parsed = match format {
        Format::Isam => isam_text::parse(file, text, policy),
        Format::G2o => g2o::parse(file, text, policy),
        Format::Toro => toro::parse(file, text, policy),
    }
    .map_err(|e| match e {
        Error::Parse { file, message, .. } => Error::Parse { file, line, message },
        other => other,
    })?;
    let entries = parsed.entries.into_iter().map(|e| Entry { line, ..e }).collect();
    let mut report = parsed.report;
    for r in &mut report.records {
        r.line = line;
    }
    Ok((entries, parsed.vertices, report))
}

/// Read a dataset file; `format` `None` detects it from the content. A faulty record (see
/// [`bad_records`]) is an error; [`read_with`] can skip or repair such records.
pub fn read(path: &Path, format: Option<Format>) -> Result<Dataset> {
    read_with(path, format, BadRecords::Error)
}

/// [`read`] under a [`BadRecords`] policy; what was skipped or repaired is in
/// [`Dataset::bad_records`].
pub fn read_with(path: &Path, format: Option<Format>, policy: BadRecords) -> Result<Dataset> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    let text = lexer::decode(path, bytes)?;
    read_text(path, &text, format, policy)
}

/// Read a dataset from text; `name` is used as its path in errors and [`Dataset::name`]
/// (`<input>` when empty).
pub fn read_str(text: &str, name: &str, format: Option<Format>) -> Result<Dataset> {
    read_str_with(text, name, format, BadRecords::Error)
}

/// [`read_str`] under a [`BadRecords`] policy.
pub fn read_str_with(text: &str, name: &str, format: Option<Format>, policy: BadRecords) -> Result<Dataset> {
    read_text(&lexer::text_path(name), text, format, policy)
}

fn read_text(path: &Path, text: &str, format: Option<Format>, policy: BadRecords) -> Result<Dataset> {
    let format = match format.or_else(|| detect_format(text)) {
        Some(f) => f,
        None => {
            return Err(match lexer::records(text).next() {
                None => lexer::parse_error(path, 0, "no measurements in file"),
                Some((line, name, _)) => {
                    let mut known: Vec<&str> = isam_text::RECORDS.to_vec();
                    known.extend_from_slice(G2O_NAMES);
                    known.extend_from_slice(&["VERTEX2", "VERTEX3"]);
                    lexer::unknown_record(path, line, name, &known)
                }
            })
        }
    };
    let parsed = match format {
        Format::Isam => isam_text::parse(path, text, policy)?,
        Format::G2o => g2o::parse(path, text, policy)?,
        Format::Toro => toro::parse(path, text, policy)?,
    };
    dataset::assemble(path.to_path_buf(), parsed)
}
