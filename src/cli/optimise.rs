//! `subsoil optimise`: the design search of a search file (`docs/physics.md#design-search`).

use super::executor::ExecutorArgs;
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use subsoil::observe::Event;
use subsoil::scenario::soil_bin::tool_pass::PassEvent;
use subsoil::search::design_search::{
    DesignSearch, EvaluatedDesign, SearchEvent, SearchOutcome, SearchPaths, run_design_search_on,
};
use subsoil::search::surrogate::StopReason;

#[derive(clap::Args, Debug)]
pub struct OptimiseArgs {
    /// Search file.
    #[arg(default_value = "designs/search.json")]
    search: PathBuf,
    /// Evaluation budget (overrides the file's).
    #[arg(long)]
    budget: Option<usize>,
    /// Soil model instead of the preset's (e.g. a file written by `subsoil calibrate`).
    #[arg(long)]
    soil: Option<std::path::PathBuf>,
    /// Soil-bin preset (overrides the file's).
    #[arg(long)]
    preset: Option<String>,
    /// Where beds are kept.
    #[arg(long, default_value = "results/beds")]
    beds: PathBuf,
    /// Output folder (default results/optimise/<name>); the search resumes from its evaluation log there (the passes come from the result cache).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    cache: super::till::PassCacheArgs,
    #[command(flatten)]
    executor: ExecutorArgs,
}

pub fn run(a: OptimiseArgs) -> anyhow::Result<()> {
    let executor = a.executor.executor()?;
    let mut search = DesignSearch::load(&a.search)?;
    if let Some(b) = a.budget {
        search.file.budget = b;
    }
    if let Some(p) = &a.preset {
        search.file.preset = p.clone();
    }
    if let Some(s) = &a.soil {
        search.file.soil = Some(s.clone());
    }
    search
        .validate()
        .context("with the command-line overrides")?;
    let f = &search.file;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/optimise").join(&f.name));
    let paths = SearchPaths {
        beds: a.beds.clone(),
        out: out.clone(),
        passes: (!a.cache.no_cache).then(|| a.cache.cache.clone()),
    };
    // Upper bound: the budget, the answer, the centre and its repeats, the base and baselines.
    let planned = f.budget
        + 1
        + (f.centre_repeats + 1) * usize::from(f.centre_repeats > 0)
        + 1
        + f.baselines.len();
    let pb = super::progress_bar(planned as u64, "evaluations");
    let progress = |e: SearchEvent<'_>| match e {
        SearchEvent::Bed(Event::Progress { done, .. }) => {
            pb.set_message(format!("settling the shared bed: {done:.2} s"))
        }
        SearchEvent::Bed(e) => super::log_event(&pb, &e),
        SearchEvent::Start { label, cached } => {
            pb.set_message(format!("{label}{}", if cached { " (cached)" } else { "" }))
        }
        SearchEvent::Pass {
            label,
            speed_kmh,
            event: PassEvent::Sample { sample, t_end, .. },
        } => pb.set_message(format!(
            "{label} at {speed_kmh} km/h: {:.0} %, draft {:.0} N",
            100.0 * sample.t_s / t_end,
            -sample.force_n[0]
        )),
        SearchEvent::Done { .. } => pb.inc(1),
    };
    let outcome = run_design_search_on(&search, &paths, &executor, progress)
        .with_context(|| format!("design search {}", a.search.display()))?;
    pb.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&json_doc(&outcome))?);
    } else {
        print_outcome(&outcome);
        println!("files in {}", out.display());
    }
    Ok(())
}

/// What `subsoil optimise --json` prints.
#[derive(serde::Serialize)]
struct OptimiseDoc<'a> {
    name: &'a str,
    preset: &'a str,
    speeds_kmh: &'a [f64],
    best: BestDoc<'a>,
    best_observed: &'a EvaluatedDesign,
    base: &'a EvaluatedDesign,
    baselines: BTreeMap<&'a str, BaselineDoc>,
    noise_sd_n: Option<f64>,
    advantage_over_base_n: f64,
    advantage_exceeds_noise: Option<bool>,
    evaluations: usize,
    new_evaluations: usize,
    stop: StopReason,
    best_design: &'a Path,
    wall_s: f64,
}

/// The answer in `subsoil optimise --json`: its design variables (by name, beside the other
/// keys; no variable name is one of them), results and the surrogate's prediction.
#[derive(serde::Serialize)]
struct BestDoc<'a> {
    #[serde(flatten)]
    variables: &'a BTreeMap<String, f64>,
    draft_n: f64,
    draft_sd_n: f64,
    d: f64,
    q: f64,
    objective_n: f64,
    predicted_objective_n: f64,
}

/// One baseline in `subsoil optimise --json`.
#[derive(serde::Serialize)]
struct BaselineDoc {
    draft_n: f64,
    d: f64,
    q: f64,
    objective_n: f64,
}

fn json_doc(o: &SearchOutcome) -> OptimiseDoc<'_> {
    OptimiseDoc {
        name: &o.name,
        preset: &o.preset,
        speeds_kmh: &o.speeds_kmh,
        best: BestDoc {
            variables: &o.best.variables,
            draft_n: o.best.draft_n,
            draft_sd_n: o.best.draft_sd_n,
            d: o.best.d,
            q: o.best.q,
            objective_n: o.best.objective_n,
            predicted_objective_n: o.predicted_objective_n,
        },
        best_observed: &o.best_observed,
        base: &o.base,
        baselines: o
            .baselines
            .iter()
            .map(|(k, b)| {
                let row = BaselineDoc {
                    draft_n: b.draft_n,
                    d: b.d,
                    q: b.q,
                    objective_n: b.objective_n,
                };
                (k.as_str(), row)
            })
            .collect(),
        noise_sd_n: o.noise_sd_n,
        advantage_over_base_n: o.advantage_over_base_n,
        advantage_exceeds_noise: o.advantage_exceeds_noise,
        evaluations: o.evaluations,
        new_evaluations: o.new_evaluations,
        stop: o.stop,
        best_design: &o.best_design_path,
        wall_s: o.wall_s,
    }
}

fn print_outcome(o: &SearchOutcome) {
    let vars = |e: &EvaluatedDesign| {
        o.variables
            .iter()
            .map(|n| format!("{n} {:.3}", e.variables.get(n).copied().unwrap_or(f64::NAN)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!(
        "design search {} ({} preset, {:?} km/h): {} evaluations ({} run now), {:?} after {} iterations, {:.0} s",
        o.name,
        o.preset,
        o.speeds_kmh,
        o.evaluations,
        o.new_evaluations,
        o.stop,
        o.iterations,
        o.wall_s
    );
    println!(
        "  best: {}: draft {:.1} ± {:.1} N, objective {:.1} N (surrogate {:.1} N), d {:.3}, q {:.3}",
        vars(&o.best),
        o.best.draft_n,
        o.best.draft_sd_n,
        o.best.objective_n,
        o.predicted_objective_n,
        o.best.d,
        o.best.q
    );
    println!(
        "  best observed: {}: objective {:.1} N",
        vars(&o.best_observed),
        o.best_observed.objective_n
    );
    for (name, b) in &o.baselines {
        println!(
            "  {name:<6} draft {:.1} ± {:.1} N, objective {:.1} N, d {:.3}, q {:.3}",
            b.draft_n, b.draft_sd_n, b.objective_n, b.d, b.q
        );
    }
    match (o.noise_sd_n, o.advantage_exceeds_noise) {
        (Some(sd), Some(sig)) => println!(
            "  advantage over the base design: {:.1} N; noise sd {:.1} N: {}",
            o.advantage_over_base_n,
            sd,
            if sig {
                "exceeds the noise (> 2·√2·sd)"
            } else {
                "within the noise"
            }
        ),
        _ => println!(
            "  advantage over the base design: {:.1} N (no noise estimate)",
            o.advantage_over_base_n
        ),
    }
}
