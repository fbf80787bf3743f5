//! SO(2): planar rotations, stored as `(cos θ, sin θ)`.
//!
//! Tangent: the scalar angular rate `w`; `Exp(w)` is the rotation by `w`, `Log(R) = θ ∈ (-π, π]`.
//! The group is abelian, so the adjoint is `1` and:
//!
//! * `compose(a, b) = a b`:   `J_a = 1`, `J_b = 1`
//! * `inverse(a) = aᵀ`:      `J = -1`
//! * `between(a, b) = aᵀ b`: `J_a = -1`, `J_b = 1`
//! * `rotate(p) = R p`:      `J_R = R (-p_y, p_x)ᵀ`, `J_p = R`
//! * `unrotate(p) = Rᵀ p = q`: `J_R = (q_y, -q_x)ᵀ`, `J_p = Rᵀ`
//!
//! Retract/local: `R · Exp(w)` and `wrap(θ_o − θ)`.

use super::{wrap_angle, LieGroup};
use nalgebra::{Matrix1, Matrix2, Matrix2x1, Vector1, Vector2};

/// A planar rotation, stored as `(cos θ, sin θ)` with `cos² + sin² = 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rot2 {
    c: f64,
    s: f64,
}

impl Default for Rot2 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Rot2 {
    /// The identity rotation.
    pub const IDENTITY: Rot2 = Rot2 { c: 1.0, s: 0.0 };

    /// Rotation by angle `theta` (radians).
    #[inline]
    pub fn from_angle(theta: f64) -> Self {
        let (s, c) = theta.sin_cos();
        Rot2 { c, s }
    }

    /// Rotation from a (not necessarily normalized) `(cos, sin)` pair; it is normalized.
    /// A zero pair gives NaN components.
    #[inline]
    pub fn from_cos_sin(c: f64, s: f64) -> Self {
        let n = c.hypot(s);
        Rot2 { c: c / n, s: s / n }
    }

    /// Rotation from an exact unit `(cos, sin)` pair, taken as is (no normalization): for restoring
    /// a saved rotation bit for bit. The caller guarantees c² + s² = 1 up to rounding.
    #[inline]
    pub const fn from_cos_sin_unchecked(c: f64, s: f64) -> Self {
        Rot2 { c, s }
    }

    /// The rotation angle in `(-π, π]`.
    #[inline]
    pub fn angle(&self) -> f64 {
        let a = self.s.atan2(self.c);
        if a == -std::f64::consts::PI {
            std::f64::consts::PI
        } else {
            a
        }
    }

    /// `cos θ`.
    #[inline]
    pub fn cos(&self) -> f64 {
        self.c
    }

    /// `sin θ`.
    #[inline]
    pub fn sin(&self) -> f64 {
        self.s
    }

    /// The 2×2 rotation matrix.
    #[inline]
    pub fn matrix(&self) -> Matrix2<f64> {
        Matrix2::new(self.c, -self.s, self.s, self.c)
    }

    /// Composition `self · other`, with a cheap first-order renormalization of `(cos, sin)`.
    #[inline]
    pub fn compose(&self, other: &Rot2) -> Rot2 {
        let c = self.c * other.c - self.s * other.s;
        let s = self.s * other.c + self.c * other.s;
        // first-order renormalization: x / |x| ≈ x (3 − |x|²)/2 for |x| ≈ 1
        let k = 0.5 * (3.0 - (c * c + s * s));
        Rot2 { c: c * k, s: s * k }
    }

    /// Inverse (transpose).
    #[inline]
    pub fn inverse(&self) -> Rot2 {
        Rot2 { c: self.c, s: -self.s }
    }

    /// `self⁻¹ · other`.
    #[inline]
    pub fn between(&self, other: &Rot2) -> Rot2 {
        self.inverse().compose(other)
    }

    /// Composition with Jacobians `(a·b, J_a = 1, J_b = 1)`.
    #[inline]
    pub fn compose_jacobians(&self, other: &Rot2) -> (Rot2, Matrix1<f64>, Matrix1<f64>) {
        (self.compose(other), Matrix1::new(1.0), Matrix1::new(1.0))
    }

    /// Inverse with Jacobian `J = -1`.
    #[inline]
    pub fn inverse_jacobian(&self) -> (Rot2, Matrix1<f64>) {
        (self.inverse(), Matrix1::new(-1.0))
    }

    /// `between` with Jacobians `(aᵀb, J_a = -1, J_b = 1)`.
    #[inline]
    pub fn between_jacobians(&self, other: &Rot2) -> (Rot2, Matrix1<f64>, Matrix1<f64>) {
        (self.between(other), Matrix1::new(-1.0), Matrix1::new(1.0))
    }

    /// Rotates a point: `R p`.
    #[inline]
    pub fn rotate(&self, p: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.c * p.x - self.s * p.y, self.s * p.x + self.c * p.y)
    }

    /// `R p` with Jacobians `(R p, J_R (2×1), J_p (2×2))`.
    #[inline]
    pub fn rotate_jacobians(&self, p: &Vector2<f64>) -> (Vector2<f64>, Matrix2x1<f64>, Matrix2<f64>) {
        let q = self.rotate(p);
        (q, Matrix2x1::new(-q.y, q.x), self.matrix())
    }

    /// Un-rotates a point: `Rᵀ p`.
    #[inline]
    pub fn unrotate(&self, p: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.c * p.x + self.s * p.y, -self.s * p.x + self.c * p.y)
    }

    /// `Rᵀ p` with Jacobians `(q = Rᵀ p, J_R = (q_y, -q_x)ᵀ, J_p = Rᵀ)`.
    #[inline]
    pub fn unrotate_jacobians(
        &self,
        p: &Vector2<f64>,
    ) -> (Vector2<f64>, Matrix2x1<f64>, Matrix2<f64>) {
        let q = self.unrotate(p);
        (q, Matrix2x1::new(q.y, -q.x), self.matrix().transpose())
    }

    /// Exponential map: rotation by `w`.
    #[inline]
    pub fn exp(w: f64) -> Rot2 {
        Rot2::from_angle(w)
    }

    /// Logarithm map: the angle in `(-π, π]`.
    #[inline]
    pub fn log(&self) -> f64 {
        self.angle()
    }

    /// Chart retraction `R · Exp(w)` (typed version of [`LieGroup::retract`]).
    #[inline]
    pub fn retract_vec(&self, d: &Vector1<f64>) -> Rot2 {
        self.compose(&Rot2::from_angle(d[0]))
    }

    /// Chart local coordinates `wrap(θ_o − θ)` (typed version of [`LieGroup::local`]).
    #[inline]
    pub fn local_vec(&self, other: &Rot2) -> Vector1<f64> {
        Vector1::new(self.between(other).angle())
    }
}

impl LieGroup for Rot2 {
    const DIM: usize = 1;
    fn identity() -> Self {
        Rot2::IDENTITY
    }
    fn compose(&self, other: &Self) -> Self {
        Rot2::compose(self, other)
    }
    fn inverse(&self) -> Self {
        Rot2::inverse(self)
    }
    fn between(&self, other: &Self) -> Self {
        Rot2::between(self, other)
    }
    fn retract(&self, delta: &[f64]) -> Self {
        assert_eq!(delta.len(), 1, "Rot2::retract: delta must have length 1");
        self.retract_vec(&Vector1::new(delta[0]))
    }
    fn local(&self, other: &Self) -> Vec<f64> {
        vec![wrap_angle(self.local_vec(other)[0])]
    }
}
