//! `subsoil till` (one design at one speed) and `subsoil compare` (the study's comparison).

use super::bed::{BedArgs, bed_for, bed_of};
use super::executor::ExecutorArgs;
use super::run_case::{PASS_FORMAT, PassCase};
use anyhow::Context;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use subsoil::design::{Design, build_mesh, build_tool, features, load_design};
use subsoil::experiment::{Executor, Lookup, ResultCache, SlurmExecutor};
use subsoil::scenario::soil_bin::bed::Bed;
use subsoil::scenario::soil_bin::comparison::ComparisonPreset;
use subsoil::scenario::soil_bin::outputs::{
    AwakeRow, FinishedCase, VtkSeriesWriter, finished_case, read_forces_csv,
    write_awake_by_distance, write_particles, write_stored_pass, write_till_outputs,
};
use subsoil::scenario::soil_bin::pass_case::{PassRun, StoredPass};
use subsoil::scenario::soil_bin::spec::{BedSpec, BinSpec, PassSettings, UntilSteady};
use subsoil::scenario::soil_bin::tool_pass::{
    AWAKE_BAND_EDGES_M, ForceSample, PassEnd, PassEvent, TillResult, awake_by_distance,
    pass_identity, run_tool_pass,
};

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

/// Runs one case into `out` (or returns the finished result found there).
#[allow(clippy::too_many_arguments)]
pub fn run_case(
    bed: &Bed,
    pass: &PassSettings,
    design_path: &Path,
    speed_kmh: f64,
    out: &Path,
    vtk: bool,
    force: bool,
    passes: &ResultCache,
) -> anyhow::Result<TillResult> {
    let design = load_design(design_path)?;
    let (mesh, parts) = build_tool(&design)?;
    let inputs = pass_identity(
        bed,
        pass,
        design.name(),
        &mesh,
        design.working_depth_m(),
        speed_kmh,
    );
    let summary = out.join("summary.json");
    if !force {
        match finished_case(out, &inputs) {
            FinishedCase::Reusable { result, note } => {
                eprintln!(
                    "{}: finished earlier, reusing {}",
                    result.design,
                    summary.display()
                );
                if let Some(n) = note {
                    eprintln!("warning: {}: {n}", result.design);
                }
                // A case folder from before the result cache (or a fresh clone's): the cache
                // gets it too, so a design search on this bed finds it.
                if !passes.is_finished::<PassRun>(&inputs.key)
                    && let Ok(samples) = read_forces_csv(&out.join("forces.csv"))
                {
                    let stored = StoredPass {
                        result: (*result).clone(),
                        samples,
                    };
                    if let Err(e) = passes.put::<PassRun>(&inputs.key, Ok(&stored)) {
                        eprintln!("warning: pass not stored in the result cache: {e}");
                    }
                }
                return Ok(*result);
            }
            FinishedCase::Stale(done) => eprintln!(
                "{}: {} is of other inputs (the design, the bed, its preset or the speed changed since): running it again",
                done.design,
                summary.display()
            ),
            FinishedCase::None => {}
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // Another command (a comparison elsewhere, a design search) may have run this very pass.
    if !force && !vtk {
        match passes.get::<PassRun>(&inputs.key)? {
            Lookup::Hit(stored) => {
                let stored = stored.relabelled(&bed.spec.name);
                write_stored_pass(out, &stored)?;
                eprintln!(
                    "{} at {speed_kmh} km/h: taken from the result cache {} (summary and forces written; pictures are drawn only when the pass runs)",
                    design.name(),
                    passes
                        .dir()
                        .map(|d| d.display().to_string())
                        .unwrap_or_default()
                );
                return Ok(stored.result);
            }
            Lookup::Corrupt(why) => eprintln!("warning: {why}"),
            Lookup::Failed(_) | Lookup::Miss => {}
        }
    }
    let pb = super::progress_bar(1000, "‰ of the pass");
    pb.set_message(format!("{} at {speed_kmh} km/h", design.name()));
    let mut vtk_writer = if vtk {
        Some(VtkSeriesWriter::new(&out.join("vtk"))?)
    } else {
        None
    };
    let vtk_every = bed.spec.preset.vtk_interval_s;
    let mut next_vtk = 0.0;
    let mut awake_rows = Vec::new();
    let mut vtk_error: Option<subsoil::Error> = None;
    let started = std::time::Instant::now();
    let observer = |PassEvent::Sample {
                        sim,
                        sample: s,
                        t_end,
                    }: PassEvent<'_>| {
        pb.set_position((1000.0 * s.t_s / t_end) as u64);
        let rate = sim.step_count() as f64 / started.elapsed().as_secs_f64().max(1e-9);
        pb.set_message(format!(
            "t {:.3} s, {:.0} steps/s, draft {:.0} N",
            s.t_s, rate, -s.force_n[0]
        ));
        if sim.sleep_settings().is_some() {
            let tool = sim.meshes().len() - 1;
            awake_rows.push(AwakeRow {
                t_s: s.t_s,
                tool_x_m: s.tool_x_m,
                wall_s: started.elapsed().as_secs_f64(),
                bands: awake_by_distance(sim, tool, &AWAKE_BAND_EDGES_M),
            });
        }
        if let Some(w) = vtk_writer.as_mut()
            && s.t_s + 1e-12 >= next_vtk
        {
            next_vtk += vtk_every;
            if let Err(e) = w.write(sim) {
                vtk_error.get_or_insert(e);
            }
        }
    };
    let outcome = run_tool_pass(
        bed,
        pass,
        design.name(),
        &mesh,
        &parts,
        design.working_depth_m(),
        speed_kmh,
        Some(&out.join("resume.state")),
        observer,
    )
    .with_context(|| format!("tool pass of {} at {speed_kmh} km/h", design.name()))?;
    pb.finish_and_clear();
    for w in &outcome.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(e) = vtk_error {
        eprintln!("warning: VTK output failed: {e}");
    }
    write_particles(&out.join("final_particles.vtp"), &outcome.sim)?;
    write_till_outputs(out, &outcome)?;
    if !awake_rows.is_empty() {
        write_awake_by_distance(
            &out.join("awake_by_distance.csv"),
            &AWAKE_BAND_EDGES_M,
            &awake_rows,
        )?;
    }
    if let Err(e) = passes.put::<PassRun>(&inputs.key, Ok(&StoredPass::of(&outcome))) {
        eprintln!("warning: pass not stored in the result cache: {e}");
    }
    Ok(outcome.result)
}

fn default_case_dir(root: &Path, design: &str, speed: f64) -> PathBuf {
    root.join(format!("{}-{}", design.to_lowercase(), speed))
}

/// A comparison's case folder: `<design>-<speed>` on bed seed 1, `<design>-<speed>-seed<n>`
/// on another.
fn compare_case_dir(root: &Path, design: &str, speed: f64, seed: u64) -> PathBuf {
    let dir = default_case_dir(root, design, speed);
    if seed == 1 {
        dir
    } else {
        PathBuf::from(format!("{}-seed{seed}", dir.display()))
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
    unresolved_features(&design_list, &bed.spec);
    if let Some(se_fraction) = a.until_steady {
        let u = UntilSteady { se_fraction };
        u.validate("--until-steady")?;
        spec.pass.until_steady = Some(u);
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_case_dir(Path::new("results/till"), design.name(), a.speed_kmh));
    let r = run_case(
        &bed,
        &spec.pass,
        &a.design,
        a.speed_kmh,
        &out,
        !a.no_vtk,
        a.force,
        &a.cache.cache(),
    )?;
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
    if a.report_only {
        let root = a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("results/compare").join(spec.name()));
        let mut cases = Vec::new();
        let mut series = Vec::new();
        for &seed in &seeds {
            for (_, d) in &designs {
                for &speed in &a.speeds_kmh {
                    let dir = compare_case_dir(&root, d.name(), speed, seed);
                    let (r, s) = subsoil::scenario::soil_bin::outputs::read_case(&dir).with_context(|| {
                        format!(
                            "--report-only: {} at {speed} km/h on bed {seed} is not finished in {}; run compare without --report-only",
                            d.name(),
                            dir.display()
                        )
                    })?;
                    cases.push(r);
                    series.push(s);
                }
            }
        }
        let unresolved = unresolved_features(&designs, &spec.bed);
        return report_comparison(
            &a,
            &root,
            ComparisonPreset {
                name: spec.name(),
                note: &spec.bed.preset.note,
            },
            &cases,
            &series,
            &unresolved,
            started,
        );
    }
    let passes = a.cache.cache();
    let beds = seeds
        .iter()
        .map(|&seed| bed_of(&a.bed, &spec, seed))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let bed = &beds[0];
    let root = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/compare").join(&bed.spec.name));
    if let Executor::Slurm(slurm) = &executor {
        // The unfinished passes as one job array; then the loop below reuses every case.
        submit_passes(slurm, &a, &spec, &beds, &designs, &root, &passes)?;
    }
    let mut cases = Vec::new();
    let mut series = Vec::new();
    for bed in &beds {
        for (path, d) in &designs {
            for &speed in &a.speeds_kmh {
                let dir = compare_case_dir(&root, d.name(), speed, bed.seed);
                let r = run_case(bed, &spec.pass, path, speed, &dir, a.vtk, a.force, &passes)?;
                if !a.bed.json {
                    print_result(&r);
                }
                cases.push(r);
                // Every finished case keeps its records; they pair the designs on each bed.
                let forces = dir.join("forces.csv");
                series.push(
                    read_forces_csv(&forces)
                        .with_context(|| format!("reading {}", forces.display()))?,
                );
            }
        }
    }
    let unresolved = unresolved_features(&designs, &bed.spec);
    report_comparison(
        &a,
        &root,
        ComparisonPreset {
            name: &bed.spec.name,
            note: &spec.bed.preset.note,
        },
        &cases,
        &series,
        &unresolved,
        started,
    )
}

/// Each design's features smaller than the preset's grain diameter, warned about on stderr.
fn unresolved_features(designs: &[(PathBuf, Design)], spec: &BedSpec) -> Vec<(String, String)> {
    let diameter_mm = 2e3 * spec.radius();
    designs
        .iter()
        .filter_map(|(_, d)| {
            let below = features::unresolved(d, diameter_mm);
            (!below.is_empty()).then(|| {
                let what = features::describe(&below);
                eprintln!(
                    "warning: {}: {what} below the {} preset's {diameter_mm:.0} mm grains: not resolved",
                    d.name(),
                    spec.name
                );
                (d.name().to_string(), what)
            })
        })
        .collect()
}

/// What `subsoil compare --json` prints.
#[derive(serde::Serialize)]
struct CompareDoc<'a> {
    preset: &'a str,
    cases: &'a [TillResult],
    wall_s: f64,
}

/// Writes the comparison of `cases` into `root` and prints it (or, with `--json`, the cases).
fn report_comparison(
    a: &CompareArgs,
    root: &Path,
    preset: ComparisonPreset<'_>,
    cases: &[TillResult],
    series: &[Vec<ForceSample>],
    unresolved: &[(String, String)],
    started: std::time::Instant,
) -> anyhow::Result<()> {
    let wall_s = started.elapsed().as_secs_f64();
    subsoil::scenario::soil_bin::comparison::write_comparison(
        root, &preset, cases, series, unresolved,
    )?;
    if a.bed.json {
        let doc = CompareDoc {
            preset: preset.name,
            cases,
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

/// The passes of `compare` not finished in `root` as one Slurm job array of `run-case`
/// ([`PassCase`]); returns when each has its `summary.json` (or an error naming the ones that
/// kept failing).
fn submit_passes(
    slurm: &SlurmExecutor,
    a: &CompareArgs,
    spec: &BinSpec,
    beds: &[Bed],
    designs: &[(PathBuf, Design)],
    root: &Path,
    passes: &ResultCache,
) -> anyhow::Result<()> {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let work = slurm.work_dir(root);
    let mut pending = Vec::new();
    let mut finished_when = HashMap::new();
    for bed in beds {
        for (path, d) in designs {
            let mesh = build_mesh(d)?;
            for &speed in &a.speeds_kmh {
                let dir = compare_case_dir(root, d.name(), speed, bed.seed);
                let inputs =
                    pass_identity(bed, &spec.pass, d.name(), &mesh, d.working_depth_m(), speed);
                if matches!(finished_case(&dir, &inputs), FinishedCase::Reusable { .. }) {
                    continue;
                }
                // A pass in the result cache needs no task: its folder is written here.
                if !a.vtk
                    && let Ok(Lookup::Hit(stored)) = passes.get::<PassRun>(&inputs.key)
                {
                    write_stored_pass(&dir, &stored.relabelled(&bed.spec.name))?;
                    continue;
                }
                let id = dir
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                pending.push((
                    id.clone(),
                    PassCase {
                        format: PASS_FORMAT.into(),
                        bin: abs(&a.bed.bin),
                        preset: a.bed.preset.clone(),
                        seed: bed.seed,
                        soil: a.bed.soil.as_deref().map(abs),
                        beds: abs(&a.bed.beds),
                        design: abs(path),
                        speed_kmh: speed,
                        out: abs(&dir),
                        vtk: a.vtk,
                        cache: (!a.cache.no_cache).then(|| abs(&a.cache.cache)),
                    },
                ));
                finished_when.insert(id, (dir, inputs));
            }
        }
    }
    let finished = |id: &str| {
        finished_when.get(id).is_some_and(|(dir, inputs)| {
            matches!(finished_case(dir, inputs), FinishedCase::Reusable { .. })
        })
    };
    slurm.fill(&work, pending, &finished, &|n| eprintln!("{n}"))?;
    Ok(())
}
