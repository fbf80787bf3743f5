//! Robust cost functions (M-estimators) applied by iteratively reweighted least squares.
//!
//! A factor with whitened residual r = S e and norm s = ||r|| costs ρ(s) instead of s². At each
//! linearization the whitened rows (Jacobian blocks and right-hand side) are scaled by √w(s), with
//! w(s) = ρ'(s) / (2 s), so that the Gauss-Newton step of the reweighted problem is the IRLS step of
//! the robust one. Weights are fixed at the linearization point: in [`crate::Isam`] they are
//! recomputed at every batch step (relinearization), in batch optimization at every iteration.
//!
//! All kernels are scaled so that ρ(s) ≈ s² for small s (plain chi2 for inliers):
//!
//! | kernel         | ρ(s)                              | w(s)                  |
//! |----------------|-----------------------------------|-----------------------|
//! | Huber k        | s² (s ≤ k), 2ks − k² (s > k)       | 1 (s ≤ k), k/s        |
//! | Cauchy k       | k² ln(1 + s²/k²)                  | 1 / (1 + s²/k²)       |
//! | pseudo-Huber k | 2k² (√(1 + s²/k²) − 1)            | 1 / √(1 + s²/k²)      |
//!
//! Wrap any factor: `Robust::new(Box::new(BetweenPose2::new(...)?), RobustKernel::Cauchy(1.0))?`.

use super::Factor;
use crate::error::{Error, Result};
use crate::key::Key;
use crate::noise::Gaussian;
use crate::values::Variable;

/// A robust kernel with its width k (in units of the whitened residual norm, i.e. standard
/// deviations).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum RobustKernel {
    /// Huber: quadratic up to k, linear beyond.
    Huber(f64),
    /// Cauchy (Lorentzian): logarithmic growth, strongly down-weights outliers.
    Cauchy(f64),
    /// Pseudo-Huber: a smooth Huber, quadratic near 0 and linear far away.
    PseudoHuber(f64),
}

impl RobustKernel {
    /// The kernel named `name` ("huber", "cauchy", "pseudo-huber") with width `k`.
    pub fn from_name(name: &str, k: f64) -> Result<RobustKernel> {
        let kernel = match name.to_ascii_lowercase().as_str() {
            "huber" => RobustKernel::Huber(k),
            "cauchy" => RobustKernel::Cauchy(k),
            "pseudo-huber" | "pseudohuber" | "pseudo_huber" => RobustKernel::PseudoHuber(k),
            _ => {
                return Err(Error::InvalidParameter {
                    name: "robust",
                    message: format!("unknown robust kernel '{name}', expected huber, cauchy or pseudo-huber"),
                })
            }
        };
        kernel.validate()?;
        Ok(kernel)
    }
    /// The kernel's name: "huber", "cauchy" or "pseudo-huber".
    pub fn name(&self) -> &'static str {
        match self {
            RobustKernel::Huber(_) => "huber",
            RobustKernel::Cauchy(_) => "cauchy",
            RobustKernel::PseudoHuber(_) => "pseudo-huber",
        }
    }
    /// The width k.
    pub fn width(&self) -> f64 {
        match *self {
            RobustKernel::Huber(k) | RobustKernel::Cauchy(k) | RobustKernel::PseudoHuber(k) => k,
        }
    }
    /// Check that the width is positive and finite.
    pub fn validate(&self) -> Result<()> {
        let k = self.width();
        if k.is_finite() && k > 0.0 {
            Ok(())
        } else {
            Err(Error::InvalidParameter { name: "robust_width", message: format!("must be a positive finite number, got {k}") })
        }
    }
    /// The robust cost ρ(s) of a whitened residual norm s ≥ 0.
    pub fn cost(&self, s: f64) -> f64 {
        match *self {
            RobustKernel::Huber(k) => {
                if s <= k {
                    s * s
                } else {
                    2.0 * k * s - k * k
                }
            }
            RobustKernel::Cauchy(k) => k * k * (s * s / (k * k)).ln_1p(),
            RobustKernel::PseudoHuber(k) => {
                let u = s / k;
                // 2k²(√(1+u²) − 1) = 2k² u² / (√(1+u²) + 1), stable for small u
                2.0 * k * k * u * u / ((1.0 + u * u).sqrt() + 1.0)
            }
        }
    }
    /// The IRLS weight w(s) = ρ'(s) / (2s) ∈ (0, 1].
    pub fn weight(&self, s: f64) -> f64 {
        match *self {
            RobustKernel::Huber(k) => {
                if s <= k {
                    1.0
                } else {
                    k / s
                }
            }
            RobustKernel::Cauchy(k) => 1.0 / (1.0 + s * s / (k * k)),
            RobustKernel::PseudoHuber(k) => 1.0 / (1.0 + s * s / (k * k)).sqrt(),
        }
    }
}

impl std::fmt::Display for RobustKernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}({})", self.name(), self.width())
    }
}

/// A factor whose cost is passed through a robust kernel (see the module docs).
#[derive(Clone, Debug)]
pub struct Robust {
    inner: Box<dyn Factor>,
    kernel: RobustKernel,
    name: String,
}

impl Robust {
    /// Wrap `inner` with `kernel` (its width must be positive). Wrapping a robust factor again is an
    /// error.
    pub fn new(inner: Box<dyn Factor>, kernel: RobustKernel) -> Result<Robust> {
        kernel.validate()?;
        if inner.robust_kernel().is_some() {
            return Err(Error::InvalidInput(format!("factor {} already has a robust kernel", inner.name())));
        }
        let name = inner.name().to_string();
        Ok(Robust { inner, kernel, name })
    }
    /// The wrapped factor.
    pub fn wrapped(&self) -> &dyn Factor {
        self.inner.as_ref()
    }
    /// The kernel.
    pub fn kernel(&self) -> RobustKernel {
        self.kernel
    }
}

impl Factor for Robust {
    fn keys(&self) -> &[Key] {
        self.inner.keys()
    }
    fn noise(&self) -> &Gaussian {
        self.inner.noise()
    }
    fn error(&self, variables: &[&Variable], jacobians: Option<&mut [Vec<f64>]>) -> Result<Vec<f64>> {
        self.inner.error(variables, jacobians)
    }
    /// The wrapped factor's name (the kernel is reported by [`Factor::robust_kernel`]).
    fn name(&self) -> &str {
        &self.name
    }
    fn is_relative(&self) -> bool {
        self.inner.is_relative()
    }
    fn back_projection(&self, pose: &Variable) -> Option<Result<super::BackProjection>> {
        self.inner.back_projection(pose)
    }
    fn initial_value(&self, key: Key, known: &dyn Fn(Key) -> Option<Variable>) -> Option<Variable> {
        self.inner.initial_value(key, known)
    }
    fn inner(&self) -> Option<&dyn Factor> {
        Some(self.inner.as_ref())
    }
    fn linearizes_concurrently(&self) -> bool {
        self.inner.linearizes_concurrently()
    }
    fn robust_kernel(&self) -> Option<RobustKernel> {
        Some(self.kernel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_derivatives_of_the_cost() {
        for kernel in [RobustKernel::Huber(1.3), RobustKernel::Cauchy(0.7), RobustKernel::PseudoHuber(2.0)] {
            for &s in &[0.01f64, 0.5, 1.0, 2.5, 10.0, 100.0] {
                let h = 1e-6 * s.max(1.0);
                let d = (kernel.cost(s + h) - kernel.cost(s - h)) / (2.0 * h);
                let w = d / (2.0 * s);
                assert!((w - kernel.weight(s)).abs() < 1e-5, "{kernel} at {s}: {w} vs {}", kernel.weight(s));
            }
            assert!((kernel.cost(1e-3) - 1e-6).abs() < 1e-9, "{kernel}");
        }
        assert!(RobustKernel::from_name("tukey", 1.0).is_err());
        assert!(RobustKernel::from_name("huber", 0.0).is_err());
    }
}
