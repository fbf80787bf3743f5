//! `--covariances last|all|none` and `--covariance-out`: marginal covariances from R (paper V-B/D),
//! selected and written by the library's `covariance::marginals` / `write_marginals`.

use crate::CovarianceArg;
use isam::covariance::{marginals, write_marginals, CovarianceSelection};
use isam::ordering::Ordering;
use isam::sparse::SqrtInformation;
use isam::Key;
use nalgebra::DMatrix;
use std::path::PathBuf;

/// The selected marginals as (key, covariance), in variable order.
pub fn compute(which: CovarianceArg, r: &SqrtInformation, ordering: &Ordering, keys: &[Key]) -> Result<Vec<(Key, DMatrix<f64>)>, String> {
    let selection = match which {
        CovarianceArg::Last => CovarianceSelection::Last,
        CovarianceArg::All => CovarianceSelection::All,
        CovarianceArg::None => CovarianceSelection::None,
    };
    marginals(r, ordering, keys, selection).map_err(|e| e.to_string())
}

/// Write the marginals (`--covariance-out`), or complain when the file was asked without a selection.
pub fn finish(path: &Option<PathBuf>, which: CovarianceArg, covariances: &[(Key, DMatrix<f64>)]) -> Result<(), String> {
    let Some(path) = path else { return Ok(()) };
    if which == CovarianceArg::None {
        return Err("--covariance-out needs --covariances last or all".into());
    }
    write_marginals(path, covariances).map_err(|e| e.to_string())
}
