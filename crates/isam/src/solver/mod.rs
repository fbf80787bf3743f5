//! Solvers: batch square-root SAM ([`optimize`], paper II) and incremental iSAM ([`Isam`], paper
//! III-IV), with their parameters and statistics.

mod batch;
mod batch_step;
mod checkpoint;
mod determined;
mod dogleg;
mod incremental;
mod params;
mod partial_reorder;
mod removal;
mod schedule;
mod state;
mod stats;
mod system;

pub use batch::{optimize, BatchResult};
pub use checkpoint::{CHECKPOINT_MAGIC, CHECKPOINT_VERSION};
pub use incremental::Isam;
pub use removal::FactorId;
pub use state::Counters;
pub use params::{BatchParams, Factorization, IsamParams, Method};
pub use stats::{BatchStats, PhaseSeconds, StopReason, UpdateStats};
pub use system::FactorGraph;
