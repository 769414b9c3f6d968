//! `subsoil calibrate`: calibrate one soil layer from its calibration file (`docs/calibration.md`).

use super::executor::ExecutorArgs;
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use subsoil::calibration::cache::RunCache;
use subsoil::calibration::joint::JointSpec;
use subsoil::calibration::layers::MeasuredProfile;
use subsoil::calibration::pipeline::{CalibrationReport, Progress, Solution, Stage, Verification};
use subsoil::calibration::report::write_report;
use subsoil::calibration::responses::FunnelAngle;
use subsoil::calibration::spec::CalibrationSetup;
use subsoil::calibration::study::{
    CalibrationEvent, ProfileRow, VirtualTests, calibrate_joint, calibrate_profile, calibrate_setup,
};
use subsoil::response_surface::anova::{DroppedTerm, FitSummary};
use subsoil::soil::SoilModel;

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
        Ok(self.tests().heap(path)?)
    }

    /// Where each virtual test's settings are.
    pub fn tests(&self) -> VirtualTests {
        VirtualTests {
            funnel: self.funnel_path(),
            cylinder: self.cylinder.clone(),
            shear_box: self.shear_box.clone(),
            require_settled: !self.allow_unsettled,
        }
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

/// Watches a calibration study: a progress bar per layer, warnings and failures on stderr.
pub fn watch(pb: &indicatif::ProgressBar) -> impl FnMut(CalibrationEvent<'_>) + Send + '_ {
    move |e| match e {
        CalibrationEvent::Progress(layer, p) => show_progress(pb, layer, p),
        CalibrationEvent::Joint(layer, p) => {
            pb.set_message(layer.to_string());
            pb.set_length(p.total as u64);
            pb.set_position(p.done as u64);
        }
        CalibrationEvent::LayerStarted(_) | CalibrationEvent::LayerDone(_) => {}
        CalibrationEvent::LayerFailed(layer, e) => {
            pb.suspend(|| eprintln!("error: layer {layer} not calibrated: {e}"))
        }
        CalibrationEvent::Warning(layer, w) => pb.suspend(|| eprintln!("warning ({layer}): {w}")),
    }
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

/// A measured profile: each layer in turn, then one material file.
fn run_profile(
    a: &CalibrateArgs,
    profile: &MeasuredProfile,
    model: &SoilModel,
) -> anyhow::Result<()> {
    let cache = a.scenario.cache()?;
    let pb = super::progress_bar(1, "funnel tests");
    let outcome = calibrate_profile(
        &a.file,
        profile,
        model,
        &a.scenario.tests(),
        &cache,
        &a.out_dir("profile"),
        watch(&pb),
    )?;
    pb.finish_and_clear();
    let soil = &outcome.soil;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&outcome)?);
    } else {
        for row in &outcome.layers {
            if let ProfileRow::Calibrated {
                layer,
                factor,
                value,
                interval_95,
                measured_mean,
                verification_mean,
                verification_std,
                ..
            } = row
            {
                let iv = interval_95.map_or("–".into(), |[lo, hi]| format!("[{lo:.4}, {hi:.4}]"));
                println!(
                    "{layer}: {factor} = {value:.4} (95 % {iv}); measured {measured_mean:.2}, verification {verification_mean:.2} ± {verification_std:.2}"
                );
            }
        }
        println!(
            "calibrated material file: {} (use it with `subsoil compare --soil {}`)",
            soil.display(),
            soil.display()
        );
    }
    let failed: Vec<&str> = outcome
        .layers
        .iter()
        .filter_map(|r| match r {
            ProfileRow::Failed { layer, .. } => Some(layer.as_str()),
            ProfileRow::Calibrated { .. } => None,
        })
        .collect();
    if !failed.is_empty() {
        anyhow::bail!(
            "{} of {} layers not calibrated ({}): they keep their starting values in {} (marked in \
             their provenance); see the errors above",
            failed.len(),
            profile.layers.len(),
            failed.join(", "),
            soil.display()
        );
    }
    Ok(())
}

/// A joint calibration: each layer in turn, then one material file.
fn run_joint(a: &CalibrateArgs, spec: &JointSpec, model: &SoilModel) -> anyhow::Result<()> {
    let cache = a.scenario.cache()?;
    let pb = super::progress_bar(1, "virtual tests");
    let outcome = calibrate_joint(
        &a.file,
        spec,
        model,
        &a.scenario.tests(),
        &cache,
        &a.out_dir("joint"),
        watch(&pb),
    )
    .context("joint calibration")?;
    pb.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&outcome)?);
        return Ok(());
    }
    for r in &outcome.layers {
        for ((f, v), iv) in r.factors.iter().zip(&r.values).zip(&r.intervals_95) {
            let iv = iv.map_or("–".into(), |[lo, hi]| format!("[{lo:.4}, {hi:.4}]"));
            println!("{}: {f} = {v:.4} (95 % {iv})", r.layer);
        }
    }
    println!("calibrated material file: {}", outcome.soil.display());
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
    let pb = super::progress_bar(1, "funnel tests");
    let report = calibrate_setup(&setup, &a.scenario.tests(), &cache, watch(&pb))
        .with_context(|| format!("calibrating {} from {}", setup.spec.layer, setup.source))?;
    pb.finish_and_clear();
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
