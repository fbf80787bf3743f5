//! The squared Mahalanobis distance of an innovation (paper eq. 12), and a lower bound of it that
//! needs no cross covariance.
//!
//! For a measurement z = h(x, l) + v, v ~ N(0, Γ), the innovation e = h(x, l) − z has covariance
//! Ξ = J Σ Jᵀ + Γ (eq. 12) with J = [J_x, J_l] and Σ the joint marginal of (x, l) (eq. 13), and
//! d² = eᵀ Ξ⁻¹ e. The cross block Σ_lx needs the pose's block column (eqs. 14-17) at the
//! landmark's row. Without it, d² is bounded from below: for a positive semidefinite
//! Σ = [Σ_xx Σ_xl; Σ_lx Σ_ll], 2 diag(Σ_xx, Σ_ll) − Σ = [Σ_xx −Σ_xl; −Σ_lx Σ_ll] is positive
//! semidefinite too (congruent to Σ through diag(I, −I)), so Ξ ⪯ Ξ_b = 2 (J_x Σ_xx J_xᵀ +
//! J_l Σ_ll J_lᵀ) + Γ and d² ≥ eᵀ Ξ_b⁻¹ e. With the conservative Σ_ll of eq. 18 (which bounds
//! the exact one, so the joint stays positive semidefinite) the bound still holds. A landmark
//! whose bound is beyond a gate is beyond it for certain, and its cross block is never needed.

use crate::error::{Error, Result};
use crate::factors::Factor;
use crate::values::Variable;
use nalgebra::{DMatrix, DVector};

/// The squared distance of the innovation e = h(x, l) − z of measurement `m` at pose `x` and
/// landmark `l`: whitened by Γ alone (NN: no marginals given), or by Ξ = J Σ Jᵀ + Γ (eq. 12) with
/// the pose marginal Σ_xx and `joint` = (Σ_ll, Σ_lx).
pub fn distance(
    m: &dyn Factor,
    x: &Variable,
    l: &Variable,
    pose_covariance: Option<&DMatrix<f64>>,
    joint: Option<&(DMatrix<f64>, DMatrix<f64>)>,
    covariance_scale: f64,
) -> Result<f64> {
    let noise = m.noise();
    if pose_covariance.is_none() || joint.is_none() {
        // NN: no Jacobians needed
        let mut e = m.error(&[x, l], None)?;
        noise.whiten_in_place(&mut e);
        return Ok(e.iter().map(|v| v * v).sum());
    }
    let rows = m.dim();
    let (dx, dl) = (x.dim(), l.dim());
    let mut jacobians = vec![vec![0.0; rows * dx], vec![0.0; rows * dl]];
    let e = m.error(&[x, l], Some(&mut jacobians))?;
    match (pose_covariance, joint) {
        (Some(sxx), Some((sll, slx))) => {
            let jx = DMatrix::from_row_slice(rows, dx, &jacobians[0]);
            let jl = DMatrix::from_row_slice(rows, dl, &jacobians[1]);
            let own = (&jx * sxx * jx.transpose() + &jl * sll * jl.transpose()) * covariance_scale + noise.covariance();
            let cross = &jl * slx * jx.transpose() * covariance_scale;
            let xi = &own + &cross + cross.transpose();
            let e = DVector::from_vec(e);
            // A conservative Σ_ll with exact cross blocks keeps the joint positive definite while
            // Σ_ll bounds the exact marginal; should rounding break that, the cross blocks are
            // dropped (block-diagonal joint, positive definite by construction).
            let chol = nalgebra::Cholesky::new(xi).or_else(|| nalgebra::Cholesky::new(own)).ok_or_else(|| {
                Error::Numerical("association: the innovation covariance Ξ is not positive definite".into())
            })?;
            Ok(e.dot(&chol.solve(&e)))
        }
        _ => {
            let mut e = e;
            noise.whiten_in_place(&mut e);
            Ok(e.iter().map(|v| v * v).sum())
        }
    }
}

/// A lower bound of [`distance`] from the marginals Σ_xx and Σ_ll alone (see the module docs):
/// eᵀ Ξ_b⁻¹ e with Ξ_b = 2 s (J_x Σ_xx J_xᵀ + J_l Σ_ll J_lᵀ) + Γ, s the covariance scale.
/// Evaluated whitened, e' = S e and J' = S J with Γ⁻¹ = SᵀS: e'ᵀ (2 s J' Σ J'ᵀ + I)⁻¹ e', on the
/// stack (it runs for every measurement and candidate of a frame).
pub fn distance_lower_bound(
    m: &dyn Factor,
    x: &Variable,
    l: &Variable,
    pose_covariance: &DMatrix<f64>,
    landmark_covariance: &DMatrix<f64>,
    covariance_scale: f64,
) -> Result<f64> {
    let mut jacobians = [Vec::new(), Vec::new()];
    lower_bound_with(m, x, l, pose_covariance, landmark_covariance, covariance_scale, &mut jacobians)
}

/// [`distance_lower_bound`] with the Jacobians' buffers given (reused over a frame's candidates).
pub(crate) fn lower_bound_with(
    m: &dyn Factor,
    x: &Variable,
    l: &Variable,
    pose_covariance: &DMatrix<f64>,
    landmark_covariance: &DMatrix<f64>,
    covariance_scale: f64,
    jacobians: &mut [Vec<f64>; 2],
) -> Result<f64> {
    const MAX: usize = 6;
    let rows = m.dim();
    let (dx, dl) = (x.dim(), l.dim());
    if rows > MAX || dx > MAX || dl > MAX {
        return Err(Error::InvalidInput(format!("association: a {} measurement of dimension {rows} on variables of dimensions {dx}, {dl} (at most {MAX} each)", m.name())));
    }
    jacobians[0].resize(rows * dx, 0.0);
    jacobians[1].resize(rows * dl, 0.0);
    let mut e = m.error(&[x, l], Some(&mut jacobians[..]))?;
    let noise = m.noise();
    noise.whiten_in_place(&mut e);
    // xi = I + 2 s Σ_blocks J' Σ J'ᵀ, row-major rows x rows
    let mut xi = [0.0; MAX * MAX];
    for i in 0..rows {
        xi[i * rows + i] = 1.0;
    }
    let mut column = [0.0; MAX];
    for (jac, cov, d) in [(&jacobians[0], pose_covariance, dx), (&jacobians[1], landmark_covariance, dl)] {
        // J' = S J, one column at a time
        let mut jw = [0.0; MAX * MAX];
        for c in 0..d {
            for r in 0..rows {
                column[r] = jac[r * d + c];
            }
            noise.whiten_in_place(&mut column[..rows]);
            for r in 0..rows {
                jw[r * d + c] = column[r];
            }
        }
        // T = J' Σ (rows x d), then xi += 2 s T J'ᵀ (Σ column-major, as nalgebra stores it)
        let sigma = cov.as_slice();
        if sigma.len() != d * d {
            return Err(Error::InvalidInput(format!("association: a {}x{} covariance for a variable of dimension {d}", cov.nrows(), cov.ncols())));
        }
        let mut t = [0.0; MAX * MAX];
        for r in 0..rows {
            let jr = &jw[r * d..(r + 1) * d];
            for c in 0..d {
                let col = &sigma[c * d..(c + 1) * d];
                t[r * d + c] = jr.iter().zip(col).map(|(a, b)| a * b).sum();
            }
        }
        for a in 0..rows {
            let ta = &t[a * d..(a + 1) * d];
            for b in 0..rows {
                let jb = &jw[b * d..(b + 1) * d];
                xi[a * rows + b] += 2.0 * covariance_scale * ta.iter().zip(jb).map(|(x, y)| x * y).sum::<f64>();
            }
        }
    }
    // Cholesky of xi and eᵀ xi⁻¹ e = |L⁻¹ e|²
    let mut lo = [0.0; MAX * MAX];
    for i in 0..rows {
        for j in 0..=i {
            let mut sum = xi[i * rows + j];
            for k in 0..j {
                sum -= lo[i * rows + k] * lo[j * rows + k];
            }
            if i == j {
                if !(sum > 0.0) {
                    return Err(Error::Numerical("association: the bounding covariance Ξ_b is not positive definite".into()));
                }
                lo[i * rows + i] = sum.sqrt();
            } else {
                lo[i * rows + j] = sum / lo[j * rows + j];
            }
        }
    }
    let mut y = [0.0; MAX];
    let mut d2 = 0.0;
    for i in 0..rows {
        let sum = e[i] - (0..i).map(|k| lo[i * rows + k] * y[k]).sum::<f64>();
        y[i] = sum / lo[i * rows + i];
        d2 += y[i] * y[i];
    }
    Ok(d2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{PosePoint2, RangeBearing2};
    use crate::geometry::{Point2, Pose2};
    use crate::key::Key;
    use crate::noise::Gaussian;
    use crate::testing::Rng;

    /// A random positive definite joint Σ of (pose, point): (Σ_xx, Σ_ll, Σ_lx).
    fn random_joint(rng: &mut Rng) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let a = DMatrix::from_fn(5, 5, |_, _| rng.normal() * 0.5);
        let s = &a * a.transpose() + DMatrix::identity(5, 5) * 1e-3;
        (s.view((0, 0), (3, 3)).into_owned(), s.view((3, 3), (2, 2)).into_owned(), s.view((3, 0), (2, 3)).into_owned())
    }

    #[test]
    fn the_lower_bound_never_exceeds_the_distance() {
        let mut rng = Rng::new(11);
        let noise = Gaussian::from_sigmas(&[0.3, 0.2]).unwrap();
        let (mut tight, mut count) = (0usize, 0usize);
        for case in 0..400 {
            let x: Variable = Pose2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0), rng.uniform(-3.0, 3.0)).into();
            let l: Variable = Point2::new(rng.uniform(-9.0, 9.0), rng.uniform(-9.0, 9.0)).into();
            let m: Box<dyn Factor> = if case % 2 == 0 {
                Box::new(PosePoint2::new(Key::pose(0), Key::landmark(1), Point2::new(rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0)), noise.clone()).unwrap())
            } else {
                Box::new(RangeBearing2::new(Key::pose(0), Key::landmark(1), rng.uniform(-3.0, 3.0), rng.uniform(1.0, 8.0), noise.clone()).unwrap())
            };
            let (sxx, sll, slx) = random_joint(&mut rng);
            // the exact Σ_ll, and a conservative one above it (eq. 18 bounds the exact marginal)
            let conservative = &sll + DMatrix::identity(2, 2) * rng.uniform(0.0, 1.0);
            for own in [sll, conservative] {
                let scale = rng.uniform(0.5, 4.0);
                let d2 = distance(m.as_ref(), &x, &l, Some(&sxx), Some(&(own.clone(), slx.clone())), scale).unwrap();
                let lb = distance_lower_bound(m.as_ref(), &x, &l, &sxx, &own, scale).unwrap();
                // the same bound with nalgebra, unwhitened
                let rows = m.dim();
                let mut jac = vec![vec![0.0; rows * 3], vec![0.0; rows * 2]];
                let e = DVector::from_vec(m.error(&[&x, &l], Some(&mut jac)).unwrap());
                let (jx, jl) = (DMatrix::from_row_slice(rows, 3, &jac[0]), DMatrix::from_row_slice(rows, 2, &jac[1]));
                let xi_b = (&jx * &sxx * jx.transpose() + &jl * &own * jl.transpose()) * (2.0 * scale) + m.noise().covariance();
                let reference = e.dot(&xi_b.cholesky().unwrap().solve(&e));
                assert!((lb - reference).abs() <= 1e-9 * reference.max(1.0), "case {case}: bound {lb} vs {reference}");
                assert!(lb <= d2 * (1.0 + 1e-12) + 1e-12, "case {case}: bound {lb} above d² {d2}");
                tight += (lb > 0.25 * d2) as usize;
                count += 1;
            }
        }
        // a bound that is useful as a pre-gate (not a trivial 0)
        assert!(tight > count / 2, "{tight} of {count} within a factor of 4");
    }
}
