//! Paired draft differences on a shared bed (`docs/statistics.md#paired-differences`).
//!
//! Every design of a comparison is pulled through the same bed at the same speed, so their
//! force records are taken at the same times and tool positions. What a pass's draft does
//! because of the bed — a denser patch, a slow rise as the soil ahead is pushed towards the
//! far wall — every design meets at the same place. The record-by-record difference from the
//! reference design cancels it, and the mean of that difference over the two passes' common
//! steady window has a standard error (batch means of the difference series) several times
//! smaller than the two passes' own. The inference is conditional on the bed: whether the
//! difference holds on other beds needs replicate beds (the bed × design interaction).

use super::tool_pass::{ForceSample, TillResult};
use crate::stats::{MeanSe, batch_means};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Fewest common records a paired difference is formed from.
pub const MIN_PAIRED_SAMPLES: usize = 6;
/// Two records are the same instant when their times differ by less than this, s.
const SAME_TIME_S: f64 = 1e-9;

/// One design's draft against the reference's on the same bed, record by record.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PairedDifference {
    /// The design.
    pub design: String,
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Bed seed both passes share.
    pub seed: u64,
    /// Common records.
    pub samples: usize,
    /// The common window, s (the intersection of the two steady windows).
    pub window_s: [f64; 2],
    /// The reference's mean draft over the common records, N.
    pub reference_n: f64,
    /// Mean of design − reference over the common records, N (negative: lower draft).
    pub mean_n: f64,
    /// Its batch-means standard error, N.
    pub se_n: f64,
    /// Degrees of freedom of `se_n`.
    pub df: f64,
    /// The batch rule's conservative fallback gave `se_n` (a short window).
    pub conservative: bool,
    /// Comparisons at this speed the interval and p are adjusted for (Bonferroni).
    pub comparisons: usize,
    /// Simultaneous interval of `mean_n`, N.
    pub interval_n: [f64; 2],
    /// Two-sided p, Bonferroni-adjusted.
    pub p: f64,
}

fn draft(s: &ForceSample) -> f64 {
    -s.force_n[0]
}

/// The paired differences of every design against `reference` at each speed where both ran
/// on the same bed seed, at simultaneous confidence `confidence` over the designs at a speed.
/// `series[i]` are the records of `cases[i]`; a pair whose records do not line up (another
/// time step or save interval) or share fewer than [`MIN_PAIRED_SAMPLES`] in their common
/// window is left out.
pub fn paired_differences(
    cases: &[TillResult],
    series: &[Vec<ForceSample>],
    reference: &str,
    confidence: f64,
) -> Vec<PairedDifference> {
    let mut out: Vec<PairedDifference> = Vec::new();
    for (i, c) in cases.iter().enumerate() {
        if c.design == reference {
            continue;
        }
        let Some(r) = cases
            .iter()
            .position(|r| r.design == reference && r.speed_kmh == c.speed_kmh && r.seed == c.seed)
        else {
            continue;
        };
        let (Some(own), Some(base)) = (series.get(i), series.get(r)) else {
            continue;
        };
        let Some(d) = difference(own, base, c.window_s, cases[r].window_s) else {
            continue;
        };
        out.push(PairedDifference {
            design: c.design.clone(),
            speed_kmh: c.speed_kmh,
            seed: c.seed,
            samples: d.samples,
            window_s: d.window_s,
            reference_n: d.reference_n,
            mean_n: d.mean.mean,
            se_n: d.mean.se,
            df: d.mean.df,
            conservative: d.mean.conservative,
            comparisons: 0,
            interval_n: [f64::NAN; 2],
            p: f64::NAN,
        });
    }
    // Bonferroni over the designs compared at a speed on a bed.
    let alpha = 1.0 - confidence;
    for k in 0..out.len() {
        let m = out
            .iter()
            .filter(|d| d.speed_kmh == out[k].speed_kmh && d.seed == out[k].seed)
            .count();
        let d = &mut out[k];
        d.comparisons = m;
        (d.interval_n, d.p) = bonferroni_t(d.mean_n, d.se_n, d.df, m, alpha);
    }
    out
}

/// `own` − `base` record by record over the intersection of their windows (s): the two passes'
/// records must be taken at the same times (one bed, step and save interval).
#[derive(Debug, Clone, Copy)]
pub struct Difference {
    /// Common records.
    pub samples: usize,
    /// The common window, s.
    pub window_s: [f64; 2],
    /// `base`'s mean draft over the common records, N.
    pub reference_n: f64,
    /// The mean of the difference series and its batch-means standard error, N.
    pub mean: MeanSe,
}

/// The draft difference `own` − `base` over the common window of `own_window_s` and
/// `base_window_s`; `None` where the records do not line up or share fewer than
/// [`MIN_PAIRED_SAMPLES`].
pub fn difference(
    own: &[ForceSample],
    base: &[ForceSample],
    own_window_s: [f64; 2],
    base_window_s: [f64; 2],
) -> Option<Difference> {
    let lo = own_window_s[0].max(base_window_s[0]);
    let hi = own_window_s[1].min(base_window_s[1]);
    let pairs: Vec<(f64, f64)> = own
        .iter()
        .zip(base)
        .take_while(|(a, b)| (a.t_s - b.t_s).abs() < SAME_TIME_S)
        .filter(|(a, _)| a.t_s >= lo - SAME_TIME_S && a.t_s <= hi + SAME_TIME_S)
        .map(|(a, b)| (draft(a), draft(b)))
        .collect();
    if pairs.len() < MIN_PAIRED_SAMPLES {
        return None;
    }
    let diff: Vec<f64> = pairs.iter().map(|(a, b)| a - b).collect();
    let mean = batch_means(&diff).ok()?;
    Some(Difference {
        samples: pairs.len(),
        window_s: [lo, hi],
        reference_n: pairs.iter().map(|(_, b)| b).sum::<f64>() / pairs.len() as f64,
        mean,
    })
}

/// The t interval of `mean` ± its `se` on `df` degrees of freedom at simultaneous level
/// 1 − `alpha` over `m` comparisons (Bonferroni), and its two-sided p adjusted the same way.
pub fn bonferroni_t(mean: f64, se: f64, df: f64, m: usize, alpha: f64) -> ([f64; 2], f64) {
    let Ok(t) = StudentsT::new(0.0, 1.0, df.max(1.0)) else {
        return ([f64::NAN; 2], f64::NAN);
    };
    let q = t.inverse_cdf(1.0 - alpha / (2.0 * m as f64));
    let p = if se > 0.0 {
        2.0 * (1.0 - t.cdf((mean / se).abs()))
    } else if mean == 0.0 {
        1.0
    } else {
        0.0
    };
    ([mean - q * se, mean + q * se], (p * m as f64).min(1.0))
}

/// One design's paired difference from the reference pooled over replicate beds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PooledDifference {
    /// The design.
    pub design: String,
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// The beds' seeds.
    pub seeds: Vec<u64>,
    /// Mean over the beds of the reference's draft in the common windows, N.
    pub reference_n: f64,
    /// Mean over the beds of design − reference, N (each bed weighs the same: a bed is one
    /// draw of the bed population).
    pub mean_n: f64,
    /// Its standard error from the noise within the passes, √(Σ SE_b²) / B, N.
    pub se_n: f64,
    /// Welch–Satterthwaite degrees of freedom of `se_n`.
    pub df: f64,
    /// Cochran's Q test of the beds' agreement (χ², B − 1 df): a small p says the difference
    /// changes from bed to bed beyond the within-pass noise, and `se_n` understates the
    /// uncertainty for other beds.
    pub heterogeneity_p: f64,
    /// Comparisons at this speed the interval and p are adjusted for (Bonferroni).
    pub comparisons: usize,
    /// Simultaneous interval of `mean_n`, N.
    pub interval_n: [f64; 2],
    /// Two-sided p, Bonferroni-adjusted.
    pub p: f64,
}

/// The paired differences of each design and speed with two or more beds, pooled over the
/// beds ([`PooledDifference`]), at simultaneous confidence `confidence` over the designs at a
/// speed.
pub fn pooled_over_beds(paired: &[PairedDifference], confidence: f64) -> Vec<PooledDifference> {
    let mut out: Vec<PooledDifference> = Vec::new();
    for d in paired {
        if out
            .iter()
            .any(|p| p.design == d.design && p.speed_kmh == d.speed_kmh)
        {
            continue;
        }
        let beds: Vec<&PairedDifference> = paired
            .iter()
            .filter(|b| b.design == d.design && b.speed_kmh == d.speed_kmh)
            .collect();
        if beds.len() < 2 {
            continue;
        }
        let n = beds.len() as f64;
        let var: f64 = beds.iter().map(|b| b.se_n * b.se_n).sum();
        let df_den: f64 = beds.iter().map(|b| b.se_n.powi(4) / b.df.max(1.0)).sum();
        let weights: Vec<f64> = beds.iter().map(|b| 1.0 / (b.se_n * b.se_n)).collect();
        let weighted = beds
            .iter()
            .zip(&weights)
            .map(|(b, w)| w * b.mean_n)
            .sum::<f64>()
            / weights.iter().sum::<f64>();
        let q: f64 = beds
            .iter()
            .zip(&weights)
            .map(|(b, w)| w * (b.mean_n - weighted).powi(2))
            .sum();
        let heterogeneity_p = statrs::distribution::ChiSquared::new(n - 1.0)
            .map(|c| 1.0 - c.cdf(q))
            .unwrap_or(f64::NAN);
        out.push(PooledDifference {
            design: d.design.clone(),
            speed_kmh: d.speed_kmh,
            seeds: beds.iter().map(|b| b.seed).collect(),
            reference_n: beds.iter().map(|b| b.reference_n).sum::<f64>() / n,
            mean_n: beds.iter().map(|b| b.mean_n).sum::<f64>() / n,
            se_n: var.sqrt() / n,
            df: if df_den > 0.0 {
                var * var / df_den
            } else {
                1.0
            },
            heterogeneity_p,
            comparisons: 0,
            interval_n: [f64::NAN; 2],
            p: f64::NAN,
        });
    }
    let alpha = 1.0 - confidence;
    for k in 0..out.len() {
        let m = out
            .iter()
            .filter(|d| d.speed_kmh == out[k].speed_kmh)
            .count();
        let d = &mut out[k];
        d.comparisons = m;
        (d.interval_n, d.p) = bonferroni_t(d.mean_n, d.se_n, d.df, m, alpha);
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::scenario::soil_bin::tool_pass::tests::{example, records};

    /// Records of a pass on the bed of `records(seed)` with the draft moved by `offset` and a
    /// design's own small noise.
    pub(crate) fn shifted(seed: u64, offset: f64, own: u64) -> Vec<ForceSample> {
        let noise = records(own);
        records(seed)
            .into_iter()
            .zip(noise)
            .map(|(mut s, n)| {
                // `records` noise is about 1000 ± 56 N; a tenth of it is the design's own.
                s.force_n[0] -= offset + 0.1 * (-n.force_n[0] - 1000.0);
                s
            })
            .collect()
    }

    #[test]
    fn a_small_difference_the_passes_noise_hides_is_resolved_when_paired() {
        let css = records(7);
        let lower = shifted(7, -30.0, 8);
        let same = shifted(7, 0.0, 9);
        let cases = vec![
            example("CSS", 5.0, 1000.0, 40.0),
            example("CBSH", 5.0, 970.0, 40.0),
            example("CBSA", 5.0, 1000.0, 40.0),
        ];
        let series = vec![css.clone(), lower, same];
        let d = paired_differences(&cases, &series, "CSS", 0.95);
        assert_eq!(d.len(), 2);
        let (h, a) = (&d[0], &d[1]);
        // Window 0.3–0.9 s: 61 common records; two comparisons at 5 km/h.
        assert_eq!(
            (h.design.as_str(), h.samples, h.comparisons),
            ("CBSH", 61, 2)
        );
        // −30 N with an SE of a tenth of the pass noise (a few N): far from 0; the unpaired
        // SEs of 40 N each could not tell.
        assert!((h.mean_n + 30.0).abs() < 4.0, "{h:?}");
        assert!(
            h.se_n < 4.0 && h.interval_n[1] < 0.0 && h.p < 0.001,
            "{h:?}"
        );
        assert!(
            a.interval_n[0] < 0.0 && a.interval_n[1] > 0.0 && a.p > 0.05,
            "{a:?}"
        );
        let base: f64 = css
            .iter()
            .filter(|s| s.t_s > 0.3 - 1e-9 && s.t_s < 0.9 + 1e-9)
            .map(draft)
            .sum::<f64>()
            / 61.0;
        assert!((h.reference_n - base).abs() < 1e-9);
    }

    fn difference(design: &str, seed: u64, mean_n: f64, se_n: f64) -> PairedDifference {
        PairedDifference {
            design: design.into(),
            speed_kmh: 5.0,
            seed,
            samples: 30,
            window_s: [0.3, 0.6],
            reference_n: 2000.0,
            mean_n,
            se_n,
            df: 4.0,
            conservative: false,
            comparisons: 2,
            interval_n: [f64::NAN; 2],
            p: f64::NAN,
        }
    }

    #[test]
    fn differences_on_two_beds_pool_to_half_the_variance_and_flag_disagreement() {
        // The session-20 numbers: CBSA − CSS at 5 km/h on two beds.
        let paired = vec![
            difference("CBSA", 1, -121.0, 58.0),
            difference("CBSA", 2, -134.0, 62.0),
            difference("CBSH", 1, -111.0, 84.0),
            difference("CBSH", 2, 300.0, 20.0),
            difference("CBSX", 1, -50.0, 10.0),
        ];
        let pooled = pooled_over_beds(&paired, 0.95);
        assert_eq!(pooled.len(), 2, "a design on one bed is not pooled");
        let a = &pooled[0];
        assert_eq!((a.design.as_str(), a.seeds.clone()), ("CBSA", vec![1, 2]));
        assert!((a.mean_n + 127.5).abs() < 1e-9);
        // √(58² + 62²) / 2 = 42.45 N on 4 + 4 − ε Welch–Satterthwaite df.
        assert!((a.se_n - 42.45).abs() < 0.01, "{a:?}");
        assert!(a.df > 7.9 && a.df < 8.0, "{a:?}");
        // Bonferroni over the two pooled designs: t(0.9875, 7.98) ≈ 2.75.
        assert!(a.interval_n[1] < 0.0 && a.interval_n[0] > -127.5 - 3.0 * 42.45);
        assert!(a.interval_n[0] < -127.5 - 2.6 * 42.45, "{a:?}");
        assert!(a.heterogeneity_p > 0.8, "the beds agree: {a:?}");
        let h = &pooled[1];
        assert!(h.heterogeneity_p < 1e-4, "−111 ± 84 vs +300 ± 20: {h:?}");
    }

    #[test]
    fn passes_on_other_beds_or_records_are_not_paired() {
        let mut other_bed = example("CBSH", 5.0, 970.0, 40.0);
        other_bed.seed = 2;
        let other_speed = example("CBSA", 7.0, 970.0, 40.0);
        let cases = vec![example("CSS", 5.0, 1000.0, 40.0), other_bed, other_speed];
        let series = vec![records(1), records(1), records(1)];
        assert!(paired_differences(&cases, &series, "CSS", 0.95).is_empty());
        // Records at other times (another save interval) do not line up.
        let cases = vec![
            example("CSS", 5.0, 1000.0, 40.0),
            example("CBSH", 5.0, 970.0, 40.0),
        ];
        let mut late = records(1);
        for s in &mut late {
            s.t_s += 0.005;
        }
        assert!(paired_differences(&cases, &[records(1), late], "CSS", 0.95).is_empty());
    }
}
