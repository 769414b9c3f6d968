//! Steady window of the draft force (`docs/physics.md#soil-bin`): the draft rises as the tool
//! enters, fluctuates about a steady value, then rises again near the far wall; only the middle
//! counts.
//!
//! Method (robust trimming):
//! 1. Keep the samples inside the kinematic window `[immersed_time_s, far_wall_time_s]` where
//!    those limits are known (the tool fully in the soil; its front a set distance from the far
//!    wall).
//! 2. Reference level: median `M` of the central half of those samples, spread
//!    `σ = 1.4826 · MAD` of the same half (robust against the ramps at either end).
//! 3. Trim from each end while the centred running mean over `2h + 1` samples deviates from `M`
//!    by more than `k · σ / √(2h + 1)` (the running mean's own noise level for independent noise).
//!    The window boundary is `h` samples inside the centre of the first running window that
//!    passes (none where the very first one passes), so ramp samples that noise let into that
//!    running window stay outside the result. Trimming never eats into the central
//!    `max(min_samples, n/5)` samples.
//!
//! Strongly autocorrelated fluctuations make the running mean noisier than `σ / √(2h + 1)`; the
//! trim then errs inwards (a shorter window inside the plateau), never outwards.
//!
//! The window mean's standard error is by batch means ([`crate::stats::batch_means`]): the
//! samples are correlated, so `sd/√n` would understate it.

use crate::error::{Error, Result};
use crate::stats::batch_means;
use serde::{Deserialize, Serialize};

const SOURCE: &str = "draft force series";

/// Tuning of [`steady_window`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SteadyWindowOptions {
    /// Time from which the tool is fully immersed, s (samples before it are dropped).
    pub immersed_time_s: Option<f64>,
    /// Time at which the tool's front reaches the far-wall margin, s (samples after it dropped).
    pub far_wall_time_s: Option<f64>,
    /// Tolerance factor `k` of the trimming test (*default* 3).
    pub k: f64,
    /// Half length `h` of the running mean, samples (*default* n/40 clamped to 2..=25).
    pub half_window: Option<usize>,
    /// Fewest samples a window may have (*default* 10).
    pub min_samples: usize,
}

impl Default for SteadyWindowOptions {
    fn default() -> Self {
        Self {
            immersed_time_s: None,
            far_wall_time_s: None,
            k: 3.0,
            half_window: None,
            min_samples: 10,
        }
    }
}

/// The steady part of a force series and its statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SteadyWindow {
    /// First time in the window, s.
    pub t0_s: f64,
    /// Last time in the window, s.
    pub t1_s: f64,
    /// Mean force over the window, N.
    pub mean_n: f64,
    /// Sample standard deviation over the window, N.
    pub sd_n: f64,
    /// Samples in the window.
    pub n_samples: usize,
    /// Index of the first sample in the input series.
    pub first_index: usize,
    /// Index one past the last sample in the input series.
    pub end_index: usize,
    /// Batch-means standard error of `mean_n`, N (0 in windows stored before it existed).
    #[serde(default)]
    pub se_n: f64,
    /// Degrees of freedom of `se_n` (batches − 1).
    #[serde(default)]
    pub se_df: f64,
    /// True where the window was too short for the batch rule and `se_n` is its conservative
    /// fallback.
    #[serde(default)]
    pub se_conservative: bool,
}

fn input_error(message: String) -> Error {
    Error::Input {
        file: SOURCE.into(),
        message,
    }
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Finds the steady window of `force_n(times_s)` (see the module doc). Times must increase
/// strictly; force in newtons (any component, usually the draft `Fx`).
pub fn steady_window(
    times_s: &[f64],
    force_n: &[f64],
    options: &SteadyWindowOptions,
) -> Result<SteadyWindow> {
    if times_s.len() != force_n.len() {
        return Err(input_error(format!(
            "{} times but {} force values",
            times_s.len(),
            force_n.len()
        )));
    }
    if let Some(i) =
        (0..times_s.len()).find(|&i| !(times_s[i].is_finite() && force_n[i].is_finite()))
    {
        return Err(input_error(format!("sample {i} is not finite")));
    }
    if let Some(i) = (1..times_s.len()).find(|&i| times_s[i] <= times_s[i - 1]) {
        return Err(input_error(format!(
            "times must increase, but sample {i} is at or before sample {}",
            i - 1
        )));
    }
    if !(options.k.is_finite() && options.k > 0.0) {
        return Err(Error::field(
            SOURCE,
            "k",
            format!("must be positive, got {}", options.k),
        ));
    }
    let min_samples = options.min_samples.max(3);
    let t_lo = options.immersed_time_s.unwrap_or(f64::NEG_INFINITY);
    let t_hi = options.far_wall_time_s.unwrap_or(f64::INFINITY);
    if t_lo.is_nan() || t_hi.is_nan() || t_hi <= t_lo {
        return Err(input_error(format!(
            "kinematic window [{t_lo}, {t_hi}] s is empty: the tool reaches the far wall before it is immersed"
        )));
    }
    let lo = times_s.partition_point(|&t| t < t_lo);
    let hi = times_s.partition_point(|&t| t <= t_hi);
    let n = hi.saturating_sub(lo);
    if n < min_samples {
        return Err(input_error(format!(
            "only {n} samples inside the kinematic window [{t_lo}, {t_hi}] s, need at least {min_samples}: \
             save force more often or run longer"
        )));
    }
    let x = &force_n[lo..hi];

    let mut central: Vec<f64> = x[n / 4..n - n / 4].to_vec();
    let m = median(&mut central);
    let mut deviations: Vec<f64> = central.iter().map(|v| (v - m).abs()).collect();
    let sigma = 1.4826 * median(&mut deviations);
    let h = options
        .half_window
        .unwrap_or(n / 40)
        .clamp(2, 25)
        .min((n - 1) / 2);
    let len = (2 * h + 1) as f64;
    // A floor keeps a noiseless plateau (σ = 0) from rejecting rounding differences.
    let tolerance = (options.k * sigma / len.sqrt())
        .max(1e-9 * m.abs())
        .max(f64::MIN_POSITIVE);

    let mut prefix = vec![0.0; n + 1];
    for i in 0..n {
        prefix[i + 1] = prefix[i] + x[i];
    }
    let running_mean = |i: usize| {
        let a = i.saturating_sub(h);
        let b = (i + h + 1).min(n);
        (prefix[b] - prefix[a]) / (b - a) as f64
    };
    let keep = min_samples.max(n / 5);
    let max_trim = (n - keep) / 2;
    let passes = |i: usize| (running_mean(i) - m).abs() <= tolerance;
    // The guard of h samples past the first passing centre drops the ramp samples that noise
    // let into that running window; a window at the series' own end needs no guard.
    let start = match (0..max_trim).find(|&i| passes(i)) {
        Some(0) => 0,
        Some(i) => (i + h).min(max_trim),
        None => max_trim,
    };
    let end = match (n - max_trim..n).rev().find(|&i| passes(i)) {
        Some(i) if i == n - 1 => n,
        Some(i) => (i + 1 - h).max(n - max_trim),
        None => n - max_trim,
    };

    window_over(times_s, force_n, lo + start, lo + end)
}

/// The window of records `first..end` of `force_n(times_s)` with its statistics (a window
/// chosen by another rule: the steady rule of [`super::steady_rule`]).
pub fn window_over(
    times_s: &[f64],
    force_n: &[f64],
    first: usize,
    end: usize,
) -> Result<SteadyWindow> {
    if !(first < end && end <= force_n.len() && times_s.len() == force_n.len()) {
        return Err(input_error(format!(
            "records {first}..{end} of {} are not a window",
            force_n.len()
        )));
    }
    let w = &force_n[first..end];
    let mean = crate::stats::mean(w);
    let var = crate::stats::sample_variance(w, mean);
    let se = batch_means(w)?;
    Ok(SteadyWindow {
        t0_s: times_s[first],
        t1_s: times_s[end - 1],
        mean_n: mean,
        sd_n: var.sqrt(),
        n_samples: w.len(),
        first_index: first,
        end_index: end,
        se_n: se.se,
        se_df: se.df,
        se_conservative: se.conservative,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// 2 s at 100 Hz: ramp 0 → 1000 N until 0.3 s, plateau 1000 ± 50 N, rise to 2000 N after 1.7 s.
    fn series(seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 50.0).unwrap();
        let t: Vec<f64> = (0..=200).map(|i| i as f64 * 0.01).collect();
        let f = t
            .iter()
            .map(|&t| {
                let base = if t < 0.3 {
                    1000.0 * t / 0.3
                } else if t <= 1.7 {
                    1000.0
                } else {
                    1000.0 + 1000.0 * (t - 1.7) / 0.3
                };
                base + noise.sample(&mut rng)
            })
            .collect();
        (t, f)
    }

    #[test]
    fn window_lies_inside_the_plateau_and_recovers_its_level() {
        for seed in 0..20 {
            let (t, f) = series(seed);
            let w = steady_window(&t, &f, &SteadyWindowOptions::default()).unwrap();
            assert!(
                w.t0_s >= 0.3 - 1e-9 && w.t1_s <= 1.7 + 1e-9,
                "seed {seed}: [{}, {}]",
                w.t0_s,
                w.t1_s
            );
            assert!(
                w.t1_s - w.t0_s > 1.0,
                "seed {seed}: window only [{}, {}]",
                w.t0_s,
                w.t1_s
            );
            assert!(
                (w.mean_n - 1000.0).abs() < 20.0,
                "seed {seed}: mean {}",
                w.mean_n
            );
            assert!((w.sd_n - 50.0).abs() < 10.0, "seed {seed}: sd {}", w.sd_n);
            assert_eq!(w.n_samples, w.end_index - w.first_index);
        }
    }

    #[test]
    fn window_se_allows_for_correlated_noise() {
        // White noise: the batch-means SE is close to sd/√n. AR(1) noise (φ = 0.8, τ = 9):
        // about three times it.
        let (t, f) = series(3);
        let w = steady_window(&t, &f, &SteadyWindowOptions::default()).unwrap();
        let naive = w.sd_n / (w.n_samples as f64).sqrt();
        assert!(
            (w.se_n / naive - 1.0).abs() < 0.4,
            "white: SE {} vs sd/√n {naive}",
            w.se_n
        );
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let e = Normal::new(0.0, 30.0).unwrap();
        let mut v = 0.0;
        let t: Vec<f64> = (0..=400).map(|i| i as f64 * 0.01).collect();
        let f: Vec<f64> = t
            .iter()
            .map(|_| {
                v = 0.8 * v + e.sample(&mut rng);
                1000.0 + v
            })
            .collect();
        let w = steady_window(&t, &f, &SteadyWindowOptions::default()).unwrap();
        let naive = w.sd_n / (w.n_samples as f64).sqrt();
        assert!(
            w.se_n > 2.0 * naive,
            "AR(1): SE {} vs sd/√n {naive}",
            w.se_n
        );
        assert!(w.se_df >= 4.0);
    }

    #[test]
    fn kinematic_limits_bound_the_window() {
        let (t, f) = series(11);
        let options = SteadyWindowOptions {
            immersed_time_s: Some(0.5),
            far_wall_time_s: Some(1.2),
            ..Default::default()
        };
        let w = steady_window(&t, &f, &options).unwrap();
        assert!(
            w.t0_s >= 0.5 - 1e-9 && w.t1_s <= 1.2 + 1e-9,
            "[{}, {}]",
            w.t0_s,
            w.t1_s
        );
        assert!(w.n_samples >= 50, "{} samples", w.n_samples);
        assert!((w.mean_n - 1000.0).abs() < 20.0, "mean {}", w.mean_n);
    }

    #[test]
    fn noiseless_plateau_is_kept_whole() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.01).collect();
        let f: Vec<f64> = t
            .iter()
            .map(|&t| if t < 0.2 { 5000.0 * t } else { 1000.0 })
            .collect();
        let w = steady_window(&t, &f, &SteadyWindowOptions::default()).unwrap();
        assert!(w.t0_s >= 0.2 - 1e-9 && w.t0_s <= 0.25, "t0 {}", w.t0_s);
        assert!((w.t1_s - 0.99).abs() < 1e-9, "t1 {}", w.t1_s);
        assert!((w.mean_n - 1000.0).abs() < 1e-6 && w.sd_n < 1e-6);
    }

    #[test]
    fn too_short_or_malformed_series_is_refused() {
        let t = [0.0, 0.01, 0.02, 0.03];
        let f = [1.0, 2.0, 3.0, 4.0];
        let err = steady_window(&t, &f, &SteadyWindowOptions::default()).unwrap_err();
        assert!(err.to_string().contains("only 4 samples"), "{err}");
        let (t, f) = series(1);
        let late = SteadyWindowOptions {
            immersed_time_s: Some(1.0),
            far_wall_time_s: Some(1.05),
            ..Default::default()
        };
        assert!(steady_window(&t, &f, &late).is_err());
        let inverted = SteadyWindowOptions {
            immersed_time_s: Some(1.5),
            far_wall_time_s: Some(0.5),
            ..Default::default()
        };
        assert!(steady_window(&t, &f, &inverted).is_err());
        assert!(steady_window(&t[1..], &f, &SteadyWindowOptions::default()).is_err());
        let mut nan = f.clone();
        nan[7] = f64::NAN;
        assert!(steady_window(&t, &nan, &SteadyWindowOptions::default()).is_err());
    }
}
