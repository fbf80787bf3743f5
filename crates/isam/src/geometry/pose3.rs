//! SE(3): 3D poses `T = (R, t)`, acting on points as `p ↦ R p + t`.
//!
//! Tangent order `(vx, vy, vz, wx, wy, wz)` — **translation first, then rotation** —
//! perturbations on the right.
//!
//! **Chart** (used by the solver): `retract(v, w) = (R · Exp(w), t + R v)`,
//! `local(o) = (Rᵀ (t_o − t), Log(Rᵀ R_o))`. To first order this is `T · Exp(ξ)`.
//!
//! **Adjoint** (order `(v, w)`): `Ad(T) = [[R, [t]× R], [0, R]]`.
//!
//! Jacobians:
//! * `compose(a, b)`: `J_a = Ad(b⁻¹)`, `J_b = I`
//! * `inverse(a)`: `J = −Ad(a)`
//! * `between(a, b) = d`: `J_a = −Ad(d⁻¹)`, `J_b = I`
//! * `transform_from(p) = R p + t`: `J_T = [R, −R [p]×]`, `J_p = R`
//! * `transform_to(p) = q = Rᵀ (p − t)`: `J_T = [−I, [q]×]`, `J_p = Rᵀ`
//!
//! **True exponential**: `Exp(v, w) = (Exp_SO3(w), J_l(w) v)`; `Log` inverts it with
//! `v = J_l(w)⁻¹ t`. Right Jacobian (Barfoot, *State Estimation for Robotics*, §7.1.5, with
//! `J_r(ξ) = J_l(−ξ)`): `J_r(v, w) = [[J_r(w), Q(−v, −w)], [0, J_r(w)]]` with
//! `Q(ρ, φ) = ½P + c₁(ΦP + PΦ + ΦPΦ) + c₂(ΦΦP + PΦΦ − 3ΦPΦ) + c₃(ΦPΦΦ + ΦΦPΦ)`,
//! `P = [ρ]×`, `Φ = [φ]×`, `c₁ = (θ − sin θ)/θ³`, `c₂ = (θ² + 2cos θ − 2)/(2θ⁴)`,
//! `c₃ = (2θ − 3 sin θ + θ cos θ)/(2θ⁵)`.

use super::{rot3::Rot3, skew, LieGroup, Point3};
use nalgebra::{Matrix3, Matrix3x6, Matrix4, Matrix6, Vector3, Vector6};

/// A 3D pose (rigid transform) `T = (R, t)`, mapping body coordinates to world coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose3 {
    /// Orientation `R`.
    pub rotation: Rot3,
    /// Position `t`.
    pub translation: Point3,
}

#[inline]
fn block6(a: &Matrix3<f64>, b: &Matrix3<f64>, c: &Matrix3<f64>, d: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(c);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
    m
}

#[inline]
fn split(xi: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(xi[0], xi[1], xi[2]),
        Vector3::new(xi[3], xi[4], xi[5]),
    )
}

/// Barfoot's `Q(ρ, φ)` (the off-diagonal block of the SE(3) left Jacobian).
fn q_left(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let (c1, c2, c3) = if t2 < 0.0625 {
        (
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2 * t2 * t2 / 362880.0,
            1.0 / 24.0 - t2 / 720.0 + t2 * t2 / 40320.0 - t2 * t2 * t2 / 3628800.0,
            1.0 / 120.0 - t2 / 2520.0 + t2 * t2 / 120960.0 - t2 * t2 * t2 / 9979200.0,
        )
    } else {
        let t = t2.sqrt();
        let (s, c) = t.sin_cos();
        (
            (t - s) / (t2 * t),
            (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2),
            (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t),
        )
    };
    let p = skew(rho);
    let f = skew(phi);
    let fp = f * p;
    let pf = p * f;
    let fpf = fp * f;
    let ff = f * f;
    p * 0.5
        + (fp + pf + fpf) * c1
        + (ff * p + pf * f - fpf * 3.0) * c2
        + (fpf * f + f * fpf) * c3
}

impl Pose3 {
    /// The identity pose.
    pub const IDENTITY: Pose3 = Pose3 {
        rotation: Rot3::IDENTITY,
        translation: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Pose from rotation and translation.
    #[inline]
    pub fn new(rotation: Rot3, translation: Point3) -> Self {
        Pose3 { rotation, translation }
    }

    /// The 4×4 homogeneous matrix `[[R, t], [0, 1]]`.
    pub fn matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// Adjoint map for the tangent order `(v, w)`: `[[R, [t]× R], [0, R]]`.
    #[inline]
    pub fn adjoint(&self) -> Matrix6<f64> {
        let r = self.rotation.matrix();
        block6(&r, &(skew(&self.translation) * r), &Matrix3::zeros(), &r)
    }

    /// Composition `self · other = (R_a R_b, t_a + R_a t_b)`.
    #[inline]
    pub fn compose(&self, other: &Pose3) -> Pose3 {
        Pose3 {
            rotation: self.rotation.compose(&other.rotation),
            translation: self.translation + self.rotation.rotate(&other.translation),
        }
    }

    /// Inverse `(Rᵀ, −Rᵀ t)`.
    #[inline]
    pub fn inverse(&self) -> Pose3 {
        Pose3 {
            rotation: self.rotation.inverse(),
            translation: -self.rotation.unrotate(&self.translation),
        }
    }

    /// `self⁻¹ · other = (R_aᵀ R_b, R_aᵀ (t_b − t_a))`.
    #[inline]
    pub fn between(&self, other: &Pose3) -> Pose3 {
        Pose3 {
            rotation: self.rotation.between(&other.rotation),
            translation: self.rotation.unrotate(&(other.translation - self.translation)),
        }
    }

    /// Composition with Jacobians `(a·b, J_a = Ad(b⁻¹), J_b = I)`.
    #[inline]
    pub fn compose_jacobians(&self, other: &Pose3) -> (Pose3, Matrix6<f64>, Matrix6<f64>) {
        (self.compose(other), other.inverse().adjoint(), Matrix6::identity())
    }

    /// Inverse with Jacobian `J = −Ad(a)`.
    #[inline]
    pub fn inverse_jacobian(&self) -> (Pose3, Matrix6<f64>) {
        (self.inverse(), -self.adjoint())
    }

    /// `between` with Jacobians `(d = a⁻¹b, J_a = −Ad(d⁻¹), J_b = I)`.
    #[inline]
    pub fn between_jacobians(&self, other: &Pose3) -> (Pose3, Matrix6<f64>, Matrix6<f64>) {
        let d = self.between(other);
        (d, -d.inverse().adjoint(), Matrix6::identity())
    }

    /// Transforms a body-frame point to the world frame: `R p + t`.
    #[inline]
    pub fn transform_from(&self, p: &Point3) -> Point3 {
        self.rotation.rotate(p) + self.translation
    }

    /// [`transform_from`](Self::transform_from) with Jacobians
    /// `(R p + t, J_T = [R, −R [p]×] (3×6), J_p = R)`.
    #[inline]
    pub fn transform_from_jacobians(&self, p: &Point3) -> (Point3, Matrix3x6<f64>, Matrix3<f64>) {
        let r = self.rotation.matrix();
        let mut jt = Matrix3x6::zeros();
        jt.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        jt.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-r * skew(p)));
        (r * p + self.translation, jt, r)
    }

    /// Transforms a world point into the body frame: `Rᵀ (p − t)`.
    #[inline]
    pub fn transform_to(&self, p: &Point3) -> Point3 {
        self.rotation.unrotate(&(p - self.translation))
    }

    /// [`transform_to`](Self::transform_to) with Jacobians
    /// `(q, J_T = [−I, [q]×] (3×6), J_p = Rᵀ)`.
    #[inline]
    pub fn transform_to_jacobians(&self, p: &Point3) -> (Point3, Matrix3x6<f64>, Matrix3<f64>) {
        let q = self.transform_to(p);
        let mut jt = Matrix3x6::zeros();
        jt.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-Matrix3::identity()));
        jt.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&q));
        (q, jt, self.rotation.matrix().transpose())
    }

    /// Chart retraction `(R · Exp(w), t + R v)` for `d = (v, w)` (typed [`LieGroup::retract`]).
    #[inline]
    pub fn retract_vec(&self, d: &Vector6<f64>) -> Pose3 {
        let (v, w) = split(d);
        Pose3 {
            rotation: self.rotation.retract_vec(&w),
            translation: self.translation + self.rotation.rotate(&v),
        }
    }

    /// Chart coordinates `(Rᵀ (t_o − t), Log(Rᵀ R_o))` (typed [`LieGroup::local`]).
    #[inline]
    pub fn local_vec(&self, other: &Pose3) -> Vector6<f64> {
        let v = self.rotation.unrotate(&(other.translation - self.translation));
        let w = self.rotation.local_vec(&other.rotation);
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    /// True SE(3) exponential of `xi = (v, w)`: `(Exp(w), J_l(w) v)`.
    #[inline]
    pub fn exp(xi: &Vector6<f64>) -> Pose3 {
        let (v, w) = split(xi);
        Pose3 {
            rotation: Rot3::exp(&w),
            translation: Rot3::left_jacobian(&w) * v,
        }
    }

    /// True SE(3) logarithm, `(J_l(w)⁻¹ t, w)` with `w = Log(R)`.
    #[inline]
    pub fn log(&self) -> Vector6<f64> {
        let w = self.rotation.log();
        let v = Rot3::left_jacobian_inverse(&w) * self.translation;
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    /// Right Jacobian of the SE(3) exponential (order `(v, w)`):
    /// `Exp(ξ + δ) ≈ Exp(ξ) · Exp(J_r(ξ) δ)`.
    pub fn exp_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (v, w) = split(xi);
        let jr = Rot3::right_jacobian(&w);
        let q = q_left(&(-v), &(-w));
        block6(&jr, &q, &Matrix3::zeros(), &jr)
    }

    /// Inverse of the right Jacobian, `J_r(ξ)⁻¹ = [[J⁻¹, −J⁻¹ Q J⁻¹], [0, J⁻¹]]`.
    pub fn exp_jacobian_inverse(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (v, w) = split(xi);
        let jri = Rot3::right_jacobian_inverse(&w);
        let q = q_left(&(-v), &(-w));
        block6(&jri, &(-jri * q * jri), &Matrix3::zeros(), &jri)
    }

    /// Jacobian of the logarithm at `self` w.r.t. a right perturbation:
    /// `Log(T · Exp(δ)) ≈ Log(T) + J_r(Log T)⁻¹ δ`.
    pub fn log_jacobian(&self) -> Matrix6<f64> {
        Self::exp_jacobian_inverse(&self.log())
    }
}

impl LieGroup for Pose3 {
    const DIM: usize = 6;
    fn identity() -> Self {
        Pose3::IDENTITY
    }
    fn compose(&self, other: &Self) -> Self {
        Pose3::compose(self, other)
    }
    fn inverse(&self) -> Self {
        Pose3::inverse(self)
    }
    fn between(&self, other: &Self) -> Self {
        Pose3::between(self, other)
    }
    fn retract(&self, delta: &[f64]) -> Self {
        assert_eq!(delta.len(), 6, "Pose3::retract: delta must have length 6");
        self.retract_vec(&Vector6::from_column_slice(delta))
    }
    fn local(&self, other: &Self) -> Vec<f64> {
        self.local_vec(other).as_slice().to_vec()
    }
}
