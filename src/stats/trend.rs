//! A straight-line trend through a series, with a standard error that allows for correlated
//! residuals: is a "steady" force still rising?
//!
//! Ordinary least squares `y = a + b x`; the slope's SE is the OLS one, `s / √Sxx`, times
//! `√τ̂` of the residuals: `n` correlated residuals carry about `n/τ̂` independent ones. τ̂ is
//! the larger of their integrated autocorrelation time (as for batch means) and the AR(1)
//! value `(1 + φ)/(1 − φ)` of their bias-corrected lag-1 correlation φ (a short series
//! understates τ̂). Degrees of freedom `n/τ̂ − 2` (at least 1).

use super::batch_means::{corrected_ar1, integrated_autocorrelation_time};
use super::describe::mean;
use super::input;
use crate::error::Result;
use statrs::distribution::{ContinuousCDF, StudentsT};

const WHAT: &str = "linear trend";

/// The fitted line and its slope's uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Trend {
    /// Slope, units of y per unit of x.
    pub slope: f64,
    /// Its standard error (inflated by √τ̂ of the residuals).
    pub se: f64,
    /// Degrees of freedom of `se`.
    pub df: f64,
    /// The line's value at the first x.
    pub start: f64,
    /// The line's value at the last x.
    pub end: f64,
    /// τ̂ of the residuals, samples.
    pub tau_int: f64,
}

impl Trend {
    /// Two-sided p of a zero slope.
    pub fn p(&self) -> f64 {
        if self.se == 0.0 {
            return if self.slope == 0.0 { 1.0 } else { 0.0 };
        }
        match StudentsT::new(0.0, 1.0, self.df) {
            Ok(t) => 2.0 * (1.0 - t.cdf((self.slope / self.se).abs())),
            Err(_) => f64::NAN,
        }
    }
}

/// The least-squares line through `(x, y)` (at least 4 points, x not all equal).
pub fn linear_trend(x: &[f64], y: &[f64]) -> Result<Trend> {
    let n = x.len();
    if n != y.len() || n < 4 {
        return Err(input(
            WHAT,
            format!(
                "{n} x and {} y values: need as many of each, at least 4",
                y.len()
            ),
        ));
    }
    if x.iter().chain(y).any(|v| !v.is_finite()) {
        return Err(input(WHAT, "a value is not a finite number".into()));
    }
    let (mx, my) = (mean(x), mean(y));
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    if sxx == 0.0 {
        return Err(input(WHAT, "every x is the same: no slope".into()));
    }
    let slope = x
        .iter()
        .zip(y)
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / sxx;
    let residuals: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| b - my - slope * (a - mx))
        .collect();
    let s2 = residuals.iter().map(|r| r * r).sum::<f64>() / (n - 2) as f64;
    let tau = if s2 > 0.0 {
        // τ̂ of a few dozen residuals is biased low; the AR(1) reading of their lag-1
        // correlation (Kendall's bias correction, as in the batch-means fallback) guards it.
        let r1 = residuals.windows(2).map(|w| w[0] * w[1]).sum::<f64>()
            / residuals.iter().map(|r| r * r).sum::<f64>();
        let phi = corrected_ar1(r1, n);
        integrated_autocorrelation_time(&residuals)?
            .max((1.0 + phi) / (1.0 - phi))
            .max(1.0)
    } else {
        1.0
    };
    let line = |v: f64| my + slope * (v - mx);
    Ok(Trend {
        slope,
        se: (s2 / sxx * tau).sqrt(),
        df: (n as f64 / tau - 2.0).max(1.0),
        start: line(x[0]),
        end: line(x[n - 1]),
        tau_int: tau,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exact_line_and_a_known_noisy_one() {
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| 3.0 + 2.0 * v).collect();
        let t = linear_trend(&x, &y).unwrap();
        assert!((t.slope - 2.0).abs() < 1e-12 && t.se < 1e-12);
        assert!((t.start - 3.0).abs() < 1e-12 && (t.end - 21.0).abs() < 1e-12);
        assert_eq!(t.p(), 0.0);
        // Alternating residuals ±1 (τ̂ = 1): s² = 10/8, Sxx = 82.5, SE = √(1.25/82.5) = 0.1231.
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, v)| 1.0 + 0.5 * v + if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let t = linear_trend(&x, &y).unwrap();
        // The alternation leans the fit: Σ(x − 4.5)·(±1) = −5, so the slope is 5/82.5 low.
        assert!((t.slope - (0.5 - 5.0 / 82.5)).abs() < 1e-12, "{t:?}");
        assert!(t.se > 0.1 && t.se < 0.13, "{t:?}");
        assert!(t.p() < 0.01);
    }

    #[test]
    fn correlated_residuals_widen_the_slope_error() {
        // A flat series with slow AR(1) noise: OLS alone would call its chance slope real.
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let e = Normal::new(0.0, 1.0).unwrap();
        let (mut falsely, mut v) = (0, 0.0);
        for _ in 0..200 {
            let y: Vec<f64> = (0..40)
                .map(|_| {
                    v = 0.8 * v + e.sample(&mut rng);
                    v
                })
                .collect();
            let x: Vec<f64> = (0..40).map(f64::from).collect();
            let t = linear_trend(&x, &y).unwrap();
            assert!(t.tau_int >= 1.0);
            falsely += usize::from(t.p() < 0.05);
        }
        // Nominal 5 %: plain OLS rejects ≈ 49 % of such series (2000 simulated); allow 15 %.
        assert!(
            falsely <= 30,
            "{falsely} of 200 flat series had a 'significant' slope"
        );
    }

    #[test]
    fn too_few_or_degenerate_points_are_refused() {
        assert!(linear_trend(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]).is_err());
        assert!(linear_trend(&[1.0; 5], &[1.0, 2.0, 3.0, 4.0, 5.0]).is_err());
        assert!(linear_trend(&[1.0, 2.0, 3.0, 4.0], &[1.0, f64::NAN, 3.0, 4.0]).is_err());
    }
}
