//! Calibration as studies (`docs/calibration.md`): a calibration file of one layer, a measured
//! profile (every layer, one factor) or a joint file (several factors per layer), each run
//! through the one run cache, its reports written to its folder and the calibrated material
//! file saved there; the CLI only picks the study by the file, watches [`CalibrationEvent`]s
//! and prints the outcome.

use crate::calibration::cache::RunCache;
use crate::calibration::joint::{
    JointLayerResult, JointProgress, JointSpec, calibrate_layer, write_layer_report,
};
use crate::calibration::layers::MeasuredProfile;
use crate::calibration::pipeline::{AngleOfRepose, CalibrationReport, Progress, calibrate};
use crate::calibration::report::write_report;
use crate::calibration::responses::{FunnelAngle, ShearQuantity, ShearResponse};
use crate::calibration::spec::{CalibrationSetup, Response};
use crate::calibration::table1_check::{LayerCheck, RoundTrip};
use crate::error::{Error, Result};
use crate::observe::Observer;
use crate::scenario::repose::HeapTestSpec;
use crate::scenario::shear_box::ShearBoxSpec;
use crate::soil::{SoilModel, SoilParameter};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Where each virtual test's settings are: the response of a calibration picks its test.
#[derive(Debug, Clone)]
pub struct VirtualTests {
    /// Funnel test settings (response `funnel_angle`).
    pub funnel: PathBuf,
    /// Lifted-cylinder settings (response `cylinder_angle`).
    pub cylinder: PathBuf,
    /// Direct-shear box settings (the shear responses).
    pub shear_box: PathBuf,
    /// A heap still moving at its time limit is an error rather than an angle.
    pub require_settled: bool,
}

impl VirtualTests {
    /// A heap test from a settings file.
    pub fn heap(&self, path: &Path) -> Result<FunnelAngle> {
        Ok(FunnelAngle {
            require_settled: self.require_settled,
            ..FunnelAngle::new(HeapTestSpec::load(path)?)
        })
    }

    /// The virtual test of response `r`, its settings read now (an unreadable file is an
    /// error naming it, raised only when a calibration needs that test).
    pub fn test(&self, r: Response) -> Result<Box<dyn AngleOfRepose + Sync>> {
        Ok(match r {
            Response::FunnelAngle => Box::new(self.heap(&self.funnel)?),
            Response::CylinderAngle => Box::new(self.heap(&self.cylinder)?),
            Response::ShearCohesionKpa | Response::ShearFrictionAngleDeg => {
                Box::new(ShearResponse {
                    spec: ShearBoxSpec::load(&self.shear_box)?,
                    quantity: shear_quantity(r),
                })
            }
        })
    }
}

/// What a calibration study reports while it runs.
#[derive(Debug)]
pub enum CalibrationEvent<'a> {
    /// A layer's one-factor calibration moved on.
    Progress(&'a str, &'a Progress),
    /// A layer's joint calibration moved on.
    Joint(&'a str, &'a JointProgress),
    /// A layer's calibration starts.
    LayerStarted(&'a str),
    /// A layer is done (its report written).
    LayerDone(&'a str),
    /// A layer could not be calibrated; the others go on.
    LayerFailed(&'a str, &'a Error),
    /// Worth telling the user about a layer; the work goes on.
    Warning(&'a str, &'a str),
}

/// One layer's one-factor calibration from `setup`, its warnings passed on as events.
pub fn calibrate_setup(
    setup: &CalibrationSetup,
    tests: &VirtualTests,
    cache: &RunCache,
    mut observer: impl for<'s> Observer<CalibrationEvent<'s>> + Send,
) -> Result<CalibrationReport> {
    let layer = setup.spec.layer.clone();
    let test = tests.test(setup.spec.response)?;
    let report = calibrate(setup, &test, cache, |p: Progress| {
        observer.observe(CalibrationEvent::Progress(&layer, &p))
    })?;
    for w in &report.warnings {
        observer.observe(CalibrationEvent::Warning(&layer, w));
    }
    Ok(report)
}

/// The shear-box number a response names.
fn shear_quantity(r: Response) -> ShearQuantity {
    if r == Response::ShearCohesionKpa {
        ShearQuantity::CohesionKpa
    } else {
        ShearQuantity::FrictionAngleDeg
    }
}

/// One layer of a measured profile: its calibration, or why it failed.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum ProfileRow {
    /// Calibrated.
    Calibrated {
        /// The layer.
        layer: String,
        /// The factor calibrated.
        factor: SoilParameter,
        /// Its value.
        value: f64,
        /// Its 95 % interval.
        interval_95: Option<[f64; 2]>,
        /// The value lies inside the design's range.
        in_range: bool,
        /// The measured response's mean.
        measured_mean: f64,
        /// The verification runs' mean at the value.
        verification_mean: f64,
        /// Their standard deviation.
        verification_std: f64,
        /// The layer's report.
        report: PathBuf,
    },
    /// Not calibrated: it keeps its starting value, marked in its provenance.
    Failed {
        /// The layer.
        layer: String,
        /// What went wrong.
        error: String,
    },
}

/// One layer of a joint calibration.
#[derive(Debug, Clone, Serialize)]
pub struct JointRow {
    /// The layer.
    pub layer: String,
    /// The factors calibrated.
    pub factors: Vec<SoilParameter>,
    /// Their values.
    pub values: Vec<f64>,
    /// Their 95 % intervals.
    pub intervals_95: Vec<Option<[f64; 2]>>,
    /// The correlation of the two factors' estimates (two factors only).
    pub correlation: Option<f64>,
    /// Every value lies inside the design's range.
    pub in_range: bool,
    /// The layer's report.
    pub report: PathBuf,
}

/// A study over layers: each layer's row and the material file written.
#[derive(Debug, Clone, Serialize)]
pub struct LayersOutcome<R> {
    /// Each layer's row.
    pub layers: Vec<R>,
    /// The calibrated material file.
    pub soil: PathBuf,
}

/// A measured profile (every layer's repeats, one factor) from `source`: each layer
/// calibrated in turn, its report in `out/<layer>/`, then one material file `out/soil.json`
/// with all of them. A layer that cannot be calibrated does not stop the others: it keeps its
/// starting value, marked in its provenance, and its row says why.
pub fn calibrate_profile(
    source: &Path,
    profile: &MeasuredProfile,
    model: &SoilModel,
    tests: &VirtualTests,
    cache: &RunCache,
    out: &Path,
    mut observer: impl for<'s> Observer<CalibrationEvent<'s>> + Send,
) -> Result<LayersOutcome<ProfileRow>> {
    let mut calibrated = model.clone();
    if let Some(r) = profile.particle_radius_mm {
        for l in &mut calibrated.layers {
            l.particle_radius_mm = r;
        }
    }
    let mut rows = Vec::new();
    for name in profile.layers.keys() {
        let spec = profile.layer_spec(model, name, 1)?;
        let setup = CalibrationSetup::new(spec, model.clone(), &source.display().to_string())?;
        let layer = calibrated.layer_index(name)?;
        let forward = |e: CalibrationEvent<'_>| observer.observe(e);
        let report = match calibrate_setup(&setup, tests, cache, forward) {
            Ok(r) => r,
            Err(e) => {
                observer.observe(CalibrationEvent::LayerFailed(name, &e));
                calibrated.layers[layer].provenance = Some(format!(
                    "NOT calibrated by `subsoil calibrate {}` ({} kept at the starting value): {e}",
                    source.display(),
                    profile.factor
                ));
                rows.push(ProfileRow::Failed {
                    layer: name.clone(),
                    error: e.to_string(),
                });
                continue;
            }
        };
        let dir = out.join(name);
        write_report(&report, &dir)?;
        let value = report
            .solution
            .values
            .get(profile.factor.as_str())
            .copied()
            .ok_or_else(|| Error::Input {
                file: source.display().to_string(),
                message: format!("layer {name}: the solution has no {}", profile.factor),
            })?;
        calibrated.set_parameter(layer, profile.factor, value);
        rows.push(ProfileRow::Calibrated {
            layer: name.clone(),
            factor: profile.factor,
            value,
            interval_95: report.solution.interval_95,
            in_range: report.solution.in_range,
            measured_mean: report.measured_angle_deg,
            verification_mean: report.verification.mean_deg,
            verification_std: report.verification.std_deg,
            report: dir.join("report.md"),
        });
        observer.observe(CalibrationEvent::LayerDone(name));
    }
    calibrated.description = format!(
        "{} calibrated by subsoil from {} ({} of {} layer(s) from {})",
        model.description,
        source.display(),
        profile.factor,
        profile.layers.len(),
        profile.response.as_str()
    );
    let soil = out.join("soil.json");
    calibrated.save(&soil)?;
    Ok(LayersOutcome { layers: rows, soil })
}

/// A joint calibration (several factors from as many responses per layer) from `source`:
/// each layer in turn, its report in `out/<layer>/`, then one material file `out/soil.json`.
pub fn calibrate_joint(
    source: &Path,
    spec: &JointSpec,
    model: &SoilModel,
    tests: &VirtualTests,
    cache: &RunCache,
    out: &Path,
    mut observer: impl for<'s> Observer<CalibrationEvent<'s>> + Send,
) -> Result<LayersOutcome<JointRow>> {
    let test = |r: Response| tests.test(r);
    let mut calibrated = model.clone();
    let mut rows = Vec::new();
    for name in spec.layers.keys() {
        let r: JointLayerResult = calibrate_layer(spec, model, name, &test, cache, |p| {
            observer.observe(CalibrationEvent::Joint(name, &p))
        })?;
        let dir = out.join(name);
        write_layer_report(&r, &dir)?;
        let layer = calibrated.layer_index(name)?;
        for (f, v) in r.factors.iter().zip(&r.values) {
            calibrated.set_parameter(layer, *f, *v);
        }
        calibrated.layers[layer].provenance = Some(format!(
            "calibrated by `subsoil calibrate {}` ({}): {}",
            source.display(),
            r.fits
                .iter()
                .map(|f| format!("{} {:.3}", f.response.as_str(), f.measured))
                .collect::<Vec<_>>()
                .join(", "),
            dir.join("report.md").display()
        ));
        for w in &r.warnings {
            observer.observe(CalibrationEvent::Warning(name, w));
        }
        rows.push(JointRow {
            layer: name.clone(),
            factors: r.factors,
            values: r.values,
            intervals_95: r.intervals_95,
            correlation: r.correlation,
            in_range: r.in_range,
            report: dir.join("report.md"),
        });
        observer.observe(CalibrationEvent::LayerDone(name));
    }
    calibrated.description = format!(
        "{} — {} calibrated by subsoil from {}",
        model.description,
        spec.factors
            .iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>()
            .join(" and "),
        source.display()
    );
    let soil = out.join("soil.json");
    calibrated.save(&soil)?;
    Ok(LayersOutcome { layers: rows, soil })
}

/// One layer's Table 1 round trip and its calibration report.
#[derive(Debug, Clone, Serialize)]
pub struct CheckedLayer {
    /// The round trip.
    #[serde(flatten)]
    pub check: LayerCheck,
    /// The layer's calibration report.
    pub report: PathBuf,
}

/// The Table 1 round trip (`table1 --check`, `docs/calibration.md`) of every layer of
/// `model` on the heap test `funnel`: each layer's reports in `out/<layer>/`.
pub fn table1_round_trip(
    trip: &RoundTrip,
    model: &SoilModel,
    funnel: &FunnelAngle,
    cache: &RunCache,
    out: &Path,
    mut observer: impl for<'s> Observer<CalibrationEvent<'s>> + Send,
) -> Result<Vec<CheckedLayer>> {
    trip.validate()?;
    let mut layers = Vec::new();
    for (layer, l) in model.layers.iter().enumerate() {
        observer.observe(CalibrationEvent::LayerStarted(&l.name));
        let check = trip.check_layer(model, layer, funnel, cache, |p: Progress| {
            observer.observe(CalibrationEvent::Progress(&l.name, &p))
        })?;
        for w in check.warnings.iter().chain(&check.report.warnings) {
            observer.observe(CalibrationEvent::Warning(&l.name, w));
        }
        let dir = out.join(&l.name);
        write_report(&check.report, &dir)?;
        observer.observe(CalibrationEvent::LayerDone(&l.name));
        layers.push(CheckedLayer {
            check,
            report: dir.join("report.md"),
        });
    }
    Ok(layers)
}
