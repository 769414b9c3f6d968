//! `subsoil repose`: a virtual angle-of-repose test (metered funnel or lifted cylinder) of one
//! soil layer, over one or more seeds.

use anyhow::Context;
use std::path::{Path, PathBuf};
use subsoil::io::vtk::{DataArray, write_mesh_vtp, write_points_vtp};
use subsoil::io::write_atomic;
use subsoil::scenario::feed::FeedReport;
use subsoil::scenario::repose::foreign::{
    ForeignFormat, ForeignHeapResult, measure_funnel_heap, read_particles,
};
use subsoil::scenario::repose::silhouette::{Heap, plot_profile};
use subsoil::scenario::repose::{
    FillMode, HeapTest, HeapTestResult, HeapTestSpec, Outcome, Progress, SeedSummary, TestKind,
    summarise,
};
use subsoil::soil::SoilModel;

/// How a funnel is filled, on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FillArg {
    /// Generated over time above the rim (the study's way).
    Metered,
    /// Placed in the funnel (and a feed tube) at t = 0, released with the orifice open; writes
    /// `initial.csv` so another code can start from the same particles.
    AtOnce,
}

/// Which test, on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TestArg {
    /// Metered pour through a funnel (calibration/funnel.json), the study's method.
    Funnel,
    /// Tube filled by a metered pour, then lifted (calibration/cylinder.json).
    Cylinder,
}

#[derive(clap::Args, Debug)]
pub struct ReposeArgs {
    /// Soil model file.
    #[arg(long, default_value = "calibration/table1.json")]
    material: PathBuf,
    /// Layer to test (a layer name of the soil model).
    #[arg(long, default_value = "plough_layer")]
    layer: String,
    /// Which test.
    #[arg(long, value_enum, default_value_t = TestArg::Funnel)]
    test: TestArg,
    /// Nominal particle radius, mm (default: the layer's).
    #[arg(long)]
    radius_mm: Option<f64>,
    /// First seed of the feed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Repeats with seeds seed, seed+1, …: mean, sd and 95 % interval of the angle.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Test settings (default: calibration/funnel.json or calibration/cylinder.json).
    #[arg(long, alias = "funnel")]
    spec: Option<PathBuf>,
    /// Override the feed rate of the settings file, particles/s.
    #[arg(long)]
    feed_rate: Option<f64>,
    /// Override the funnel's orifice, particle diameters.
    #[arg(long)]
    orifice_diameters: Option<f64>,
    /// Override how the funnel is filled (default: the settings file's, metered unless it says).
    #[arg(long, value_enum)]
    fill: Option<FillArg>,
    /// Output folder (default: results/repose/<test>/<layer>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print a JSON summary on stdout instead of text.
    #[arg(long)]
    json: bool,
    /// Measure a final particle set written by another code instead of running: a CSV with
    /// header x_m,y_m,z_m,radius_m or a LAMMPS `dump custom … x y z radius` (SI units, plate top at
    /// z = 0, funnel axis at x = y = 0), with these funnel settings and radius. Writes files only
    /// with --out.
    #[arg(long, value_name = "FILE")]
    measure: Option<PathBuf>,
    /// With --measure: the other code's run did not come to rest (no arch is called).
    #[arg(long, requires = "measure")]
    unsettled: bool,
}

/// What `subsoil repose` writes to `summary.json` (and prints with --json).
#[derive(serde::Serialize)]
struct ReposeDoc<'a> {
    test: &'static str,
    layer: &'a str,
    spec: String,
    summary: &'a SeedSummary,
    runs: Vec<RunRow<'a>>,
    out: String,
}

/// One seed's run in [`ReposeDoc`].
#[derive(serde::Serialize)]
struct RunRow<'a> {
    seed: u64,
    outcome: Outcome,
    angle_deg: f64,
    spread_deg: f64,
    atan_height_over_foot_deg: f64,
    heap_height_diameters: f64,
    foot_radius_diameters: f64,
    top_half_width_diameters: f64,
    particles: usize,
    particles_in_heap: usize,
    particles_in_funnel: usize,
    settled: bool,
    feed: &'a FeedReport,
    sim_time_s: f64,
    wall_s: f64,
    warnings: &'a [String],
}

impl<'a> RunRow<'a> {
    fn of(r: &'a HeapTestResult) -> Self {
        RunRow {
            seed: r.seed,
            outcome: r.outcome,
            angle_deg: r.angle_deg,
            spread_deg: r.spread_deg,
            atan_height_over_foot_deg: r.atan_height_over_foot_deg,
            heap_height_diameters: r.heap_height_diameters,
            foot_radius_diameters: r.foot_radius_diameters,
            top_half_width_diameters: r.top_half_width_diameters,
            particles: r.particles,
            particles_in_heap: r.particles_in_heap,
            particles_in_funnel: r.particles_in_funnel,
            settled: r.settled,
            feed: &r.feed,
            sim_time_s: r.sim_time_s,
            wall_s: r.wall_s,
            warnings: &r.warnings,
        }
    }
}

/// What `subsoil repose --measure --json` prints.
#[derive(serde::Serialize)]
struct MeasuredDoc<'a> {
    test: &'static str,
    layer: &'a str,
    spec: String,
    measured_file: String,
    format: ForeignFormat,
    runs: [MeasuredRow<'a>; 1],
    out: Option<String>,
}

/// The measured heap in [`MeasuredDoc`].
#[derive(serde::Serialize)]
struct MeasuredRow<'a> {
    /// Always `None` (`null`): the heap was poured by another code.
    seed: Option<u64>,
    outcome: Outcome,
    angle_deg: f64,
    spread_deg: f64,
    atan_height_over_foot_deg: f64,
    heap_height_diameters: f64,
    foot_radius_diameters: f64,
    top_half_width_diameters: f64,
    particles: usize,
    particles_in_heap: usize,
    particles_in_funnel: usize,
    particles_below_plate: usize,
    settled: bool,
    heap_reaches_orifice: bool,
    warnings: &'a [String],
}

impl<'a> MeasuredRow<'a> {
    fn of(r: &'a ForeignHeapResult) -> Self {
        MeasuredRow {
            seed: None,
            outcome: r.outcome,
            angle_deg: r.angle_deg,
            spread_deg: r.spread_deg,
            atan_height_over_foot_deg: r.atan_height_over_foot_deg,
            heap_height_diameters: r.heap_height_diameters,
            foot_radius_diameters: r.foot_radius_diameters,
            top_half_width_diameters: r.top_half_width_diameters,
            particles: r.particles,
            particles_in_heap: r.particles_in_heap,
            particles_in_funnel: r.particles_in_funnel,
            particles_below_plate: r.particles_below_plate,
            settled: r.settled,
            heap_reaches_orifice: r.heap_reaches_orifice,
            warnings: &r.warnings,
        }
    }
}

pub fn run(a: ReposeArgs) -> anyhow::Result<()> {
    super::note_source(&a.material);
    let model = SoilModel::load(&a.material)?;
    let (kind, default_spec) = match a.test {
        TestArg::Funnel => (TestKind::Funnel, "calibration/funnel.json"),
        TestArg::Cylinder => (TestKind::Cylinder, "calibration/cylinder.json"),
    };
    let spec_path = a.spec.clone().unwrap_or_else(|| default_spec.into());
    let mut spec = HeapTestSpec::load(&spec_path)?;
    if spec.test != kind {
        anyhow::bail!(
            "{} is a {} test but --test {} was asked for; pass a {} settings file with --spec",
            spec_path.display(),
            spec.test.as_str(),
            kind.as_str(),
            kind.as_str()
        );
    }
    if let Some(rate) = a.feed_rate {
        spec.feed.rate_per_s = rate;
    }
    if let (Some(o), Some(f)) = (a.orifice_diameters, spec.funnel.as_mut()) {
        f.orifice_diameters = o;
    }
    match a.fill {
        Some(FillArg::Metered) => spec.fill = FillMode::Metered,
        Some(FillArg::AtOnce) => spec.fill = FillMode::AtOnce,
        None => {}
    }
    spec.validate("command line")?;
    let layer = model.layer_index(&a.layer)?;
    if let Some(r) = a.radius_mm
        && !(r.is_finite() && r > 0.0)
    {
        anyhow::bail!("--radius-mm is {r}; it must be a positive number of millimetres");
    }
    if let Some(file) = &a.measure {
        return measure(&a, &model, layer, &spec, &spec_path, file);
    }
    if a.seeds == 0 {
        anyhow::bail!("--seeds is 0; run at least one seed");
    }
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("results/repose")
            .join(kind.as_str())
            .join(&a.layer)
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;

    let mut results = Vec::new();
    for seed in a.seed..a.seed + a.seeds {
        let test = HeapTest {
            model: model.clone(),
            layer,
            spec: spec.clone(),
            radius_m: a.radius_mm.map(|r| r * 1e-3),
            seed,
        };
        let limit_ms = (spec.time_limit_s * 1e3).ceil() as u64;
        let pb = super::progress_bar(limit_ms, "ms simulated");
        let result = test
            .run(|p: Progress| {
                pb.set_position((p.time_s * 1e3) as u64);
                pb.set_message(format!(
                    "seed {seed} {:?}: {}/{} fed, KE {:.1e} mgd",
                    p.phase, p.fed, p.total, p.kinetic_energy_ratio
                ));
            })
            .with_context(|| format!("{} test of layer {}", kind.as_str(), a.layer))?;
        pb.finish_and_clear();
        for w in &result.warnings {
            eprintln!("warning (seed {seed}): {w}");
        }
        let dir = if a.seeds > 1 {
            out.join(format!("seed-{seed}"))
        } else {
            out.clone()
        };
        write_run(&dir, &spec, &result)?;
        if !a.json {
            println!("{}", one_line(&result));
        }
        results.push(result);
    }
    let summary = summarise(&results);
    let doc = ReposeDoc {
        test: kind.as_str(),
        layer: &a.layer,
        spec: spec_path.display().to_string(),
        summary: &summary,
        runs: results.iter().map(RunRow::of).collect(),
        out: out.display().to_string(),
    };
    let summary_path = out.join("summary.json");
    write_atomic(
        &summary_path,
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        if results.len() > 1 {
            println!(
                "{} seeds: angle {:.1}° ± {:.1}° (sd), 95 % interval ± {:.1}°; atan(H/R) {:.1}°; outcomes {:?}",
                summary.runs,
                summary.mean_deg,
                summary.sd_deg,
                summary.ci95_half_width_deg,
                summary.mean_atan_height_over_foot_deg,
                summary.outcomes
            );
        }
        println!("written to {}", out.display());
    }
    Ok(())
}

/// `--measure`: a heap poured by another code, measured and classified as our runs are.
fn measure(
    a: &ReposeArgs,
    model: &SoilModel,
    layer: usize,
    spec: &HeapTestSpec,
    spec_path: &Path,
    file: &Path,
) -> anyhow::Result<()> {
    let radius_m = a
        .radius_mm
        .map_or(model.layers[layer].particle_radius_mm, |r| r)
        * 1e-3;
    let set = read_particles(file)?;
    let r = measure_funnel_heap(&set, spec, radius_m, !a.unsettled)
        .with_context(|| format!("measuring {}", file.display()))?;
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    let doc = MeasuredDoc {
        test: "funnel",
        layer: &a.layer,
        spec: spec_path.display().to_string(),
        measured_file: file.display().to_string(),
        format: r.format,
        runs: [MeasuredRow::of(&r)],
        out: a.out.as_ref().map(|o| o.display().to_string()),
    };
    if let Some(out) = &a.out {
        write_measured(out, spec, &r)?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("{}", measured_line(&a.layer, file, &r));
        if let Some(out) = &a.out {
            println!("written to {}", out.display());
        }
    }
    Ok(())
}

/// A measured foreign heap as one line of text (the fields of [`one_line`] a file can give).
fn measured_line(layer: &str, file: &Path, r: &ForeignHeapResult) -> String {
    format!(
        "{layer} {}: {} — angle {:.1}° ± {:.1}° (atan H/R {:.1}°), heap {:.1} d high, foot {:.1} d, \
         {} of {} particles in the heap, {} in the funnel; {}",
        file.display(),
        r.outcome.as_str().to_uppercase(),
        r.angle_deg,
        r.spread_deg,
        r.atan_height_over_foot_deg,
        r.heap_height_diameters,
        r.foot_radius_diameters,
        r.particles_in_heap,
        r.particles,
        r.particles_in_funnel,
        if r.settled {
            "at rest (as told)"
        } else {
            "NOT at rest (as told)"
        },
    )
}

/// `result.json` and `silhouette.png` of a measured foreign heap.
fn write_measured(dir: &Path, spec: &HeapTestSpec, r: &ForeignHeapResult) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if spec.save_plot
        && let Some(rep) = &r.repose
    {
        let heap = Heap {
            positions: &r.heap_positions,
            radii: &r.heap_radii,
            plate_z: 0.0,
        };
        plot_profile(&dir.join("silhouette.png"), &heap, rep)?;
    }
    write_atomic(
        &dir.join("result.json"),
        (serde_json::to_string_pretty(r)? + "\n").as_bytes(),
    )?;
    Ok(())
}

/// One run as one line of text.
fn one_line(r: &HeapTestResult) -> String {
    format!(
        "{} seed {}: {} — angle {:.1}° ± {:.1}° (atan H/R {:.1}°), heap {:.1} d high, foot {:.1} d, \
         {} of {} particles in the heap, {} in the {}; {}; {:.2} s simulated in {:.0} s",
        r.layer,
        r.seed,
        r.outcome.as_str().to_uppercase(),
        r.angle_deg,
        r.spread_deg,
        r.atan_height_over_foot_deg,
        r.heap_height_diameters,
        r.foot_radius_diameters,
        r.particles_in_heap,
        r.particles,
        r.particles_in_funnel,
        r.test.as_str(),
        if r.settled { "at rest" } else { "NOT at rest" },
        r.sim_time_s,
        r.wall_s
    )
}

/// The run's files: `result.json`, `silhouette.png`, VTK of the particles and boundaries.
fn write_run(dir: &Path, spec: &HeapTestSpec, result: &HeapTestResult) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let (heap_pos, heap_rad) = result.heap_particles();
    if spec.save_plot
        && let Some(r) = &result.repose
    {
        let heap = Heap {
            positions: &heap_pos,
            radii: &heap_rad,
            plate_z: 0.0,
        };
        plot_profile(&dir.join("silhouette.png"), &heap, r)?;
    }
    if spec.save_vtk {
        let speed: Vec<f64> = result
            .velocities
            .iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            .collect();
        write_points_vtp(
            &dir.join("heap.vtp"),
            &result.positions,
            &[
                DataArray::f64("radius_m", result.radii.clone()),
                DataArray::vec3("velocity_m_s", result.velocities.clone()),
                DataArray::f64("speed_m_s", speed),
                DataArray::u8(
                    "in_heap",
                    result.in_heap.iter().map(|&b| u8::from(b)).collect(),
                ),
            ],
        )?;
        write_mesh_vtp(
            &dir.join(format!("{}.vtp", result.test.as_str())),
            &result.shell,
            &[],
            &[],
        )?;
        write_mesh_vtp(&dir.join("plate.vtp"), &result.plate, &[], &[])?;
    }
    if !result.initial.is_empty() {
        // The at-once fill's particles at t = 0, for another code to start from.
        let mut csv = String::from("x_m,y_m,z_m,radius_m\n");
        for [x, y, z, r] in &result.initial {
            csv.push_str(&format!("{x:e},{y:e},{z:e},{r:e}\n"));
        }
        write_atomic(&dir.join("initial.csv"), csv.as_bytes())?;
    }
    write_atomic(
        &dir.join("result.json"),
        (serde_json::to_string_pretty(result)? + "\n").as_bytes(),
    )?;
    Ok(())
}
