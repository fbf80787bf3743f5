//! `--covariances last|all|none` and `--covariance-out`: marginal covariances from R (paper V-B/D).

use crate::CovarianceArg;
use isam::covariance::Covariances;
use isam::ordering::Ordering;
use isam::sparse::SqrtInformation;
use isam::Key;
use nalgebra::DMatrix;
use std::io::Write;
use std::path::PathBuf;

/// The selected marginals as (key, covariance), in variable order.
pub fn compute(which: CovarianceArg, r: &SqrtInformation, ordering: &Ordering, keys: &[Key]) -> Result<Vec<(Key, DMatrix<f64>)>, String> {
    if which == CovarianceArg::None || keys.is_empty() {
        return Ok(Vec::new());
    }
    let mut cov = Covariances::new(r, ordering, keys).map_err(|e| e.to_string())?;
    match which {
        CovarianceArg::Last => {
            let last = keys.iter().rev().find(|k| k.is_pose()).copied().unwrap_or(keys[keys.len() - 1]);
            let column = cov.block_column(last).map_err(|e| e.to_string())?;
            Ok(vec![(last, column.marginal(r))])
        }
        CovarianceArg::All => {
            let by_position = cov.all_marginals();
            Ok(keys.iter().enumerate().map(|(v, &k)| (k, by_position[ordering.position[v]].clone())).collect())
        }
        CovarianceArg::None => Ok(Vec::new()),
    }
}

/// Write the marginals (`--covariance-out`), or complain when the file was asked without a selection.
pub fn finish(path: &Option<PathBuf>, which: CovarianceArg, covariances: &[(Key, DMatrix<f64>)]) -> Result<(), String> {
    let Some(path) = path else { return Ok(()) };
    if which == CovarianceArg::None {
        return Err("--covariance-out needs --covariances last or all".into());
    }
    let err = |e: std::io::Error| format!("{}: {e}", path.display());
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(err)?);
    for (key, m) in covariances {
        write!(f, "{}", key.index()).map_err(err)?;
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                write!(f, " {}", m[(i, j)]).map_err(err)?;
            }
        }
        writeln!(f).map_err(err)?;
    }
    f.flush().map_err(err)
}
