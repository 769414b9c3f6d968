//! `subsoil till` (one design at one speed) and `subsoil compare` (the study's comparison).

use super::bed::{BedArgs, bed_for, bed_of};
use super::executor::ExecutorArgs;
use anyhow::Context;
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use subsoil::design::load_design;
use subsoil::experiment::{Executor, ResultCache};
use subsoil::scenario::soil_bin::spec::{BinSpec, UntilSteady};
use subsoil::scenario::soil_bin::study::{
    self, BedSource, CaseOptions, Comparison, ComparisonCases, StudyEvent,
};
use subsoil::scenario::soil_bin::tool_pass::{PassEnd, PassEvent, TillResult};

#[derive(clap::Args, Debug)]
pub struct TillArgs {
    /// Design file.
    #[arg(long, default_value = "designs/cbsa.json")]
    design: PathBuf,
    /// Travel speed, km/h.
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    speed_kmh: f64,
    #[command(flatten)]
    bed: BedArgs,
    /// Output folder (default results/till/<design>-<speed>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip the VTK series (the final state and the force cloud are still written).
    #[arg(long)]
    no_vtk: bool,
    /// Recompute even if the folder holds a finished result.
    #[arg(long)]
    force: bool,
    /// End the pass once it is steady (docs/convergence.md) and the draft's standard error is
    /// at most this fraction of its mean (default 0.02), or at the travel limit; overrides the
    /// preset's `until_steady`.
    #[arg(long, value_name = "SE_FRACTION", num_args = 0..=1, default_missing_value = "0.02")]
    until_steady: Option<f64>,
    #[command(flatten)]
    cache: PassCacheArgs,
}

/// The result cache of tool passes, shared by `till`, `compare`, `optimise` and `run-case`.
#[derive(clap::Args, Debug, Clone)]
pub struct PassCacheArgs {
    /// Folder of the result cache of tool passes: a pass finished by any command (a comparison
    /// elsewhere, a design search) is taken from it instead of run again.
    #[arg(long, default_value = "results/cache/pass")]
    pub cache: PathBuf,
    /// Neither read nor fill the result cache.
    #[arg(long)]
    pub no_cache: bool,
}

impl PassCacheArgs {
    /// The cache these arguments name.
    pub fn cache(&self) -> ResultCache {
        if self.no_cache {
            ResultCache::disabled()
        } else {
            ResultCache::in_dir(&self.cache)
        }
    }
}

/// The CLI's observer of a study: notes and warnings on stderr, the running pass on a
/// progress bar (created when a pass starts, cleared when a case finishes).
struct StudyWatcher {
    bar: Option<ProgressBar>,
    started: std::time::Instant,
}

impl StudyWatcher {
    fn new() -> Self {
        StudyWatcher {
            bar: None,
            started: std::time::Instant::now(),
        }
    }

    fn observe(&mut self, e: StudyEvent<'_>) {
        match e {
            StudyEvent::Note(n) => self.line(&n),
            StudyEvent::Warning(w) => self.line(&format!("warning: {w}")),
            StudyEvent::Bed(e) => {
                let bar = self.bar("‰ of the stage");
                super::log_event(bar, &e);
            }
            StudyEvent::Pass(PassEvent::Sample { sim, sample, t_end }) => {
                if self.bar.is_none() {
                    self.started = std::time::Instant::now();
                }
                let elapsed = self.started.elapsed().as_secs_f64().max(1e-9);
                let bar = self.bar("‰ of the pass");
                bar.set_position((1000.0 * sample.t_s / t_end) as u64);
                bar.set_message(format!(
                    "t {:.3} s, {:.0} steps/s, draft {:.0} N",
                    sample.t_s,
                    sim.step_count() as f64 / elapsed,
                    -sample.force_n[0]
                ));
            }
            StudyEvent::Finished(_) => {
                if let Some(b) = self.bar.take() {
                    b.finish_and_clear();
                }
            }
        }
    }

    fn bar(&mut self, unit: &str) -> &ProgressBar {
        self.bar
            .get_or_insert_with(|| super::progress_bar(1000, unit))
    }

    fn line(&self, text: &str) {
        match &self.bar {
            Some(b) => b.println(text),
            None => eprintln!("{text}"),
        }
    }
}

/// Warns, for each design, of its features smaller than the preset's grains.
fn warn_unresolved(unresolved: &[(String, String)], spec: &BinSpec) {
    for (design, what) in unresolved {
        eprintln!(
            "warning: {design}: {what} below the {} preset's {:.0} mm grains: not resolved",
            spec.name(),
            2e3 * spec.bed.radius()
        );
    }
}

pub fn run(a: TillArgs) -> anyhow::Result<()> {
    if !(a.speed_kmh.is_finite() && a.speed_kmh > 0.0) {
        anyhow::bail!("--speed-kmh must be > 0 (got {})", a.speed_kmh);
    }
    super::note_source(&a.design);
    let design = load_design(&a.design)?;
    let (mut spec, bed) = bed_for(&a.bed)?;
    let design_list = [(a.design.clone(), design.clone())];
    warn_unresolved(
        &study::unresolved_features(&design_list, spec.bed.radius()),
        &spec,
    );
    if let Some(se_fraction) = a.until_steady {
        let u = UntilSteady { se_fraction };
        u.validate("--until-steady")?;
        spec.pass.until_steady = Some(u);
    }
    let out = a.out.clone().unwrap_or_else(|| {
        study::case_dir(Path::new("results/till"), design.name(), a.speed_kmh, 1)
    });
    let mut watch = StudyWatcher::new();
    let r = study::run_case(
        &bed,
        &spec.pass,
        &a.design,
        a.speed_kmh,
        &out,
        CaseOptions {
            vtk: !a.no_vtk,
            force: a.force,
        },
        &a.cache.cache(),
        |e: StudyEvent<'_>| watch.observe(e),
    )
    .with_context(|| format!("tool pass of {} at {} km/h", design.name(), a.speed_kmh))?;
    if a.bed.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print_result(&r);
        println!("files in {}", out.display());
    }
    Ok(())
}

fn print_result(r: &TillResult) {
    let se = r
        .draft_se_n
        .map_or("—".to_string(), |se| format!("{se:.1}"));
    println!(
        "{} at {} km/h ({} preset): draft {:.1} N (batch-means SE {se} N, sample sd {:.1} N), vertical {:.1} N, window {:.3}–{:.3} s",
        r.design,
        r.speed_kmh,
        r.preset,
        r.draft_n,
        r.draft_sd_n,
        r.vertical_n,
        r.window_s[0],
        r.window_s[1]
    );
    let ended = match r.ended_by {
        Some(PassEnd::Steady) => ", ended steady",
        Some(PassEnd::TravelLimit) => ", ran to the travel limit",
        Some(PassEnd::Guard) => ", stopped early by a guard (see the warning)",
        None => "",
    };
    match &r.steadiness {
        Some(s) => println!(
            "  {} (docs/convergence.md): trend {:+.0} ± {:.0} N per 100 mm over {:.0}–{:.0} mm against a limit of {:.0}{ended}",
            r.steadiness_label(),
            s.slope_n_per_100mm,
            s.slope_half_width_n_per_100mm,
            s.from_travel_mm,
            s.to_travel_mm,
            s.limit_n_per_100mm
        ),
        None => println!("  {}{ended}", r.steadiness_label()),
    }
    println!(
        "  d = {:.3}, q = {:.3}, w = {:.3}; At {:.0}, Ad {:.0}, Ae {:.0}, Ap {:.0}, Apd {:.0} mm²; {} particles, {:.1} s wall",
        r.d, r.q, r.w, r.at_mm2, r.ad_mm2, r.ae_mm2, r.ap_mm2, r.apd_mm2, r.particles, r.wall_s
    );
    if let Some(parts) = &r.parts {
        let each: Vec<String> = parts
            .iter()
            .map(|p| {
                format!(
                    "{} {:.1} ± {:.1} N ({:.0} %)",
                    p.part.name(),
                    p.draft_n,
                    p.draft_se_n,
                    100.0 * p.draft_n / r.draft_n
                )
            })
            .collect();
        println!("  draft by part: {}", each.join(", "));
    }
}

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// Design files.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "designs/css.json,designs/cbsh.json,designs/cbsa.json"
    )]
    designs: Vec<PathBuf>,
    /// Speeds, km/h.
    #[arg(long, value_delimiter = ',', default_value = "3,5,7")]
    speeds_kmh: Vec<f64>,
    #[command(flatten)]
    bed: BedArgs,
    /// Replicate beds: every design and speed is pulled through the bed of each seed
    /// (default: --seed if given, else the preset's `bed_seeds`, else seed 1).
    #[arg(long, value_delimiter = ',', conflicts_with = "seed")]
    seeds: Option<Vec<u64>>,
    /// Output folder (default results/compare/<preset>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also write a VTK series per case (large).
    #[arg(long)]
    vtk: bool,
    /// Recompute finished cases.
    #[arg(long)]
    force: bool,
    /// Only redraw the comparison (tables, plots) from the case folders already in the output
    /// folder: no bed is prepared and no pass run; a missing case is an error.
    #[arg(long, conflicts_with_all = ["force", "vtk"])]
    report_only: bool,
    #[command(flatten)]
    cache: PassCacheArgs,
    #[command(flatten)]
    executor: ExecutorArgs,
}

pub fn compare(a: CompareArgs) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    for &s in &a.speeds_kmh {
        if !(s.is_finite() && s > 0.0) {
            anyhow::bail!("speeds must be > 0 km/h (got {s})");
        }
    }
    let designs: Vec<_> = a
        .designs
        .iter()
        .map(|p| {
            super::note_source(p);
            load_design(p).map(|d| (p.clone(), d))
        })
        .collect::<Result<_, _>>()?;
    let executor = a.executor.executor()?;
    if !executor.is_local() && a.force {
        anyhow::bail!(
            "--force with --executor slurm: remove the case folders to be recomputed instead"
        );
    }
    let spec = super::bed::spec_for(&a.bed)?;
    let seeds = compare_seeds(&a, &spec)?;
    let root = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/compare").join(spec.name()));
    let source = BedSource {
        bin: a.bed.bin.clone(),
        preset: a.bed.preset.clone(),
        soil: a.bed.soil.clone(),
        beds: a.bed.beds.clone(),
    };
    let comparison = Comparison {
        spec: &spec,
        source: &source,
        designs: &designs,
        speeds_kmh: &a.speeds_kmh,
        root: &root,
    };
    warn_unresolved(&comparison.unresolved_features(), &spec);
    let cases = if a.report_only {
        comparison
            .read(&seeds)
            .context("--report-only: run compare without it first")?
    } else {
        let beds = seeds
            .iter()
            .map(|&seed| bed_of(&a.bed, &spec, seed))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let slurm = match &executor {
            Executor::Slurm(s) => Some(s),
            Executor::Local => None,
        };
        let mut watch = StudyWatcher::new();
        let json = a.bed.json;
        comparison.run(
            &beds,
            CaseOptions {
                vtk: a.vtk,
                force: a.force,
            },
            &a.cache.cache(),
            slurm,
            |e: StudyEvent<'_>| match e {
                StudyEvent::Finished(r) => {
                    watch.observe(StudyEvent::Finished(r));
                    if !json {
                        print_result(r);
                    }
                }
                e => watch.observe(e),
            },
        )?
    };
    comparison.report(&cases)?;
    report_comparison(&a, &root, spec.name(), &cases, started)
}

/// What `subsoil compare --json` prints.
#[derive(serde::Serialize)]
struct CompareDoc<'a> {
    preset: &'a str,
    cases: &'a [TillResult],
    wall_s: f64,
}

/// Prints the comparison written into `root` (or, with `--json`, the cases).
fn report_comparison(
    a: &CompareArgs,
    root: &Path,
    preset: &str,
    cases: &ComparisonCases,
    started: std::time::Instant,
) -> anyhow::Result<()> {
    let wall_s = started.elapsed().as_secs_f64();
    if a.bed.json {
        let doc = CompareDoc {
            preset,
            cases: &cases.cases,
            wall_s,
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "\ncomparison table and plots in {} ({:.0} s)",
            root.display(),
            wall_s
        );
        if let Ok(md) = std::fs::read_to_string(root.join("comparison.md")) {
            println!("{md}");
        }
    }
    Ok(())
}

/// The beds a comparison runs on: `--seeds`, else `--seed`, else the preset's `bed_seeds`,
/// else seed 1.
fn compare_seeds(a: &CompareArgs, spec: &BinSpec) -> anyhow::Result<Vec<u64>> {
    if let Some(seeds) = &a.seeds {
        let mut sorted = seeds.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if seeds.is_empty() || sorted.len() != seeds.len() {
            anyhow::bail!("--seeds {seeds:?}: give one or more distinct seeds");
        }
        return Ok(seeds.clone());
    }
    if let Some(seed) = a.bed.seed {
        return Ok(vec![seed]);
    }
    Ok(spec.plan.bed_seeds.clone().unwrap_or_else(|| vec![1]))
}
