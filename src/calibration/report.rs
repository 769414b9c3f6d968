//! Files of a calibration (`docs/calibration.md`), written into one folder
//! (`results/calibration/<layer>/` by default):
//! `design.csv`, `steepest_ascent.csv` (that design only), `anova.csv`, `coefficients.csv`,
//! `anova.md`, `surface.png` (response surface over the two most significant factors, the others
//! at the solution; one factor: the fitted curve), `predicted_vs_observed.png`, `material.json`
//! (the calibrated soil model, same form as `calibration/table1.json`), `report.json` and
//! `report.md`.

use crate::calibration::pipeline::CalibrationReport;
use crate::error::{Error, Result};
use crate::io::plot::{Series, heatmap, scatter_xy};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Grid of the response-surface heat map, cells per axis.
const SURFACE_GRID: usize = 41;

fn csv_err(path: &Path) -> impl Fn(csv::Error) -> Error + '_ {
    move |e| Error::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v}"))
}

/// Writes every file of `report` into `dir` (created if needed); returns the paths written.
pub fn write_report(report: &CalibrationReport, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut written = Vec::new();
    let names: Vec<&str> = report.factors.iter().map(|f| f.name.as_str()).collect();

    // Design table, in run order.
    let path = dir.join("design.csv");
    let mut w = csv::Writer::from_path(&path).map_err(csv_err(&path))?;
    let mut header = vec![
        "run_order".to_string(),
        "run".into(),
        "repeat".into(),
        "seed".into(),
    ];
    header.extend(names.iter().map(|n| format!("coded {n}")));
    header.extend(names.iter().map(|n| n.to_string()));
    header.extend(["angle_deg".into(), "cached".into(), "error".into()]);
    w.write_record(&header).map_err(csv_err(&path))?;
    let mut by_order: Vec<_> = report.observations.iter().collect();
    by_order.sort_by_key(|o| (o.order, o.repeat));
    for o in by_order {
        let mut rec = vec![
            o.order.to_string(),
            o.run.to_string(),
            o.repeat.to_string(),
            o.seed.to_string(),
        ];
        rec.extend(o.coded.iter().map(|v| format!("{v}")));
        rec.extend(o.real.iter().map(|v| format!("{v}")));
        rec.push(opt(o.angle_deg));
        rec.push(o.cached.to_string());
        rec.push(o.error.clone().unwrap_or_default());
        w.write_record(&rec).map_err(csv_err(&path))?;
    }
    w.flush().map_err(|e| Error::io(&path, e))?;
    written.push(path);

    if let Some(sa) = &report.steepest_ascent {
        let path = dir.join("steepest_ascent.csv");
        let mut w = csv::Writer::from_path(&path).map_err(csv_err(&path))?;
        let mut header = vec!["step".to_string()];
        header.extend(names.iter().map(|n| n.to_string()));
        header.extend(["mean_angle_deg".into(), "angles_deg".into()]);
        w.write_record(&header).map_err(csv_err(&path))?;
        for s in &sa.steps {
            let mut rec = vec![s.step.to_string()];
            rec.extend(s.real.iter().map(|v| format!("{v}")));
            rec.push(format!("{}", s.mean_deg));
            rec.push(
                s.angles_deg
                    .iter()
                    .map(|a| format!("{a:.3}"))
                    .collect::<Vec<_>>()
                    .join(" "),
            );
            w.write_record(&rec).map_err(csv_err(&path))?;
        }
        w.flush().map_err(|e| Error::io(&path, e))?;
        written.push(path);
    }

    // ANOVA and coefficients.
    let path = dir.join("anova.csv");
    let mut w = csv::Writer::from_path(&path).map_err(csv_err(&path))?;
    w.write_record(["source", "ss", "df", "ms", "f", "p"])
        .map_err(csv_err(&path))?;
    for r in report.anova.table() {
        w.write_record([
            r.source.clone(),
            format!("{}", r.ss),
            r.df.to_string(),
            opt(r.ms),
            opt(r.f),
            opt(r.p),
        ])
        .map_err(csv_err(&path))?;
    }
    w.flush().map_err(|e| Error::io(&path, e))?;
    written.push(path);

    let path = dir.join("coefficients.csv");
    let mut w = csv::Writer::from_path(&path).map_err(csv_err(&path))?;
    w.write_record(["term", "coefficient_coded", "std_error", "t", "p"])
        .map_err(csv_err(&path))?;
    let names_all = report.fit.term_names();
    for (i, name) in names_all.iter().enumerate() {
        let test = report
            .anova
            .terms
            .iter()
            .find(|t| t.term == report.fit.terms[i]);
        w.write_record([
            name.clone(),
            format!("{}", report.fit.coefficients[i]),
            test.map_or(String::new(), |t| format!("{}", t.std_error)),
            opt(test.and_then(|t| t.t)),
            opt(test.and_then(|t| t.p)),
        ])
        .map_err(csv_err(&path))?;
    }
    w.flush().map_err(|e| Error::io(&path, e))?;
    written.push(path);

    let path = dir.join("anova.md");
    let mut md = format!(
        "# ANOVA, {} model in coded factors ({})\n\n",
        report.model_kind, report.layer
    );
    md += &report.anova.to_markdown();
    if !report.dropped.is_empty() {
        md += "\nFull model before dropping insignificant terms:\n\n";
        md += &report.full_anova.to_markdown();
    }
    write_text(&path, &md)?;
    written.push(path);

    // Plots.
    let path = dir.join("surface.png");
    surface_plot(report, &path)?;
    written.push(path);
    let path = dir.join("predicted_vs_observed.png");
    let points: Vec<(f64, f64)> = report
        .fit
        .fitted
        .iter()
        .zip(&report.fit.y)
        .map(|(p, o)| (*p, *o))
        .collect();
    let lo = points
        .iter()
        .flat_map(|(a, b)| [*a, *b])
        .fold(f64::INFINITY, f64::min);
    let hi = points
        .iter()
        .flat_map(|(a, b)| [*a, *b])
        .fold(f64::NEG_INFINITY, f64::max);
    scatter_xy(
        &path,
        &format!("{}: predicted vs observed angle", report.layer),
        "predicted angle (°)",
        "observed angle (°)",
        &[("design runs".to_string(), points)],
        &[Series::new(
            "observed = predicted",
            vec![(lo, lo), (hi, hi)],
        )],
    )?;
    written.push(path);

    // Calibrated material, full report, summary.
    let path = dir.join("material.json");
    report.calibrated.save(&path)?;
    written.push(path);
    let path = dir.join("report.json");
    let json = serde_json::to_string_pretty(report).map_err(|e| Error::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })?;
    write_text(&path, &(json + "\n"))?;
    written.push(path);
    let path = dir.join("report.md");
    write_text(&path, &markdown(report))?;
    written.push(path);
    Ok(written)
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// The two factors with the largest |t| (or |coefficient| without t) over the terms that
/// contain them, most significant first.
pub fn most_significant_factors(report: &CalibrationReport) -> Vec<usize> {
    let k = report.factors.len();
    let score = |i: usize| {
        report
            .anova
            .terms
            .iter()
            .filter(|t| t.term.factors().contains(&i))
            .map(|t| t.t.unwrap_or(t.coefficient).abs())
            .fold(0.0f64, f64::max)
    };
    let mut idx: Vec<usize> = (0..k).collect();
    idx.sort_by(|a, b| score(*b).total_cmp(&score(*a)));
    idx
}

fn surface_plot(report: &CalibrationReport, path: &Path) -> Result<()> {
    let fit = &report.fit;
    let f = &report.factors;
    if f.len() == 1 {
        let curve: Vec<(f64, f64)> = (0..=100)
            .map(|i| {
                let u = -1.0 + 2.0 * i as f64 / 100.0;
                (f[0].to_real(u), fit.eval(&[u]))
            })
            .collect();
        let obs: Vec<(f64, f64)> = fit
            .x
            .iter()
            .zip(&fit.y)
            .map(|(x, y)| (f[0].to_real(x[0]), *y))
            .collect();
        let m = report.measured_angle_deg;
        return scatter_xy(
            path,
            &format!("{}: angle of repose vs {}", report.layer, f[0].name),
            &f[0].name,
            "angle of repose (°)",
            &[
                ("funnel tests".to_string(), obs),
                (
                    "solution".to_string(),
                    vec![(report.solution.real[0], report.solution.predicted_deg)],
                ),
            ],
            &[
                Series::new(format!("{} fit", report.model_kind), curve),
                Series::new(
                    format!("measured {m:.2}°"),
                    vec![(f[0].low, m), (f[0].high, m)],
                ),
            ],
        );
    }
    let order = most_significant_factors(report);
    let (a, b) = (order[0], order[1]);
    let n = SURFACE_GRID;
    let mut values = Vec::with_capacity(n * n);
    for row in 0..n {
        for col in 0..n {
            let mut u = report.solution.coded.clone();
            u[a] = -1.0 + 2.0 * col as f64 / (n - 1) as f64;
            u[b] = -1.0 + 2.0 * row as f64 / (n - 1) as f64;
            values.push(fit.eval(&u));
        }
    }
    heatmap(
        path,
        &format!(
            "{}: predicted angle (°), other factors at the solution",
            report.layer
        ),
        &f[a].name,
        &f[b].name,
        (f[a].low, f[a].high),
        (f[b].low, f[b].high),
        n,
        n,
        &values,
        &[(report.solution.real[a], report.solution.real[b])],
    )
}

/// The short `report.md`: inputs, design, ANOVA summary, solution, verification.
pub fn markdown(r: &CalibrationReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Calibration of `{}`\n", r.layer);
    let _ = writeln!(s, "Input: `{}`; scenario key `{}`.\n", r.source, r.scenario);
    let _ = writeln!(
        s,
        "Measured angle of repose: **{:.2}°**{}. Particle radius simulated: {} mm.\n",
        r.measured_angle_deg,
        if r.measured_placeholder {
            " — **PLACEHOLDER, not a measurement**: replace it with the measured mean"
        } else {
            ""
        },
        r.particle_radius_mm
    );
    let _ = writeln!(
        s,
        "## Factors\n\n| factor | low | high | calibrated |\n|---|---|---|---|"
    );
    for (i, f) in r.factors.iter().enumerate() {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.5} |",
            f.name, f.low, f.high, r.solution.real[i]
        );
    }
    if !r.fixed.is_empty() {
        let _ = writeln!(s, "\nFixed: {}", {
            r.fixed
                .iter()
                .map(|(n, v)| format!("{n} = {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        });
    }
    let failed = r
        .observations
        .iter()
        .filter(|o| o.angle_deg.is_none())
        .count();
    let _ = writeln!(
        s,
        "\n## Design\n\n{} design, {} funnel tests ({} failed); {} run now, {} from the cache. \
         Table: `design.csv`.\n",
        r.design,
        r.observations.len(),
        failed,
        r.runs_evaluated,
        r.runs_cached
    );
    let m = &r.anova.summary;
    let _ = writeln!(
        s,
        "## Response surface\n\n{} model in coded factors: model F = {}, p = {}; R² = {:.4}, \
         adjusted R² = {}, predicted R² = {}, residual s = {:.3}°. Full table: `anova.md`.\n",
        r.model_kind,
        r.anova.model.f.map_or("–".into(), |v| format!("{v:.3}")),
        r.anova.model.p.map_or("–".into(), |v| format!("{v:.3e}")),
        m.r_squared,
        m.adj_r_squared.map_or("–".into(), |v| format!("{v:.4}")),
        m.pred_r_squared.map_or("–".into(), |v| format!("{v:.4}")),
        m.std_dev
    );
    let _ = writeln!(s, "| term | coefficient (coded) | p |\n|---|---|---|");
    for t in &r.anova.terms {
        let _ = writeln!(
            s,
            "| {} | {:.4} | {} |",
            t.name,
            t.coefficient,
            t.p.map_or("–".into(), |p| format!("{p:.3e}"))
        );
    }
    if !r.dropped.is_empty() {
        let _ = writeln!(
            s,
            "\nDropped as insignificant: {}.",
            r.dropped
                .iter()
                .map(|d| format!("{} (p = {:.3})", d.name, d.p))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if let Some(sa) = &r.steepest_ascent {
        let _ = writeln!(
            s,
            "\n## Steepest {}\n\nMoved: {}. Steps (`steepest_ascent.csv`): {}. Best step: {}{}.\n\
             Suggested ranges for a response surface: {}.",
            sa.direction,
            sa.moved.join(", "),
            sa.steps
                .iter()
                .map(|p| format!("{}: {:.2}°", p.step, p.mean_deg))
                .collect::<Vec<_>>()
                .join(", "),
            sa.steps[sa.best_step].step,
            if sa.bracketed {
                ""
            } else {
                " (measured angle not bracketed)"
            },
            sa.suggested_factors
                .iter()
                .map(|f| format!("{} {:.4}–{:.4}", f.name, f.low, f.high))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let sol = &r.solution;
    let _ = writeln!(
        s,
        "\n## Solution\n\n{}; nearest the {}{}; predicted {:.3}°. Method: {}.",
        sol.values
            .iter()
            .map(|(n, v)| format!("{n} = {v:.5}"))
            .collect::<Vec<_>>()
            .join(", "),
        sol.reference,
        sol.coded_distance
            .map_or(String::new(), |d| format!(" (coded distance {d:.3})")),
        sol.predicted_deg,
        sol.method
    );
    let v = &r.verification;
    let _ = writeln!(
        s,
        "\n## Verification\n\n{} funnel tests at the solution (seeds {:?}): {:.2}° ± {:.2}°; \
         error {:+.2}° ({:.2} % of the measured angle). Calibrated material: `material.json`.",
        v.angles_deg.len(),
        v.seeds,
        v.mean_deg,
        v.std_deg,
        v.error_deg,
        v.rel_error_percent
    );
    if !r.warnings.is_empty() {
        let _ = writeln!(s, "\n## Warnings\n");
        for w in &r.warnings {
            let _ = writeln!(s, "- {w}");
        }
    }
    s
}
