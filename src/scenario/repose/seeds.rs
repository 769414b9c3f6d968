//! Repeats of a heap test over seeds: the angle's mean, standard deviation and 95 % interval
//! (Student t), and the outcome classes seen. The calibration uses the mean and carries the noise
//! into its intervals.

use super::outcome::Outcome;
use super::run::HeapTestResult;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::collections::BTreeMap;

/// Summary of repeated heap tests.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SeedSummary {
    /// Runs summarised.
    pub runs: usize,
    /// Runs with a measured angle.
    pub measured: usize,
    /// Mean angle over the measured runs, degrees.
    pub mean_deg: f64,
    /// Sample standard deviation, degrees (NaN for one run).
    pub sd_deg: f64,
    /// Half-width of the 95 % interval of the mean, degrees (NaN for one run).
    pub ci95_half_width_deg: f64,
    /// Mean of `atan(H / R_foot)`, degrees.
    pub mean_atan_height_over_foot_deg: f64,
    /// Count of each outcome class.
    pub outcomes: BTreeMap<String, usize>,
    /// Mean wall time per run, s.
    pub mean_wall_s: f64,
}

/// Mean, sd and 95 % interval of `values` (NaN where undefined).
pub fn mean_sd_ci95(values: &[f64]) -> (f64, f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let (mean, sd) = crate::stats::mean_sd(values);
    if n < 2 {
        return (mean, f64::NAN, f64::NAN);
    }
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .map(|d| d.inverse_cdf(0.975))
        .unwrap_or(f64::NAN);
    (mean, sd, t * sd / (n as f64).sqrt())
}

/// Summarises runs of one setting over seeds.
pub fn summarise(results: &[HeapTestResult]) -> SeedSummary {
    let angles: Vec<f64> = results
        .iter()
        .map(|r| r.angle_deg)
        .filter(|a| a.is_finite())
        .collect();
    let (mean, sd, ci) = mean_sd_ci95(&angles);
    let atan: Vec<f64> = results
        .iter()
        .map(|r| r.atan_height_over_foot_deg)
        .filter(|a| a.is_finite())
        .collect();
    let mut outcomes = BTreeMap::new();
    for o in [
        Outcome::Cone,
        Outcome::Mesa,
        Outcome::Clogged,
        Outcome::Spread,
    ] {
        let k = results.iter().filter(|r| r.outcome == o).count();
        if k > 0 {
            outcomes.insert(o.as_str().to_string(), k);
        }
    }
    SeedSummary {
        runs: results.len(),
        measured: angles.len(),
        mean_deg: mean,
        sd_deg: sd,
        ci95_half_width_deg: ci,
        mean_atan_height_over_foot_deg: mean_sd_ci95(&atan).0,
        outcomes,
        mean_wall_s: results.iter().map(|r| r.wall_s).sum::<f64>() / results.len().max(1) as f64,
    }
}
