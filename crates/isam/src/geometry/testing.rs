//! Numerical-differentiation helpers for checking analytic Jacobians.
//!
//! Jacobians are computed by central differences **in the solver chart**:
//! column `i` of `J` is `(y₀.local(f(x.retract(+h eᵢ))) − y₀.local(f(x.retract(−h eᵢ)))) / 2h`
//! with `y₀ = f(x)` and `h = 1e-6`, which matches the right-perturbation convention of the
//! analytic Jacobians in [`crate::geometry`]. These work for any [`LieGroup`], including
//! user-defined ones.

use super::LieGroup;
use nalgebra::{DMatrix, DVector};

/// Step used by the central differences.
pub const STEP: f64 = 1e-6;

fn unit(n: usize, i: usize, h: f64) -> Vec<f64> {
    let mut d = vec![0.0; n];
    d[i] = h;
    d
}

/// Numerical Jacobian (`Y::DIM × X::DIM`) of a group-valued function `f` at `x`,
/// by central differences in the chart (`retract` on the input, `local` on the output).
pub fn numerical_jacobian<X: LieGroup, Y: LieGroup>(f: impl Fn(&X) -> Y, x: &X) -> DMatrix<f64> {
    let y0 = f(x);
    let mut j = DMatrix::zeros(Y::DIM, X::DIM);
    for i in 0..X::DIM {
        let yp = f(&x.retract(&unit(X::DIM, i, STEP)));
        let ym = f(&x.retract(&unit(X::DIM, i, -STEP)));
        let dp = y0.local(&yp);
        let dm = y0.local(&ym);
        for r in 0..Y::DIM {
            j[(r, i)] = (dp[r] - dm[r]) / (2.0 * STEP);
        }
    }
    j
}

/// Numerical Jacobian (`len × X::DIM`) of a vector-valued function `f` at `x`
/// (plain differences on the output, chart `retract` on the input).
pub fn numerical_jacobian_vec<X: LieGroup>(f: impl Fn(&X) -> DVector<f64>, x: &X) -> DMatrix<f64> {
    let m = f(x).len();
    let mut j = DMatrix::zeros(m, X::DIM);
    for i in 0..X::DIM {
        let yp = f(&x.retract(&unit(X::DIM, i, STEP)));
        let ym = f(&x.retract(&unit(X::DIM, i, -STEP)));
        for r in 0..m {
            j[(r, i)] = (yp[r] - ym[r]) / (2.0 * STEP);
        }
    }
    j
}

/// Numerical Jacobian (`Y::DIM × n`) of a group-valued function of a plain vector
/// (e.g. an exponential map), by central differences on the input.
pub fn numerical_jacobian_euclidean<Y: LieGroup>(
    f: impl Fn(&DVector<f64>) -> Y,
    x: &DVector<f64>,
) -> DMatrix<f64> {
    let n = x.len();
    let y0 = f(x);
    let mut j = DMatrix::zeros(Y::DIM, n);
    for i in 0..n {
        let mut xp = x.clone();
        xp[i] += STEP;
        let mut xm = x.clone();
        xm[i] -= STEP;
        let dp = y0.local(&f(&xp));
        let dm = y0.local(&f(&xm));
        for r in 0..Y::DIM {
            j[(r, i)] = (dp[r] - dm[r]) / (2.0 * STEP);
        }
    }
    j
}

/// Panics with a readable message unless `analytic` and `numeric` have the same shape and
/// `max |a − n| ≤ tol · max(1, max |n|)`. Accepts any nalgebra matrices (fixed or dynamic).
/// NaN entries always fail.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // deliberate: NaN must fail the check
pub fn assert_matrix_close<R1, C1, S1, R2, C2, S2>(
    analytic: &nalgebra::Matrix<f64, R1, C1, S1>,
    numeric: &nalgebra::Matrix<f64, R2, C2, S2>,
    tol: f64,
    what: &str,
) where
    R1: nalgebra::Dim,
    C1: nalgebra::Dim,
    S1: nalgebra::RawStorage<f64, R1, C1>,
    R2: nalgebra::Dim,
    C2: nalgebra::Dim,
    S2: nalgebra::RawStorage<f64, R2, C2>,
{
    let (ra, ca) = analytic.shape();
    let (rn, cn) = numeric.shape();
    assert!(
        ra == rn && ca == cn,
        "{what}: shape mismatch: analytic {ra}x{ca} vs numeric {rn}x{cn}"
    );
    let mut max_err = 0.0f64;
    let mut max_abs = 0.0f64;
    let mut worst = (0, 0);
    for r in 0..ra {
        for c in 0..ca {
            let a = analytic[(r, c)];
            let n = numeric[(r, c)];
            let e = (a - n).abs();
            if !(e <= max_err) {
                max_err = e;
                worst = (r, c);
            }
            max_abs = max_abs.max(n.abs());
        }
    }
    let bound = tol * max_abs.max(1.0);
    if !(max_err <= bound) {
        let fmt = |m: &dyn Fn(usize, usize) -> f64| {
            let mut s = String::new();
            for r in 0..ra {
                s.push_str("  [");
                for c in 0..ca {
                    s.push_str(&format!(" {:>12.6e}", m(r, c)));
                }
                s.push_str(" ]\n");
            }
            s
        };
        panic!(
            "{what}: matrices differ (max |err| = {max_err:.3e} at {worst:?}, allowed {bound:.3e})\n\
             analytic:\n{}numeric:\n{}",
            fmt(&|r, c| analytic[(r, c)]),
            fmt(&|r, c| numeric[(r, c)])
        );
    }
}
