//! Incremental Powell's dog leg (RISE: Rosen, Kaess, Leonard, "RISE: An incremental trust-region
//! method for robust online sparse least-squares estimation", IEEE T-RO 2014) on iSAM's R.
//!
//! The solver keeps R and d of the system linearized at x⁰ (paper eqs. 10-11), so the local model
//! of the cost at x⁰ ⊕ δ is m(δ) = ‖Rδ - d‖² (plus a constant). Gauss-Newton takes the model's
//! minimizer δ_gn = R⁻¹d every step (eq. 9). The dog leg keeps its own iterate δ_c instead, and
//! every solve step moves it inside a trust region of radius Δ:
//! - the Gauss-Newton step h_gn = δ_gn - δ_c, from the same back-substitution as Gauss-Newton;
//! - the steepest-descent step of the model at δ_c: g = Rᵀ(d - Rδ_c), scaled to the model's
//!   minimum along it, α = ‖g‖²/‖Rg‖² (the Cauchy point h_sd = αg);
//! - h = h_gn if ‖h_gn‖ ≤ Δ; else (Δ/‖g‖)g if ‖h_sd‖ ≥ Δ; else the point of the segment from h_sd
//!   to h_gn at distance Δ;
//! - the gain ratio ρ = (F(x⁰⊕δ_c) - F(x⁰⊕(δ_c+h))) / (m(δ_c) - m(δ_c+h)) of the true cost F
//!   (Σρ(‖S e‖), chi2 without robust kernels) against the model decides: δ_c ← δ_c + h if ρ > 0;
//!   Δ ← max(Δ, 3‖h‖) if ρ > 0.75, Δ ← ‖h‖/2 if ρ < 0.25 (a rejected step is retried, shorter,
//!   a few times within the step).
//!
//! Nothing is factored for it: R is the one Gauss-Newton has, Givens-updated (the same R, exactly,
//! as in the Gauss-Newton mode). The products Rδ_c, Rᵀr and Rg cost one pass over R each, and the
//! predicted decrease needs no more, since R h_gn = d - Rδ_c. A batch step relinearizes at the
//! current estimate (x⁰ ← x⁰ ⊕ δ_c, δ_c ← 0) and then takes a dog-leg step like any other.

use super::batch::retract_all;
use super::incremental::Isam;
use crate::error::{Error, Result};

/// A rejected step is retried with the shrunken radius at most this many times within one solve.
const ATTEMPTS: usize = 4;

/// One dog-leg step h = a·h_gn + b·g and the decrease the model predicts for it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Blend {
    /// Weight of the Gauss-Newton step.
    pub gauss_newton: f64,
    /// Weight of the model's steepest-descent direction g.
    pub gradient: f64,
    /// ‖h‖.
    pub length: f64,
}

/// The dog-leg step inside radius `radius`, from ‖h_gn‖, ‖g‖, α = ‖g‖²/‖Rg‖² and g·h_gn.
pub(crate) fn blend(gn_norm: f64, g_norm: f64, alpha: f64, g_dot_gn: f64, radius: f64) -> Blend {
    if gn_norm <= radius {
        return Blend { gauss_newton: 1.0, gradient: 0.0, length: gn_norm };
    }
    let sd_norm = alpha * g_norm;
    if sd_norm >= radius || g_norm == 0.0 {
        let b = if g_norm > 0.0 { radius / g_norm } else { 0.0 };
        return Blend { gauss_newton: 0.0, gradient: b, length: b * g_norm };
    }
    // h = h_sd + β (h_gn - h_sd), ‖h‖ = Δ: a quadratic in β with one root in (0, 1]
    let sd_sq = sd_norm * sd_norm;
    let sd_dot_gn = alpha * g_dot_gn;
    let diff_sq = gn_norm * gn_norm - 2.0 * sd_dot_gn + sd_sq;
    let sd_dot_diff = sd_dot_gn - sd_sq;
    let c = sd_sq - radius * radius;
    let beta = if diff_sq > 0.0 {
        (-sd_dot_diff + (sd_dot_diff * sd_dot_diff - diff_sq * c).max(0.0).sqrt()) / diff_sq
    } else {
        1.0
    };
    let beta = beta.clamp(0.0, 1.0);
    Blend { gauss_newton: beta, gradient: (1.0 - beta) * alpha, length: radius }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// What one dog-leg solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct DoglegOutcome {
    /// Trial steps rejected (ρ ≤ 0) before one was accepted or the attempts ran out.
    pub rejected: usize,
    /// Whether a step was accepted (false: the estimate stays where it was).
    pub accepted: bool,
}

impl Isam {
    /// The cost F (Σ ρ(‖S e‖) over all factors) at x⁰ ⊕ `delta`, into `values` (reused).
    fn cost_at(&self, delta: &[f64], values: &mut Vec<crate::values::Variable>) -> Result<f64> {
        retract_all(&self.linear.ordering, &self.linear.r, &self.problem.linpoint, delta, values);
        self.problem.graph.robust_cost(values)
    }

    /// F at x⁰ ⊕ `delta` (the current δ_c): the cached cost of the last dog-leg solve plus the
    /// factors added since, or all factors when there is no cache.
    fn cost_now(&self, delta: &[f64], values: &mut Vec<crate::values::Variable>) -> Result<f64> {
        let graph = &self.problem.graph;
        match self.linear.cost {
            Some((counted, cost)) if counted <= graph.num_factors() => {
                let mut total = cost;
                for f in counted..graph.num_factors() {
                    let vars: Vec<crate::values::Variable> = graph.factor_variables(f).iter().map(|&v| self.problem.value_at(&self.linear, v)).collect();
                    let refs: Vec<&crate::values::Variable> = vars.iter().collect();
                    total += crate::factors::robust_chi2(graph.factor(f), &refs)?;
                }
                Ok(total)
            }
            _ => self.cost_at(delta, values),
        }
    }

    /// A dog-leg solve (module documentation): `gauss_newton` is δ_gn = R⁻¹d, just
    /// back-substituted; moves `linear.delta` (δ_c) and the trust radius. An error leaves both as
    /// they were.
    pub(super) fn dogleg_solve(&mut self, gauss_newton: Vec<f64>) -> Result<DoglegOutcome> {
        let n = self.linear.r.dim();
        let mut outcome = DoglegOutcome { accepted: true, rejected: 0 };
        let current = &self.linear.delta;
        let h_gn: Vec<f64> = gauss_newton.iter().zip(current).map(|(a, b)| a - b).collect();
        // (δ_gn is not needed past h_gn: its buffer goes back to the solver's spare one)
        self.linear.scratch = gauss_newton;
        let gn_norm = dot(&h_gn, &h_gn).sqrt();
        if gn_norm == 0.0 {
            return Ok(outcome);
        }
        let mut values = Vec::new();
        let cost_now = self.cost_now(current, &mut values)?;
        if !cost_now.is_finite() {
            return Err(Error::Numerical(format!("the cost at the current estimate is not finite ({cost_now})")));
        }
        // model residual at δ_c: r = d - Rδ_c (= R h_gn); g = Rᵀr; Rg
        let mut residual = vec![0.0; n];
        self.linear.r.multiply(&h_gn, &mut residual);
        let mut g = vec![0.0; n];
        self.linear.r.multiply_transpose(&residual, &mut g);
        let mut rg = vec![0.0; n];
        self.linear.r.multiply(&g, &mut rg);
        let (g_sq, rg_sq) = (dot(&g, &g), dot(&rg, &rg));
        let g_norm = g_sq.sqrt();
        let alpha = if rg_sq > 0.0 { g_sq / rg_sq } else { 0.0 };
        let (g_dot_gn, r_sq, r_dot_rg) = (dot(&g, &h_gn), dot(&residual, &residual), dot(&residual, &rg));
        let mut candidate = vec![0.0; n];
        let mut radius = self.linear.trust_radius;
        let mut cost_after = cost_now;
        outcome.accepted = false;
        for _ in 0..ATTEMPTS {
            let step = blend(gn_norm, g_norm, alpha, g_dot_gn, radius);
            let (a, b) = (step.gauss_newton, step.gradient);
            for i in 0..n {
                candidate[i] = self.linear.delta[i] + a * h_gn[i] + b * g[i];
            }
            // R h = a r + b Rg; predicted decrease ‖r‖² - ‖r - Rh‖² = 2 rᵀRh - ‖Rh‖²
            let r_dot_rh = a * r_sq + b * r_dot_rg;
            let rh_sq = a * a * r_sq + 2.0 * a * b * r_dot_rg + b * b * rg_sq;
            let predicted = 2.0 * r_dot_rh - rh_sq;
            let cost = self.cost_at(&candidate, &mut values).unwrap_or(f64::INFINITY);
            let rho = if predicted > 0.0 && cost.is_finite() { (cost_now - cost) / predicted } else { -1.0 };
            if rho > 0.75 {
                radius = radius.max(3.0 * step.length);
            } else if rho < 0.25 {
                radius = 0.5 * step.length.min(radius);
            }
            if rho > 0.0 {
                outcome.accepted = true;
                cost_after = cost;
                break;
            }
            outcome.rejected += 1;
            if !(radius > f64::MIN_POSITIVE) {
                break;
            }
        }
        // (a batch step restores at least the initial radius)
        self.linear.trust_radius = radius.max(f64::MIN_POSITIVE);
        self.linear.cost = Some((self.problem.graph.num_factors(), cost_after));
        if outcome.accepted {
            self.linear.delta = candidate;
        }
        Ok(outcome)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ‖a·h_gn + b·g‖ for 2D vectors, to check the blend's length.
    fn length(h_gn: [f64; 2], g: [f64; 2], s: Blend) -> f64 {
        let h = [s.gauss_newton * h_gn[0] + s.gradient * g[0], s.gauss_newton * h_gn[1] + s.gradient * g[1]];
        (h[0] * h[0] + h[1] * h[1]).sqrt()
    }

    #[test]
    fn the_three_cases_of_the_dog_leg() {
        let (h_gn, g) = ([3.0, 4.0], [1.0, 0.0]);
        let gn_norm = 5.0;
        let alpha = 2.0; // Cauchy point (2, 0)
        let g_dot_gn = 3.0;
        // inside: the Gauss-Newton step
        let s = blend(gn_norm, 1.0, alpha, g_dot_gn, 6.0);
        assert_eq!((s.gauss_newton, s.gradient), (1.0, 0.0));
        // the Cauchy point is outside: steepest descent cut to the radius
        let s = blend(gn_norm, 1.0, alpha, g_dot_gn, 1.5);
        assert_eq!(s.gauss_newton, 0.0);
        assert!((length(h_gn, g, s) - 1.5).abs() < 1e-12);
        // between: on the segment from (2, 0) to (3, 4), at distance 3
        let s = blend(gn_norm, 1.0, alpha, g_dot_gn, 3.0);
        assert!(s.gauss_newton > 0.0 && s.gauss_newton < 1.0);
        assert!((length(h_gn, g, s) - 3.0).abs() < 1e-12, "{}", length(h_gn, g, s));
        let point = [s.gauss_newton * 3.0 + s.gradient, s.gauss_newton * 4.0];
        let beta = (point[0] - 2.0) / 1.0;
        assert!((point[1] - 4.0 * beta).abs() < 1e-12, "on the segment");
    }
}
