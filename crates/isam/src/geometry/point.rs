//! Points `R²` / `R³` as (additive) Lie groups.
//!
//! [`Point2`] and [`Point3`] are plain nalgebra vectors. Group law: `compose = a + b`,
//! `inverse = −a`, `between = b − a`, `retract(d) = a + d`, `local(b) = b − a`,
//! `Exp = Log = identity`. All Jacobians are `±I`.
//!
//! Because these are foreign types, their typed methods live in the extension trait
//! [`PointOps`]. Note that `Point2::identity()` resolves to nalgebra's inherent constructor
//! (which is *not* zero); use `<Point2 as LieGroup>::identity()` or `Point2::zeros()`.

use super::LieGroup;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

/// A 2D point.
pub type Point2 = Vector2<f64>;
/// A 3D point.
pub type Point3 = Vector3<f64>;

/// Typed (allocation-free) group operations and Jacobians for [`Point2`] / [`Point3`].
pub trait PointOps: Sized + Copy {
    /// The square Jacobian matrix type (`Matrix2` or `Matrix3`).
    type Jacobian;
    /// `(a + b, J_a = I, J_b = I)`.
    fn compose_jacobians(&self, other: &Self) -> (Self, Self::Jacobian, Self::Jacobian);
    /// `(−a, J = −I)`.
    fn inverse_jacobian(&self) -> (Self, Self::Jacobian);
    /// `(b − a, J_a = −I, J_b = I)`.
    fn between_jacobians(&self, other: &Self) -> (Self, Self::Jacobian, Self::Jacobian);
    /// Chart retraction `a + d`.
    fn retract_vec(&self, d: &Self) -> Self;
    /// Chart coordinates `b − a`.
    fn local_vec(&self, other: &Self) -> Self;
    /// Exponential map (identity).
    fn expmap(v: &Self) -> Self;
    /// Logarithm map (identity).
    fn logmap(&self) -> Self;
}

macro_rules! impl_point {
    ($t:ty, $m:ty, $n:expr) => {
        impl PointOps for $t {
            type Jacobian = $m;
            #[inline]
            fn compose_jacobians(&self, other: &Self) -> (Self, $m, $m) {
                (self + other, <$m>::identity(), <$m>::identity())
            }
            #[inline]
            fn inverse_jacobian(&self) -> (Self, $m) {
                (-self, -<$m>::identity())
            }
            #[inline]
            fn between_jacobians(&self, other: &Self) -> (Self, $m, $m) {
                (other - self, -<$m>::identity(), <$m>::identity())
            }
            #[inline]
            fn retract_vec(&self, d: &Self) -> Self {
                self + d
            }
            #[inline]
            fn local_vec(&self, other: &Self) -> Self {
                other - self
            }
            #[inline]
            fn expmap(v: &Self) -> Self {
                *v
            }
            #[inline]
            fn logmap(&self) -> Self {
                *self
            }
        }

        impl LieGroup for $t {
            const DIM: usize = $n;
            fn identity() -> Self {
                <$t>::zeros()
            }
            fn compose(&self, other: &Self) -> Self {
                self + other
            }
            fn inverse(&self) -> Self {
                -self
            }
            fn between(&self, other: &Self) -> Self {
                other - self
            }
            fn retract(&self, delta: &[f64]) -> Self {
                assert_eq!(delta.len(), $n, "point retract: wrong delta length");
                self + <$t>::from_column_slice(delta)
            }
            fn local(&self, other: &Self) -> Vec<f64> {
                (other - self).as_slice().to_vec()
            }
        }
    };
}

impl_point!(Point2, Matrix2<f64>, 2);
impl_point!(Point3, Matrix3<f64>, 3);
