//! The Mohr–Coulomb line τ = c + σ tan φ fitted by ordinary least squares, with standard
//! errors and Student-t intervals of c and φ.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// A straight-line fit of shear stress against normal stress (both kPa).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MohrCoulombFit {
    /// Points fitted.
    pub points: usize,
    /// Cohesion (the intercept), kPa.
    pub cohesion_kpa: f64,
    /// Standard error of the cohesion, kPa (NaN, written `null`, with only two points).
    pub cohesion_se_kpa: f64,
    /// 95 % interval of the cohesion, kPa.
    pub cohesion_ci95_kpa: (f64, f64),
    /// Friction angle, degrees: atan of the slope.
    pub friction_angle_deg: f64,
    /// Standard error of the friction angle, degrees (delta method: SE(slope)/(1 + slope²)).
    pub friction_angle_se_deg: f64,
    /// 95 % interval of the friction angle, degrees: atan of the slope's interval ends.
    pub friction_angle_ci95_deg: (f64, f64),
    /// The slope tan φ.
    pub slope: f64,
    /// Standard error of the slope.
    pub slope_se: f64,
    /// Coefficient of determination.
    pub r_squared: f64,
}

/// Least-squares fit of `tau_kpa` against `sigma_kpa`. Needs at least two distinct normal
/// stresses; with two the line is exact and the errors are undefined (NaN).
pub fn mohr_coulomb_fit(sigma_kpa: &[f64], tau_kpa: &[f64]) -> Result<MohrCoulombFit> {
    let n = sigma_kpa.len();
    if n != tau_kpa.len() {
        return Err(Error::Input {
            file: "Mohr–Coulomb fit".into(),
            message: format!("{n} normal stresses but {} shear stresses", tau_kpa.len()),
        });
    }
    if sigma_kpa.iter().chain(tau_kpa).any(|v| !v.is_finite()) {
        return Err(Error::Input {
            file: "Mohr–Coulomb fit".into(),
            message: "a stress is not finite (a run gave no shear curve)".into(),
        });
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (sx, sy) = (mean(sigma_kpa), mean(tau_kpa));
    let sxx: f64 = sigma_kpa.iter().map(|x| (x - sx).powi(2)).sum();
    let syy: f64 = tau_kpa.iter().map(|y| (y - sy).powi(2)).sum();
    let sxy: f64 = sigma_kpa
        .iter()
        .zip(tau_kpa)
        .map(|(x, y)| (x - sx) * (y - sy))
        .sum();
    if n < 2 || sxx <= 1e-12 * (1.0 + sx * sx) {
        return Err(Error::field(
            "shear box",
            "normal_stresses_kpa",
            "needs at least two different normal stresses to fit c and φ",
        ));
    }
    let slope = sxy / sxx;
    let intercept = sy - slope * sx;
    let ss_res: f64 = sigma_kpa
        .iter()
        .zip(tau_kpa)
        .map(|(x, y)| (y - intercept - slope * x).powi(2))
        .sum();
    let r_squared = if syy > 0.0 { 1.0 - ss_res / syy } else { 1.0 };
    let df = n as f64 - 2.0;
    let (slope_se, intercept_se, t) = if df > 0.0 {
        let s2 = ss_res / df;
        let t = StudentsT::new(0.0, 1.0, df)
            .map(|d| d.inverse_cdf(0.975))
            .unwrap_or(f64::NAN);
        (
            (s2 / sxx).sqrt(),
            (s2 * (1.0 / n as f64 + sx * sx / sxx)).sqrt(),
            t,
        )
    } else {
        (f64::NAN, f64::NAN, f64::NAN)
    };
    let deg = |s: f64| s.atan().to_degrees();
    Ok(MohrCoulombFit {
        points: n,
        cohesion_kpa: intercept,
        cohesion_se_kpa: intercept_se,
        cohesion_ci95_kpa: (intercept - t * intercept_se, intercept + t * intercept_se),
        friction_angle_deg: deg(slope),
        friction_angle_se_deg: (slope_se / (1.0 + slope * slope)).to_degrees(),
        friction_angle_ci95_deg: (deg(slope - t * slope_se), deg(slope + t * slope_se)),
        slope,
        slope_se,
        r_squared,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_noisy_line_has_the_textbook_errors() {
        // y = 1 + 0.5 x with residuals +0.1, −0.2, +0.1 at x = 1, 2, 3.
        let f = mohr_coulomb_fit(&[1.0, 2.0, 3.0], &[1.6, 1.8, 2.6]).unwrap();
        assert!((f.slope - 0.5).abs() < 1e-12 && (f.cohesion_kpa - 1.0).abs() < 1e-12);
        // s² = 0.06 / 1; SE(slope) = √(0.06 / 2); SE(c) = √(0.06 (1/3 + 4/2)).
        assert!((f.slope_se - 0.03f64.sqrt()).abs() < 1e-12);
        assert!((f.cohesion_se_kpa - (0.06f64 * (1.0 / 3.0 + 2.0)).sqrt()).abs() < 1e-12);
        let t = 12.706_204_736;
        assert!((f.cohesion_ci95_kpa.1 - (1.0 + t * f.cohesion_se_kpa)).abs() < 1e-6);
    }
}
