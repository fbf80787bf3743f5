//! SO(3): 3D rotations, stored as an orthonormal `Matrix3`.
//!
//! Tangent `w = (wx, wy, wz)`, perturbations on the right: `R · Exp(w)`.
//!
//! * Rodrigues: `Exp(w) = I + (sin θ/θ) W + ((1 − cos θ)/θ²) W²`, `θ = |w|`, `W = [w]×`.
//! * `Log(R)` is computed via the unit quaternion (Shepperd's method), which is robust both near
//!   the identity and near `θ = π`: `w = 2 atan2(|q_v|, q_w) q_v / |q_v|`.
//! * Right Jacobian: `J_r(w) = I − ((1 − cos θ)/θ²) W + ((θ − sin θ)/θ³) W²`,
//!   inverse `J_r⁻¹(w) = I + W/2 + (1/θ² − cot(θ/2)/(2θ)) W²`.
//!   (`J_l(w) = J_r(−w)`.)
//!
//! Jacobians (adjoint `Ad(R) = R`):
//! * `compose(a, b)`: `J_a = R_bᵀ`, `J_b = I`
//! * `inverse(a)`: `J = −R_a`
//! * `between(a, b) = aᵀ b`: `J_a = −(aᵀ b)ᵀ`, `J_b = I`
//! * `rotate(p) = R p`: `J_R = −R [p]×`, `J_p = R`
//! * `unrotate(p) = q = Rᵀ p`: `J_R = [q]×`, `J_p = Rᵀ`
//!
//! Compositions re-orthonormalize with a cheap Gram–Schmidt step, so orthonormality is kept to
//! machine precision under arbitrarily long chains of compositions.

use super::{skew, LieGroup};
use nalgebra::{Matrix3, Vector3};

/// A 3D rotation, stored as an orthonormal 3×3 matrix (determinant +1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rot3 {
    m: Matrix3<f64>,
}

impl Default for Rot3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// Gram–Schmidt on the columns: c0 normalized, c1 orthogonalized & normalized, c2 = c0 × c1.
#[inline]
fn gram_schmidt(m: &Matrix3<f64>) -> Matrix3<f64> {
    let c0 = m.column(0).into_owned();
    let c0 = c0 / c0.norm();
    let c1 = m.column(1).into_owned();
    let c1 = c1 - c0 * c0.dot(&c1);
    let c1 = c1 / c1.norm();
    let c2 = c0.cross(&c1);
    Matrix3::from_columns(&[c0, c1, c2])
}

/// Coefficients `(sin θ/θ, (1−cos θ)/θ², (θ − sin θ)/θ³)` for θ² = `t2`, robust near 0.
#[inline]
fn rodrigues_coeffs(t2: f64) -> (f64, f64, f64) {
    if t2 < 0.0625 {
        // θ < 0.25: Taylor series
        let a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)));
        let b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0 * (1.0 - t2 / 90.0)));
        let c = 1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0 * (1.0 - t2 / 110.0)));
        (a, b, c)
    } else {
        let t = t2.sqrt();
        let (s, _) = t.sin_cos();
        let h = (0.5 * t).sin();
        (s / t, 2.0 * h * h / t2, (t - s) / (t2 * t))
    }
}

/// `1/θ² − cot(θ/2)/(2θ)`, robust near 0 (θ² = `t2`).
#[inline]
pub(crate) fn jr_inv_coeff(t2: f64) -> f64 {
    if t2 < 0.04 {
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 * t2 * t2 / 1209600.0
    } else {
        let t = t2.sqrt();
        let (sh, ch) = (0.5 * t).sin_cos();
        1.0 / t2 - ch / (2.0 * t * sh)
    }
}

impl Rot3 {
    /// The identity rotation.
    pub const IDENTITY: Rot3 = Rot3 {
        m: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
    };

    /// The rotation matrix.
    #[inline]
    pub fn matrix(&self) -> Matrix3<f64> {
        self.m
    }

    /// Builds a rotation from an approximately orthonormal matrix by projecting it onto SO(3)
    /// (polar decomposition via Newton iteration, falling back to Gram–Schmidt on the columns if
    /// the matrix is singular or the result would be a reflection).
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // deliberate: NaN-safe comparisons
    pub fn from_matrix(m: Matrix3<f64>) -> Rot3 {
        let mut x = m;
        for _ in 0..30 {
            let Some(inv) = x.try_inverse() else {
                return Rot3 { m: gram_schmidt(&m) };
            };
            let nx = 0.5 * (x + inv.transpose());
            let diff = (nx - x).abs().max();
            x = nx;
            if !(diff > 1e-15) {
                break;
            }
        }
        if !(x.determinant() > 0.0) {
            return Rot3 { m: gram_schmidt(&m) };
        }
        Rot3 { m: gram_schmidt(&x) }
    }

    /// Wraps a matrix that the caller guarantees to be a rotation (no check, no projection).
    #[inline]
    pub fn from_matrix_unchecked(m: Matrix3<f64>) -> Rot3 {
        Rot3 { m }
    }

    /// Elementary rotation about x.
    #[inline]
    pub fn rx(a: f64) -> Rot3 {
        let (s, c) = a.sin_cos();
        Rot3 { m: Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c) }
    }

    /// Elementary rotation about y.
    #[inline]
    pub fn ry(a: f64) -> Rot3 {
        let (s, c) = a.sin_cos();
        Rot3 { m: Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c) }
    }

    /// Elementary rotation about z.
    #[inline]
    pub fn rz(a: f64) -> Rot3 {
        let (s, c) = a.sin_cos();
        Rot3 { m: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0) }
    }

    /// `Rz(yaw) · Ry(pitch) · Rx(roll)`.
    pub fn from_ypr(yaw: f64, pitch: f64, roll: f64) -> Rot3 {
        let (sy, cy) = yaw.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sr, cr) = roll.sin_cos();
        Rot3 {
            m: Matrix3::new(
                cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
                sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
                -sp, cp * sr, cp * cr,
            ),
        }
    }

    /// Inverse of [`from_ypr`](Self::from_ypr): `(yaw, pitch, roll)` with pitch in `[-π/2, π/2]`.
    /// At gimbal lock (pitch = ±π/2) the split between yaw and roll is arbitrary.
    pub fn ypr(&self) -> (f64, f64, f64) {
        let m = &self.m;
        let pitch = (-m[(2, 0)]).atan2(m[(0, 0)].hypot(m[(1, 0)]));
        let yaw = m[(1, 0)].atan2(m[(0, 0)]);
        let roll = m[(2, 1)].atan2(m[(2, 2)]);
        (yaw, pitch, roll)
    }

    /// Rotation from a quaternion `(qx, qy, qz, qw)` (Hamilton convention, normalized here).
    /// Returns `None` if the norm is zero or non-finite.
    pub fn from_quaternion(qx: f64, qy: f64, qz: f64, qw: f64) -> Option<Rot3> {
        let s = qx.abs().max(qy.abs()).max(qz.abs()).max(qw.abs());
        if !(s.is_finite() && s > 0.0 && (qx + qy + qz + qw).is_finite()) {
            return None;
        }
        let (x, y, z, w) = (qx / s, qy / s, qz / s, qw / s);
        let n = (x * x + y * y + z * z + w * w).sqrt();
        let (x, y, z, w) = (x / n, y / n, z / n, w / n);
        Some(Rot3 {
            m: Matrix3::new(
                1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w),
                2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w),
                2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y),
            ),
        })
    }

    /// Unit quaternion `[qx, qy, qz, qw]` with `qw ≥ 0` (Shepperd's method).
    pub fn quaternion(&self) -> [f64; 4] {
        let m = &self.m;
        let (m00, m11, m22) = (m[(0, 0)], m[(1, 1)], m[(2, 2)]);
        let tr = m00 + m11 + m22;
        let (mut x, mut y, mut z, mut w);
        if tr > 0.0 {
            let s = 2.0 * (1.0 + tr).sqrt();
            w = 0.25 * s;
            x = (m[(2, 1)] - m[(1, 2)]) / s;
            y = (m[(0, 2)] - m[(2, 0)]) / s;
            z = (m[(1, 0)] - m[(0, 1)]) / s;
        } else if m00 > m11 && m00 > m22 {
            let s = 2.0 * (1.0 + m00 - m11 - m22).sqrt();
            w = (m[(2, 1)] - m[(1, 2)]) / s;
            x = 0.25 * s;
            y = (m[(0, 1)] + m[(1, 0)]) / s;
            z = (m[(0, 2)] + m[(2, 0)]) / s;
        } else if m11 > m22 {
            let s = 2.0 * (1.0 + m11 - m00 - m22).sqrt();
            w = (m[(0, 2)] - m[(2, 0)]) / s;
            x = (m[(0, 1)] + m[(1, 0)]) / s;
            y = 0.25 * s;
            z = (m[(1, 2)] + m[(2, 1)]) / s;
        } else {
            let s = 2.0 * (1.0 + m22 - m00 - m11).sqrt();
            w = (m[(1, 0)] - m[(0, 1)]) / s;
            x = (m[(0, 2)] + m[(2, 0)]) / s;
            y = (m[(1, 2)] + m[(2, 1)]) / s;
            z = 0.25 * s;
        }
        if w < 0.0 {
            x = -x;
            y = -y;
            z = -z;
            w = -w;
        }
        let n = (x * x + y * y + z * z + w * w).sqrt();
        [x / n, y / n, z / n, w / n]
    }

    /// Composition `self · other`, re-orthonormalized.
    #[inline]
    pub fn compose(&self, other: &Rot3) -> Rot3 {
        Rot3 { m: gram_schmidt(&(self.m * other.m)) }
    }

    /// Inverse (transpose).
    #[inline]
    pub fn inverse(&self) -> Rot3 {
        Rot3 { m: self.m.transpose() }
    }

    /// `self⁻¹ · other = Rᵀ R_o`, re-orthonormalized.
    #[inline]
    pub fn between(&self, other: &Rot3) -> Rot3 {
        Rot3 { m: gram_schmidt(&(self.m.tr_mul(&other.m))) }
    }

    /// Composition with Jacobians `(a·b, J_a = R_bᵀ, J_b = I)`.
    #[inline]
    pub fn compose_jacobians(&self, other: &Rot3) -> (Rot3, Matrix3<f64>, Matrix3<f64>) {
        (self.compose(other), other.m.transpose(), Matrix3::identity())
    }

    /// Inverse with Jacobian `J = −R`.
    #[inline]
    pub fn inverse_jacobian(&self) -> (Rot3, Matrix3<f64>) {
        (self.inverse(), -self.m)
    }

    /// `between` with Jacobians `(d = aᵀb, J_a = −dᵀ, J_b = I)`.
    #[inline]
    pub fn between_jacobians(&self, other: &Rot3) -> (Rot3, Matrix3<f64>, Matrix3<f64>) {
        let d = self.between(other);
        (d, -d.m.transpose(), Matrix3::identity())
    }

    /// Rotates a vector: `R p`.
    #[inline]
    pub fn rotate(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.m * p
    }

    /// `R p` with Jacobians `(R p, J_R = −R [p]×, J_p = R)`.
    #[inline]
    pub fn rotate_jacobians(&self, p: &Vector3<f64>) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        (self.m * p, -self.m * skew(p), self.m)
    }

    /// Un-rotates a vector: `Rᵀ p`.
    #[inline]
    pub fn unrotate(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.m.tr_mul(p)
    }

    /// `Rᵀ p` with Jacobians `(q = Rᵀ p, J_R = [q]×, J_p = Rᵀ)`.
    #[inline]
    pub fn unrotate_jacobians(
        &self,
        p: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let q = self.m.tr_mul(p);
        (q, skew(&q), self.m.transpose())
    }

    /// Exponential map (Rodrigues), robust near zero.
    #[inline]
    pub fn exp(w: &Vector3<f64>) -> Rot3 {
        let t2 = w.norm_squared();
        let (a, b, _) = rodrigues_coeffs(t2);
        let wm = skew(w);
        Rot3 { m: Matrix3::identity() + wm * a + wm * wm * b }
    }

    /// Logarithm map, returning `w` with `|w| ∈ [0, π]`; robust near 0 and near π.
    #[inline]
    pub fn log(&self) -> Vector3<f64> {
        let [x, y, z, w] = self.quaternion();
        let v = Vector3::new(x, y, z);
        let n = v.norm();
        if n < 1e-10 {
            // θ ≈ 2 n / w, with relative error O(n²)
            v * (2.0 / w)
        } else {
            v * (2.0 * n.atan2(w) / n)
        }
    }

    /// Right Jacobian of the SO(3) exponential: `Exp(w + δ) ≈ Exp(w) · Exp(J_r(w) δ)`.
    #[inline]
    pub fn right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
        let t2 = w.norm_squared();
        let (_, b, c) = rodrigues_coeffs(t2);
        let wm = skew(w);
        Matrix3::identity() - wm * b + wm * wm * c
    }

    /// Left Jacobian `J_l(w) = J_r(−w)` (also the `V` matrix of the SE(3) exponential).
    #[inline]
    pub fn left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
        Self::right_jacobian(&(-w))
    }

    /// Inverse of the right Jacobian: `Log(R · Exp(δ)) ≈ Log(R) + J_r⁻¹(Log R) δ`.
    /// Singular at `|w| = 2π`.
    #[inline]
    pub fn right_jacobian_inverse(w: &Vector3<f64>) -> Matrix3<f64> {
        let t2 = w.norm_squared();
        let wm = skew(w);
        Matrix3::identity() + wm * 0.5 + wm * wm * jr_inv_coeff(t2)
    }

    /// Inverse of the left Jacobian, `J_l⁻¹(w) = J_r⁻¹(−w)`.
    #[inline]
    pub fn left_jacobian_inverse(w: &Vector3<f64>) -> Matrix3<f64> {
        Self::right_jacobian_inverse(&(-w))
    }

    /// Chart retraction `R · Exp(w)` (typed [`LieGroup::retract`]).
    #[inline]
    pub fn retract_vec(&self, w: &Vector3<f64>) -> Rot3 {
        self.compose(&Rot3::exp(w))
    }

    /// Chart coordinates `Log(Rᵀ R_o)` (typed [`LieGroup::local`]).
    #[inline]
    pub fn local_vec(&self, other: &Rot3) -> Vector3<f64> {
        Rot3 { m: self.m.tr_mul(&other.m) }.log()
    }
}

impl LieGroup for Rot3 {
    const DIM: usize = 3;
    fn identity() -> Self {
        Rot3::IDENTITY
    }
    fn compose(&self, other: &Self) -> Self {
        Rot3::compose(self, other)
    }
    fn inverse(&self) -> Self {
        Rot3::inverse(self)
    }
    fn between(&self, other: &Self) -> Self {
        Rot3::between(self, other)
    }
    fn retract(&self, delta: &[f64]) -> Self {
        assert_eq!(delta.len(), 3, "Rot3::retract: delta must have length 3");
        self.retract_vec(&Vector3::new(delta[0], delta[1], delta[2]))
    }
    fn local(&self, other: &Self) -> Vec<f64> {
        self.local_vec(other).as_slice().to_vec()
    }
}
