//! Saved state of the incremental solver: [`Isam::save`] / [`Isam::load`].
//!
//! A checkpoint holds the complete solver, as the parts of [`super::state`] serialize themselves:
//! the parameters; the problem (variables with their linearization point and factors, each saved
//! through the kind registry [`crate::registry`], so a user kind that registers itself is saved
//! too); the linear state (block rows of R and d with the accumulated residual, the ordering, δ, the
//! column norms, what the last solve covered); the pending changes and the counters. Every float is
//! stored so that it reads back bit for bit, so a run saved at step k and continued is identical to
//! an uninterrupted run.
//!
//! Format: the line [`CHECKPOINT_MAGIC`], the line `version N` ([`CHECKPOINT_VERSION`]), the line
//! `checksum H` (FNV-1a 64 of the document, 16 hex digits: any single changed byte is refused), then
//! one JSON document. Files are written atomically ([`crate::files::write_atomically`]: a temporary file
//! in the same directory, flushed to disk, renamed over `PATH`, through a symbolic link to its
//! target), so a crash at any moment leaves either the previous checkpoint or the new one, never a
//! partial file. Loading validates every size and index,
//! so a damaged or foreign file is an error, never a panic.

use super::params::IsamParams;
use super::state::{Counters, LinearState, PendingChanges, Problem};
use super::Isam;
use crate::error::{Error, Result};
use std::path::Path;

/// The first line of every checkpoint file.
pub const CHECKPOINT_MAGIC: &str = "ISAM-RS CHECKPOINT";
/// The format version written (and the only one read). Versions 1 and 2 (before the kind registry,
/// before the checksum) are refused with a message saying so.
pub const CHECKPOINT_VERSION: u32 = 3;

/// FNV-1a, 64 bits: the checksum of the JSON document. Every step is a bijection of the state
/// (xor with a byte, multiply by an odd prime mod 2⁶⁴), so any change of a single byte changes it.
fn checksum(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// The checkpoint document as written: the solver's parts, borrowed.
#[derive(serde::Serialize)]
struct StateRef<'a> {
    params: &'a IsamParams,
    problem: &'a Problem,
    linear: &'a LinearState,
    pending: &'a PendingChanges,
    counters: &'a Counters,
}

/// The checkpoint document as read.
#[derive(serde::Deserialize)]
struct State {
    params: IsamParams,
    problem: Problem,
    linear: LinearState,
    pending: PendingChanges,
    counters: Counters,
}

fn bad(what: impl Into<String>) -> Error {
    Error::InvalidInput(format!("checkpoint: {}", what.into()))
}

impl Isam {
    /// The complete solver state as checkpoint bytes (the content [`Isam::save`] writes). An error
    /// names a factor or variable kind that is not registered ([`crate::registry`]).
    pub fn to_checkpoint_bytes(&self) -> Result<Vec<u8>> {
        let state = StateRef {
            params: &self.params,
            problem: &self.problem,
            linear: &self.linear,
            pending: &self.pending,
            counters: &self.counters,
        };
        let body = serde_json::to_vec(&state).map_err(|e| Error::InvalidInput(format!("checkpoint: cannot encode: {e}")))?;
        let mut out = format!("{CHECKPOINT_MAGIC}\nversion {CHECKPOINT_VERSION}\nchecksum {:016x}\n", checksum(&body)).into_bytes();
        out.extend_from_slice(&body);
        out.push(b'\n');
        Ok(out)
    }

    /// Save the complete solver to `path`, atomically (see the module docs of `checkpoint`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let bytes = self.to_checkpoint_bytes()?;
        crate::files::write_atomically(path.as_ref(), &bytes)
    }

    /// Load a solver saved by [`Isam::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Isam> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        Isam::from_checkpoint_bytes(&bytes).map_err(|e| match e {
            Error::InvalidInput(m) => Error::Parse { file: path.to_path_buf(), line: 0, message: m },
            other => other,
        })
    }

    /// A solver from checkpoint bytes ([`Isam::to_checkpoint_bytes`]); every size and index is
    /// validated.
    pub fn from_checkpoint_bytes(bytes: &[u8]) -> Result<Isam> {
        let mut lines = bytes.splitn(4, |&b| b == b'\n');
        let magic = lines.next().unwrap_or_default();
        if magic != CHECKPOINT_MAGIC.as_bytes() {
            return Err(bad(format!("not a checkpoint file (the first line is not '{CHECKPOINT_MAGIC}')")));
        }
        let version = lines.next().unwrap_or_default();
        let version = std::str::from_utf8(version)
            .ok()
            .and_then(|v| v.strip_prefix("version "))
            .and_then(|v| v.trim().parse::<u32>().ok())
            .ok_or_else(|| bad("the second line is not 'version N'"))?;
        if version != CHECKPOINT_VERSION {
            return Err(bad(format!(
                "format version {version} is not supported (this build reads version {CHECKPOINT_VERSION}{})",
                if version < CHECKPOINT_VERSION { "; older files were written before the kind registry or the checksum: run again from the dataset" } else { "" }
            )));
        }
        let stated = lines.next().unwrap_or_default();
        let stated = std::str::from_utf8(stated)
            .ok()
            .and_then(|l| l.strip_prefix("checksum "))
            .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
            .ok_or_else(|| bad("the third line is not 'checksum <16 hex digits>'"))?;
        let body = lines.next().unwrap_or_default();
        let body = body.strip_suffix(b"\n").unwrap_or(body);
        if checksum(body) != stated {
            return Err(bad("the content does not match its checksum: the file is damaged or was edited"));
        }
        let state: State = serde_json::from_slice(body).map_err(|e| bad(format!("damaged or truncated content: {e}")))?;
        Isam::from_state(state).map_err(|e| match e {
            Error::InvalidInput(m) if !m.starts_with("checkpoint:") => bad(m),
            other => other,
        })
    }

    /// The solver from its parts, each validated, then checked against each other.
    fn from_state(s: State) -> Result<Isam> {
        s.params.validate()?;
        s.pending.validate(&s.problem)?;
        let dims: Vec<usize> = (0..s.pending.variables).map(|v| s.problem.graph.kind(v).dim()).collect();
        let linear = s.linear.validated(&dims)?;
        Ok(Isam { params: s.params, problem: s.problem, linear, pending: s.pending, counters: s.counters, structure: Default::default(), linearized_factors: 0, batch_linearizations: Vec::new() })
    }
}
