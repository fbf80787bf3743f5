//! Writing covariances and the linear system to text files.
//!
//! - [`write_covariances`]: one line per variable, its id (the key's index: 12 for `x12`, 5 for
//!   `l5`) followed by its d x d marginal covariance row-major, space-separated, in the tangent
//!   order (Pose2: x y θ; Pose3: vx vy vz wx wy wz; points: coordinates).
//! - [`export_linear_system`]: the whitened Jacobian blocks A and right-hand sides b of every
//!   factor at the linearization point of R, for checking against other solvers (the GTSAM
//!   script `bench/gtsam_marginals.py`).

use crate::error::{Error, Result};
use crate::key::Key;
use crate::ordering::Ordering;
use crate::sparse::SqrtInformation;
use crate::Isam;
use nalgebra::DMatrix;

use super::Covariances;
use std::io::Write;
use std::path::Path;

/// Which marginal covariances [`write_covariances`] writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CovarianceSelection {
    /// The most recent pose only (from its block column, eqs. 14-17).
    Last,
    /// Every variable, in the order the variables were added (one bottom-up sweep of eqs. 22-23).
    All,
    /// None: nothing is written and no file is created.
    None,
}

impl std::str::FromStr for CovarianceSelection {
    type Err = Error;
    fn from_str(s: &str) -> Result<CovarianceSelection> {
        match s.to_ascii_lowercase().as_str() {
            "last" => Ok(CovarianceSelection::Last),
            "all" => Ok(CovarianceSelection::All),
            "none" => Ok(CovarianceSelection::None),
            _ => Err(Error::InvalidParameter { name: "covariances", message: format!("unknown selection '{s}', expected last, all or none") }),
        }
    }
}

fn io_error(path: &Path, source: std::io::Error) -> Error {
    Error::Io { path: path.to_path_buf(), source }
}

/// The selected marginal covariances of R (in `ordering`, whose variable indices name `keys`), as
/// (key, d x d block) in variable order: the most recent pose's from its block column (eqs. 14-17),
/// or every variable's from one bottom-up sweep of eqs. 22-23. Works for the incremental solver's R
/// and for the R of a batch solve alike.
pub fn marginals(
    r: &SqrtInformation,
    ordering: &Ordering,
    keys: &[Key],
    which: CovarianceSelection,
) -> Result<Vec<(Key, DMatrix<f64>)>> {
    // Variables added since the last update are not in R yet: the first r.len() indices are.
    let keys = &keys[..keys.len().min(r.len())];
    if which == CovarianceSelection::None || keys.is_empty() {
        return Ok(Vec::new());
    }
    let mut cov = Covariances::new(r, ordering, keys)?;
    match which {
        CovarianceSelection::Last => {
            let last = keys
                .iter()
                .rev()
                .find(|k| k.is_pose())
                .copied()
                .ok_or_else(|| Error::InvalidInput("there is no pose in R".into()))?;
            Ok(vec![(last, cov.block_column(last)?.marginal(r))])
        }
        CovarianceSelection::All => {
            let by_position = cov.all_marginals();
            Ok(keys.iter().enumerate().map(|(v, &k)| (k, by_position[ordering.position[v]].clone())).collect())
        }
        CovarianceSelection::None => Ok(Vec::new()),
    }
}

/// Write marginals to `path` in the format of the [module docs](self).
pub fn write_marginals(path: &Path, marginals: &[(Key, DMatrix<f64>)]) -> Result<()> {
    let mut w = Vec::new();
    for (key, m) in marginals {
        let mut line = key.index().to_string();
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                line.push(' ');
                line.push_str(&format!("{}", m[(i, j)]));
            }
        }
        line.push('\n');
        w.write_all(line.as_bytes()).map_err(|e| io_error(path, e))?;
    }
    crate::files::write_atomically(path, &w)
}

/// Write marginal covariances of the solver's current R to `path` (see the [module docs](self));
/// [`CovarianceSelection::None`] writes nothing and creates no file.
pub fn write_covariances(path: &Path, isam: &Isam, which: CovarianceSelection) -> Result<()> {
    if which == CovarianceSelection::None {
        return Ok(());
    }
    let selected = marginals(isam.sqrt_information(), isam.ordering(), isam.graph().keys(), which)?;
    write_marginals(path, &selected)
}

/// Write the linearized whitened system that R factors (A, b of every factor at the
/// linearization point, [`Isam::linear_system`]) to `path`:
///
/// ```text
/// V <variable index> <key> <dim>                                  one per variable
/// F <k> <var_1> <d_1> … <var_k> <d_k> <rows> <A_1 row-major> … <A_k row-major> <b>
/// ```
pub fn export_linear_system(path: &Path, isam: &Isam) -> Result<()> {
    let mut w: Vec<u8> = Vec::new();
    let graph = isam.graph();
    let ordering = isam.ordering();
    let n = isam.sqrt_information().len();
    let mut out = String::new();
    for v in 0..n {
        out.push_str(&format!("V {v} {} {}\n", graph.key(v), graph.kind(v).dim()));
    }
    for (positions, lin) in isam.linear_system()? {
        out.push_str(&format!("F {}", positions.len()));
        for (&p, block) in positions.iter().zip(&lin.blocks) {
            let v = ordering.order[p];
            out.push_str(&format!(" {v} {}", block.len() / lin.rows.max(1)));
        }
        out.push_str(&format!(" {}", lin.rows));
        for block in &lin.blocks {
            for x in block {
                out.push_str(&format!(" {x}"));
            }
        }
        for x in &lin.rhs {
            out.push_str(&format!(" {x}"));
        }
        out.push('\n');
        if out.len() > 1 << 20 {
            w.write_all(out.as_bytes()).map_err(|e| io_error(path, e))?;
            out.clear();
        }
    }
    w.write_all(out.as_bytes()).map_err(|e| io_error(path, e))?;
    crate::files::write_atomically(path, &w)
}
