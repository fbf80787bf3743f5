//! Factors: the terms of the nonlinear least-squares objective (paper eq. 5).
//!
//! A factor with measurement noise S (upper-triangular square-root information, [`crate::noise`])
//! contributes ||S e(x)||² where e is its unwhitened error. Linearized at x⁰ with right perturbations
//! x = x⁰ ⊕ δ (paper eqs. 24-29, with the whitening of eq. 30) it gives block rows
//! `S J_k δ_k ≈ -S e(x⁰)`, i.e. rows of A and b of paper eq. 31.
//!
//! Implement [`Factor`] for your own measurement models: give the keys, the noise model and
//! [`Factor::error`] with analytic Jacobians; check them with [`crate::geometry::testing`].

mod between;
mod landmark;
mod prior;
pub mod robust;

pub use between::{BetweenPose2, BetweenPose3};
pub use robust::{Robust, RobustKernel};
pub use landmark::{Bearing2, PosePoint2, PosePoint3, RangeBearing2};
pub use prior::Prior;

use crate::error::{Error, Result};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::{Variable, VariableKind};
use std::fmt::Debug;

/// One term of the objective: a measurement function of some variables and its Gaussian noise.
pub trait Factor: Debug + Send + Sync {
    /// The variables this factor depends on, in the order [`Factor::error`] receives them.
    fn keys(&self) -> &[Key];
    /// The noise model; its dimension is the factor's number of scalar rows.
    fn noise(&self) -> &Gaussian;
    /// The unwhitened error e(x) at `variables` (one per key, in key order). When `jacobians` is given
    /// (one matrix per key, row-major `dim x variable.dim()`, pre-sized), fill it with d e / d δ_k for
    /// right perturbations x_k ⊕ δ_k. An error if a variable has the wrong kind.
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>>;
    /// A short name for messages and files ("BetweenPose2", ...).
    fn name(&self) -> &str;
    /// The measurement, if this factor type has one the io writers know how to write.
    fn measurement(&self) -> Option<Measurement> {
        None
    }
    /// Number of scalar rows.
    fn dim(&self) -> usize {
        self.noise().dim()
    }
    /// The robust kernel applied to this factor's whitened residual, if any ([`Robust`]); `None`
    /// (the default) is the plain squared cost.
    fn robust_kernel(&self) -> Option<RobustKernel> {
        None
    }
}

/// The measurement of a built-in factor, for writers (g2o) and inspection.
#[derive(Clone, Debug, PartialEq)]
pub enum Measurement {
    /// A prior on a variable.
    Prior(Variable),
    /// A relative planar pose.
    BetweenPose2(crate::geometry::Pose2),
    /// A relative pose in space.
    BetweenPose3(crate::geometry::Pose3),
    /// A landmark's position in the frame of a planar pose.
    PosePoint2(crate::geometry::Point2),
    /// A landmark's position in the frame of a pose in space.
    PosePoint3(crate::geometry::Point3),
    /// Bearing (rad) and range to a landmark, planar.
    RangeBearing2 {
        /// Bearing in the robot frame.
        bearing: f64,
        /// Range.
        range: f64,
    },
    /// Bearing (rad) to a landmark, planar.
    Bearing2(f64),
}

/// A factor linearized at a point: whitened Jacobian blocks and right-hand side (b = -S e).
#[derive(Clone, Debug)]
pub struct Linearization {
    /// Number of rows.
    pub rows: usize,
    /// Per key, the whitened block S J_k, row-major `rows x d_k`.
    pub blocks: Vec<Vec<f64>>,
    /// The whitened negative error -S e(x⁰).
    pub rhs: Vec<f64>,
}

/// Linearize a factor at `variables`: whitened Jacobians and -S e. Non-finite results are an error.
pub fn linearize(factor: &dyn Factor, variables: &[&Variable]) -> Result<Linearization> {
    let rows = factor.dim();
    let mut blocks: Vec<Vec<f64>> = variables.iter().map(|v| vec![0.0; rows * v.dim()]).collect();
    let mut e = factor.error(variables, Some(&mut blocks))?;
    check_error_len(factor, &e)?;
    let noise = factor.noise();
    noise.whiten_in_place(&mut e);
    for (block, v) in blocks.iter_mut().zip(variables) {
        noise.whiten_rows_in_place(block, v.dim());
    }
    if let Some(kernel) = factor.robust_kernel() {
        // IRLS: scale the whitened rows by sqrt(w(s)), s the whitened residual norm.
        let s = e.iter().map(|x| x * x).sum::<f64>().sqrt();
        let sw = kernel.weight(s).sqrt();
        if sw != 1.0 {
            e.iter_mut().for_each(|x| *x *= sw);
            blocks.iter_mut().flatten().for_each(|x| *x *= sw);
        }
    }
    let mut rhs = e;
    rhs.iter_mut().for_each(|x| *x = -*x);
    if rhs.iter().chain(blocks.iter().flatten()).any(|x| !x.is_finite()) {
        return Err(Error::Numerical(format!(
            "factor {} on {:?} linearizes to non-finite values",
            factor.name(),
            factor.keys()
        )));
    }
    Ok(Linearization { rows, blocks, rhs })
}

/// The whitened squared error ||S e(x)||² of one factor.
pub fn chi2(factor: &dyn Factor, variables: &[&Variable]) -> Result<f64> {
    let mut e = factor.error(variables, None)?;
    check_error_len(factor, &e)?;
    factor.noise().whiten_in_place(&mut e);
    Ok(e.iter().map(|x| x * x).sum())
}

/// The robust cost ρ(||S e(x)||) of one factor (its plain chi2 when it has no robust kernel).
pub fn robust_chi2(factor: &dyn Factor, variables: &[&Variable]) -> Result<f64> {
    let plain = chi2(factor, variables)?;
    Ok(match factor.robust_kernel() {
        Some(kernel) => kernel.cost(plain.sqrt()),
        None => plain,
    })
}

fn check_error_len(factor: &dyn Factor, e: &[f64]) -> Result<()> {
    if e.len() != factor.dim() {
        return Err(Error::InvalidInput(format!(
            "factor {} returned an error of length {} but its noise model has dimension {}",
            factor.name(),
            e.len(),
            factor.dim()
        )));
    }
    Ok(())
}

pub(crate) fn kind_error(factor: &str, index: usize, want: VariableKind, got: &Variable) -> Error {
    Error::InvalidInput(format!(
        "factor {factor}: variable {index} must be a {}, got a {}",
        want.name(),
        got.kind().name()
    ))
}

pub(crate) fn check_noise_dim(factor: &str, noise: &Gaussian, want: usize) -> Result<()> {
    if noise.dim() != want {
        return Err(Error::InvalidInput(format!(
            "factor {factor} needs a noise model of dimension {want}, got {}",
            noise.dim()
        )));
    }
    Ok(())
}

/// Write a fixed-size nalgebra matrix into a row-major slice.
pub(crate) fn put<const R: usize, const C: usize>(dst: &mut [f64], m: &nalgebra::SMatrix<f64, R, C>) {
    for i in 0..R {
        for j in 0..C {
            dst[i * C + j] = m[(i, j)];
        }
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::*;

    /// Check every Jacobian block of a factor against central differences.
    pub fn check_jacobians(factor: &dyn Factor, variables: &[Variable]) {
        let refs: Vec<&Variable> = variables.iter().collect();
        let rows = factor.dim();
        let mut blocks: Vec<Vec<f64>> = variables.iter().map(|v| vec![0.0; rows * v.dim()]).collect();
        factor.error(&refs, Some(&mut blocks)).unwrap();
        for (k, v) in variables.iter().enumerate() {
            let d = v.dim();
            let h = 1e-6;
            for c in 0..d {
                let mut plus = variables.to_vec();
                let mut minus = variables.to_vec();
                let mut delta = vec![0.0; d];
                delta[c] = h;
                plus[k] = v.retract(&delta);
                delta[c] = -h;
                minus[k] = v.retract(&delta);
                let ep = factor.error(&plus.iter().collect::<Vec<_>>(), None).unwrap();
                let em = factor.error(&minus.iter().collect::<Vec<_>>(), None).unwrap();
                for r in 0..rows {
                    let mut diff = ep[r] - em[r];
                    // angle errors may wrap between the two evaluations
                    if diff.abs() > std::f64::consts::PI {
                        diff -= diff.signum() * 2.0 * std::f64::consts::PI;
                    }
                    let num = diff / (2.0 * h);
                    let ana = blocks[k][r * d + c];
                    assert!(
                        (num - ana).abs() < 1e-6 * (1.0 + num.abs()),
                        "{}: d e[{r}] / d {k}[{c}]: analytic {ana} vs numerical {num}",
                        factor.name()
                    );
                }
            }
        }
    }
}
