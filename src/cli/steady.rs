//! `subsoil steady`: the steady rule's verdict on finished passes, as a table and a plot of
//! the draft along travel (`docs/convergence.md`).

use anyhow::Context;
use std::fmt::Write as _;
use std::path::PathBuf;
use subsoil::io::plot::{Series, line_chart};
use subsoil::scenario::soil_bin::outputs::read_case;
use subsoil::scenario::soil_bin::tool_pass::{PassEnd, TillResult, travel_of};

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
        None => "",
    };
    let _ = write!(line, " {ended} | {:.1} |", r.wall_s / 60.0);
    line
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
        let doc: Vec<serde_json::Value> = cases
            .iter()
            .map(|(_, dir, r, _)| serde_json::json!({ "case": dir, "summary": r }))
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
    if let Some(p) = &a.plot {
        eprintln!("plot in {}", p.display());
    }
    Ok(())
}
