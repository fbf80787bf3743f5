//! SE(2): planar poses `T = (R, t)`, acting on points as `p ↦ R p + t`.
//!
//! Tangent order `(vx, vy, w)`, perturbations on the right.
//!
//! **Chart** (used by the solver): `retract(d) = (R·Exp(d2), t + R (d0, d1))`,
//! `local(o) = (Rᵀ (t_o − t), wrap(θ_o − θ))`. To first order this is `T · Exp(d)`.
//!
//! **Adjoint** (for the order `(v, w)`): `Ad(T) = [[R, (t_y, −t_x)ᵀ], [0, 1]]`.
//!
//! Jacobians:
//! * `compose(a, b)`: `J_a = Ad(b⁻¹)`, `J_b = I`
//! * `inverse(a)`:    `J = −Ad(a)`
//! * `between(a, b) = d`: `J_a = −Ad(d⁻¹)`, `J_b = I`
//! * `transform_from(p) = R p + t`: `J_T = [R, R (−p_y, p_x)ᵀ]`, `J_p = R`
//! * `transform_to(p) = q = Rᵀ (p − t)`: `J_T = [−I, (q_y, −q_x)ᵀ]`, `J_p = Rᵀ`
//! * `bearing = atan2(q_y, q_x)`: `∂b/∂q = (−q_y, q_x)/r²`; `range = |q|`: `∂r/∂q = qᵀ/r`
//!
//! **True exponential**: `Exp(v, w) = (Rot(w), V(w) v)` with
//! `V(w) = A I + B J`, `A = sin w / w`, `B = (1 − cos w)/w`, `J = [[0, −1], [1, 0]]`.
//! Right Jacobian: `J_r = [[Rᵀ V, c], [0, 1]]` with `Rᵀ V = A I − B J` and
//! `c = ((w − sin w)/w²) v + ((1 − cos w)/w²) J v`.

use super::{rot2::Rot2, wrap_angle, LieGroup, Point2};
use nalgebra::{Matrix1x2, Matrix1x3, Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

/// A planar pose (rigid transform) `T = (R, t)`, mapping body coordinates to world coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose2 {
    /// Orientation `R`.
    pub rotation: Rot2,
    /// Position `t`.
    pub translation: Point2,
}

/// `sin w / w`, `(1 − cos w)/w` (robust near 0).
#[inline]
fn ab(w: f64) -> (f64, f64) {
    if w.abs() < 1e-9 {
        (1.0 - w * w / 6.0, 0.5 * w)
    } else {
        let h = (0.5 * w).sin();
        (w.sin() / w, 2.0 * h * h / w)
    }
}

impl Pose2 {
    /// The identity pose.
    pub const IDENTITY: Pose2 = Pose2 {
        rotation: Rot2::IDENTITY,
        translation: Vector2::new(0.0, 0.0),
    };

    /// Pose at `(x, y)` with heading `theta` (radians).
    #[inline]
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose2 {
            rotation: Rot2::from_angle(theta),
            translation: Vector2::new(x, y),
        }
    }

    /// Pose from its parts.
    #[inline]
    pub fn from_parts(rotation: Rot2, translation: Point2) -> Self {
        Pose2 { rotation, translation }
    }

    /// x coordinate of the translation.
    #[inline]
    pub fn x(&self) -> f64 {
        self.translation.x
    }

    /// y coordinate of the translation.
    #[inline]
    pub fn y(&self) -> f64 {
        self.translation.y
    }

    /// Heading angle in `(-π, π]`.
    #[inline]
    pub fn theta(&self) -> f64 {
        self.rotation.angle()
    }

    /// The 3×3 homogeneous matrix `[[R, t], [0, 1]]`.
    pub fn matrix(&self) -> Matrix3<f64> {
        let r = self.rotation.matrix();
        Matrix3::new(
            r[(0, 0)], r[(0, 1)], self.translation.x,
            r[(1, 0)], r[(1, 1)], self.translation.y,
            0.0, 0.0, 1.0,
        )
    }

    /// Adjoint map for the tangent order `(vx, vy, w)`: `[[R, (t_y, −t_x)ᵀ], [0, 1]]`.
    #[inline]
    pub fn adjoint(&self) -> Matrix3<f64> {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let t = &self.translation;
        Matrix3::new(c, -s, t.y, s, c, -t.x, 0.0, 0.0, 1.0)
    }

    /// Composition `self · other = (R_a R_b, t_a + R_a t_b)`.
    #[inline]
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        Pose2 {
            rotation: self.rotation.compose(&other.rotation),
            translation: self.translation + self.rotation.rotate(&other.translation),
        }
    }

    /// Inverse `(Rᵀ, −Rᵀ t)`.
    #[inline]
    pub fn inverse(&self) -> Pose2 {
        let ri = self.rotation.inverse();
        Pose2 {
            rotation: ri,
            translation: -ri.rotate(&self.translation),
        }
    }

    /// `self⁻¹ · other = (R_aᵀ R_b, R_aᵀ (t_b − t_a))`.
    #[inline]
    pub fn between(&self, other: &Pose2) -> Pose2 {
        Pose2 {
            rotation: self.rotation.between(&other.rotation),
            translation: self.rotation.unrotate(&(other.translation - self.translation)),
        }
    }

    /// Composition with Jacobians `(a·b, J_a = Ad(b⁻¹), J_b = I)`.
    #[inline]
    pub fn compose_jacobians(&self, other: &Pose2) -> (Pose2, Matrix3<f64>, Matrix3<f64>) {
        (self.compose(other), other.inverse().adjoint(), Matrix3::identity())
    }

    /// Inverse with Jacobian `J = −Ad(a)`.
    #[inline]
    pub fn inverse_jacobian(&self) -> (Pose2, Matrix3<f64>) {
        (self.inverse(), -self.adjoint())
    }

    /// `between` with Jacobians `(d = a⁻¹b, J_a = −Ad(d⁻¹), J_b = I)`.
    #[inline]
    pub fn between_jacobians(&self, other: &Pose2) -> (Pose2, Matrix3<f64>, Matrix3<f64>) {
        let d = self.between(other);
        (d, -d.inverse().adjoint(), Matrix3::identity())
    }

    /// Transforms a point from the body frame to the world frame: `R p + t`.
    #[inline]
    pub fn transform_from(&self, p: &Point2) -> Point2 {
        self.rotation.rotate(p) + self.translation
    }

    /// [`transform_from`](Self::transform_from) with Jacobians `(R p + t, J_T (2×3), J_p (2×2))`.
    #[inline]
    pub fn transform_from_jacobians(&self, p: &Point2) -> (Point2, Matrix2x3<f64>, Matrix2<f64>) {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let rp = self.rotation.rotate(p);
        let jt = Matrix2x3::new(c, -s, -rp.y, s, c, rp.x);
        (rp + self.translation, jt, self.rotation.matrix())
    }

    /// Transforms a world point into the body frame: `Rᵀ (p − t)`.
    #[inline]
    pub fn transform_to(&self, p: &Point2) -> Point2 {
        self.rotation.unrotate(&(p - self.translation))
    }

    /// [`transform_to`](Self::transform_to) with Jacobians `(q, J_T = [−I, (q_y, −q_x)ᵀ], J_p = Rᵀ)`.
    #[inline]
    pub fn transform_to_jacobians(&self, p: &Point2) -> (Point2, Matrix2x3<f64>, Matrix2<f64>) {
        let q = self.transform_to(p);
        let jt = Matrix2x3::new(-1.0, 0.0, q.y, 0.0, -1.0, -q.x);
        (q, jt, self.rotation.matrix().transpose())
    }

    /// Bearing (`atan2` of the point in the body frame, in `(-π, π]`) and range to a world point.
    #[inline]
    pub fn bearing_range_to(&self, p: &Point2) -> (f64, f64) {
        let q = self.transform_to(p);
        (wrap_angle(q.y.atan2(q.x)), q.norm())
    }

    /// Bearing to a point with Jacobians `(bearing, J_T (1×3), J_p (1×2))`.
    /// At zero range the Jacobians are zero.
    #[inline]
    pub fn bearing_to_jacobians(&self, p: &Point2) -> (f64, Matrix1x3<f64>, Matrix1x2<f64>) {
        let (q, jt, jp) = self.transform_to_jacobians(p);
        let r2 = q.norm_squared();
        let db = if r2 > 0.0 {
            Matrix1x2::new(-q.y / r2, q.x / r2)
        } else {
            Matrix1x2::zeros()
        };
        (wrap_angle(q.y.atan2(q.x)), db * jt, db * jp)
    }

    /// Range to a point with Jacobians `(range, J_T (1×3), J_p (1×2))`.
    /// At zero range the Jacobians are zero.
    #[inline]
    pub fn range_to_jacobians(&self, p: &Point2) -> (f64, Matrix1x3<f64>, Matrix1x2<f64>) {
        let (q, jt, jp) = self.transform_to_jacobians(p);
        let r = q.norm();
        let dr = if r > 0.0 {
            Matrix1x2::new(q.x / r, q.y / r)
        } else {
            Matrix1x2::zeros()
        };
        (r, dr * jt, dr * jp)
    }

    /// Bearing and range with stacked Jacobians: `(bearing, range, J_T (2×3), J_p (2×2))`,
    /// row 0 = bearing, row 1 = range.
    #[inline]
    pub fn bearing_range_to_jacobians(
        &self,
        p: &Point2,
    ) -> (f64, f64, Matrix2x3<f64>, Matrix2<f64>) {
        let (q, jt, jp) = self.transform_to_jacobians(p);
        let r2 = q.norm_squared();
        let r = r2.sqrt();
        let d = if r2 > 0.0 {
            Matrix2::new(-q.y / r2, q.x / r2, q.x / r, q.y / r)
        } else {
            Matrix2::zeros()
        };
        (wrap_angle(q.y.atan2(q.x)), r, d * jt, d * jp)
    }

    /// Chart retraction `(R·Exp(d2), t + R (d0, d1))` (typed [`LieGroup::retract`]).
    #[inline]
    pub fn retract_vec(&self, d: &Vector3<f64>) -> Pose2 {
        Pose2 {
            rotation: self.rotation.compose(&Rot2::from_angle(d.z)),
            translation: self.translation + self.rotation.rotate(&Vector2::new(d.x, d.y)),
        }
    }

    /// Chart coordinates `(Rᵀ (t_o − t), wrap(θ_o − θ))` (typed [`LieGroup::local`]).
    #[inline]
    pub fn local_vec(&self, other: &Pose2) -> Vector3<f64> {
        let v = self.rotation.unrotate(&(other.translation - self.translation));
        Vector3::new(v.x, v.y, self.rotation.between(&other.rotation).angle())
    }

    /// True SE(2) exponential map of `xi = (vx, vy, w)`: `(Rot(w), V(w) v)`.
    #[inline]
    pub fn exp(xi: &Vector3<f64>) -> Pose2 {
        let w = xi.z;
        let (a, b) = ab(w);
        Pose2 {
            rotation: Rot2::from_angle(w),
            translation: Vector2::new(a * xi.x - b * xi.y, b * xi.x + a * xi.y),
        }
    }

    /// True SE(2) logarithm map, `(V(θ)⁻¹ t, θ)` with `θ ∈ (-π, π]`.
    #[inline]
    pub fn log(&self) -> Vector3<f64> {
        let w = self.theta();
        let (a, b) = ab(w);
        let n = a * a + b * b;
        let t = &self.translation;
        Vector3::new((a * t.x + b * t.y) / n, (-b * t.x + a * t.y) / n, w)
    }

    /// Right Jacobian `J_r(xi)` of the SE(2) exponential:
    /// `Exp(xi + δ) ≈ Exp(xi) · Exp(J_r(xi) δ)`.
    pub fn exp_jacobian(xi: &Vector3<f64>) -> Matrix3<f64> {
        let w = xi.z;
        let (a, b) = ab(w);
        let (c1, c2) = if w.abs() < 1e-2 {
            let w2 = w * w;
            (w / 6.0 * (1.0 - w2 / 20.0 * (1.0 - w2 / 42.0)), 0.5 - w2 / 24.0 * (1.0 - w2 / 30.0))
        } else {
            let h = (0.5 * w).sin();
            ((w - w.sin()) / (w * w), 2.0 * h * h / (w * w))
        };
        let (vx, vy) = (xi.x, xi.y);
        // Rᵀ V = A I − B J = [[A, B], [−B, A]]
        Matrix3::new(
            a, b, c1 * vx - c2 * vy,
            -b, a, c1 * vy + c2 * vx,
            0.0, 0.0, 1.0,
        )
    }

    /// Inverse of the right Jacobian, `J_r(xi)⁻¹`.
    pub fn exp_jacobian_inverse(xi: &Vector3<f64>) -> Matrix3<f64> {
        let j = Self::exp_jacobian(xi);
        // j = [[M, m], [0, 1]], M = [[A, B], [−B, A]]  =>  M⁻¹ = [[A, −B], [B, A]] / (A² + B²)
        let (a, b) = (j[(0, 0)], j[(0, 1)]);
        let n = a * a + b * b;
        let mi = Matrix2::new(a / n, -b / n, b / n, a / n);
        let m = mi * Vector2::new(j[(0, 2)], j[(1, 2)]);
        Matrix3::new(
            mi[(0, 0)], mi[(0, 1)], -m.x,
            mi[(1, 0)], mi[(1, 1)], -m.y,
            0.0, 0.0, 1.0,
        )
    }

    /// Jacobian of the logarithm at `self` w.r.t. a right perturbation:
    /// `Log(T · Exp(δ)) ≈ Log(T) + J_r(Log T)⁻¹ δ`.
    pub fn log_jacobian(&self) -> Matrix3<f64> {
        Self::exp_jacobian_inverse(&self.log())
    }
}

impl LieGroup for Pose2 {
    const DIM: usize = 3;
    fn identity() -> Self {
        Pose2::IDENTITY
    }
    fn compose(&self, other: &Self) -> Self {
        Pose2::compose(self, other)
    }
    fn inverse(&self) -> Self {
        Pose2::inverse(self)
    }
    fn between(&self, other: &Self) -> Self {
        Pose2::between(self, other)
    }
    fn retract(&self, delta: &[f64]) -> Self {
        assert_eq!(delta.len(), 3, "Pose2::retract: delta must have length 3");
        self.retract_vec(&Vector3::new(delta[0], delta[1], delta[2]))
    }
    fn local(&self, other: &Self) -> Vec<f64> {
        self.local_vec(other).as_slice().to_vec()
    }
}
