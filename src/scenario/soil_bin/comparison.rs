//! The study's comparison: draft and disturbance per design and speed, each design's draft
//! change against CSS with its interval, Tukey-type letters per speed and a two-way ANOVA of
//! the draft, as CSV, Markdown and plots. What the numbers mean: `docs/statistics.md`.
//!
//! Passes that share design and speed (differing in bed seed) are replicates of one cell.
//! - Draft, every cell with ≥ 2 passes at a speed: Tukey's HSD on the pass means with the
//!   speed's pooled within-cell mean square (the noise between beds and passes).
//! - Draft, otherwise (today: one pass per cell): Games–Howell on each cell's batch-means SE
//!   with its degrees of freedom — the noise within a pass only, not the scatter between beds.
//! - Ad, Ae, d, q, w: one value per pass, so letters only where every cell at the speed has
//!   ≥ 2 passes (Tukey's HSD as for the draft).

use super::paired::{PairedDifference, PooledDifference, paired_differences, pooled_over_beds};
use super::tool_pass::{ForceSample, TillResult};
use crate::design::ToolPart;
use crate::error::{Error, Result};
use crate::io::plot::{Series, grouped_bars_with_errors, line_chart};
use crate::stats::{
    Pairwise, TwoWayAnova, beds_for_paired_difference, detectable_difference, games_howell,
    linear_trend, passes_for_difference, tukey_hsd, two_way_anova,
};
use std::fmt::Write as _;
use std::path::Path;

/// The design every other is compared with.
pub const REFERENCE_DESIGN: &str = "CSS";
/// Simultaneous confidence of the intervals and letters.
pub const CONFIDENCE: f64 = 0.95;
/// The draft difference replication is planned for, as a fraction of CSS's draft.
pub const PLANNED_DIFFERENCE: f64 = 0.05;
/// Probability of detecting it that replication is planned for.
pub const PLANNED_POWER: f64 = 0.8;
/// Normal quantile of the draft plot's error bars (±1.96 SE: 95 % for one mean).
const ERROR_BAR_Z: f64 = 1.96;

/// A per-pass metric without a within-pass error: name in the tables, CSV column, value.
type Metric = (&'static str, &'static str, fn(&TillResult) -> f64);

const METRICS: [Metric; 5] = [
    ("d", "d", |c| c.d),
    ("q", "q", |c| c.q),
    ("w", "w", |c| c.w),
    ("Ad", "ad", |c| c.ad_mm2),
    ("Ae", "ae", |c| c.ae_mm2),
];

/// The passes of one design at one speed.
struct Cell<'a> {
    passes: Vec<&'a TillResult>,
}

impl Cell<'_> {
    fn r(&self) -> usize {
        self.passes.len()
    }

    fn mean(&self, f: impl Fn(&TillResult) -> f64) -> f64 {
        self.passes.iter().map(|c| f(c)).sum::<f64>() / self.r() as f64
    }

    /// Sum of squares of the passes about their mean.
    fn within_ss(&self, f: impl Fn(&TillResult) -> f64 + Copy) -> f64 {
        let m = self.mean(f);
        self.passes.iter().map(|c| (f(c) - m).powi(2)).sum()
    }

    /// Standard error of the cell's draft and its degrees of freedom: between passes where
    /// there are ≥ 2, else the pass's batch-means SE; `None` where a pass lacks it.
    fn draft_se(&self) -> Option<(f64, f64)> {
        let r = self.r() as f64;
        if self.r() >= 2 {
            let var = self.within_ss(|c| c.draft_n) / (r - 1.0);
            return Some(((var / r).sqrt(), r - 1.0));
        }
        let c = self.passes[0];
        Some((c.draft_se_n?, c.draft_se_df.unwrap_or(f64::INFINITY)))
    }

    /// [`Cell::draft_se`] with the scatter between passes pooled over the replicated cells
    /// of its speed (`row`): with two beds a cell alone has one degree of freedom, and its SE
    /// can come out at a few newtons by chance; the pooled mean square is the one Tukey's HSD
    /// uses.
    fn pooled_draft_se(&self, row: &[Option<Cell>]) -> Option<(f64, f64)> {
        if self.r() < 2 {
            return self.draft_se();
        }
        let replicated = row.iter().flatten().filter(|c| c.r() >= 2);
        let (ss, df) = replicated.fold((0.0, 0.0), |(ss, df), c| {
            (ss + c.within_ss(|p| p.draft_n), df + (c.r() - 1) as f64)
        });
        Some(((ss / df / self.r() as f64).sqrt(), df))
    }

    /// Passes the steady rule judged steady (`docs/convergence.md`).
    fn steady_passes(&self) -> usize {
        self.passes.iter().filter(|c| c.is_steady()).count()
    }

    /// Where the last of the cell's passes became steady, mm of travel; none unless all are.
    fn steady_from_mm(&self) -> Option<f64> {
        (self.steady_passes() == self.r()).then(|| {
            self.passes
                .iter()
                .filter_map(|c| c.steadiness.map(|s| s.from_travel_mm))
                .fold(0.0, f64::max)
        })
    }

    fn conservative(&self) -> bool {
        self.r() == 1 && self.passes[0].draft_se_conservative == Some(true)
    }
}

/// The comparisons at one speed.
struct SpeedRanking {
    /// Indices (into the design list) of the designs run at this speed.
    designs: Vec<usize>,
    /// Draft comparison, or why there is none.
    draft: std::result::Result<Pairwise, String>,
    /// Tukey's HSD per metric of [`METRICS`] (where every cell has ≥ 2 passes).
    metrics: Vec<Option<Pairwise>>,
}

impl SpeedRanking {
    fn letters(p: &std::result::Result<Pairwise, String>, slot: Option<usize>) -> String {
        match (p, slot) {
            (Ok(p), Some(k)) => p.letters[k].clone(),
            _ => String::new(),
        }
    }

    fn slot(&self, design: usize) -> Option<usize> {
        self.designs.iter().position(|&d| d == design)
    }
}

/// Tukey's HSD over replicated cells on metric `f` (pooled within-cell mean square).
fn replicated_hsd(cells: &[&Cell], f: impl Fn(&TillResult) -> f64 + Copy) -> Result<Pairwise> {
    let means: Vec<f64> = cells.iter().map(|c| c.mean(f)).collect();
    let r: Vec<usize> = cells.iter().map(|c| c.r()).collect();
    let df: usize = r.iter().map(|r| r - 1).sum();
    let ss: f64 = cells.iter().map(|c| c.within_ss(f)).sum();
    tukey_hsd(&means, &r, ss / df as f64, df as f64, CONFIDENCE)
}

fn rank_speed(cells: &[Option<Cell>]) -> SpeedRanking {
    let designs: Vec<usize> = (0..cells.len()).filter(|&d| cells[d].is_some()).collect();
    let present: Vec<&Cell> = designs.iter().filter_map(|&d| cells[d].as_ref()).collect();
    let replicated = present.iter().all(|c| c.r() >= 2);
    let draft = if present.len() < 2 {
        Err("only one design at this speed".to_string())
    } else if replicated {
        replicated_hsd(&present, |c| c.draft_n).map_err(|e| e.to_string())
    } else {
        let se: Option<Vec<(f64, f64)>> = present
            .iter()
            .map(|c| if c.r() == 1 { c.draft_se() } else { None })
            .collect();
        match se {
            Some(se) => {
                let means: Vec<f64> = present.iter().map(|c| c.mean(|c| c.draft_n)).collect();
                let (s, df): (Vec<f64>, Vec<f64>) = se.into_iter().unzip();
                games_howell(&means, &s, &df, CONFIDENCE).map_err(|e| e.to_string())
            }
            None if present.iter().any(|c| c.r() >= 2) => {
                Err("some designs have replicate passes here and some one".to_string())
            }
            None => Err("a pass has no draft standard error".to_string()),
        }
    };
    let metrics = METRICS
        .iter()
        .map(|(_, _, f)| {
            (replicated && present.len() >= 2)
                .then(|| replicated_hsd(&present, *f).ok())
                .flatten()
        })
        .collect();
    SpeedRanking {
        designs,
        draft,
        metrics,
    }
}

/// The change of a design's draft against the reference at the same speed: N, its interval,
/// p, and the reference's mean (for %).
struct Change {
    difference: f64,
    interval: Option<(f64, f64, f64)>,
    reference: f64,
}

fn change(
    ranking: &SpeedRanking,
    cells: &[Option<Cell>],
    design: usize,
    reference: Option<usize>,
) -> Option<Change> {
    let reference = reference.filter(|&r| r != design)?;
    let base = cells[reference].as_ref()?.mean(|c| c.draft_n);
    let own = cells[design].as_ref()?.mean(|c| c.draft_n);
    let interval = match (
        &ranking.draft,
        ranking.slot(design),
        ranking.slot(reference),
    ) {
        (Ok(p), Some(i), Some(j)) => p.pair(i, j).map(|p| (p.lower, p.upper, p.p)),
        _ => None,
    };
    Some(Change {
        difference: own - base,
        interval,
        reference: base,
    })
}

/// `−12.3` with a true minus sign (Markdown only; the CSV keeps plain numbers).
fn signed(v: f64, decimals: usize) -> String {
    let s = format!("{:+.*}", decimals, v);
    s.replacen('-', "−", 1)
}

/// `= 0.123` or `< 0.001`.
fn p_value(p: f64) -> String {
    if p < 0.001 {
        "< 0.001".into()
    } else {
        format!("= {p:.3}")
    }
}

fn csv_number(v: Option<f64>, decimals: usize) -> String {
    v.filter(|v| v.is_finite())
        .map_or(String::new(), |v| format!("{v:.decimals$}"))
}

/// Writes `comparison.csv`, `comparison.md`, `draft.png` and `disturbance.png` into `dir`.
/// Writes the comparison of `cases` into `dir`; `series[i]`, the force records of `cases[i]`
/// (may be empty), give the paired differences on a shared bed.
pub fn write_comparison(
    dir: &Path,
    preset: &str,
    cases: &[TillResult],
    series: &[Vec<ForceSample>],
    unresolved: &[(String, String)],
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut designs: Vec<String> = Vec::new();
    let mut speeds: Vec<f64> = Vec::new();
    for c in cases {
        if !designs.contains(&c.design) {
            designs.push(c.design.clone());
        }
        if !speeds.contains(&c.speed_kmh) {
            speeds.push(c.speed_kmh);
        }
    }
    // cells[speed][design]
    let cells: Vec<Vec<Option<Cell>>> = speeds
        .iter()
        .map(|&s| {
            designs
                .iter()
                .map(|d| {
                    let passes: Vec<&TillResult> = cases
                        .iter()
                        .filter(|c| &c.design == d && c.speed_kmh == s)
                        .collect();
                    (!passes.is_empty()).then_some(Cell { passes })
                })
                .collect()
        })
        .collect();
    let rankings: Vec<SpeedRanking> = cells.iter().map(|row| rank_speed(row)).collect();
    let reference = designs.iter().position(|d| d == REFERENCE_DESIGN);
    let replicated = cells.iter().flatten().flatten().any(|c| c.r() >= 2);

    let path = dir.join("comparison.csv");
    let err = |e: csv::Error| Error::Input {
        file: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(&path).map_err(err)?;
    let mut header: Vec<String> = [
        "design",
        "speed_kmh",
        "passes",
        "draft_n",
        "draft_se_n",
        "draft_se_df",
        "draft_se_conservative",
        "draft_sd_n",
        "draft_change_vs_css_n",
        "draft_change_vs_css_lo_n",
        "draft_change_vs_css_hi_n",
        "draft_change_vs_css_pct",
        "draft_change_vs_css_lo_pct",
        "draft_change_vs_css_hi_pct",
        "draft_change_vs_css_p",
        "draft_letters",
        "d",
        "q",
        "w",
        "ad_mm2",
        "ae_mm2",
    ]
    .map(String::from)
    .to_vec();
    header.extend(METRICS.iter().map(|(_, col, _)| format!("{col}_letters")));
    header.extend(["steady_passes".to_string(), "steady_from_mm".to_string()]);
    w.write_record(&header).map_err(err)?;

    let mut table = String::new();
    let metric_header: String = METRICS
        .iter()
        .map(|(name, _, _)| {
            let unit = if name.starts_with('A') { " (mm²)" } else { "" };
            format!(" {name}{unit} |")
        })
        .collect();
    let _ = writeln!(
        table,
        "| design | speed (km/h) | passes | draft (N) | draft change vs CSS | draft letters |{metric_header}"
    );
    let _ = writeln!(table, "|---|---|---|---|---|---|{}", "---|".repeat(5));
    let mut any_conservative = false;
    for (d, design) in designs.iter().enumerate() {
        for (s, &speed) in speeds.iter().enumerate() {
            let Some(cell) = &cells[s][d] else { continue };
            let ranking = &rankings[s];
            let slot = ranking.slot(d);
            let draft = cell.mean(|c| c.draft_n);
            let se = cell.pooled_draft_se(&cells[s]);
            let sd = cell.mean(|c| c.draft_sd_n);
            let ch = change(ranking, &cells[s], d, reference);
            let pct = |v: f64| ch.as_ref().map(|c| 100.0 * v / c.reference);
            let interval = ch.as_ref().and_then(|c| c.interval);
            let draft_letters = SpeedRanking::letters(&ranking.draft, slot);
            let metric_letters: Vec<String> = ranking
                .metrics
                .iter()
                .map(|p| match (p, slot) {
                    (Some(p), Some(k)) => p.letters[k].clone(),
                    _ => String::new(),
                })
                .collect();
            let values: Vec<f64> = METRICS.iter().map(|(_, _, f)| cell.mean(f)).collect();
            let mut row = vec![
                design.clone(),
                format!("{speed}"),
                cell.r().to_string(),
                format!("{draft:.2}"),
                csv_number(se.map(|s| s.0), 2),
                csv_number(se.map(|s| s.1), 0),
                if cell.r() == 1 {
                    cell.passes[0]
                        .draft_se_conservative
                        .map_or(String::new(), |b| b.to_string())
                } else {
                    String::new()
                },
                format!("{sd:.2}"),
                csv_number(ch.as_ref().map(|c| c.difference), 2),
                csv_number(interval.map(|i| i.0), 2),
                csv_number(interval.map(|i| i.1), 2),
                csv_number(ch.as_ref().and_then(|c| pct(c.difference)), 2),
                csv_number(interval.and_then(|i| pct(i.0)), 2),
                csv_number(interval.and_then(|i| pct(i.1)), 2),
                csv_number(interval.map(|i| i.2), 4),
                draft_letters.clone(),
            ];
            row.extend(values.iter().zip(METRICS.iter()).map(|(v, (name, _, _))| {
                if name.starts_with('A') {
                    format!("{v:.0}")
                } else {
                    format!("{v:.4}")
                }
            }));
            row.extend(metric_letters.iter().cloned());
            row.push(cell.steady_passes().to_string());
            row.push(csv_number(cell.steady_from_mm(), 0));
            w.write_record(&row).map_err(err)?;

            let conservative = cell.conservative();
            any_conservative |= conservative;
            let unsteady = if cell.steady_passes() < cell.r() {
                " ‡"
            } else {
                ""
            };
            let draft_md = match se {
                Some((se, _)) => format!(
                    "{draft:.1} ± {se:.1}{}{unsteady}",
                    if conservative { " †" } else { "" }
                ),
                None => format!("{draft:.1} ± —{unsteady}"),
            };
            let change_md = match &ch {
                None => "—".to_string(),
                Some(c) => {
                    let mut t = format!(
                        "{} N, {} %",
                        signed(c.difference, 0),
                        signed(100.0 * c.difference / c.reference, 1)
                    );
                    if let Some((lo, hi, p)) = c.interval {
                        let _ = write!(
                            t,
                            " [{}, {}], p {}",
                            signed(100.0 * lo / c.reference, 1),
                            signed(100.0 * hi / c.reference, 1),
                            p_value(p)
                        );
                    }
                    t
                }
            };
            let letters_md = if draft_letters.is_empty() {
                "—".to_string()
            } else {
                draft_letters
            };
            let metrics_md: String = values
                .iter()
                .zip(METRICS.iter())
                .zip(&metric_letters)
                .map(|((v, (name, _, _)), l)| {
                    let v = if name.starts_with('A') {
                        format!("{v:.0}")
                    } else {
                        format!("{v:.3}")
                    };
                    if l.is_empty() {
                        format!(" {v} |")
                    } else {
                        format!(" {v} {l} |")
                    }
                })
                .collect();
            let _ = writeln!(
                table,
                "| {design} | {speed} | {} | {draft_md} | {change_md} | {letters_md} |{metrics_md}",
                cell.r()
            );
        }
    }
    w.flush().map_err(|e| Error::io(&path, e))?;

    let mut md = format!("# Soil-bin comparison ({preset} preset)\n\n");
    let steady = cases.iter().filter(|c| c.is_steady()).count();
    let _ = writeln!(
        md,
        "**Steady passes (docs/convergence.md): {steady} of {}.**{}\n",
        cases.len(),
        if steady < cases.len() {
            " ‡ marks a draft with a pass that is not steady: the mean of a trimmed window of a \
             force still changing along travel, which depends on where the window lies — not a \
             steady draft, and not a result to compare with the study's."
        } else {
            ""
        }
    );
    if replicated {
        md.push_str(
            "Draft: mean of the passes ± its standard error between passes (replicate beds), \
             from their scatter pooled over the designs at that speed (the mean square of the \
             letters: a cell of two passes alone has one degree of freedom); a cell with one pass \
             shows its batch-means SE (the noise within that pass only).\n",
        );
    } else {
        md.push_str(
            "Draft: window mean ± batch-means SE (the window: the steady rule's where the pass is \
             steady, else the trimmed window of docs/statistics.md) — the standard error of the window mean, \
             allowing for the correlation between successive force records (docs/statistics.md). \
             One pass per design and speed: the SE measures the noise within a pass, not the \
             scatter from one bed to another, which can be larger.\n",
        );
    }
    if any_conservative {
        md.push_str(
            "† the window was too short for the batch rule (5 batches of 3 autocorrelation \
             times); its SE is the conservative fallback.\n",
        );
    }
    if !unresolved.is_empty() {
        let _ = writeln!(
            md,
            "**Features below the grain diameter** (the preset's grains bridge them: their effect \
             on the draft is not simulated here, `docs/validation.md#feature-size`): {}.\n",
            unresolved
                .iter()
                .map(|(design, what)| format!("{design}: {what}"))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    let _ = writeln!(
        md,
        "\nDraft change vs CSS: (design − CSS) at the same speed, in N and in % of CSS's draft; \
         **negative = lower draft than CSS = a reduction**. In brackets the {:.0} % simultaneous \
         interval of the change in % (the N interval over CSS's mean), and its adjusted p.\n",
        100.0 * CONFIDENCE
    );
    let _ = writeln!(
        md,
        "Letters, per speed: designs sharing a letter do not differ significantly (α = {:.2}, \
         simultaneous over the designs at that speed); the highest value gets a. Draft: {}.\n",
        1.0 - CONFIDENCE,
        if replicated {
            "Tukey's HSD on the passes (pooled within-cell variance)"
        } else {
            "Games–Howell on the batch-means SEs (Welch–Satterthwaite degrees of freedom from \
             the batches)"
        }
    );
    md.push_str(&table);
    md.push('\n');
    for (s, r) in rankings.iter().enumerate() {
        if let Err(why) = &r.draft {
            let _ = writeln!(md, "No draft letters at {} km/h: {why}.\n", speeds[s]);
        }
    }
    if rankings
        .iter()
        .any(|r| r.metrics.iter().all(Option::is_none))
    {
        md.push_str(
            "Letters for d, q, w, Ad and Ae need replicate beds (two or more passes of every design \
             at a speed, differing in bed seed): a pass gives one value of each, with no noise \
             estimate of its own.\n\n",
        );
    }
    md.push_str(&anova_section(&designs, &cells));
    let paired = paired_differences(cases, series, REFERENCE_DESIGN, CONFIDENCE);
    write_paired_csv(&dir.join("paired.csv"), &paired)?;
    md.push_str(&steadiness_section(cases));
    md.push_str(&trend_section(cases, series));
    md.push_str(&paired_section(&paired));
    let pooled = pooled_over_beds(&paired, CONFIDENCE);
    write_pooled_csv(&dir.join("paired_pooled.csv"), &pooled)?;
    md.push_str(&pooled_section(&pooled));
    md.push_str(&parts_section(cases));
    md.push_str(&replication_section(&speeds, &cells, reference, &paired));
    std::fs::write(dir.join("comparison.md"), md).map_err(|e| Error::io(dir, e))?;

    let groups: Vec<String> = speeds.iter().map(|s| format!("{s} km/h")).collect();
    let cell_value = |s: usize, d: usize, f: &dyn Fn(&Cell) -> Option<f64>| {
        cells[s][d].as_ref().and_then(f).unwrap_or(f64::NAN)
    };
    let draft: Vec<Vec<f64>> = (0..designs.len())
        .map(|d| {
            (0..speeds.len())
                .map(|s| cell_value(s, d, &|c| Some(c.mean(|c| c.draft_n))))
                .collect()
        })
        .collect();
    let bars: Vec<Vec<f64>> = (0..designs.len())
        .map(|d| {
            (0..speeds.len())
                .map(|s| {
                    cell_value(s, d, &|c| {
                        c.pooled_draft_se(&cells[s]).map(|s| ERROR_BAR_Z * s.0)
                    })
                })
                .collect()
        })
        .collect();
    grouped_bars_with_errors(
        &dir.join("draft.png"),
        &format!(
            "{} ({preset} preset), error bars ±1.96 SE ({})",
            if steady == cases.len() {
                "Steady draft".to_string()
            } else {
                format!(
                    "Draft, {} of {} passes NOT steady",
                    cases.len() - steady,
                    cases.len()
                )
            },
            if replicated {
                "between passes, pooled per speed"
            } else {
                "batch means, within a pass"
            }
        ),
        "draft (N)",
        &groups,
        &designs,
        &draft,
        &bars,
    )?;
    let mut series = Vec::new();
    for (d, name) in designs.iter().enumerate() {
        for (label, _, f) in &METRICS[..3] {
            series.push(Series::new(
                format!("{name} {label}"),
                speeds
                    .iter()
                    .enumerate()
                    .map(|(s, &v)| (v, cell_value(s, d, &|c| Some(c.mean(f)))))
                    .collect(),
            ));
        }
    }
    line_chart(
        &dir.join("disturbance.png"),
        &format!("Disturbance d, bulkiness q, pan disturbance w ({preset})"),
        "speed (km/h)",
        "ratio",
        &series,
        None,
    )?;
    Ok(())
}

/// The draft's two-way ANOVA (design × speed) as a Markdown section.
/// The scatter of one pass's draft at a speed, and where it comes from: the pooled sd between
/// the passes of a cell where some cell has replicates, else the root mean square of the
/// passes' batch-means SEs (the noise within a pass: a lower bound of the scatter between beds).
fn pass_scatter(row: &[Option<Cell>]) -> Option<(f64, &'static str)> {
    let cells: Vec<&Cell> = row.iter().flatten().collect();
    let df: usize = cells.iter().map(|c| c.r().saturating_sub(1)).sum();
    if df > 0 {
        let ss: f64 = cells.iter().map(|c| c.within_ss(|p| p.draft_n)).sum();
        return Some(((ss / df as f64).sqrt(), "sd between passes"));
    }
    let se: Vec<f64> = cells
        .iter()
        .filter_map(|c| c.passes[0].draft_se_n)
        .collect();
    rms(&se).map(|v| (v, "rms batch-means SE of one pass"))
}

/// Root mean square (`None` for no values).
fn rms(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

/// How many passes per case would detect a [`PLANNED_DIFFERENCE`] in draft, from the noise
/// measured at each speed ([`crate::stats::power`]).
fn replication_section(
    speeds: &[f64],
    cells: &[Vec<Option<Cell>>],
    reference: Option<usize>,
    paired: &[PairedDifference],
) -> String {
    let alpha = 1.0 - CONFIDENCE;
    let mut md = format!(
        "\n## Replication needed\n\nPasses per design and speed that would detect a draft difference \
         of {:.0} % of CSS's between two designs (two-sided, α = {alpha:.2}, power {:.0} %; one \
         pair's test — a simultaneous comparison of three designs needs somewhat more), from the \
         scatter of one pass measured here. Where that scatter is the noise within a pass, the \
         scatter between beds can only add to it. The last column plans for designs compared \
         paired on shared beds (every design through each bed, as here), from the rms standard \
         error of one bed's paired difference: that counts the noise within a bed, not a \
         difference that changes from bed to bed.\n\n\
         | speed (km/h) | scatter of one pass (N) | from | {:.0} % of CSS (N) | passes per case | \
         smallest difference detectable now | beds, paired |\n|---|---|---|---|---|---|---|\n",
        100.0 * PLANNED_DIFFERENCE,
        100.0 * PLANNED_POWER,
        100.0 * PLANNED_DIFFERENCE,
    );
    for (s, row) in cells.iter().enumerate() {
        let Some((sigma, source)) = pass_scatter(row) else {
            continue;
        };
        let present: Vec<&Cell> = row.iter().flatten().collect();
        let base = match reference.and_then(|r| row[r].as_ref()) {
            Some(c) => c.mean(|p| p.draft_n),
            None => {
                present.iter().map(|c| c.mean(|p| p.draft_n)).sum::<f64>() / present.len() as f64
            }
        };
        let delta = PLANNED_DIFFERENCE * base;
        let now = present.iter().map(|c| c.r()).min().unwrap_or(1);
        let (Ok(n), Ok(mdd)) = (
            passes_for_difference(sigma, delta, alpha, PLANNED_POWER),
            detectable_difference(sigma, now, alpha, PLANNED_POWER),
        ) else {
            continue;
        };
        let se: Vec<f64> = paired
            .iter()
            .filter(|d| d.speed_kmh == speeds[s])
            .map(|d| d.se_n)
            .collect();
        let beds = rms(&se)
            .and_then(|v| beds_for_paired_difference(v, delta, alpha, PLANNED_POWER).ok())
            .map_or("—".to_string(), |n| n.to_string());
        let _ = writeln!(
            md,
            "| {} | {sigma:.0} | {source} | {delta:.0} | {n} | {mdd:.0} N ({:.1} %) with {now} | {beds} |",
            speeds[s],
            100.0 * mdd / base
        );
    }
    md
}

/// Where on the tool the draft acts: each pass's steady-window draft on the edge, the rest of
/// the shank and the tine (passes without the split are left out; empty when none has it).
fn parts_section(cases: &[TillResult]) -> String {
    let mut rows = String::new();
    for c in cases {
        let Some(parts) = &c.parts else { continue };
        let cells: String = parts
            .iter()
            .map(|p| {
                format!(
                    " {:.0} ± {:.0} ({:.0} %) |",
                    p.draft_n,
                    p.draft_se_n,
                    100.0 * p.draft_n / c.draft_n
                )
            })
            .collect();
        let _ = writeln!(
            rows,
            "| {} | {} | {} | {:.0} |{cells}",
            c.design, c.speed_kmh, c.seed, c.draft_n
        );
    }
    if rows.is_empty() {
        return rows;
    }
    let names: String = ToolPart::ALL
        .iter()
        .map(|p| format!(" {} (N, share) |", p.name()))
        .collect();
    format!(
        "\n## Draft by tool part\n\nSteady-window draft on the shank's leading edge (bevel strips), \
         the rest of the shank and the tine, each ± its batch-means SE; the parts sum to the \
         draft.\n\n| design | speed (km/h) | bed (seed) | draft (N) |{names}\n|---|---|---|---|---|---|---|\n{rows}"
    )
}

/// The steady rule's verdict on every pass: its steady window, or the candidate closest to
/// passing for a pass that is not steady.
fn steadiness_section(cases: &[TillResult]) -> String {
    let mut rows = String::new();
    for c in cases {
        let Some(s) = &c.steadiness else {
            let _ = writeln!(
                rows,
                "| {} | {} | {} | not judged | | | | |",
                c.design, c.speed_kmh, c.seed
            );
            continue;
        };
        let _ = writeln!(
            rows,
            "| {} | {} | {} | {} | {:.0}–{:.0} | {} ± {:.0} | {:.0} | {:.2} |",
            c.design,
            c.speed_kmh,
            c.seed,
            if s.steady { "steady" } else { "not steady" },
            s.from_travel_mm,
            s.to_travel_mm,
            signed(s.slope_n_per_100mm, 0),
            s.slope_half_width_n_per_100mm,
            s.limit_n_per_100mm,
            s.ratio(),
        );
    }
    format!(
        "\n## Steadiness\n\nThe steady rule (`docs/convergence.md`): a window of at least 300 mm of \
         travel is steady when the draft's trend along it, with its 95 % interval, stays inside \
         ±2 % of the window's mean per 100 mm. Shown: the steady window, or for a pass that is \
         not steady the window closest to passing; ratio = (|slope| + half width) / limit, \
         steady at ≤ 1.\n\n\
         | design | speed (km/h) | bed (seed) | verdict | travel (mm) | slope ± 95 % (N per 100 mm) | \
         limit (N per 100 mm) | ratio |\n|---|---|---|---|---|---|---|---|\n{rows}"
    )
}

/// Whether each pass's draft is still rising through its steady window: the least-squares
/// slope against the tool's travel ([`crate::stats::trend`]).
fn trend_section(cases: &[TillResult], series: &[Vec<ForceSample>]) -> String {
    let mut rows = String::new();
    for (c, s) in cases.iter().zip(series) {
        let (x, y): (Vec<f64>, Vec<f64>) = s
            .iter()
            .filter(|r| r.t_s >= c.window_s[0] - 1e-9 && r.t_s <= c.window_s[1] + 1e-9)
            .map(|r| (1e3 * r.tool_x_m, -r.force_n[0]))
            .unzip();
        let Ok(t) = linear_trend(&x, &y) else {
            continue;
        };
        let _ = writeln!(
            rows,
            "| {} | {} | {} | {} | {:.0}–{:.0} | {} ± {:.0} | {} | {:.0} → {:.0} |",
            c.design,
            c.speed_kmh,
            c.seed,
            x.len(),
            x[0],
            x[x.len() - 1],
            signed(100.0 * t.slope, 0),
            100.0 * t.se,
            p_value(t.p()).trim_start_matches("= "),
            t.start,
            t.end,
        );
    }
    if rows.is_empty() {
        return rows;
    }
    format!(
        "\n## Draft along the reported window\n\nLeast-squares slope of the draft against the \
         tool's travel over each pass's reported window (its SE allows for correlated residuals, \
         `docs/statistics.md#trend`). A slope well away from zero says the draft was still \
         changing: the window mean then depends on where the window lies.\n\n\
         | design | speed (km/h) | bed (seed) | records | travel (mm) | slope (N per 100 mm) | p | \
         line, start → end (N) |\n|---|---|---|---|---|---|---|---|\n{rows}"
    )
}

/// `paired.csv`: one row per paired difference (none: the file is not written).
fn write_paired_csv(path: &Path, paired: &[PairedDifference]) -> Result<()> {
    if paired.is_empty() {
        return Ok(());
    }
    let header = [
        "design",
        "speed_kmh",
        "seed",
        "records",
        "window_t0_s",
        "window_t1_s",
        "css_draft_n",
        "difference_n",
        "difference_se_n",
        "difference_se_df",
        "conservative",
        "comparisons",
        "interval_lo_n",
        "interval_hi_n",
        "p_bonferroni",
    ];
    let rows = paired.iter().map(|d| {
        vec![
            d.design.clone(),
            d.speed_kmh.to_string(),
            d.seed.to_string(),
            d.samples.to_string(),
            format!("{:.6}", d.window_s[0]),
            format!("{:.6}", d.window_s[1]),
            format!("{:.3}", d.reference_n),
            format!("{:.3}", d.mean_n),
            format!("{:.3}", d.se_n),
            d.df.to_string(),
            d.conservative.to_string(),
            d.comparisons.to_string(),
            format!("{:.3}", d.interval_n[0]),
            format!("{:.3}", d.interval_n[1]),
            format!("{:.6}", d.p),
        ]
    });
    crate::io::write_csv(path, &header, rows)
}

fn write_pooled_csv(path: &Path, pooled: &[PooledDifference]) -> Result<()> {
    if pooled.is_empty() {
        // A folder that had replicate beds before must not keep their stale table.
        return match std::fs::remove_file(path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path, e)),
            _ => Ok(()),
        };
    }
    let header = [
        "design",
        "speed_kmh",
        "seeds",
        "css_draft_n",
        "difference_n",
        "difference_se_n",
        "difference_se_df",
        "heterogeneity_p",
        "comparisons",
        "interval_lo_n",
        "interval_hi_n",
        "p_bonferroni",
    ];
    let rows = pooled.iter().map(|d| {
        let seeds: Vec<String> = d.seeds.iter().map(u64::to_string).collect();
        vec![
            d.design.clone(),
            d.speed_kmh.to_string(),
            seeds.join(" "),
            format!("{:.3}", d.reference_n),
            format!("{:.3}", d.mean_n),
            format!("{:.3}", d.se_n),
            format!("{:.3}", d.df),
            format!("{:.6}", d.heterogeneity_p),
            d.comparisons.to_string(),
            format!("{:.3}", d.interval_n[0]),
            format!("{:.3}", d.interval_n[1]),
            format!("{:.6}", d.p),
        ]
    });
    crate::io::write_csv(path, &header, rows)
}

/// What a difference's interval says of design − CSS.
fn verdict(interval: [f64; 2]) -> &'static str {
    if interval[1] < 0.0 {
        "lower draft"
    } else if interval[0] > 0.0 {
        "higher draft"
    } else {
        "no difference resolved"
    }
}

/// The paired differences pooled over replicate beds ([`super::paired::pooled_over_beds`]).
fn pooled_section(pooled: &[PooledDifference]) -> String {
    if pooled.is_empty() {
        return String::new();
    }
    let mut md = format!(
        "\n## Paired, pooled over the beds\n\nThe mean over the beds of each bed's paired \
         difference (each bed weighs the same), its SE from the noise within the passes \
         (√(Σ SE²) / beds, Welch–Satterthwaite df), {:.0} % intervals Bonferroni over the designs \
         at a speed. Cochran's Q asks whether the beds agree: where they do not (p < 0.05), the \
         difference changes from bed to bed and more beds are needed before it is a property \
         of the design.\n\n\
         | speed (km/h) | design | beds | CSS there (N) | design − CSS (N) | % of CSS | \
         interval (N) | p | beds agree (Q p) | verdict |\n|---|---|---|---|---|---|---|---|---|---|\n",
        100.0 * CONFIDENCE
    );
    for d in pooled {
        let verdict = if d.heterogeneity_p < 0.05 {
            "beds disagree"
        } else {
            verdict(d.interval_n)
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.0} | {} ± {:.0} | {} | [{}, {}] | {} | {:.2} | {verdict} |",
            d.speed_kmh,
            d.design,
            d.seeds.len(),
            d.reference_n,
            signed(d.mean_n, 0),
            d.se_n,
            signed(100.0 * d.mean_n / d.reference_n, 1),
            signed(d.interval_n[0], 0),
            signed(d.interval_n[1], 0),
            p_value(d.p).trim_start_matches("= "),
            d.heterogeneity_p,
        );
    }
    md
}

/// The paired differences against CSS on the shared bed ([`super::paired`]).
fn paired_section(paired: &[PairedDifference]) -> String {
    if paired.is_empty() {
        return String::new();
    }
    let mut md = format!(
        "\n## Paired on the shared bed\n\nEvery design went through the same bed at each speed, \
         so its force records line up with CSS's, time for time. Design − CSS record by record \
         over the two passes' common steady window: what the bed does to the draft (a denser \
         patch, the rise as the soil ahead is pushed towards the far wall) cancels, and the \
         difference's batch-means SE is that of the difference series. {:.0} % intervals, \
         Bonferroni over the designs at a speed on a bed. The verdict holds for that bed; \
         replicate beds say whether it holds for others.\n\n\
         | speed (km/h) | design | bed (seed) | records | window (s) | CSS there (N) | \
         design − CSS (N) | % of CSS | interval (N) | p | verdict |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
        100.0 * CONFIDENCE
    );
    for d in paired {
        let verdict = verdict(d.interval_n);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3}–{:.3} | {:.0} | {} ± {:.0}{} | {} | [{}, {}] | {} | {verdict} |",
            d.speed_kmh,
            d.design,
            d.seed,
            d.samples,
            d.window_s[0],
            d.window_s[1],
            d.reference_n,
            signed(d.mean_n, 0),
            d.se_n,
            if d.conservative { " †" } else { "" },
            signed(100.0 * d.mean_n / d.reference_n, 1),
            signed(d.interval_n[0], 0),
            signed(d.interval_n[1], 0),
            p_value(d.p).trim_start_matches("= "),
        );
    }
    md
}

fn anova_section(designs: &[String], cells: &[Vec<Option<Cell>>]) -> String {
    let mut md = String::from("## Two-way ANOVA of the draft (design × speed)\n\n");
    let table: Option<Vec<Vec<Vec<f64>>>> = (0..designs.len())
        .map(|d| {
            cells
                .iter()
                .map(|row| {
                    row[d]
                        .as_ref()
                        .map(|c| c.passes.iter().map(|p| p.draft_n).collect())
                })
                .collect()
        })
        .collect();
    let result: std::result::Result<TwoWayAnova, String> = match table {
        None => Err("not every design was run at every speed".into()),
        Some(t) => two_way_anova(&t, ("design", "speed")).map_err(|e| e.to_string()),
    };
    let anova = match result {
        Ok(a) => a,
        Err(why) => {
            let _ = writeln!(md, "Not formed: {why}.");
            return md;
        }
    };
    if anova.has_interaction() {
        let _ = writeln!(
            md,
            "{} passes per cell: the model with the interaction; the error is the scatter \
             between passes of a cell.\n",
            anova.replicates
        );
    } else {
        md.push_str(
            "One pass per cell: the additive model, the design × speed interaction serving as \
             the error (an interaction, if there is one, counts as noise here and hides effects; \
             the batch-means SEs do not enter).\n\n",
        );
    }
    md.push_str("| source | SS (N²) | df | MS (N²) | F | p |\n|---|---|---|---|---|---|\n");
    let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or(String::new(), f);
    for r in &anova.rows {
        let _ = writeln!(
            md,
            "| {} | {:.0} | {} | {} | {} | {} |",
            r.source,
            r.ss,
            r.df,
            opt(r.ms, &|v| format!("{v:.0}")),
            opt(r.f, &|v| format!("{v:.2}")),
            opt(r.p, &|v| p_value(v).trim_start_matches("= ").to_string()),
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::soil_bin::tool_pass::PartForce;
    use crate::scenario::soil_bin::tool_pass::tests::example;
    use std::path::PathBuf;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("target")
            .join("comparison-tests")
            .join(name);
        std::fs::remove_dir_all(&dir).ok();
        dir
    }

    /// The nine cases: CSS, CBSH, CBSA at 3, 5, 7 km/h, one pass each, `draft[design][speed]`
    /// with batch-means SE `se`.
    fn nine(draft: [[f64; 3]; 3], se: f64) -> Vec<TillResult> {
        let mut cases = Vec::new();
        for (d, name) in ["CSS", "CBSH", "CBSA"].iter().enumerate() {
            for (s, speed) in [3.0, 5.0, 7.0].iter().enumerate() {
                cases.push(example(name, *speed, draft[d][s], se));
            }
        }
        cases
    }

    /// The first line of `md` that starts with `prefix`.
    fn line<'a>(md: &'a str, prefix: &str) -> &'a str {
        md.lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no line {prefix:?} in\n{md}"))
    }

    fn md_row<'a>(md: &'a str, design: &str, speed: &str) -> &'a str {
        md.lines()
            .find(|l| l.starts_with(&format!("| {design} | {speed} |")))
            .unwrap_or_else(|| panic!("no row {design} {speed} in\n{md}"))
    }

    fn csv_rows(dir: &Path) -> Vec<csv::StringRecord> {
        let mut r = csv::Reader::from_path(dir.join("comparison.csv")).unwrap();
        r.records().map(|r| r.unwrap()).collect()
    }

    #[test]
    fn passes_that_are_not_steady_are_marked_in_every_table() {
        let dir = temp_dir("steadiness");
        let mut cases = nine([[1600.0, 1700.0, 1800.0]; 3], 100.0);
        let rule = crate::scenario::soil_bin::steady_rule::SteadyRule::default();
        let x: Vec<f64> = (0..=80).map(|i| i as f64 * 0.005).collect();
        let flat = rule.assess(&x, &vec![1700.0; x.len()]).unwrap();
        let rising: Vec<f64> = x.iter().map(|v| 1700.0 + 2000.0 * v).collect();
        let not = rule.assess(&x, &rising).unwrap();
        assert!(flat.steady && !not.steady);
        for c in cases.iter_mut() {
            c.steadiness = Some(if c.design == "CBSA" { not } else { flat });
        }
        // One of CSS's passes never judged: not counted steady.
        cases[0].steadiness = None;
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        assert!(
            md.contains("Steady passes (docs/convergence.md): 5 of 9."),
            "{md}"
        );
        assert!(md_row(&md, "CSS", "3").contains(" ‡ |"));
        assert!(!md_row(&md, "CSS", "5").contains('‡'));
        assert!(md_row(&md, "CBSA", "7").contains(" ‡ |"));
        assert!(line(&md, "| CSS | 3 | 1 | not judged").contains("not judged"));
        assert!(md.contains("| CBSA | 5 | 1 | not steady |"));
        let rows = csv_rows(&dir);
        let css5 = rows
            .iter()
            .find(|r| &r[0] == "CSS" && &r[1] == "5")
            .unwrap();
        let cbsa5 = rows
            .iter()
            .find(|r| &r[0] == "CBSA" && &r[1] == "5")
            .unwrap();
        let n = css5.len();
        assert_eq!((&css5[n - 2], &css5[n - 1]), ("1", "0"));
        assert_eq!((&cbsa5[n - 2], &cbsa5[n - 1]), ("0", ""));
    }

    #[test]
    fn replication_is_planned_from_the_measured_noise() {
        let dir = temp_dir("replication");
        let cases = nine([[1600.0, 1700.0, 1800.0]; 3], 100.0);
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        // σ = 100 N, δ = 5 % of 1600 = 80 N: 2 (2.8016 · 100 / 80)² = 24.5 → 25 passes; one pass
        // detects 2.8016 · 100 · √2 = 396 N = 24.8 % of 1600.
        let row = line(&md, "| 3 | 100 |");
        assert!(
            row.contains("| 80 | 25 | 396 N (24.8 %) with 1 | — |"),
            "{row}"
        );
        assert!(!md.contains("Paired on the shared bed") && !dir.join("paired.csv").exists());
        assert!(!md.contains("Draft along the reported window"));
        // With the records: CBSH 30 N below CSS on the same bed, CBSA level with it.
        use crate::scenario::soil_bin::paired::tests::shifted;
        use crate::scenario::soil_bin::tool_pass::tests::records;
        let series: Vec<_> = (0..9u64)
            .map(|i| match i / 3 {
                0 => records(i % 3),
                1 => shifted(i % 3, -30.0, 10 + i),
                _ => shifted(i % 3, 0.0, 10 + i),
            })
            .collect();
        write_comparison(&dir, "quick", &cases, &series, &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        let h3 = line(&md, "| 3 | CBSH | 1 | 61 |");
        assert!(h3.ends_with("| lower draft |"), "{h3}");
        let a3 = line(&md, "| 3 | CBSA | 1 | 61 |");
        assert!(a3.ends_with("| no difference resolved |"), "{a3}");
        assert_eq!(
            csv::Reader::from_path(dir.join("paired.csv"))
                .unwrap()
                .records()
                .count(),
            6
        );
        // Paired SEs of a few N: one bed resolves 5 % (80 N).
        let row = line(&md, "| 3 | 100 |");
        assert!(row.ends_with("| 1 |"), "{row}");
        // Replicate passes: the sd between them is the scatter (here 2 passes, sd 40 N).
        let mut cases = nine([[1600.0, 1700.0, 1800.0]; 3], 100.0);
        cases.extend(nine([[1680.0, 1780.0, 1880.0]; 3], 100.0));
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        // Within-cell sd: |1600 − 1680| / √2 = 56.6 N; δ = 5 % of 1640 = 82 N → 2 (2.8016 · 0.690)² = 7.5 → 8.
        let row = line(&md, "| 3 | 57 | sd between passes |");
        assert!(row.contains("| 82 | 8 |"), "{row}");
        // Each cell's SE from the scatter pooled over the speed's cells: 80 N apart in every
        // cell, MS = 3200 N², SE of a two-pass mean √(3200 / 2) = 40 N. One cell made alike
        // (its passes equal) does not get an SE of 0: the pooled MS is then 2133 N² → 32.7 N.
        assert!(
            md_row(&md, "CSS", "3").contains("| 1640.0 ± 40.0 |"),
            "{md}"
        );
        let mut alike = cases.clone();
        alike[9].draft_n = 1600.0;
        write_comparison(&dir, "quick", &alike, &[], &[]).unwrap();
        let md_alike = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        assert!(
            md_row(&md_alike, "CSS", "3").contains("| 1600.0 ± 32.7 |"),
            "{md_alike}"
        );
        assert!(!dir.join("paired_pooled.csv").exists());
        // Two beds with their records: CBSH 30 N below CSS on each, pooled over the two.
        for c in &mut cases[9..] {
            c.seed = 2;
        }
        let bed_series = |bed: u64| -> Vec<Vec<ForceSample>> {
            (0..9u64)
                .map(|i| match i / 3 {
                    0 => records(10 * bed + i % 3),
                    1 => shifted(10 * bed + i % 3, -30.0, 100 * bed + i),
                    _ => shifted(10 * bed + i % 3, 0.0, 100 * bed + i),
                })
                .collect()
        };
        let mut series = bed_series(1);
        series.extend(bed_series(2));
        write_comparison(&dir, "quick", &cases, &series, &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        assert!(md.contains("| 7 | CBSA | 2 | 61 |"), "{md}");
        let (_, pooled_section) = md.split_once("## Paired, pooled over the beds").unwrap();
        let pooled = line(pooled_section.trim_start(), "| 3 | CBSH | 2 | ");
        assert!(pooled.ends_with("| lower draft |"), "{pooled}");
        let level = line(pooled_section.trim_start(), "| 3 | CBSA | 2 | ");
        assert!(level.ends_with("| no difference resolved |"), "{level}");
        let rows = csv::Reader::from_path(dir.join("paired_pooled.csv"))
            .unwrap()
            .records()
            .count();
        assert_eq!(rows, 6);
    }

    #[test]
    fn a_lower_draft_reads_as_a_negative_change_with_its_letters() {
        let dir = temp_dir("nine");
        // CBSH 11.2 % below CSS at 3 km/h, SE 20 N each: clearly apart. At 5 km/h all within
        // noise; at 7 km/h CBSA above.
        let cases = nine(
            [
                [1614.0, 1662.0, 1832.0],
                [1433.0, 1672.0, 1840.0],
                [1620.0, 1655.0, 2100.0],
            ],
            20.0,
        );
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        let css3 = md_row(&md, "CSS", "3");
        let cbsh3 = md_row(&md, "CBSH", "3");
        assert!(css3.contains("1614.0 ± 20.0"), "{css3}");
        // −181 N = −11.2 % of 1614; interval ±(q(3, 18)/√2)·√2·20 N ≈ ±72 N ≈ ±4.5 %.
        assert!(cbsh3.contains("−181 N, −11.2 % [−15."), "{cbsh3}");
        assert!(cbsh3.contains("−6."), "{cbsh3}");
        // CSS and CBSA share a (highest), CBSH alone b.
        assert!(
            css3.contains("| a |") && cbsh3.contains("| b |"),
            "{css3}\n{cbsh3}"
        );
        assert!(md_row(&md, "CBSA", "3").contains("| a |"));
        for d in ["CSS", "CBSH", "CBSA"] {
            assert!(
                md_row(&md, d, "5").contains("| a |"),
                "{}",
                md_row(&md, d, "5")
            );
        }
        let cbsa7 = md_row(&md, "CBSA", "7");
        assert!(
            cbsa7.contains("+268 N, +14.6 %") && cbsa7.contains("| a |"),
            "{cbsa7}"
        );
        assert!(md_row(&md, "CSS", "7").contains("| b |"));
        assert!(md.contains("negative = lower draft than CSS = a reduction"));
        assert!(md.contains("batch-means SE"));
        assert!(md.contains("Letters for d, q, w, Ad and Ae need replicate beds"));
        // Additive two-way ANOVA: 2 df each for design and speed, 4 for the residual.
        assert!(md.contains("| Residual (design × speed) |"), "{md}");
        assert!(
            md.lines()
                .any(|l| l.starts_with("| design |") && l.contains("| 2 |"))
        );

        let rows = csv_rows(&dir);
        assert_eq!(rows.len(), 9);
        let cbsh = rows
            .iter()
            .find(|r| &r[0] == "CBSH" && &r[1] == "3")
            .unwrap();
        let number = |i: usize| cbsh[i].parse::<f64>().unwrap();
        assert_eq!(number(8), -181.0);
        assert!(number(9) < number(8) && number(8) < number(10) && number(10) < 0.0);
        assert!((number(11) + 11.21).abs() < 0.01);
        assert_eq!(&cbsh[15], "b");
        assert!(cbsh[21].is_empty(), "no letters for d without replicates");
        let css = rows
            .iter()
            .find(|r| &r[0] == "CSS" && &r[1] == "3")
            .unwrap();
        assert!(css[8].is_empty() && &css[4] == "20.00");
        assert!(dir.join("draft.png").exists() && dir.join("disturbance.png").exists());
    }

    #[test]
    fn replicate_beds_give_letters_for_every_metric() {
        let dir = temp_dir("replicates");
        let mut cases = Vec::new();
        for (name, draft, d) in [
            ("CSS", 1600.0, 0.60),
            ("CBSH", 1400.0, 0.50),
            ("CBSA", 1590.0, 0.59),
        ] {
            for speed in [3.0, 5.0] {
                for (seed, jitter) in [(1, -10.0), (2, 10.0)] {
                    let mut c = example(name, speed, draft + jitter, 30.0);
                    c.seed = seed;
                    c.d = d + jitter * 1e-3;
                    cases.push(c);
                }
            }
        }
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        assert!(!md.contains("need replicate beds"), "{md}");
        assert!(md.contains("Tukey's HSD on the passes"));
        let cbsh = md_row(&md, "CBSH", "3");
        // Passes 1390 and 1410: SE between them 10 N. d 0.49 / 0.51 → 0.500, CSS 0.600 and
        // CBSA 0.590 within the HSD (q(3, 3)/√2 · √(2 · 0.0002/2) ≈ 0.059) of each other.
        assert!(cbsh.contains("| 2 | 1400.0 ± 10.0 |"), "{cbsh}");
        assert!(cbsh.contains(" 0.500 b |"), "{cbsh}");
        assert!(md_row(&md, "CSS", "3").contains(" 0.600 a |"));
        assert!(md.contains("2 passes per cell: the model with the interaction"));
        assert!(md.contains("| design × speed |"));
        let rows = csv_rows(&dir);
        assert_eq!(rows.len(), 6);
        assert!(rows.iter().all(|r| &r[2] == "2" && !r[21].is_empty()));
    }

    #[test]
    fn a_case_without_its_standard_error_still_gets_a_table() {
        let dir = temp_dir("missing-se");
        let mut cases = nine([[1000.0; 3], [900.0; 3], [950.0; 3]], 10.0);
        cases[4].draft_se_n = None; // CBSH at 5 km/h
        cases.retain(|c| !(c.design == "CBSA" && c.speed_kmh == 7.0));
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        assert!(md_row(&md, "CBSH", "5").contains("900.0 ± —"));
        assert!(md.contains("No draft letters at 5 km/h: a pass has no draft standard error."));
        assert!(md_row(&md, "CBSH", "3").contains("−100 N, −10.0 % ["));
        assert!(
            md.contains("Not formed: not every design was run at every speed."),
            "{md}"
        );
    }

    #[test]
    fn the_draft_by_tool_part_is_tabled_where_the_passes_have_it() {
        let dir = temp_dir("parts");
        let mut cases = nine([[1000.0; 3], [900.0; 3], [950.0; 3]], 10.0);
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        assert!(
            !md.contains("Draft by tool part"),
            "no pass has a split: no section"
        );
        let part = |part, draft_n| PartForce {
            part,
            draft_n,
            draft_se_n: 5.0,
            vertical_n: 0.0,
            vertical_se_n: 1.0,
        };
        cases[1].parts = Some(vec![
            part(ToolPart::Edge, 620.0),
            part(ToolPart::Shank, 10.0),
            part(ToolPart::Tine, 370.0),
        ]);
        write_comparison(&dir, "quick", &cases, &[], &[]).unwrap();
        let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
        let section = &md[md.find("## Draft by tool part").expect("the section")..];
        let row = line(section, "| CSS | 5 |");
        assert_eq!(
            row,
            "| CSS | 5 | 1 | 1000 | 620 ± 5 (62 %) | 10 ± 5 (1 %) | 370 ± 5 (37 %) |"
        );
        assert!(
            !section.contains("| CSS | 3 |"),
            "a pass without the split is left out"
        );
    }
}
