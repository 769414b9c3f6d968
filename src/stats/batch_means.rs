//! The standard error of the mean of an autocorrelated series, by batch means.
//!
//! Successive samples of a force series are correlated, so `sd/√n` understates the error of
//! their mean by `√τ`, τ the integrated autocorrelation time (for AR(1) with coefficient φ,
//! τ = (1 + φ)/(1 − φ): a factor 3 at φ = 0.8).
//!
//! Rule ([`batch_means`]):
//! 1. τ̂ from the sample autocovariances by Geyer's initial monotone sequence (sums of
//!    adjacent pairs of lags while positive, forced non-increasing).
//! 2. Batches of length `b ≥ 3 τ̂` (a batch of b samples understates its variance by about
//!    τ/(2b): 17 % at 3τ̂ in the variance, 8 % in the SE). If that leaves at least
//!    [`MIN_BATCHES`] batches, the SE is that of the batch means: `sd(batch means)/√m`, with
//!    `m − 1` degrees of freedom.
//! 3. Otherwise the series is too short to measure its own correlation well (τ̂ itself is
//!    biased low in a series of a few τ) and the result is flagged `conservative`: the largest
//!    of (a) batch means over five batches, (b) `sd·√(τ̂/n)`, (c) the exact SE of the mean of
//!    an AR(1) series whose coefficient is the lag-1 autocorrelation with Kendall's bias
//!    correction `(n r₁ + 1)/(n − 3)` (capped at 0.95, and its variance corrected for the
//!    mean's share), never more than the sample sd (an effective sample size of one); with
//!    four degrees of freedom (the five batches'). On AR(1) series of 20–60 samples this
//!    rule's SE averages within about 10 % of the true one at φ = 0 … 0.8.

use super::input;
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// Fewest batches the batch-means SE is formed from.
pub const MIN_BATCHES: usize = 5;
/// Batch length in units of the integrated autocorrelation time.
pub const BATCH_LENGTH_PER_TAU: f64 = 3.0;
/// Upper limit of the AR(1) coefficient in the short-series fallback.
const MAX_AR1: f64 = 0.95;

const WHAT: &str = "batch means";

/// The mean of a series and its standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSe {
    /// Mean of the series.
    pub mean: f64,
    /// Standard error of the mean (see the module doc for the rule).
    pub se: f64,
    /// Degrees of freedom of `se` (batches − 1).
    pub df: f64,
    /// `sd/√n`, the SE the samples would have were they independent.
    pub naive_se: f64,
    /// Integrated autocorrelation time τ̂, samples (≥ 1).
    pub tau_int: f64,
    /// Samples per batch.
    pub batch_length: usize,
    /// Batches.
    pub batches: usize,
    /// True where the series was shorter than [`MIN_BATCHES`] batches of 3τ̂ and `se` is the
    /// conservative fallback.
    pub conservative: bool,
}

/// Sample autocovariances of `x` about its mean (divisor n), computed lag by lag.
struct Autocovariance {
    centred: Vec<f64>,
}

impl Autocovariance {
    fn new(x: &[f64], mean: f64) -> Self {
        Self {
            centred: x.iter().map(|v| v - mean).collect(),
        }
    }

    fn at(&self, lag: usize) -> f64 {
        let c = &self.centred;
        let n = c.len();
        if lag >= n {
            return 0.0;
        }
        c[..n - lag]
            .iter()
            .zip(&c[lag..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / n as f64
    }
}

fn mean_of(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

fn check(x: &[f64]) -> Result<()> {
    if x.len() < 2 {
        return Err(input(
            WHAT,
            format!("{} samples: a standard error needs at least 2", x.len()),
        ));
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(input(WHAT, format!("sample {i} is not finite")));
    }
    Ok(())
}

/// Geyer's initial monotone sequence estimate of τ on the autocovariances.
fn tau_from(acov: &Autocovariance, n: usize) -> f64 {
    let g0 = acov.at(0);
    if g0 <= 0.0 {
        return 1.0;
    }
    let mut sum = -g0;
    let mut previous = f64::INFINITY;
    let mut k = 0;
    while 2 * k + 1 < n {
        let pair = acov.at(2 * k) + acov.at(2 * k + 1);
        if pair <= 0.0 {
            break;
        }
        let pair = pair.min(previous);
        previous = pair;
        sum += 2.0 * pair;
        k += 1;
    }
    (sum / g0).max(1.0)
}

/// The integrated autocorrelation time τ = 1 + 2 Σ ρ(t) of `x`, in samples (≥ 1), by Geyer's
/// initial monotone sequence. Needs at least 2 finite samples.
pub fn integrated_autocorrelation_time(x: &[f64]) -> Result<f64> {
    check(x)?;
    let acov = Autocovariance::new(x, mean_of(x));
    Ok(tau_from(&acov, x.len()))
}

/// SE of the mean from `batches` equal batches (the remainder split between the two ends).
fn batch_se(x: &[f64], batches: usize) -> (f64, usize) {
    let length = x.len() / batches;
    let offset = (x.len() - batches * length) / 2;
    let means: Vec<f64> = (0..batches)
        .map(|j| mean_of(&x[offset + j * length..offset + (j + 1) * length]))
        .collect();
    let m = mean_of(&means);
    let var = means.iter().map(|b| (b - m).powi(2)).sum::<f64>() / (batches - 1) as f64;
    ((var / batches as f64).sqrt(), length)
}

/// The AR(1) coefficient of a series of `n` whose lag-1 autocorrelation is `r1`, with
/// Kendall's bias correction `(n r₁ + 1)/(n − 3)`, in `[0, MAX_AR1]`.
pub(crate) fn corrected_ar1(r1: f64, n: usize) -> f64 {
    ((n as f64 * r1 + 1.0) / (n as f64 - 3.0)).clamp(0.0, MAX_AR1)
}

/// n·Var(mean)/σ² of an AR(1) series of `n` samples with coefficient `phi` ∈ [0, 1).
fn ar1_variance_factor(phi: f64, n: usize) -> f64 {
    let mut sum = 0.0;
    let mut power = 1.0;
    for t in 1..n {
        power *= phi;
        if power < 1e-16 {
            break;
        }
        sum += (1.0 - t as f64 / n as f64) * power;
    }
    1.0 + 2.0 * sum
}

/// The mean of `x` and its standard error by batch means (see the module doc for the rule
/// and its short-series fallback). Needs at least 2 finite samples.
pub fn batch_means(x: &[f64]) -> Result<MeanSe> {
    check(x)?;
    let n = x.len();
    let mean = mean_of(x);
    let acov = Autocovariance::new(x, mean);
    let sd = (acov.at(0) * n as f64 / (n - 1) as f64).sqrt();
    let naive_se = sd / (n as f64).sqrt();
    let tau = tau_from(&acov, n);
    let length = (BATCH_LENGTH_PER_TAU * tau).ceil() as usize;
    let batches = n / length.max(1);
    if batches >= MIN_BATCHES {
        let (se, batch_length) = batch_se(x, batches);
        return Ok(MeanSe {
            mean,
            se,
            df: (batches - 1) as f64,
            naive_se,
            tau_int: tau,
            batch_length,
            batches,
            conservative: false,
        });
    }
    // Too short for the rule: the largest of three estimates, none above sd.
    let batches = if n >= 2 * MIN_BATCHES { MIN_BATCHES } else { n };
    let (se_batches, batch_length) = batch_se(x, batches);
    let se_tau = sd * (tau / n as f64).sqrt();
    let se_ar1 = if n >= 8 && acov.at(0) > 0.0 {
        let r1 = acov.at(1) / acov.at(0);
        let phi = corrected_ar1(r1, n);
        let f = ar1_variance_factor(phi, n);
        // E[s²] = σ² (n − f)/(n − 1) for a series with this correlation.
        let sigma2 = sd * sd * (n - 1) as f64 / (n as f64 - f).max(1.0);
        (sigma2 * f / n as f64).sqrt()
    } else {
        0.0
    };
    Ok(MeanSe {
        mean,
        se: se_batches.max(se_tau).max(se_ar1).min(sd),
        df: (batches - 1) as f64,
        naive_se,
        tau_int: tau,
        batch_length,
        batches,
        conservative: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// A stationary AR(1) series x_t = φ x_{t−1} + e_t with unit innovations.
    fn ar1(n: usize, phi: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let e = |rng: &mut ChaCha8Rng| -> f64 { StandardNormal.sample(rng) };
        let mut v = e(rng) / (1.0 - phi * phi).sqrt();
        (0..n)
            .map(|_| {
                let x = v;
                v = phi * v + e(rng);
                x
            })
            .collect()
    }

    /// The exact sd of the mean of `n` samples of that series.
    fn true_se(n: usize, phi: f64) -> f64 {
        (ar1_variance_factor(phi, n) / (1.0 - phi * phi) / n as f64).sqrt()
    }

    struct Replicates {
        mean_se: f64,
        mean_naive: f64,
        sd_of_means: f64,
        conservative: usize,
    }

    fn replicate(n: usize, phi: f64, reps: usize, seed: u64) -> Replicates {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut se, mut naive, mut means, mut conservative) = (0.0, 0.0, Vec::new(), 0);
        for _ in 0..reps {
            let r = batch_means(&ar1(n, phi, &mut rng)).unwrap();
            se += r.se;
            naive += r.naive_se;
            means.push(r.mean);
            conservative += usize::from(r.conservative);
        }
        let m = mean_of(&means);
        let sd = (means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (reps - 1) as f64).sqrt();
        Replicates {
            mean_se: se / reps as f64,
            mean_naive: naive / reps as f64,
            sd_of_means: sd,
            conservative,
        }
    }

    #[test]
    fn long_ar1_series_se_matches_the_spread_of_its_means() {
        let (n, phi) = (2000, 0.8);
        let r = replicate(n, phi, 300, 7);
        let truth = true_se(n, phi);
        // The simulation agrees with the analytic sd of the mean (300 replicates: ±8 %).
        assert!(
            (r.sd_of_means / truth - 1.0).abs() < 0.15,
            "sd of means {} vs analytic {truth}",
            r.sd_of_means
        );
        assert_eq!(r.conservative, 0, "a 2000-sample series is long enough");
        let ratio = r.mean_se / truth;
        assert!((0.85..1.1).contains(&ratio), "mean SE / true SE = {ratio}");
        // sd/√n misses the correlation by √((1 + φ)/(1 − φ)) = 3.
        let under = truth / r.mean_naive;
        assert!((under - 3.0).abs() < 0.15, "true / naive = {under}");
    }

    #[test]
    fn short_ar1_series_is_flagged_and_not_understated() {
        // A steady window of 60 samples with τ = 9: the fallback carries it.
        let (n, phi) = (60, 0.8);
        let r = replicate(n, phi, 1000, 11);
        let truth = true_se(n, phi);
        assert!(r.conservative > 600, "{} of 1000 flagged", r.conservative);
        let ratio = r.mean_se / truth;
        assert!((0.9..1.3).contains(&ratio), "mean SE / true SE = {ratio}");
        let under = truth / r.mean_naive;
        assert!((2.7..3.5).contains(&under), "true / naive = {under}");
    }

    #[test]
    fn independent_samples_get_the_naive_se() {
        let r = replicate(1000, 0.0, 200, 3);
        let truth = true_se(1000, 0.0);
        assert_eq!(r.conservative, 0);
        assert!(
            (r.mean_se / truth - 1.0).abs() < 0.06,
            "{} vs {truth}",
            r.mean_se
        );
        assert!((r.mean_naive / truth - 1.0).abs() < 0.03);
        let short = replicate(40, 0.0, 500, 4);
        let ratio = short.mean_se / true_se(40, 0.0);
        assert!((0.9..1.15).contains(&ratio), "40 samples: {ratio}");
    }

    #[test]
    fn tau_of_ar1_is_close_to_its_formula() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let tau = integrated_autocorrelation_time(&ar1(20_000, 0.8, &mut rng)).unwrap();
        assert!((tau - 9.0).abs() < 1.0, "tau {tau}");
        let tau = integrated_autocorrelation_time(&ar1(20_000, 0.0, &mut rng)).unwrap();
        assert!((tau - 1.0).abs() < 0.15, "tau {tau}");
    }

    #[test]
    fn constant_series_has_zero_se_and_bad_input_is_refused() {
        let r = batch_means(&[3.0; 50]).unwrap();
        assert_eq!((r.mean, r.se, r.tau_int), (3.0, 0.0, 1.0));
        assert!(batch_means(&[1.0]).is_err());
        assert!(batch_means(&[1.0, f64::NAN, 2.0]).is_err());
        let tiny = batch_means(&[1.0, 2.0, 4.0]).unwrap();
        assert!(tiny.conservative && tiny.se > 0.0 && tiny.df == 2.0);
    }
}
