//! Solvers: batch square-root SAM ([`optimize`], paper II) and incremental iSAM ([`Isam`], paper
//! III-IV), with their parameters and statistics.

mod batch;
mod incremental;
mod params;
mod stats;
mod system;

pub use batch::{optimize, BatchResult};
pub use incremental::{FactorId, Isam, CHECKPOINT_MAGIC, CHECKPOINT_VERSION};
pub use params::{BatchParams, Factorization, IsamParams, Method};
pub use stats::{BatchStats, UpdateStats};
pub use system::FactorGraph;
