//! Positive controls: does the model rank what is known? (`docs/validation.md#positive-controls`)
//!
//! A control plan (`designs/controls/plan.json`) names factors whose effect on the draft is
//! known in sign — a deeper, wider or steeper tine draws more — and one design file per level.
//! Every level was pulled through the same bed at the same speed (one comparison), so the
//! highest level's force records line up with the lowest's: their record-by-record difference
//! is the control's test, at 95 % simultaneous confidence over the plan's factors. A factor
//! with `power_law` also gets the exponent n of draft ∝ levelⁿ.

use super::outputs::read_case;
use super::paired::{Difference, bonferroni_t, difference};
use super::study::case_dir;
use super::tool_pass::{ForceSample, TillResult};
use crate::design::load_design;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};
use std::path::{Path, PathBuf};

/// Confidence of the controls' intervals, simultaneous over a plan's factors.
pub const CONFIDENCE: f64 = 0.95;

/// The sign a factor's effect on the draft is known to have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// A higher level draws more.
    Increases,
    /// A higher level draws less.
    Decreases,
}

/// One level of a factor: its value (in the factor's unit) and the design that has it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlLevel {
    /// The factor's value at this level, in the factor's `unit`.
    pub value: f64,
    /// The design file (relative to the working directory).
    pub design: PathBuf,
}

/// A factor varied one at a time about the baseline design.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlFactor {
    /// What is varied ("working depth").
    pub name: String,
    /// Unit of the levels' values ("mm", "deg").
    pub unit: String,
    /// The known sign of its effect on the draft.
    pub expected: Direction,
    /// Also fit draft ∝ levelⁿ (levels must be positive).
    #[serde(default)]
    pub power_law: bool,
    /// At least two levels.
    pub levels: Vec<ControlLevel>,
}

/// The positive controls of one comparison.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlPlan {
    /// Free text.
    #[serde(default)]
    pub note: Option<String>,
    /// The speed every level ran at, km/h.
    pub speed_kmh: f64,
    /// The bed seed every level ran on.
    #[serde(default = "first_seed")]
    pub seed: u64,
    /// The factors.
    pub factors: Vec<ControlFactor>,
}

fn first_seed() -> u64 {
    1
}

impl ControlPlan {
    /// Reads and checks a plan file.
    pub fn load(path: &Path) -> Result<Self> {
        let plan: Self = crate::io::json::read_json(path)?;
        let file = path.display().to_string();
        if plan.factors.is_empty() {
            return Err(Error::field(
                &file,
                "factors",
                "is empty: name at least one factor",
            ));
        }
        for (i, f) in plan.factors.iter().enumerate() {
            if f.levels.len() < 2 {
                return Err(Error::field(
                    &file,
                    format!("factors[{i}].levels"),
                    "needs at least two levels to show a direction",
                ));
            }
            let finite = f.levels.iter().all(|l| l.value.is_finite());
            let positive = f.levels.iter().all(|l| l.value > 0.0);
            if !finite || (f.power_law && !positive) {
                return Err(Error::field(
                    &file,
                    format!("factors[{i}].levels"),
                    "values must be finite (and positive for a power law)",
                ));
            }
        }
        Ok(plan)
    }
}

/// One level's pass.
#[derive(Debug, Clone, Serialize)]
pub struct LevelResult {
    /// The level's value.
    pub value: f64,
    /// The design's name.
    pub design: String,
    /// Window-mean draft, N, and its batch-means standard error.
    pub draft_n: f64,
    /// Its batch-means SE, N.
    pub draft_se_n: f64,
    /// The pass is steady (`docs/convergence.md`).
    pub steady: bool,
}

/// A record-by-record difference between two levels' passes.
#[derive(Debug, Clone, Serialize)]
pub struct LevelDifference {
    /// Lower and higher level's values.
    pub levels: [f64; 2],
    /// Common records.
    pub samples: usize,
    /// The lower level's mean draft over them, N.
    pub reference_n: f64,
    /// Higher − lower, N.
    pub mean_n: f64,
    /// Its batch-means SE, N.
    pub se_n: f64,
    /// Interval of `mean_n`, N (simultaneous over the plan's factors for the end-to-end test,
    /// plain 95 % for a step).
    pub interval_n: [f64; 2],
}

/// The exponent n of draft ∝ levelⁿ.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PowerLaw {
    /// Weighted least-squares slope of ln draft on ln level.
    pub exponent: f64,
    /// Its standard error (inflated by the scatter's excess over the drafts' SEs, if any).
    pub se: f64,
    /// 95 % interval.
    pub interval: [f64; 2],
}

/// What a control shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The end-to-end difference lies beyond the noise on the known side.
    KnownWay,
    /// It lies beyond the noise on the other side: the model ranks this factor wrongly.
    Opposite,
    /// Its interval contains zero.
    NotResolved,
    /// The two passes' records do not line up (another bed, step or save interval).
    NotPaired,
}

impl Verdict {
    /// Words for a report.
    pub fn words(self) -> &'static str {
        match self {
            Verdict::KnownWay => "moves the known way",
            Verdict::Opposite => "**moves the wrong way**",
            Verdict::NotResolved => "not resolved",
            Verdict::NotPaired => "not paired",
        }
    }
}

/// One factor's result.
#[derive(Debug, Clone, Serialize)]
pub struct FactorResult {
    /// The factor.
    pub name: String,
    /// Unit of its levels.
    pub unit: String,
    /// The known direction.
    pub expected: Direction,
    /// Levels by increasing value.
    pub levels: Vec<LevelResult>,
    /// Highest − lowest level.
    pub end_to_end: Option<LevelDifference>,
    /// Each level − the one below it.
    pub steps: Vec<Option<LevelDifference>>,
    /// Every step's mean has the known sign.
    pub monotone: bool,
    /// The power law, where asked for.
    pub power_law: Option<PowerLaw>,
    /// What the control shows.
    pub verdict: Verdict,
}

/// Every factor of a plan, read from a comparison's case folders.
#[derive(Debug, Clone, Serialize)]
pub struct ControlsReport {
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Bed seed.
    pub seed: u64,
    /// Preset the passes ran on.
    pub preset: String,
    /// The factors.
    pub factors: Vec<FactorResult>,
}

/// Reads every level's case from `results` (a comparison's output folder) and assesses each
/// factor. A missing case is an error naming its folder and the command that makes it.
pub fn assess(plan: &ControlPlan, results: &Path) -> Result<ControlsReport> {
    let mut factors = Vec::new();
    let mut preset = String::new();
    for f in &plan.factors {
        let mut cases: Vec<(f64, TillResult, Vec<ForceSample>)> = Vec::new();
        for l in &f.levels {
            let design = load_design(&l.design)?;
            let dir = case_dir(results, design.name(), plan.speed_kmh, plan.seed);
            let (r, s) = read_case(&dir).map_err(|e| Error::Input {
                file: dir.display().to_string(),
                message: format!(
                    "no finished pass of {} at {} km/h ({e}); run the comparison first (scripts/validation/positive_controls.sh)",
                    design.name(),
                    plan.speed_kmh
                ),
            })?;
            preset.clone_from(&r.preset);
            cases.push((l.value, r, s));
        }
        cases.sort_by(|a, b| a.0.total_cmp(&b.0));
        factors.push(assess_factor(f, &cases, plan.factors.len()));
    }
    Ok(ControlsReport {
        speed_kmh: plan.speed_kmh,
        seed: plan.seed,
        preset,
        factors,
    })
}

/// One factor from its levels' passes (sorted by value), at confidence [`CONFIDENCE`]
/// simultaneous over `factors` tests.
pub fn assess_factor(
    f: &ControlFactor,
    cases: &[(f64, TillResult, Vec<ForceSample>)],
    factors: usize,
) -> FactorResult {
    let alpha = 1.0 - CONFIDENCE;
    let diff = |lo: usize, hi: usize, m: usize| {
        let (a, b) = (&cases[hi], &cases[lo]);
        difference(&a.2, &b.2, a.1.window_s, b.1.window_s)
            .map(|d| level_difference([b.0, a.0], &d, m, alpha))
    };
    let sign = match f.expected {
        Direction::Increases => 1.0,
        Direction::Decreases => -1.0,
    };
    let end_to_end = diff(0, cases.len() - 1, factors);
    let steps: Vec<_> = (1..cases.len()).map(|i| diff(i - 1, i, 1)).collect();
    let monotone = steps
        .iter()
        .all(|s| s.as_ref().is_some_and(|s| sign * s.mean_n > 0.0));
    let verdict = match &end_to_end {
        None => Verdict::NotPaired,
        Some(d) if sign * d.interval_n[0] > 0.0 && sign * d.interval_n[1] > 0.0 => {
            Verdict::KnownWay
        }
        Some(d) if sign * d.interval_n[0] < 0.0 && sign * d.interval_n[1] < 0.0 => {
            Verdict::Opposite
        }
        Some(_) => Verdict::NotResolved,
    };
    let levels: Vec<LevelResult> = cases
        .iter()
        .map(|(v, r, _)| LevelResult {
            value: *v,
            design: r.design.clone(),
            draft_n: r.draft_n,
            draft_se_n: r.draft_se_n.unwrap_or(f64::NAN),
            steady: r.is_steady(),
        })
        .collect();
    let power_law = if f.power_law {
        let points: Vec<(f64, f64, f64)> = levels
            .iter()
            .map(|l| (l.value, l.draft_n, l.draft_se_n))
            .collect();
        power_law_fit(&points)
    } else {
        None
    };
    FactorResult {
        name: f.name.clone(),
        unit: f.unit.clone(),
        expected: f.expected,
        levels,
        end_to_end,
        steps,
        monotone,
        power_law,
        verdict,
    }
}

fn level_difference(levels: [f64; 2], d: &Difference, m: usize, alpha: f64) -> LevelDifference {
    let (interval_n, _) = bonferroni_t(d.mean.mean, d.mean.se, d.mean.df, m, alpha);
    LevelDifference {
        levels,
        samples: d.samples,
        reference_n: d.reference_n,
        mean_n: d.mean.mean,
        se_n: d.mean.se,
        interval_n,
    }
}

/// The exponent of y ∝ xⁿ from points (x, y, SE of y): weighted least squares of ln y on ln x
/// with weights (y/SE)². Where the scatter about the line exceeds what the SEs allow (χ²/dof
/// above 1) the SE is inflated by √(χ²/dof) and the interval uses t on n − 2 degrees of
/// freedom; else the normal quantile. `None` with fewer than two usable points or one x.
/// The levels' drafts come from one bed, so their errors are positively correlated and this
/// SE, which treats them as independent, errs on the wide side.
pub fn power_law_fit(points: &[(f64, f64, f64)]) -> Option<PowerLaw> {
    let p: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|(x, y, se)| *x > 0.0 && *y > 0.0 && *se > 0.0 && se.is_finite())
        .map(|&(x, y, se)| (x.ln(), y.ln(), (y / se).powi(2)))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let sw: f64 = p.iter().map(|q| q.2).sum();
    let xm = p.iter().map(|q| q.2 * q.0).sum::<f64>() / sw;
    let ym = p.iter().map(|q| q.2 * q.1).sum::<f64>() / sw;
    let sxx: f64 = p.iter().map(|q| q.2 * (q.0 - xm).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let n = p.iter().map(|q| q.2 * (q.0 - xm) * (q.1 - ym)).sum::<f64>() / sxx;
    let mut se = sxx.recip().sqrt();
    let dof = p.len() as f64 - 2.0;
    let chi2: f64 = p
        .iter()
        .map(|q| q.2 * (q.1 - ym - n * (q.0 - xm)).powi(2))
        .sum();
    let q = if dof > 0.0 && chi2 / dof > 1.0 {
        se *= (chi2 / dof).sqrt();
        StudentsT::new(0.0, 1.0, dof).ok()?.inverse_cdf(0.975)
    } else {
        Normal::standard().inverse_cdf(0.975)
    };
    Some(PowerLaw {
        exponent: n,
        se,
        interval: [n - q * se, n + q * se],
    })
}

/// The report as Markdown: one table of the factors, one of every level and step.
pub fn markdown(r: &ControlsReport) -> String {
    let mut s = format!(
        "Positive controls on `{}` at {} km/h, bed seed {}: each factor varied one at a time about CSS, \
         every level on the same bed, so the highest level's force records are differenced from the \
         lowest's record by record (`docs/validation.md#positive-controls`). Intervals 95 %, \
         simultaneous over the {} factors for the end-to-end test; plain 95 % for a step.\n\n",
        r.preset,
        r.speed_kmh,
        r.seed,
        r.factors.len()
    );
    // CSS is a level of every factor: count each pass once.
    let mut passes: Vec<(&str, bool)> = r
        .factors
        .iter()
        .flat_map(|f| f.levels.iter().map(|l| (l.design.as_str(), l.steady)))
        .collect();
    passes.sort();
    passes.dedup();
    let unsteady = passes.iter().filter(|p| !p.1).count();
    if unsteady > 0 {
        s += &format!(
            "**{unsteady} of {} passes are not steady** (‡): their drafts are trimmed-window means of a \
             force still changing along travel; the paired differences cancel what the bed does to every \
             level alike, not a level's own drift.\n\n",
            passes.len()
        );
    }
    s += "| factor | known | levels | highest − lowest (N) | % | interval (N) | monotone | exponent n (95 %) | verdict |\n";
    s += "|---|---|---|---|---|---|---|---|---|\n";
    for f in &r.factors {
        let levels = f
            .levels
            .iter()
            .map(|l| format!("{}", l.value))
            .collect::<Vec<_>>()
            .join(" / ");
        let (d, pct, iv) = match &f.end_to_end {
            Some(d) => (
                format!("{:+.0} ± {:.0}", d.mean_n, d.se_n),
                format!("{:+.1}", 100.0 * d.mean_n / d.reference_n),
                format!("[{:+.0}, {:+.0}]", d.interval_n[0], d.interval_n[1]),
            ),
            None => ("—".into(), "—".into(), "—".into()),
        };
        let n = f.power_law.map_or("—".into(), |p| {
            format!(
                "{:.2} ± {:.2} [{:.2}, {:.2}]",
                p.exponent, p.se, p.interval[0], p.interval[1]
            )
        });
        let known = match f.expected {
            Direction::Increases => "more",
            Direction::Decreases => "less",
        };
        s += &format!(
            "| {} | {} draft as it grows | {} {} | {} | {} | {} | {} | {} | {} |\n",
            f.name,
            known,
            levels,
            f.unit,
            d,
            pct,
            iv,
            if f.monotone { "yes" } else { "no" },
            n,
            f.verdict.words()
        );
    }
    s += "\n| factor | level | design | draft ± SE (N) | step from the level below (N) | step's 95 % interval (N) |\n";
    s += "|---|---|---|---|---|---|\n";
    for f in &r.factors {
        for (i, l) in f.levels.iter().enumerate() {
            let mark = if l.steady { "" } else { " ‡" };
            let (step, iv) = match i.checked_sub(1).and_then(|k| f.steps[k].as_ref()) {
                Some(d) => (
                    format!("{:+.0} ± {:.0}", d.mean_n, d.se_n),
                    format!("[{:+.0}, {:+.0}]", d.interval_n[0], d.interval_n[1]),
                ),
                None => ("—".into(), "—".into()),
            };
            s += &format!(
                "| {} | {} {} | {} | {:.0} ± {:.0}{} | {} | {} |\n",
                f.name, l.value, f.unit, l.design, l.draft_n, l.draft_se_n, mark, step, iv
            );
        }
    }
    s
}

/// Writes `controls.md`, `controls.json` and `controls.png` (draft against each factor's level
/// relative to its lowest) into `dir`; each file is written whole or not at all.
pub fn write_report(dir: &Path, r: &ControlsReport) -> Result<()> {
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        let tmp = dir.join(format!("{name}.tmp"));
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, &path))
            .map_err(|e| Error::io(&path, e))
    };
    write("controls.md", &markdown(r))?;
    let json = serde_json::to_string_pretty(r).map_err(|e| Error::Input {
        file: dir.join("controls.json").display().to_string(),
        message: e.to_string(),
    })?;
    write("controls.json", &json)?;
    let series: Vec<crate::io::plot::Series> = r
        .factors
        .iter()
        .map(|f| {
            let base = f.levels[0].value;
            crate::io::plot::Series::new(
                format!("{} ({} / {} {})", f.name, "level", base, f.unit),
                f.levels
                    .iter()
                    .map(|l| (l.value / base, l.draft_n))
                    .collect(),
            )
        })
        .collect();
    crate::io::plot::line_chart(
        &dir.join("controls.png"),
        &format!("Positive controls ({}, {} km/h)", r.preset, r.speed_kmh),
        "level relative to the lowest",
        "draft (N)",
        &series,
        None,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_law_recovers_an_exact_exponent_with_the_se_of_its_weights() {
        // y = 3 x^1.7 at 4 levels, 2 % SE each: ln y has SE 0.02 at every point.
        let xs = [250.0f64, 300.0, 350.0, 400.0];
        let pts: Vec<_> = xs
            .iter()
            .map(|&x| (x, 3.0 * x.powf(1.7), 0.02 * 3.0 * x.powf(1.7)))
            .collect();
        let p = power_law_fit(&pts).unwrap();
        assert!((p.exponent - 1.7).abs() < 1e-12, "{p:?}");
        // Equal weights 1/0.02²: SE = 0.02 / sqrt(Σ (ln x − mean)²).
        let lx: Vec<f64> = xs.iter().map(|x| x.ln()).collect();
        let m = lx.iter().sum::<f64>() / 4.0;
        let se = 0.02 / lx.iter().map(|v| (v - m).powi(2)).sum::<f64>().sqrt();
        assert!((p.se - se).abs() < 1e-12 * se, "{} vs {se}", p.se);
        assert!((p.interval[1] - p.exponent - 1.959964 * se).abs() < 1e-5 * se);
    }

    #[test]
    fn power_law_widens_when_the_scatter_exceeds_the_errors() {
        // Points off the line by 10 % with 1 % SEs: χ²/dof ≫ 1, so SE grows and t(2) is used.
        let pts = [
            (1.0, 1.0, 0.01),
            (2.0, 2.2, 0.022),
            (3.0, 2.7, 0.027),
            (4.0, 4.4, 0.044),
        ];
        let p = power_law_fit(&pts).unwrap();
        let plain = {
            let lx: Vec<f64> = pts.iter().map(|p| p.0.ln()).collect();
            let m = lx.iter().sum::<f64>() / 4.0;
            0.01 / lx.iter().map(|v| (v - m).powi(2)).sum::<f64>().sqrt()
        };
        assert!(p.se > 3.0 * plain, "{} vs {plain}", p.se);
        let t2 = 4.302653;
        assert!((p.interval[1] - p.exponent - t2 * p.se).abs() < 1e-5 * p.se);
    }

    #[test]
    fn power_law_needs_two_distinct_levels() {
        assert!(power_law_fit(&[(1.0, 2.0, 0.1)]).is_none());
        assert!(power_law_fit(&[(1.0, 2.0, 0.1), (1.0, 3.0, 0.1)]).is_none());
    }

    fn pass(design: &str, draft: impl Fn(usize) -> f64) -> (TillResult, Vec<ForceSample>) {
        let samples: Vec<ForceSample> = (0..40)
            .map(|i| ForceSample {
                t_s: 0.01 * i as f64,
                force_n: [-draft(i), 0.0, 0.0],
                torque_nm: [0.0; 3],
                tool_x_m: 0.01 * i as f64,
                part_force_n: None,
            })
            .collect();
        let r = TillResult {
            window_s: [0.1, 0.39],
            ..crate::scenario::soil_bin::tool_pass::tests::example(design, 5.0, draft(0), 10.0)
        };
        (r, samples)
    }

    fn factor(expected: Direction) -> ControlFactor {
        ControlFactor {
            name: "working depth".into(),
            unit: "mm".into(),
            expected,
            power_law: false,
            levels: vec![],
        }
    }

    /// A bed noise every level meets alike, plus each level's own offset and a little noise.
    fn levels(offsets: [f64; 3]) -> Vec<(f64, TillResult, Vec<ForceSample>)> {
        let bed = |i: usize| 200.0 * ((i as f64) * 0.7).sin();
        let own = |i: usize, k: usize| 5.0 * ((i * 7 + k * 3) as f64 * 1.3).cos();
        (0..3)
            .map(|k| {
                let (r, s) = pass(&format!("L{k}"), |i| {
                    2000.0 + offsets[k] + bed(i) + own(i, k)
                });
                (250.0 + 50.0 * k as f64, r, s)
            })
            .collect()
    }

    #[test]
    fn a_control_that_moves_the_known_way_beyond_the_bed_noise_passes() {
        let r = assess_factor(
            &factor(Direction::Increases),
            &levels([0.0, 100.0, 200.0]),
            3,
        );
        assert_eq!(r.verdict, Verdict::KnownWay, "{r:?}");
        assert!(r.monotone);
        let d = r.end_to_end.unwrap();
        assert!((d.mean_n - 200.0).abs() < 5.0, "{d:?}");
        // The bed's ±200 N swing cancels: the difference's SE is that of the small own noise.
        assert!(d.se_n < 5.0, "{d:?}");
    }

    #[test]
    fn a_control_that_moves_the_other_way_is_named_so() {
        let r = assess_factor(
            &factor(Direction::Increases),
            &levels([0.0, -100.0, -200.0]),
            3,
        );
        assert_eq!(r.verdict, Verdict::Opposite);
        assert!(!r.monotone);
        let r = assess_factor(
            &factor(Direction::Decreases),
            &levels([0.0, -100.0, -200.0]),
            3,
        );
        assert_eq!(r.verdict, Verdict::KnownWay);
    }

    #[test]
    fn the_committed_plan_loads_and_names_designs_that_exist() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let plan = ControlPlan::load(&root.join("designs/controls/plan.json")).unwrap();
        assert_eq!(plan.factors.len(), 3);
        for l in plan.factors.iter().flat_map(|f| &f.levels) {
            load_design(&root.join(&l.design)).unwrap();
        }
    }

    #[test]
    fn a_plan_with_one_level_or_a_missing_case_is_refused_with_what_to_do() {
        let dir = std::env::temp_dir().join(format!("subsoil-controls-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("plan.json");
        let one = r#"{"speed_kmh": 5, "factors": [{"name": "depth", "unit": "mm",
            "expected": "increases", "levels": [{"value": 1, "design": "designs/css.json"}]}]}"#;
        std::fs::write(&path, one).unwrap();
        let e = ControlPlan::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("factors[0].levels") && e.contains("two levels"),
            "{e}"
        );
        let bad = one.replace("increases", "grows");
        std::fs::write(&path, bad).unwrap();
        let e = ControlPlan::load(&path).unwrap_err().to_string();
        assert!(e.contains("factors[0].expected"), "{e}");
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let plan = ControlPlan::load(&root.join("designs/controls/plan.json")).unwrap();
        let plan = ControlPlan {
            factors: plan
                .factors
                .into_iter()
                .map(|mut f| {
                    for l in &mut f.levels {
                        l.design = root.join(&l.design);
                    }
                    f
                })
                .collect(),
            ..plan
        };
        let e = assess(&plan, &dir).unwrap_err().to_string();
        assert!(
            e.contains("css-depth-250-5") && e.contains("positive_controls.sh"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_change_inside_the_noise_is_not_resolved() {
        let r = assess_factor(&factor(Direction::Increases), &levels([0.0, 0.5, 1.0]), 3);
        assert_eq!(r.verdict, Verdict::NotResolved, "{r:?}");
    }
}
