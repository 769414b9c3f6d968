//! `subsoil calibrate`: calibrate one soil layer from its calibration file (`docs/calibration.md`).

use super::executor::ExecutorArgs;
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use subsoil::calibration::cache::RunCache;
use subsoil::calibration::joint::{JointProgress, JointSpec, calibrate_layer, write_layer_report};
use subsoil::calibration::layers::MeasuredProfile;
use subsoil::calibration::pipeline::AngleOfRepose;
use subsoil::calibration::pipeline::{
    CalibrationReport, Progress, Solution, Stage, Verification, calibrate,
};
use subsoil::calibration::report::write_report;
use subsoil::calibration::responses::{FunnelAngle, ShearQuantity, ShearResponse};
use subsoil::calibration::spec::CalibrationSetup;
use subsoil::calibration::spec::Response;
use subsoil::response_surface::anova::{DroppedTerm, FitSummary};
use subsoil::scenario::repose::HeapTestSpec;
use subsoil::scenario::shear_box::ShearBoxSpec;
use subsoil::soil::{SoilModel, SoilParameter};

/// The funnel settings of `calibrate` when `--funnel` is not given.
pub const DEFAULT_FUNNEL: &str = "calibration/funnel.json";

/// Options shared by `calibrate` and `table1 --check`: the funnel scenario and the run cache.
#[derive(clap::Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// Funnel test settings (response `funnel_angle`; lengths in particle diameters) [default:
    /// calibration/funnel.json; `table1 --check`: calibration/funnel_table1_check.json].
    #[arg(long)]
    pub funnel: Option<PathBuf>,
    /// Lifted-cylinder settings (response `cylinder_angle`).
    #[arg(long, default_value = "calibration/cylinder.json")]
    pub cylinder: PathBuf,
    /// Direct-shear box settings (responses `shear_cohesion_kpa`, `shear_friction_angle_deg`).
    #[arg(long, default_value = "calibration/shear_box.json")]
    pub shear_box: PathBuf,
    /// Accept heaps still moving at the funnel's time limit.
    #[arg(long)]
    pub allow_unsettled: bool,
    /// Folder of the run cache.
    #[arg(long, default_value = "results/cache/calibration")]
    pub cache: PathBuf,
    /// Run everything afresh and store nothing.
    #[arg(long)]
    pub no_cache: bool,
    #[command(flatten)]
    pub executor: ExecutorArgs,
}

impl ScenarioArgs {
    /// The funnel scenario (`--funnel`, else `default_funnel`) and the cache.
    pub fn load(&self, default_funnel: &str) -> anyhow::Result<(FunnelAngle, RunCache)> {
        let funnel = self.funnel.clone().unwrap_or_else(|| default_funnel.into());
        Ok((self.heap_test(&funnel)?, self.cache()?))
    }

    /// The funnel settings file of `calibrate`: `--funnel` or calibration/funnel.json.
    pub fn funnel_path(&self) -> PathBuf {
        self.funnel.clone().unwrap_or_else(|| DEFAULT_FUNNEL.into())
    }

    /// A heap test from a settings file.
    pub fn heap_test(&self, path: &Path) -> anyhow::Result<FunnelAngle> {
        let spec = HeapTestSpec::load(path)?;
        Ok(FunnelAngle {
            require_settled: !self.allow_unsettled,
            ..FunnelAngle::new(spec)
        })
    }

    /// The run cache with its executor, checked before anything runs or is submitted.
    pub fn cache(&self) -> anyhow::Result<RunCache> {
        let cache = if self.no_cache {
            RunCache::disabled()
        } else {
            RunCache::new(&self.cache)
        };
        let executor = self.executor.executor()?;
        let cache = cache.with_executor(executor)?;
        if !cache.executor().is_local() {
            // Reachable and writable before anything is submitted.
            std::fs::create_dir_all(&self.cache).with_context(|| {
                format!(
                    "the run cache {} (the tasks write their results there)",
                    self.cache.display()
                )
            })?;
        }
        Ok(cache)
    }
}

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Calibration file: one layer (e.g. calibration/plough_layer.json) or a measured profile
    /// with every layer's repeats (e.g. calibration/example_measured.json).
    file: PathBuf,
    /// Print one JSON document on stdout (calibrated values, ANOVA summary, verification).
    #[arg(long)]
    json: bool,
    /// Output folder (default: results/calibration/<layer>).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    scenario: ScenarioArgs,
}

impl CalibrateArgs {
    /// `--out`, or `results/calibration/<file stem>` (`fallback` for a file without a stem).
    fn out_dir(&self, fallback: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            let stem = self.file.file_stem().map_or_else(
                || fallback.to_string(),
                |s| s.to_string_lossy().into_owned(),
            );
            PathBuf::from("results/calibration").join(stem)
        })
    }
}

/// The shear-box number a response names.
fn shear_quantity(r: Response) -> ShearQuantity {
    if r == Response::ShearCohesionKpa {
        ShearQuantity::CohesionKpa
    } else {
        ShearQuantity::FrictionAngleDeg
    }
}

/// Runs a calibration with a progress bar on stderr.
pub fn run_with_progress(
    setup: &CalibrationSetup,
    scenario: &(impl AngleOfRepose + Sync),
    cache: &RunCache,
) -> anyhow::Result<CalibrationReport> {
    let pb = super::progress_bar(1, "funnel tests");
    let layer = setup.spec.layer.clone();
    let report = calibrate(setup, scenario, cache, |p: Progress| {
        show_progress(&pb, &layer, &p)
    })
    .with_context(|| format!("calibrating {} from {}", setup.spec.layer, setup.source))?;
    pb.finish_and_clear();
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(report)
}

/// A calibration's progress on a bar.
pub fn show_progress(pb: &indicatif::ProgressBar, layer: &str, p: &Progress) {
    let stage = match p.stage {
        Stage::Design => "design",
        Stage::SteepestAscent => "steepest-ascent step",
        Stage::Verification => "verification",
    };
    pb.set_length(p.total as u64);
    pb.set_position(p.done as u64);
    pb.set_message(format!("{layer}: {stage} ({} cached)", p.cached));
}

/// What `subsoil calibrate --json` prints for a one-layer calibration file.
#[derive(serde::Serialize)]
pub struct Summary<'a> {
    layer: &'a str,
    source: &'a str,
    measured_angle_deg: f64,
    measured_placeholder: bool,
    design: &'a str,
    particle_radius_mm: f64,
    calibrated: &'a BTreeMap<String, f64>,
    solution: &'a Solution,
    anova: AnovaSummary<'a>,
    verification: &'a Verification,
    runs_evaluated: usize,
    runs_cached: usize,
    warnings: &'a [String],
    out: &'a Path,
}

/// The model and its ANOVA in [`Summary`].
#[derive(serde::Serialize)]
struct AnovaSummary<'a> {
    model_kind: &'a str,
    model_f: Option<f64>,
    model_p: Option<f64>,
    lack_of_fit_p: Option<f64>,
    summary: &'a FitSummary,
    terms: Vec<TermRow<'a>>,
    dropped: &'a [DroppedTerm],
}

/// One model term in [`AnovaSummary`].
#[derive(serde::Serialize)]
struct TermRow<'a> {
    name: &'a str,
    coefficient: f64,
    p: Option<f64>,
}

/// The `--json` summary of a report.
pub fn summary_json<'a>(r: &'a CalibrationReport, out: &'a Path) -> Summary<'a> {
    Summary {
        layer: &r.layer,
        source: &r.source,
        measured_angle_deg: r.measured_angle_deg,
        measured_placeholder: r.measured_placeholder,
        design: &r.design,
        particle_radius_mm: r.particle_radius_mm,
        calibrated: &r.solution.values,
        solution: &r.solution,
        anova: AnovaSummary {
            model_kind: &r.model_kind,
            model_f: r.anova.model.f,
            model_p: r.anova.model.p,
            lack_of_fit_p: r.anova.lack_of_fit.as_ref().and_then(|l| l.p),
            summary: &r.anova.summary,
            terms: r
                .anova
                .terms
                .iter()
                .map(|t| TermRow {
                    name: &t.name,
                    coefficient: t.coefficient,
                    p: t.p,
                })
                .collect(),
            dropped: &r.dropped,
        },
        verification: &r.verification,
        runs_evaluated: r.runs_evaluated,
        runs_cached: r.runs_cached,
        warnings: &r.warnings,
        out,
    }
}

/// What `subsoil calibrate --json` prints for a profile or joint file: each layer's row
/// ([`ProfileRow`] or [`JointRow`]) and the material file written.
#[derive(serde::Serialize)]
struct LayersDoc<'a, R> {
    layers: &'a [R],
    soil: &'a Path,
}

/// One layer of a measured profile in [`LayersDoc`]: its calibration, or why it failed.
#[derive(serde::Serialize)]
#[serde(untagged)]
enum ProfileRow<'a> {
    Calibrated {
        layer: &'a str,
        factor: SoilParameter,
        value: f64,
        interval_95: Option<[f64; 2]>,
        in_range: bool,
        measured_mean: f64,
        verification_mean: f64,
        report: PathBuf,
    },
    Failed {
        layer: &'a str,
        error: String,
    },
}

/// One layer of a joint calibration in [`LayersDoc`].
#[derive(serde::Serialize)]
struct JointRow<'a> {
    layer: &'a str,
    factors: Vec<SoilParameter>,
    values: Vec<f64>,
    intervals_95: Vec<Option<[f64; 2]>>,
    correlation: Option<f64>,
    in_range: bool,
    report: PathBuf,
}

/// Runs one calibration on the virtual test its response names.
fn run_setup(
    setup: &CalibrationSetup,
    args: &ScenarioArgs,
    cache: &RunCache,
) -> anyhow::Result<CalibrationReport> {
    match setup.spec.response {
        Response::FunnelAngle => {
            run_with_progress(setup, &args.heap_test(&args.funnel_path())?, cache)
        }
        Response::CylinderAngle => {
            run_with_progress(setup, &args.heap_test(&args.cylinder)?, cache)
        }
        Response::ShearCohesionKpa | Response::ShearFrictionAngleDeg => {
            let shear = ShearResponse {
                spec: ShearBoxSpec::load(&args.shear_box)?,
                quantity: shear_quantity(setup.spec.response),
            };
            run_with_progress(setup, &shear, cache)
        }
    }
}

/// A measured profile (every layer's repeats, one factor): each layer calibrated in turn, then
/// one material file with all of them.
fn run_profile(
    a: &CalibrateArgs,
    profile: &MeasuredProfile,
    model: &SoilModel,
) -> anyhow::Result<()> {
    let cache = a.scenario.cache()?;
    let out = a.out_dir("profile");
    let mut calibrated = model.clone();
    if let Some(r) = profile.particle_radius_mm {
        for l in &mut calibrated.layers {
            l.particle_radius_mm = r;
        }
    }
    let mut rows = Vec::new();
    let mut failed = Vec::new();
    for name in profile.layers.keys() {
        let spec = profile.layer_spec(model, name, 1)?;
        let setup = CalibrationSetup::new(spec, model.clone(), &a.file.display().to_string())?;
        // A layer that cannot be calibrated does not stop the others; it keeps its starting
        // value, marked, and the command fails at the end.
        let report = match run_setup(&setup, &a.scenario, &cache) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("error: layer {name} not calibrated: {e:#}");
                let layer = calibrated.layer_index(name)?;
                calibrated.layers[layer].provenance = Some(format!(
                    "NOT calibrated by `subsoil calibrate {}` ({} kept at the starting value): {e:#}",
                    a.file.display(),
                    profile.factor
                ));
                failed.push(name.clone());
                rows.push(ProfileRow::Failed {
                    layer: name,
                    error: format!("{e:#}"),
                });
                continue;
            }
        };
        let dir = out.join(name);
        write_report(&report, &dir).with_context(|| format!("writing {}", dir.display()))?;
        let value = report
            .solution
            .values
            .get(profile.factor.as_str())
            .copied()
            .with_context(|| format!("layer {name}: the solution has no {}", profile.factor))?;
        let layer = calibrated.layer_index(name)?;
        calibrated.set_parameter(layer, profile.factor, value);
        rows.push(ProfileRow::Calibrated {
            layer: name,
            factor: profile.factor,
            value,
            interval_95: report.solution.interval_95,
            in_range: report.solution.in_range,
            measured_mean: report.measured_angle_deg,
            verification_mean: report.verification.mean_deg,
            report: dir.join("report.md"),
        });
        if !a.json {
            let iv = report
                .solution
                .interval_95
                .map_or("–".into(), |[lo, hi]| format!("[{lo:.4}, {hi:.4}]"));
            println!(
                "{name}: {} = {value:.4} (95 % {iv}); measured {:.2}, verification {:.2} ± {:.2}",
                profile.factor,
                report.measured_angle_deg,
                report.verification.mean_deg,
                report.verification.std_deg
            );
        }
    }
    calibrated.description = format!(
        "{} calibrated by subsoil from {} ({} of {} layer(s) from {})",
        model.description,
        a.file.display(),
        profile.factor,
        profile.layers.len(),
        profile.response.as_str()
    );
    let soil_path = out.join("soil.json");
    calibrated.save(&soil_path)?;
    if a.json {
        let doc = LayersDoc {
            layers: &rows,
            soil: &soil_path,
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "calibrated material file: {} (use it with `subsoil compare --soil {}`)",
            soil_path.display(),
            soil_path.display()
        );
    }
    if !failed.is_empty() {
        anyhow::bail!(
            "{} of {} layers not calibrated ({}): they keep their starting values in {} (marked in \
             their provenance); see the errors above",
            failed.len(),
            profile.layers.len(),
            failed.join(", "),
            soil_path.display()
        );
    }
    Ok(())
}

/// A joint calibration (several factors from as many responses per layer): each layer in turn,
/// then one material file with all of them.
fn run_joint(a: &CalibrateArgs, spec: &JointSpec, model: &SoilModel) -> anyhow::Result<()> {
    let cache = a.scenario.cache()?;
    let out = a.out_dir("joint");
    let heap = |path: &Path| a.scenario.heap_test(path);
    let funnel = heap(&a.scenario.funnel_path())?;
    let cylinder = heap(&a.scenario.cylinder).ok();
    let shear_box = ShearBoxSpec::load(&a.scenario.shear_box).ok();
    let scenario = |r: Response| -> subsoil::Result<Box<dyn AngleOfRepose + Sync>> {
        let missing = |what: &str, path: &Path| subsoil::Error::Input {
            file: path.display().to_string(),
            message: format!(
                "the {what} settings could not be read; response {}",
                r.as_str()
            ),
        };
        Ok(match r {
            Response::FunnelAngle => Box::new(funnel.clone()),
            Response::CylinderAngle => Box::new(
                cylinder
                    .clone()
                    .ok_or_else(|| missing("cylinder", &a.scenario.cylinder))?,
            ),
            Response::ShearCohesionKpa | Response::ShearFrictionAngleDeg => {
                Box::new(ShearResponse {
                    spec: shear_box
                        .clone()
                        .ok_or_else(|| missing("shear box", &a.scenario.shear_box))?,
                    quantity: shear_quantity(r),
                })
            }
        })
    };
    let mut calibrated = model.clone();
    let mut rows = Vec::new();
    for name in spec.layers.keys() {
        let pb = super::progress_bar(1, "virtual tests");
        pb.set_message(name.clone());
        let progress = |p: JointProgress| {
            pb.set_length(p.total as u64);
            pb.set_position(p.done as u64);
        };
        let r = calibrate_layer(spec, model, name, &scenario, &cache, progress)
            .with_context(|| format!("joint calibration of layer {name}"))?;
        pb.finish_and_clear();
        let dir = out.join(name);
        write_layer_report(&r, &dir).with_context(|| format!("writing {}", dir.display()))?;
        let layer = calibrated.layer_index(name)?;
        for (f, v) in r.factors.iter().zip(&r.values) {
            calibrated.set_parameter(layer, *f, *v);
        }
        calibrated.layers[layer].provenance = Some(format!(
            "calibrated by `subsoil calibrate {}` ({}): {}",
            a.file.display(),
            r.fits
                .iter()
                .map(|f| format!("{} {:.3}", f.response.as_str(), f.measured))
                .collect::<Vec<_>>()
                .join(", "),
            dir.join("report.md").display()
        ));
        if !a.json {
            for ((f, v), iv) in r.factors.iter().zip(&r.values).zip(&r.intervals_95) {
                let iv = iv.map_or("–".into(), |[lo, hi]| format!("[{lo:.4}, {hi:.4}]"));
                println!("{name}: {f} = {v:.4} (95 % {iv})");
            }
            for w in &r.warnings {
                eprintln!("warning ({name}): {w}");
            }
        }
        rows.push(JointRow {
            layer: name,
            factors: r.factors,
            values: r.values,
            intervals_95: r.intervals_95,
            correlation: r.correlation,
            in_range: r.in_range,
            report: dir.join("report.md"),
        });
    }
    calibrated.description = format!(
        "{} — {} calibrated by subsoil from {}",
        model.description,
        spec.factors
            .iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>()
            .join(" and "),
        a.file.display()
    );
    let soil_path = out.join("soil.json");
    calibrated.save(&soil_path)?;
    if a.json {
        let doc = LayersDoc {
            layers: &rows,
            soil: &soil_path,
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("calibrated material file: {}", soil_path.display());
    }
    Ok(())
}

pub fn run(a: CalibrateArgs) -> anyhow::Result<()> {
    if let Some((spec, model)) = JointSpec::load(&a.file)? {
        return run_joint(&a, &spec, &model);
    }
    if let Some((profile, model)) = MeasuredProfile::load(&a.file)? {
        return run_profile(&a, &profile, &model);
    }
    let setup = CalibrationSetup::load(&a.file)?;
    let cache = a.scenario.cache()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/calibration").join(&setup.spec.layer));
    let report = run_setup(&setup, &a.scenario, &cache)?;
    write_report(&report, &out).with_context(|| format!("writing {}", out.display()))?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary_json(&report, &out))?
        );
        return Ok(());
    }
    if report.measured_placeholder {
        eprintln!(
            "warning: the measured angle in {} is a PLACEHOLDER, not a measurement",
            setup.source
        );
    }
    println!(
        "{}: {} design, {} funnel tests ({} run, {} cached), {} model R² {:.4}",
        report.layer,
        report.design,
        report.observations.len(),
        report.runs_evaluated,
        report.runs_cached,
        report.model_kind,
        report.anova.summary.r_squared
    );
    for (name, v) in &report.solution.values {
        println!("  {name:<32} {v:.5}");
    }
    let v = &report.verification;
    println!(
        "measured {:.2}°, predicted {:.2}°, verification {:.2}° ± {:.2}° ({} seeds), error {:+.2}° ({:.2} %)",
        report.measured_angle_deg,
        report.solution.predicted_deg,
        v.mean_deg,
        v.std_deg,
        v.angles_deg.len(),
        v.error_deg,
        v.rel_error_percent
    );
    println!("report: {}", out.join("report.md").display());
    Ok(())
}
