//! Is a pass steady? The rule of `docs/convergence.md`, fixed before the convergence runs.
//!
//! Candidate windows start and end on a grid of travel (25 mm) and span at least 300 mm. On a
//! window the draft's least-squares trend along travel has an autocorrelation-aware standard
//! error ([`crate::stats::linear_trend`]); the window is steady when the slope's 95 % interval
//! lies inside ±2 % of the window's mean draft per 100 mm. The pass's steady window is the
//! earliest-starting steady candidate, and of those the longest.
//!
//! [`SteadyRule::assess`] judges a finished record; [`SteadyRule::assess_ending_at_last`] judges
//! only the windows that end at the last record, which is what a pass run until steady asks
//! while it runs.

use crate::error::{Error, Result};
use crate::stats::{batch_means, linear_trend};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// The rule's constants (`docs/convergence.md`; not to be tuned after seeing data).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyRule {
    /// Grid of window starts and ends along travel, m.
    pub grid_m: f64,
    /// Shortest window, m of travel.
    pub min_span_m: f64,
    /// Allowed drift: fraction of the window mean per `per_m` of travel.
    pub tolerance_fraction: f64,
    /// Travel the tolerance is stated per, m.
    pub per_m: f64,
    /// Two-sided confidence of the slope's interval.
    pub confidence: f64,
}

impl Default for SteadyRule {
    fn default() -> Self {
        Self {
            grid_m: 0.025,
            min_span_m: 0.3,
            tolerance_fraction: 0.02,
            per_m: 0.1,
            confidence: 0.95,
        }
    }
}

/// What the rule says of a pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Steadiness {
    /// True when some window passed the rule.
    pub steady: bool,
    /// The steady window (or, for a pass that is not steady, the candidate closest to passing;
    /// the whole record when no candidate is long enough): its start, mm of travel.
    pub from_travel_mm: f64,
    /// Its end, mm of travel.
    pub to_travel_mm: f64,
    /// Mean draft over it, N.
    pub mean_n: f64,
    /// Batch-means standard error of that mean, N.
    pub se_n: f64,
    /// The draft's slope along travel, N per 100 mm.
    pub slope_n_per_100mm: f64,
    /// Half width of the slope's interval, N per 100 mm.
    pub slope_half_width_n_per_100mm: f64,
    /// The rule's limit on |slope| + half width over this window, N per 100 mm.
    pub limit_n_per_100mm: f64,
    /// Records in the window.
    pub records: usize,
    /// The window is records `first_record..end_record` of the series judged.
    pub first_record: usize,
    /// One past its last record.
    pub end_record: usize,
}

impl Steadiness {
    /// How far the slope's interval reaches against the limit (≤ 1: steady).
    pub fn ratio(&self) -> f64 {
        (self.slope_n_per_100mm.abs() + self.slope_half_width_n_per_100mm) / self.limit_n_per_100mm
    }

    /// "steady from 250 mm" or "not steady", for tables.
    pub fn label(&self) -> String {
        if self.steady {
            format!("steady from {:.0} mm", self.from_travel_mm)
        } else {
            "not steady".into()
        }
    }
}

fn input(message: String) -> Error {
    Error::Input {
        file: "steady rule".into(),
        message,
    }
}

impl SteadyRule {
    /// Judges the whole record: `travel_m` (increasing) and `draft_n`, one value per record,
    /// already restricted to the kinematic window. At least 4 records.
    pub fn assess(&self, travel_m: &[f64], draft_n: &[f64]) -> Result<Steadiness> {
        self.search(travel_m, draft_n, false)
    }

    /// Judges the records whose travel lies in `[from_m, to_m]`: what a pass would report had
    /// its kinematic window started at `from_m` and its travel limit been `to_m` (a shorter bin,
    /// or one whose far wall should not be reached).
    pub fn assess_between(
        &self,
        travel_m: &[f64],
        draft_n: &[f64],
        from_m: f64,
        to_m: f64,
    ) -> Result<Steadiness> {
        let keep: Vec<usize> = (0..travel_m.len().min(draft_n.len()))
            .filter(|&k| travel_m[k] >= from_m - 1e-9 && travel_m[k] <= to_m + 1e-9)
            .collect();
        let x: Vec<f64> = keep.iter().map(|&k| travel_m[k]).collect();
        let y: Vec<f64> = keep.iter().map(|&k| draft_n[k]).collect();
        self.assess(&x, &y)
    }

    /// Judges only the windows that end at the last record.
    pub fn assess_ending_at_last(&self, travel_m: &[f64], draft_n: &[f64]) -> Result<Steadiness> {
        self.search(travel_m, draft_n, true)
    }

    fn search(&self, x: &[f64], y: &[f64], ending_at_last: bool) -> Result<Steadiness> {
        if x.len() != y.len() || x.len() < 4 {
            return Err(input(format!(
                "{} travel and {} draft values: need as many of each, at least 4",
                x.len(),
                y.len()
            )));
        }
        if x.windows(2)
            .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
            || y.iter().any(|v| !v.is_finite())
        {
            return Err(input(
                "travel must increase and every draft be a finite number".into(),
            ));
        }
        let g = self.grid_m;
        // Grid nodes relative to the first record, so a record sits at or after its node.
        let origin = x[0];
        let node = |k: usize| origin + k as f64 * g;
        let nodes = ((x[x.len() - 1] - origin) / g + 1e-9).floor() as usize;
        let min_k = (self.min_span_m / g - 1e-9).ceil() as usize;
        let mut best: Option<Steadiness> = None;
        let mut first_steady: Option<Steadiness> = None;
        for a in 0..=nodes {
            let ends: Box<dyn Iterator<Item = usize>> = if ending_at_last {
                Box::new(std::iter::once(nodes))
            } else {
                Box::new((a + min_k..=nodes).rev())
            };
            for b in ends {
                if b < a + min_k {
                    continue;
                }
                let lo = x.partition_point(|&v| v < node(a) - 1e-12);
                let hi = if ending_at_last && b == nodes {
                    x.len()
                } else {
                    x.partition_point(|&v| v <= node(b) + 1e-12)
                };
                if hi < lo + 4 {
                    continue;
                }
                let s = self.judge(x, y, lo..hi, node(a), node(b).max(x[hi - 1]))?;
                if s.steady {
                    // Ends run from the farthest down: the first steady one is the longest.
                    first_steady = Some(s);
                    break;
                }
                if best.as_ref().is_none_or(|b| s.ratio() < b.ratio()) {
                    best = Some(s);
                }
            }
            if first_steady.is_some() {
                break;
            }
        }
        match first_steady.or(best) {
            Some(s) => Ok(s),
            // No candidate is long enough: the whole record, never steady.
            None => {
                let s = self.judge(x, y, 0..x.len(), x[0], x[x.len() - 1])?;
                Ok(Steadiness { steady: false, ..s })
            }
        }
    }

    /// The rule on one window of records.
    fn judge(
        &self,
        x: &[f64],
        y: &[f64],
        records: std::ops::Range<usize>,
        from: f64,
        to: f64,
    ) -> Result<Steadiness> {
        let (first_record, end_record) = (records.start, records.end);
        let (x, y) = (&x[records.clone()], &y[records]);
        let trend = linear_trend(x, y)?;
        let mean = crate::stats::mean(y);
        let t = StudentsT::new(0.0, 1.0, trend.df)
            .map_err(|e| input(format!("Student t on {} df: {e}", trend.df)))?
            .inverse_cdf(0.5 + 0.5 * self.confidence);
        let per = self.per_m;
        let slope = trend.slope * per;
        let half = t * trend.se * per;
        let limit = self.tolerance_fraction * mean.abs();
        Ok(Steadiness {
            steady: slope.abs() + half <= limit && to - from >= self.min_span_m - 1e-9,
            from_travel_mm: from * 1e3,
            to_travel_mm: to * 1e3,
            mean_n: mean,
            se_n: batch_means(y)?.se,
            slope_n_per_100mm: slope,
            slope_half_width_n_per_100mm: half,
            limit_n_per_100mm: limit,
            records: y.len(),
            first_record,
            end_record,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Records every 5 mm over `len_m`, draft `f(x)` plus independent noise of sd `sd`.
    fn series(len_m: f64, sd: f64, seed: u64, f: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sd).unwrap();
        let x: Vec<f64> = (0..=(len_m / 0.005).round() as usize)
            .map(|i| i as f64 * 0.005)
            .collect();
        let y = x.iter().map(|&v| f(v) + noise.sample(&mut rng)).collect();
        (x, y)
    }

    #[test]
    fn a_flat_draft_is_steady_from_its_start() {
        let (x, y) = series(0.6, 20.0, 1, |_| 2000.0);
        let s = SteadyRule::default().assess(&x, &y).unwrap();
        assert!(s.steady, "{s:?}");
        assert_eq!(s.from_travel_mm, 0.0);
        // The longest window from the start: the whole 600 mm.
        assert!((s.to_travel_mm - 600.0).abs() < 1e-6, "{s:?}");
        assert!((s.mean_n - 2000.0).abs() < 5.0, "{s:?}");
        // Limit 2 % of 2000 N = 40 N per 100 mm.
        assert!((s.limit_n_per_100mm - 40.0).abs() < 0.2);
    }

    #[test]
    fn a_draft_rising_3_percent_per_100_mm_is_not_steady() {
        // 60 N per 100 mm on 2000 N: beyond the 40 N allowed even without noise.
        let (x, y) = series(0.6, 5.0, 2, |v| 2000.0 + 600.0 * v);
        let s = SteadyRule::default().assess(&x, &y).unwrap();
        assert!(!s.steady, "{s:?}");
        assert!((s.slope_n_per_100mm - 60.0).abs() < 3.0, "{s:?}");
        assert!(s.ratio() > 1.0);
    }

    #[test]
    fn a_ramp_then_a_plateau_is_steady_from_the_plateau() {
        // Rises to 2000 N over the first 150 mm, flat after: steady from within a grid node or
        // two of the plateau, not from the start (a window from 125 mm carries 25 mm of the
        // ramp over 575 mm, a slope inside the 2 % tolerance).
        let (x, y) = series(0.7, 10.0, 3, |v| 2000.0 * (v / 0.15).min(1.0));
        let s = SteadyRule::default().assess(&x, &y).unwrap();
        assert!(s.steady, "{s:?}");
        assert!(
            (100.0..=175.0).contains(&s.from_travel_mm),
            "steady from {} mm",
            s.from_travel_mm
        );
    }

    #[test]
    fn a_record_shorter_than_300_mm_is_never_steady() {
        let (x, y) = series(0.25, 1.0, 4, |_| 2000.0);
        let s = SteadyRule::default().assess(&x, &y).unwrap();
        assert!(!s.steady);
        assert_eq!(s.records, x.len());
    }

    #[test]
    fn noise_too_large_for_the_interval_is_not_steady() {
        // Flat in truth, but sd 400 N over 60 records leaves the slope's interval wider than
        // 40 N per 100 mm: the rule cannot tell, so it does not call it steady.
        let (x, y) = series(0.3, 400.0, 5, |_| 2000.0);
        let s = SteadyRule::default().assess(&x, &y).unwrap();
        assert!(!s.steady, "{s:?}");
        assert!(s.slope_half_width_n_per_100mm > 40.0);
    }

    #[test]
    fn windows_ending_now_ignore_an_earlier_plateau() {
        // Flat for 400 mm, then rising steeply (a far wall): the whole record has a steady
        // window, but none ends at the last record.
        let (x, y) = series(0.6, 5.0, 6, |v| 2000.0 + 8000.0 * (v - 0.4).max(0.0));
        let rule = SteadyRule::default();
        assert!(rule.assess(&x, &y).unwrap().steady);
        assert!(!rule.assess_ending_at_last(&x, &y).unwrap().steady);
        let upto = x.partition_point(|&v| v <= 0.4);
        let now = rule.assess_ending_at_last(&x[..upto], &y[..upto]).unwrap();
        assert!(
            now.steady && (now.to_travel_mm - 400.0).abs() < 1e-6,
            "{now:?}"
        );
    }

    #[test]
    fn bad_input_is_refused() {
        let rule = SteadyRule::default();
        assert!(rule.assess(&[0.0, 0.1, 0.2], &[1.0, 2.0, 3.0]).is_err());
        assert!(rule.assess(&[0.0, 0.1, 0.1, 0.2], &[1.0; 4]).is_err());
        assert!(
            rule.assess(&[0.0, 0.1, 0.2, 0.3], &[1.0, f64::NAN, 1.0, 1.0])
                .is_err()
        );
    }
}
