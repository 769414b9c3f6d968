//! `subsoil calibrate`: calibrate one soil layer from its calibration file (SPEC §5).

use crate::calibration::cache::RunCache;
use crate::calibration::funnel_adapter::FunnelAngle;
use crate::calibration::pipeline::{CalibrationReport, Progress, Stage, calibrate};
use crate::calibration::report::write_report;
use crate::calibration::spec::CalibrationSetup;
use crate::scenario::repose::HeapTestSpec;
use anyhow::Context;
use std::path::{Path, PathBuf};

/// Options shared by `calibrate` and `table1 --check`: the funnel scenario and the run cache.
#[derive(clap::Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// Heap test settings (a funnel or a cylinder file; lengths in particle diameters).
    #[arg(long, default_value = "calibration/funnel.json")]
    pub funnel: PathBuf,
    /// Accept heaps still moving at the funnel's time limit.
    #[arg(long)]
    pub allow_unsettled: bool,
    /// Folder of the run cache.
    #[arg(long, default_value = "results/cache/calibration")]
    pub cache: PathBuf,
    /// Run everything afresh and store nothing.
    #[arg(long)]
    pub no_cache: bool,
}

impl ScenarioArgs {
    /// The funnel scenario and the cache.
    pub fn load(&self) -> anyhow::Result<(FunnelAngle, RunCache)> {
        let spec = HeapTestSpec::load(&self.funnel)?;
        let scenario = FunnelAngle {
            require_settled: !self.allow_unsettled,
            ..FunnelAngle::new(spec)
        };
        let cache = if self.no_cache {
            RunCache::disabled()
        } else {
            RunCache::new(&self.cache)
        };
        Ok((scenario, cache))
    }
}

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Calibration file (e.g. calibration/plough_layer.json).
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

/// Runs a calibration with a progress bar on stderr.
pub fn run_with_progress(
    setup: &CalibrationSetup,
    scenario: &FunnelAngle,
    cache: &RunCache,
) -> anyhow::Result<CalibrationReport> {
    let pb = super::progress_bar(1, "funnel tests");
    let layer = setup.spec.layer.clone();
    let report = calibrate(setup, scenario, cache, |p: &Progress| {
        let stage = match p.stage {
            Stage::Design => "design",
            Stage::SteepestAscent => "steepest-ascent step",
            Stage::Verification => "verification",
        };
        pb.set_length(p.total as u64);
        pb.set_position(p.done as u64);
        pb.set_message(format!("{layer}: {stage} ({} cached)", p.cached));
    })
    .with_context(|| format!("calibrating {} from {}", setup.spec.layer, setup.source))?;
    pb.finish_and_clear();
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(report)
}

/// The `--json` summary of a report.
pub fn summary_json(r: &CalibrationReport, out: &Path) -> serde_json::Value {
    serde_json::json!({
        "layer": r.layer,
        "source": r.source,
        "measured_angle_deg": r.measured_angle_deg,
        "measured_placeholder": r.measured_placeholder,
        "design": r.design,
        "particle_radius_mm": r.particle_radius_mm,
        "calibrated": r.solution.values,
        "solution": r.solution,
        "anova": {
            "model_kind": r.model_kind,
            "model_f": r.anova.model.f,
            "model_p": r.anova.model.p,
            "lack_of_fit_p": r.anova.lack_of_fit.as_ref().and_then(|l| l.p),
            "summary": r.anova.summary,
            "terms": r.anova.terms.iter().map(|t| serde_json::json!({
                "name": t.name, "coefficient": t.coefficient, "p": t.p
            })).collect::<Vec<_>>(),
            "dropped": r.dropped,
        },
        "verification": r.verification,
        "runs_evaluated": r.runs_evaluated,
        "runs_cached": r.runs_cached,
        "warnings": r.warnings,
        "out": out,
    })
}

pub fn run(a: CalibrateArgs) -> anyhow::Result<()> {
    let setup = CalibrationSetup::load(&a.file)?;
    let (scenario, cache) = a.scenario.load()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/calibration").join(&setup.spec.layer));
    let report = run_with_progress(&setup, &scenario, &cache)?;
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
