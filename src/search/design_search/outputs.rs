//! The search's files: `evaluations.csv`, `convergence.png`, `surface.png`, `summary.json`.

use super::{DesignSearch, EvaluatedDesign, SearchOutcome};
use crate::error::{Error, Result};
use crate::io::plot::{Series, heatmap, scatter_xy};
use crate::response_surface::box_minimise::Bounds;
use crate::response_surface::regression::{Fit, fit, quadratic_terms};
use std::path::Path;

/// Grid cells per axis of the surface plot.
const GRID: usize = 40;

/// Writes every output; `extra` holds the evaluations outside the search history
/// (kind, sideways shift in mm, evaluation).
pub(super) fn write_outputs(
    out: &Path,
    search: &DesignSearch,
    outcome: &SearchOutcome,
    extra: &[(String, f64, EvaluatedDesign)],
) -> Result<()> {
    write_csv(&out.join("evaluations.csv"), outcome, extra)?;
    write_convergence(&out.join("convergence.png"), outcome)?;
    write_surface(&out.join("surface.png"), search, outcome)?;
    let path = out.join("summary.json");
    let text = serde_json::to_string_pretty(outcome).map_err(|e| Error::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })?;
    std::fs::write(&path, text + "\n").map_err(|e| Error::io(&path, e))
}

fn write_csv(
    path: &Path,
    outcome: &SearchOutcome,
    extra: &[(String, f64, EvaluatedDesign)],
) -> Result<()> {
    let err = |e: csv::Error| Error::Input {
        file: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    let mut header: Vec<String> = ["index", "iteration", "kind", "label"]
        .map(String::from)
        .to_vec();
    header.extend(outcome.variables.iter().cloned());
    header.extend(
        [
            "lateral_offset_mm",
            "draft_n",
            "draft_sd_n",
            "d",
            "q",
            "objective_n",
            "wall_s",
        ]
        .map(String::from),
    );
    w.write_record(&header).map_err(err)?;
    let row = |index: String, iteration: String, kind: &str, offset: f64, e: &EvaluatedDesign| {
        let mut r = vec![index, iteration, kind.to_string(), e.label.clone()];
        r.extend(
            outcome
                .variables
                .iter()
                .map(|n| e.variables.get(n).map_or(String::new(), |v| format!("{v}"))),
        );
        r.extend([
            format!("{offset}"),
            format!("{:.3}", e.draft_n),
            format!("{:.3}", e.draft_sd_n),
            format!("{:.5}", e.d),
            format!("{:.5}", e.q),
            format!("{:.3}", e.objective_n),
            format!("{:.1}", e.wall_s),
        ]);
        r
    };
    for h in &outcome.history {
        let kind = format!("{:?}", h.role).to_lowercase();
        w.write_record(row(
            h.index.to_string(),
            h.iteration.to_string(),
            &kind,
            0.0,
            &h.design,
        ))
        .map_err(err)?;
    }
    w.write_record(row(
        String::new(),
        String::new(),
        "best",
        0.0,
        &outcome.best,
    ))
    .map_err(err)?;
    for (kind, offset, e) in extra {
        w.write_record(row(String::new(), String::new(), kind, *offset, e))
            .map_err(err)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

fn write_convergence(path: &Path, outcome: &SearchOutcome) -> Result<()> {
    let points: Vec<(f64, f64)> = outcome
        .history
        .iter()
        .map(|h| (h.index as f64, h.design.objective_n))
        .collect();
    let mut best = f64::INFINITY;
    let best_so_far: Vec<(f64, f64)> = points
        .iter()
        .map(|&(i, v)| {
            best = best.min(v);
            (i, best)
        })
        .collect();
    let last = points.last().map_or(1.0, |p| p.0.max(1.0));
    let mut lines = vec![Series::new("best so far", best_so_far)];
    let mut level = |name: String, v: f64| lines.push(Series::new(name, vec![(0.0, v), (last, v)]));
    level("base design".into(), outcome.base.objective_n);
    for (name, b) in &outcome.baselines {
        level(name.clone(), b.objective_n);
    }
    level(
        "answer (surrogate optimum)".into(),
        outcome.best.objective_n,
    );
    scatter_xy(
        path,
        &format!("Design search {}: objective per evaluation", outcome.name),
        "evaluation",
        "objective (N)",
        &[("evaluations".to_string(), points)],
        &lines,
    )
}

/// A full quadratic in coded units fitted to every search evaluation.
fn global_fit(bounds: &Bounds, outcome: &SearchOutcome) -> Result<Fit> {
    let k = outcome.variables.len();
    let x: Vec<Vec<f64>> = outcome
        .history
        .iter()
        .map(|h| {
            let real: Vec<f64> = outcome
                .variables
                .iter()
                .map(|n| h.design.variables.get(n).copied().unwrap_or(f64::NAN))
                .collect();
            bounds.to_coded(&real)
        })
        .collect();
    let y: Vec<f64> = outcome
        .history
        .iter()
        .map(|h| h.design.objective_n)
        .collect();
    fit(&quadratic_terms(k), &x, &y)
}

/// Objective over the two most influential variables (the others at the answer) from a
/// quadratic fitted to every evaluation; with one variable, the objective against it.
fn write_surface(path: &Path, search: &DesignSearch, outcome: &SearchOutcome) -> Result<()> {
    let vars = &search.file.variables;
    let lower: Vec<f64> = vars.iter().map(|v| v.bounds[0]).collect();
    let upper: Vec<f64> = vars.iter().map(|v| v.bounds[1]).collect();
    let bounds = Bounds::new(&lower, &upper)?;
    let real_of = |e: &EvaluatedDesign| -> Vec<f64> {
        outcome
            .variables
            .iter()
            .map(|n| e.variables.get(n).copied().unwrap_or(f64::NAN))
            .collect()
    };
    let fitted = global_fit(&bounds, outcome).ok();
    let best_coded = bounds.to_coded(&real_of(&outcome.best));
    let evaluated: Vec<Vec<f64>> = outcome.history.iter().map(|h| real_of(&h.design)).collect();
    let title = format!("Design search {}: objective (N)", outcome.name);
    if vars.len() == 1 || fitted.is_none() {
        let points: Vec<(f64, f64)> = evaluated
            .iter()
            .zip(&outcome.history)
            .map(|(x, h)| (x[0], h.design.objective_n))
            .collect();
        let lines: Vec<Series> = match (&fitted, vars.len()) {
            (Some(f), 1) => vec![Series::new(
                "quadratic fit",
                (0..=GRID)
                    .map(|i| {
                        let u = -1.0 + 2.0 * i as f64 / GRID as f64;
                        (bounds.to_real_clamped(&[u])[0], f.eval(&[u]))
                    })
                    .collect(),
            )],
            _ => Vec::new(),
        };
        return scatter_xy(
            path,
            &title,
            &vars[0].name,
            "objective (N)",
            &[("evaluations".to_string(), points)],
            &lines,
        );
    }
    let Some(f) = fitted else { return Ok(()) };
    // Influence: how far the fit moves along each variable, the others at the answer.
    let influence: Vec<f64> = (0..vars.len())
        .map(|j| {
            let values: Vec<f64> = (0..=20)
                .map(|i| {
                    let mut u = best_coded.clone();
                    u[j] = -1.0 + 0.1 * i as f64;
                    f.eval(&u)
                })
                .collect();
            values.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                - values.iter().copied().fold(f64::INFINITY, f64::min)
        })
        .collect();
    let mut order: Vec<usize> = (0..vars.len()).collect();
    order.sort_by(|a, b| influence[*b].total_cmp(&influence[*a]));
    let (i, j) = (order[0].min(order[1]), order[0].max(order[1]));
    let mut values = Vec::with_capacity(GRID * GRID);
    for row in 0..GRID {
        for col in 0..GRID {
            let mut u = best_coded.clone();
            u[i] = -1.0 + 2.0 * (col as f64 + 0.5) / GRID as f64;
            u[j] = -1.0 + 2.0 * (row as f64 + 0.5) / GRID as f64;
            values.push(f.eval(&u));
        }
    }
    let points: Vec<(f64, f64)> = evaluated.iter().map(|x| (x[i], x[j])).collect();
    let others: Vec<String> = (0..vars.len())
        .filter(|m| *m != i && *m != j)
        .map(|m| format!("{} = {:.3}", vars[m].name, real_of(&outcome.best)[m]))
        .collect();
    let title = if others.is_empty() {
        format!("{title}, quadratic fit")
    } else {
        format!("{title}, quadratic fit, {}", others.join(", "))
    };
    heatmap(
        path,
        &title,
        &vars[i].name,
        &vars[j].name,
        (lower[i], upper[i]),
        (lower[j], upper[j]),
        GRID,
        GRID,
        &values,
        &points,
    )
}
