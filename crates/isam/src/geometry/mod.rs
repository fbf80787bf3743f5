//! Geometry: the Lie groups used by the SLAM solver and their analytic Jacobians.
//!
//! Types: [`Rot2`] (SO(2)), [`Pose2`] (SE(2)), [`Point2`] (R^2), [`Rot3`] (SO(3)),
//! [`Pose3`] (SE(3)), [`Point3`] (R^3).
//!
//! # Conventions (the solver depends on these)
//!
//! * Perturbations are applied **on the right**, in the body frame: `x ⊞ δ ≈ x · Exp(δ)`.
//! * Tangent orders: `Rot2 = (w)`, `Pose2 = (vx, vy, w)`, `Rot3 = (wx, wy, wz)`,
//!   `Pose3 = (vx, vy, vz, wx, wy, wz)` (translation first, then rotation),
//!   points: their coordinates.
//! * The solver chart (`retract` / `local`) is the *decoupled* chart:
//!   - `Pose2::retract(d) = (t + R (d0, d1), θ + d2)`,
//!     `Pose2::local(o) = (Rᵀ (t_o − t), wrap(θ_o − θ))`;
//!   - `Pose3::retract(d) = (R · Exp(w), t + R v)`, `Pose3::local(o) = (Rᵀ (t_o − t), Log(Rᵀ R_o))`;
//!   - `Rot3::retract(w) = R · Exp(w)`, `Rot3::local(o) = Log(Rᵀ R_o)`; `Rot2` likewise with angles;
//!   - points: addition / subtraction.
//!
//!   To first order this chart equals `x · Exp(δ)` with the true SE(n) exponential, so every
//!   Jacobian evaluated at zero perturbation coincides with GTSAM's (apart from the tangent
//!   ordering of `Pose3`, which here is translation first).
//! * All analytic Jacobians (`*_jacobians`) are with respect to right perturbations of the
//!   inputs in this chart, with the output measured by `local` at the result (for vector
//!   outputs such as points: plain differences).
//! * Angles are wrapped to `(-π, π]` by [`wrap_angle`].
//!
//! The true group exponential maps (`Pose2::exp`, `Pose3::exp`, `Rot3::exp`, …) and their
//! right Jacobians are provided separately; the solver normally only needs the chart.
//!
//! [`testing`] contains numerical-differentiation helpers usable on any [`LieGroup`].
//!
//! **Pitfall:** [`Point2`] and [`Point3`] are plain nalgebra vectors, so `Point2::identity()`
//! resolves to nalgebra's inherent (matrix-identity) constructor, *not* the group identity.
//! Use `<Point2 as LieGroup>::identity()` or `Point2::zeros()` for the group identity.

pub mod point;
pub mod pose2;
pub mod pose3;
pub mod rot2;
pub mod rot3;
pub mod testing;

#[cfg(test)]
mod tests;

pub use point::{Point2, Point3, PointOps};
pub use pose2::Pose2;
pub use pose3::Pose3;
pub use rot2::Rot2;
pub use rot3::Rot3;

use std::f64::consts::PI;

/// A (matrix) Lie group together with the solver's retraction chart.
///
/// `retract` / `local` implement the decoupled chart described in the [module docs](self);
/// `a.retract(&a.local(&b)) == b` (up to rounding) and `a.local(&a) == 0`.
/// The slice-based methods exist for generic code and tests; each concrete type also offers
/// allocation-free typed equivalents (`retract_vec` / `local_vec`).
pub trait LieGroup: Clone + std::fmt::Debug + PartialEq + Send + Sync + 'static {
    /// Dimension of the tangent space.
    const DIM: usize;
    /// The group identity.
    fn identity() -> Self;
    /// Group composition `self · other`.
    fn compose(&self, other: &Self) -> Self;
    /// Group inverse.
    fn inverse(&self) -> Self;
    /// Relative element `self⁻¹ · other`.
    fn between(&self, other: &Self) -> Self {
        self.inverse().compose(other)
    }
    /// Chart retraction; `delta.len()` must equal [`Self::DIM`] (panics otherwise).
    fn retract(&self, delta: &[f64]) -> Self;
    /// Inverse of [`retract`](Self::retract): the chart coordinates of `other` around `self`.
    fn local(&self, other: &Self) -> Vec<f64>;
}

/// Wraps an angle to the half-open interval `(-π, π]`.
///
/// `π` stays `π`, `-π` maps to `π`. Non-finite input gives NaN.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let two_pi = 2.0 * PI;
    let mut r = a.rem_euclid(two_pi); // in [0, 2π)
    if r > PI {
        r -= two_pi;
    }
    // rounding safety: keep strictly inside (-π, π]
    if r <= -PI {
        r += two_pi;
    }
    r
}

/// Skew-symmetric (cross-product) matrix `[v]×` with `[v]× u = v × u`.
#[inline]
pub fn skew(v: &nalgebra::Vector3<f64>) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}
