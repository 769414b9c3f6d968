//! Replication planning: how many passes per case make a difference of a given size detectable.
//!
//! Two cases, `n` independent passes each, the passes of one case scattered with sd σ. The
//! difference of their means has SE `σ √(2/n)`; a two-sided test at level α detects a true
//! difference δ with probability `power` when `δ ≥ (z₁₋α/₂ + z_power) σ √(2/n)` (normal
//! approximation, as for planning: with few passes the t quantiles make it a little larger).
//! Hence `n = ⌈2 ((z₁₋α/₂ + z_power) σ / δ)²⌉`. This is one pair's test; a simultaneous
//! comparison of several designs (Tukey, Games–Howell) needs somewhat more.

use super::input;
use crate::error::Result;
use statrs::distribution::{ContinuousCDF, Normal};

const WHAT: &str = "replication planning";

/// `z₁₋α/₂ + z_power`, after checking both lie in (0, 1).
fn z_sum(alpha: f64, power: f64) -> Result<f64> {
    for (name, v) in [("alpha", alpha), ("power", power)] {
        if !(v > 0.0 && v < 1.0) {
            return Err(input(WHAT, format!("{name} is {v}; it must lie in (0, 1)")));
        }
    }
    let n = Normal::standard();
    Ok(n.inverse_cdf(1.0 - alpha / 2.0) + n.inverse_cdf(power))
}

/// Passes per case that detect a difference `delta` between two cases whose passes scatter
/// with sd `sigma` (same units), two-sided at level `alpha` with probability `power`.
pub fn passes_for_difference(sigma: f64, delta: f64, alpha: f64, power: f64) -> Result<usize> {
    if !(sigma.is_finite() && sigma >= 0.0 && delta.is_finite() && delta > 0.0) {
        return Err(input(
            WHAT,
            format!("sd {sigma} and difference {delta}: need sd ≥ 0 and difference > 0"),
        ));
    }
    let z = z_sum(alpha, power)?;
    Ok(((2.0 * (z * sigma / delta).powi(2)).ceil() as usize).max(1))
}

/// Replicate beds that detect a difference `delta` when each bed gives a paired difference
/// of two designs (both pulled through it) with standard error `se_one` (same units): the
/// one-sample form, `n = ⌈((z₁₋α/₂ + z_power) se_one / δ)²⌉`.
pub fn beds_for_paired_difference(
    se_one: f64,
    delta: f64,
    alpha: f64,
    power: f64,
) -> Result<usize> {
    // A paired difference is one sample of sd `se_one`: the two-group formula at σ = se_one/√2.
    passes_for_difference(se_one / 2f64.sqrt(), delta, alpha, power)
}

/// Smallest difference detected with `n` passes per case (the inverse of
/// [`passes_for_difference`]).
pub fn detectable_difference(sigma: f64, n: usize, alpha: f64, power: f64) -> Result<f64> {
    if n == 0 || !(sigma.is_finite() && sigma >= 0.0) {
        return Err(input(
            WHAT,
            format!("sd {sigma} with {n} passes: need sd ≥ 0 and at least one pass"),
        ));
    }
    Ok(z_sum(alpha, power)? * sigma * (2.0 / n as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_textbook_case_needs_sixteen_per_group() {
        // δ = σ at α = 0.05, 80 % power: 2 (1.95996 + 0.84162)² = 15.70 → 16.
        assert_eq!(passes_for_difference(1.0, 1.0, 0.05, 0.8).unwrap(), 16);
        // Halving the difference quadruples the passes: 62.8 → 63.
        assert_eq!(passes_for_difference(1.0, 0.5, 0.05, 0.8).unwrap(), 63);
        // Paired on shared beds, SE 1 per bed, δ = 1: (2.8016)² = 7.85 → 8 beds.
        assert_eq!(beds_for_paired_difference(1.0, 1.0, 0.05, 0.8).unwrap(), 8);
        let d = detectable_difference(1.0, 16, 0.05, 0.8).unwrap();
        assert!((d - 2.80158 * (2.0f64 / 16.0).sqrt()).abs() < 1e-4, "{d}");
        // The two are inverse: n passes detect at least the difference they were sized for.
        for n in [1, 3, 10, 40] {
            let d = detectable_difference(2.5, n, 0.05, 0.9).unwrap();
            assert!(passes_for_difference(2.5, d * 1.0001, 0.05, 0.9).unwrap() <= n);
        }
    }

    #[test]
    fn impossible_plans_are_refused() {
        assert!(passes_for_difference(1.0, 0.0, 0.05, 0.8).is_err());
        assert!(passes_for_difference(-1.0, 1.0, 0.05, 0.8).is_err());
        assert!(passes_for_difference(1.0, 1.0, 1.0, 0.8).is_err());
        assert!(detectable_difference(1.0, 0, 0.05, 0.8).is_err());
        assert!(detectable_difference(1.0, 4, 0.05, 0.0).is_err());
    }
}
