//! `subsoil steady`: the steady rule's verdict on finished passes, as a table and a plot of
//! the draft along travel (`docs/convergence.md`).

use anyhow::Context;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use subsoil::io::plot::{Series, line_chart};
use subsoil::scenario::soil_bin::outputs::read_case;
use subsoil::scenario::soil_bin::paired::paired_differences;
use subsoil::scenario::soil_bin::steady_rule::SteadyRule;
use subsoil::scenario::soil_bin::tool_pass::{ForceSample, PassEnd, TillResult, travel_of};

#[derive(clap::Args, Debug)]
pub struct SteadyArgs {
    /// Case folders (each with summary.json and forces.csv, as till and compare write them).
    #[arg(required = true)]
    cases: Vec<PathBuf>,
    /// Also draw the draft of every case against the tool's travel into this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print JSON (each case's folder, summary) instead of the table.
    #[arg(long)]
    json: bool,
    /// Also pair every case with this reference case record by record (same records' times:
    /// the same bed and save interval), over their common window: the draft difference with
    /// its batch-means SE and a 95 % interval, Bonferroni over the cases.
    #[arg(long, value_name = "CASE_DIR")]
    paired_with: Option<PathBuf>,
    /// Judge each pass again on its records up to this travel (mm), from the start of its
    /// stored window: what the pass would report with that travel limit (a far wall kept out
    /// of the window). The table then shows the new verdict and the window's mean ± SE.
    #[arg(long, value_name = "MM")]
    to_travel_mm: Option<f64>,
}

/// One Markdown row of a judged pass.
fn row(name: &str, r: &TillResult) -> String {
    let mut line = format!(
        "| {name} | {} | {} | {} |",
        r.preset,
        r.particles,
        r.steadiness_label()
    );
    let se = r.draft_se_n.unwrap_or(f64::NAN);
    let _ = write!(
        line,
        " {:.0} ± {:.0} ({:.1} %) | {:.0} |",
        r.draft_n,
        se,
        100.0 * se / r.draft_n,
        r.vertical_n
    );
    match &r.steadiness {
        Some(s) => {
            let _ = write!(
                line,
                " {:.0}–{:.0} | {:+.0} ± {:.0} | {:.0} | {:.2} |",
                s.from_travel_mm,
                s.to_travel_mm,
                s.slope_n_per_100mm,
                s.slope_half_width_n_per_100mm,
                s.limit_n_per_100mm,
                s.ratio()
            );
        }
        None => line.push_str(" | | | |"),
    }
    let ended = match r.ended_by {
        Some(PassEnd::Steady) => "steady",
        Some(PassEnd::TravelLimit) => "travel limit",
        Some(PassEnd::Guard) => "stopped by a guard",
        None => "",
    };
    let _ = write!(line, " {ended} | {:.1} |", r.wall_s / 60.0);
    line
}

/// `r` judged again on its records from its stored window's start up to `to_mm` of travel.
fn rejudged(r: TillResult, samples: &[ForceSample], to_mm: f64) -> anyhow::Result<TillResult> {
    let Some(stored) = r.steadiness else {
        anyhow::bail!(
            "the summary holds no steady verdict to start from (a pass of an older format)"
        );
    };
    if !(to_mm.is_finite() && to_mm > stored.from_travel_mm) {
        anyhow::bail!(
            "--to-travel-mm {to_mm} must lie beyond the window's start, {:.0} mm",
            stored.from_travel_mm
        );
    }
    let travel = travel_of(r.speed_kmh, samples);
    let draft: Vec<f64> = samples.iter().map(|s| -s.force_n[0]).collect();
    let s = SteadyRule::default().assess_between(
        &travel,
        &draft,
        stored.from_travel_mm * 1e-3,
        to_mm * 1e-3,
    )?;
    Ok(TillResult {
        draft_n: s.mean_n,
        draft_se_n: Some(s.se_n),
        steadiness: Some(s),
        ended_by: None,
        ..r
    })
}

/// One case of `subsoil steady --json`: its folder and summary.
#[derive(serde::Serialize)]
struct SteadyRow<'a> {
    case: &'a Path,
    summary: &'a TillResult,
}

pub fn run(a: SteadyArgs) -> anyhow::Result<()> {
    let mut cases = Vec::new();
    for dir in &a.cases {
        let (r, samples) =
            read_case(dir).with_context(|| format!("reading the case in {}", dir.display()))?;
        // The folder and its parent: case folders of different comparisons share names.
        let parts: Vec<String> = dir
            .components()
            .rev()
            .take(2)
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        let name = parts.into_iter().rev().collect::<Vec<_>>().join("/");
        let r = match a.to_travel_mm {
            Some(to) => rejudged(r, &samples, to)
                .with_context(|| format!("judging {} up to {to} mm", dir.display()))?,
            None => r,
        };
        cases.push((name, dir.clone(), r, samples));
    }
    if let Some(path) = &a.plot {
        let series: Vec<Series> = cases
            .iter()
            .map(|(name, _, r, samples)| {
                let travel = travel_of(r.speed_kmh, samples);
                let points = travel
                    .iter()
                    .zip(samples)
                    .map(|(x, s)| (1e3 * x, -s.force_n[0]))
                    .collect();
                let mark = if r.is_steady() { "" } else { " (not steady)" };
                Series::new(format!("{name}{mark}"), points)
            })
            .collect();
        line_chart(
            path,
            "Draft along travel (steady rule: docs/convergence.md)",
            "travel of the tool tip (mm)",
            "draft (N)",
            &series,
            None,
        )?;
    }
    if a.json {
        let doc: Vec<SteadyRow> = cases
            .iter()
            .map(|(_, dir, r, _)| SteadyRow {
                case: dir,
                summary: r,
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }
    println!(
        "| case | preset | particles | verdict | draft ± SE (N) | vertical (N) | window (mm of travel) | slope ± 95 % (N per 100 mm) | limit | ratio | ended by | wall (min) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, _, r, _) in &cases {
        println!("{}", row(name, r));
    }
    if let Some(reference) = &a.paired_with {
        println!();
        print_paired(reference, &cases)?;
    }
    if let Some(p) = &a.plot {
        eprintln!("plot in {}", p.display());
    }
    Ok(())
}

type Case = (String, PathBuf, TillResult, Vec<ForceSample>);

/// Each case's draft against `reference`'s, record by record ([`paired_differences`]).
fn print_paired(reference: &std::path::Path, cases: &[Case]) -> anyhow::Result<()> {
    const REFERENCE: &str = "reference";
    let (base, base_samples) = read_case(reference)
        .with_context(|| format!("reading the reference case in {}", reference.display()))?;
    let mut results = vec![TillResult {
        design: REFERENCE.into(),
        ..base.clone()
    }];
    let mut series = vec![base_samples];
    for (name, dir, r, samples) in cases {
        if dir == reference {
            continue;
        }
        results.push(TillResult {
            design: name.clone(),
            speed_kmh: base.speed_kmh,
            seed: base.seed,
            ..r.clone()
        });
        series.push(samples.clone());
    }
    let paired = paired_differences(&results, &series, REFERENCE, 0.95);
    println!(
        "Paired with {} ({}), record by record over the common window; 95 % intervals Bonferroni over {} cases:\n",
        reference.display(),
        base.preset,
        paired.first().map_or(0, |p| p.comparisons)
    );
    println!(
        "| case | records | window (s) | reference (N) | difference (N) | % | 95 % interval (N) | p |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for p in &paired {
        println!(
            "| {} | {} | {:.3}–{:.3} | {:.0} | {:+.0} ± {:.0} | {:+.1} | [{:+.0}, {:+.0}] | {:.3} |",
            p.design,
            p.samples,
            p.window_s[0],
            p.window_s[1],
            p.reference_n,
            p.mean_n,
            p.se_n,
            100.0 * p.mean_n / p.reference_n,
            p.interval_n[0],
            p.interval_n[1],
            p.p
        );
    }
    let missing = cases.iter().filter(|c| c.1 != reference).count() - paired.len();
    if missing > 0 {
        println!(
            "\n{missing} case(s) not paired: their records are not at the reference's times or share fewer than 6 in the common window."
        );
    }
    Ok(())
}
