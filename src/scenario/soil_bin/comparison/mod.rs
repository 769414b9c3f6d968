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
    preset: &ComparisonPreset<'_>,
    cases: &[TillResult],
    series: &[Vec<ForceSample>],
    unresolved: &[(String, String)],
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let plan = Plan::of(cases);
    let rows = table_rows(&plan);
    write_csv(&dir.join("comparison.csv"), &rows)?;
    let (table, any_conservative) = markdown_table(&rows);
    let md = report(
        dir,
        preset,
        cases,
        series,
        unresolved,
        &plan,
        (&table, any_conservative),
    )?;
    std::fs::write(dir.join("comparison.md"), md).map_err(|e| Error::io(dir, e))?;
    draw_plots(dir, preset.name, cases, &plan)
}

/// The preset a comparison ran on: its name, and its note, which states how converged it is
/// (step, bin size, steadiness: `docs/convergence.md`).
#[derive(Debug, Clone, Copy)]
pub struct ComparisonPreset<'a> {
    /// The preset's name.
    pub name: &'a str,
    /// Its note in the bin file (empty: none).
    pub note: &'a str,
}

/// The comparison's layout: designs and speeds in order of appearance, the cells of each
/// speed and design, each speed's ranking, CSS's index.
struct Plan<'a> {
    designs: Vec<String>,
    speeds: Vec<f64>,
    /// cells[speed][design]
    cells: Vec<Vec<Option<Cell<'a>>>>,
    rankings: Vec<SpeedRanking>,
    reference: Option<usize>,
    replicated: bool,
}

impl<'a> Plan<'a> {
    fn of(cases: &'a [TillResult]) -> Self {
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
        Plan {
            designs,
            speeds,
            cells,
            rankings,
            reference,
            replicated,
        }
    }
}

/// One row of the comparison table: a design at a speed, its statistics computed once for the
/// CSV and the Markdown table.
struct TableRow<'a> {
    design: &'a str,
    speed: f64,
    cell: &'a Cell<'a>,
    draft: f64,
    /// Pooled SE and its degrees of freedom.
    se: Option<(f64, f64)>,
    sd: f64,
    change: Option<Change>,
    draft_letters: String,
    /// [`METRICS`] in order: the cell's mean and its letters.
    metrics: Vec<(f64, String)>,
}

impl TableRow<'_> {
    /// The change against CSS as a percentage of CSS's draft.
    fn pct(&self, v: f64) -> Option<f64> {
        self.change.as_ref().map(|c| 100.0 * v / c.reference)
    }

    fn interval(&self) -> Option<(f64, f64, f64)> {
        self.change.as_ref().and_then(|c| c.interval)
    }
}

/// The table's rows, designs in order, each design's speeds in order.
fn table_rows<'a>(plan: &'a Plan<'a>) -> Vec<TableRow<'a>> {
    let mut rows = Vec::new();
    for (d, design) in plan.designs.iter().enumerate() {
        for (s, &speed) in plan.speeds.iter().enumerate() {
            let Some(cell) = &plan.cells[s][d] else {
                continue;
            };
            let ranking = &plan.rankings[s];
            let slot = ranking.slot(d);
            let metrics = METRICS
                .iter()
                .zip(&ranking.metrics)
                .map(|((_, _, f), p)| {
                    let letters = match (p, slot) {
                        (Some(p), Some(k)) => p.letters[k].clone(),
                        _ => String::new(),
                    };
                    (cell.mean(f), letters)
                })
                .collect();
            rows.push(TableRow {
                design,
                speed,
                cell,
                draft: cell.mean(|c| c.draft_n),
                se: cell.pooled_draft_se(&plan.cells[s]),
                sd: cell.mean(|c| c.draft_sd_n),
                change: change(ranking, &plan.cells[s], d, plan.reference),
                draft_letters: SpeedRanking::letters(&ranking.draft, slot),
                metrics,
            });
        }
    }
    rows
}

/// A metric's value as the tables write it: areas in whole mm², ratios to `decimals`.
fn metric_value(name: &str, v: f64, decimals: usize) -> String {
    if name.starts_with('A') {
        format!("{v:.0}")
    } else {
        format!("{v:.decimals$}")
    }
}

/// `comparison.csv`: one line per row.
fn write_csv(path: &Path, rows: &[TableRow]) -> Result<()> {
    let err = |e: csv::Error| Error::Input {
        file: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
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
    for r in rows {
        let interval = r.interval();
        let mut line = vec![
            r.design.to_string(),
            format!("{}", r.speed),
            r.cell.r().to_string(),
            format!("{:.2}", r.draft),
            csv_number(r.se.map(|s| s.0), 2),
            csv_number(r.se.map(|s| s.1), 0),
            if r.cell.r() == 1 {
                r.cell.passes[0]
                    .draft_se_conservative
                    .map_or(String::new(), |b| b.to_string())
            } else {
                String::new()
            },
            format!("{:.2}", r.sd),
            csv_number(r.change.as_ref().map(|c| c.difference), 2),
            csv_number(interval.map(|i| i.0), 2),
            csv_number(interval.map(|i| i.1), 2),
            csv_number(r.change.as_ref().and_then(|c| r.pct(c.difference)), 2),
            csv_number(interval.and_then(|i| r.pct(i.0)), 2),
            csv_number(interval.and_then(|i| r.pct(i.1)), 2),
            csv_number(interval.map(|i| i.2), 4),
            r.draft_letters.clone(),
        ];
        line.extend(
            r.metrics
                .iter()
                .zip(METRICS.iter())
                .map(|((v, _), (name, _, _))| metric_value(name, *v, 4)),
        );
        line.extend(r.metrics.iter().map(|(_, l)| l.clone()));
        line.push(r.cell.steady_passes().to_string());
        line.push(csv_number(r.cell.steady_from_mm(), 0));
        w.write_record(&line).map_err(err)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// The Markdown table of the rows, and whether any cell's SE is the conservative fallback.
fn markdown_table(rows: &[TableRow]) -> (String, bool) {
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
    for r in rows {
        let conservative = r.cell.conservative();
        any_conservative |= conservative;
        let unsteady = if r.cell.steady_passes() < r.cell.r() {
            " ‡"
        } else {
            ""
        };
        let draft_md = match r.se {
            Some((se, _)) => format!(
                "{:.1} ± {se:.1}{}{unsteady}",
                r.draft,
                if conservative { " †" } else { "" }
            ),
            None => format!("{:.1} ± —{unsteady}", r.draft),
        };
        let change_md = match &r.change {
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
        let letters_md = if r.draft_letters.is_empty() {
            "—"
        } else {
            &r.draft_letters
        };
        let metrics_md: String = r
            .metrics
            .iter()
            .zip(METRICS.iter())
            .map(|((v, l), (name, _, _))| {
                let v = metric_value(name, *v, 3);
                if l.is_empty() {
                    format!(" {v} |")
                } else {
                    format!(" {v} {l} |")
                }
            })
            .collect();
        let _ = writeln!(
            table,
            "| {} | {} | {} | {draft_md} | {change_md} | {letters_md} |{metrics_md}",
            r.design,
            r.speed,
            r.cell.r()
        );
    }
    (table, any_conservative)
}

/// `comparison.md`: the header, the table, the ANOVA and every section; writes the paired
/// differences' CSV files on the way.
fn report(
    dir: &Path,
    preset: &ComparisonPreset<'_>,
    cases: &[TillResult],
    series: &[Vec<ForceSample>],
    unresolved: &[(String, String)],
    plan: &Plan,
    (table, any_conservative): (&str, bool),
) -> Result<String> {
    let (designs, speeds, cells, rankings) =
        (&plan.designs, &plan.speeds, &plan.cells, &plan.rankings);
    let (reference, replicated) = (plan.reference, plan.replicated);
    let mut md = format!("# Soil-bin comparison ({} preset)\n\n", preset.name);
    if !preset.note.is_empty() {
        md += &format!("**The preset, as its note states it:** {}\n\n", preset.note);
    }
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
    md.push_str(table);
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
    md.push_str(&anova_section(designs, cells));
    let paired = paired_differences(cases, series, REFERENCE_DESIGN, CONFIDENCE);
    write_paired_csv(&dir.join("paired.csv"), &paired)?;
    md.push_str(&steadiness_section(cases));
    md.push_str(&trend_section(cases, series));
    md.push_str(&paired_section(&paired));
    let pooled = pooled_over_beds(&paired, CONFIDENCE);
    write_pooled_csv(&dir.join("paired_pooled.csv"), &pooled)?;
    md.push_str(&pooled_section(&pooled));
    md.push_str(&parts_section(cases));
    md.push_str(&replication_section(speeds, cells, reference, &paired));
    Ok(md)
}

/// `draft.png` (draft per speed and design, ±1.96 SE) and `disturbance.png`.
fn draw_plots(dir: &Path, preset: &str, cases: &[TillResult], plan: &Plan) -> Result<()> {
    let (designs, speeds, cells) = (&plan.designs, &plan.speeds, &plan.cells);
    let replicated = plan.replicated;
    let steady = cases.iter().filter(|c| c.is_steady()).count();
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
        designs,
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

mod sections;
use sections::*;
#[cfg(test)]
mod tests;
