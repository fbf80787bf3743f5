//! The chi-square gate of data association: a measurement of dimension d is compatible with a
//! landmark when its squared Mahalanobis distance (paper eq. 12) is at most the `confidence`
//! quantile of the χ²(d) distribution.

use crate::error::{Error, Result};

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error below 1e-14).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let sum: f64 = G[0] + G.iter().enumerate().skip(1).map(|(i, g)| g / (x + i as f64)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// The regularized lower incomplete gamma function P(a, x) (series for x < a + 1, continued
/// fraction otherwise; Numerical Recipes 6.2).
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let front = (-x + a * x.ln() - ln_gamma(a)).exp();
    if x < a + 1.0 {
        let (mut term, mut sum, mut n) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        sum * front
    } else {
        // Lentz's continued fraction for Q(a, x)
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - front * h
    }
}

/// The χ²(dof) cumulative distribution function at x.
pub fn chi_square_cdf(dof: usize, x: f64) -> f64 {
    gamma_p(dof as f64 / 2.0, x / 2.0)
}

/// The `confidence` quantile of χ²(dof): the gate on the squared Mahalanobis distance. An error for
/// a confidence outside (0, 1) or zero degrees of freedom.
pub fn chi_square_quantile(dof: usize, confidence: f64) -> Result<f64> {
    if dof == 0 || !(confidence > 0.0 && confidence < 1.0) {
        return Err(Error::InvalidParameter {
            name: "gate",
            message: format!("the gate confidence must be in (0, 1) and the dimension positive, got {confidence} with {dof}"),
        });
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while chi_square_cdf(dof, hi) < confidence {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi_square_cdf(dof, mid) < confidence {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_tables_and_closed_forms() {
        // dof 2: -2 ln(1 - p)
        for p in [0.5, 0.9, 0.95, 0.99, 0.999] {
            let q = chi_square_quantile(2, p).unwrap();
            assert!((q - (-2.0 * (1.0f64 - p).ln())).abs() < 1e-9, "{p}: {q}");
        }
        // standard tables
        for (dof, p, want) in [(1, 0.95, 3.841_458_820_694_124), (1, 0.99, 6.634_896_601_021_214), (3, 0.95, 7.814_727_903_251_178), (3, 0.99, 11.344_866_730_144_373), (6, 0.99, 16.811_893_829_770_93)] {
            let q = chi_square_quantile(dof, p).unwrap();
            assert!((q - want).abs() < 1e-7 * want, "dof {dof} p {p}: {q} vs {want}");
        }
        assert!(chi_square_quantile(2, 1.0).is_err());
        assert!(chi_square_quantile(0, 0.9).is_err());
    }
}
