//! The Table 1 round trip (`subsoil table1 --check`): simulate a layer's funnel test at its
//! Table 1 values, take the mean angle as "measured", calibrate the soil–soil surface energy
//! back from it with friction and rolling friction held, and compare the answer with Table 1.
//! Pass: within [`TOLERANCE`] of Table 1, and Table 1 inside the 95 % interval.

use super::cache::{RunCache, RunKey};
use super::layers::{OneFactor, one_factor_spec};
use super::pipeline::{AngleOfRepose, CalibrationReport, Progress, calibrate};
use super::spec::{CalibrationSetup, MeasuredAngle, Response};
use crate::error::{Error, Result};
use crate::observe::Observer;
use crate::soil::{SoilModel, SoilParameter};
use rayon::prelude::*;
use std::path::PathBuf;

/// The calibrated factor.
pub const PARAMETER: SoilParameter = SoilParameter::SoilSoilSurfaceEnergy;
/// The design's range, as factors of the Table 1 value (not centred on it, on purpose).
pub const RANGE: (f64, f64) = (0.5, 1.6);
/// Levels of the design.
pub const LEVELS: usize = 3;
/// Seeds of the "measured" runs start here (the design's start at 1: no run is shared).
pub const MEASURED_SEED_BASE: u64 = 101;
/// Runs at the answer.
pub const VERIFICATION_SEEDS: usize = 3;
/// Fewer "measured" angles than this is an error.
pub const MIN_MEASURED: usize = 3;
/// Largest relative error of a pass.
pub const TOLERANCE: f64 = 0.10;

/// How the round trip is run.
#[derive(Debug, Clone)]
pub struct RoundTrip {
    /// "Measured" runs per layer (the study took 5).
    pub seeds: usize,
    /// Runs per design level.
    pub design_seeds: usize,
    /// Fresh seeds at each design level (`1 + level·design_seeds …`) instead of the same seeds
    /// `1 … design_seeds` at every level.
    pub independent_seeds: bool,
    /// Particle radius of every run, mm (`None`: the layers').
    pub radius_mm: Option<f64>,
    /// The soil model file (named in the reports).
    pub soil_model: PathBuf,
}

/// One layer's round trip.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LayerCheck {
    /// Layer name.
    pub layer: String,
    /// Mean of the "measured" angles, degrees.
    pub simulated_angle_deg: f64,
    /// The "measured" angles, degrees.
    pub simulated_angles_deg: Vec<f64>,
    /// The calibrated surface energy, J/m².
    pub recovered_surface_energy: f64,
    /// Table 1's surface energy, J/m².
    pub table1_surface_energy: f64,
    /// (recovered − Table 1) / Table 1 (negative: recovered below Table 1).
    pub signed_error: f64,
    /// |recovered − Table 1| / Table 1.
    pub rel_error: f64,
    /// 95 % interval of the recovered value, J/m².
    pub interval_95: Option<[f64; 2]>,
    /// Table 1's value lies inside the interval.
    pub interval_covers_table1: bool,
    /// Within [`TOLERANCE`], in range and covered.
    pub pass: bool,
    /// Angles at the answer, degrees.
    pub verification_angles_deg: Vec<f64>,
    /// Their mean minus the "measured" angle, degrees.
    pub verification_error_deg: f64,
    /// Particle radius of the runs, mm.
    pub particle_radius_mm: f64,
    /// Runs computed now.
    pub runs_evaluated: usize,
    /// Runs read from the cache.
    pub runs_cached: usize,
    /// Warnings of the "measured" runs, seed by seed (a run left out among them); the
    /// design's own are in the report.
    pub warnings: Vec<String>,
    /// The calibration's full report.
    #[serde(skip)]
    pub report: CalibrationReport,
}

impl RoundTrip {
    /// Checks that the settings can give an answer.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, message: String| Error::field("table1 --check", field, message);
        if self.seeds < MIN_MEASURED {
            return Err(bad(
                "seeds",
                format!("is {}; at least {MIN_MEASURED} measured runs", self.seeds),
            ));
        }
        if self.design_seeds == 0 {
            return Err(bad("design_seeds", "is 0; at least 1 run per level".into()));
        }
        if let Some(r) = self.radius_mm
            && !(r.is_finite() && r > 0.0)
        {
            return Err(bad(
                "radius_mm",
                format!("is {r}; it must be a positive number of millimetres"),
            ));
        }
        Ok(())
    }

    /// The round trip of layer `layer` of `model`; `observer` as [`calibrate`]'s.
    pub fn check_layer(
        &self,
        model: &SoilModel,
        layer: usize,
        scenario: &(impl AngleOfRepose + Sync),
        cache: &RunCache,
        observer: impl Observer<Progress> + Send,
    ) -> Result<LayerCheck> {
        self.validate()?;
        let l = &model.layers[layer];
        let mut at_table1 = model.clone();
        if let Some(r) = self.radius_mm {
            at_table1.set_parameter(layer, SoilParameter::ParticleRadius, r);
        }
        let seeds: Vec<u64> =
            (MEASURED_SEED_BASE..MEASURED_SEED_BASE + self.seeds as u64).collect();
        let (angles, warnings) = measured_angles(scenario, cache, &at_table1, layer, &seeds)?;
        let simulated = angles.iter().sum::<f64>() / angles.len() as f64;
        let gamma = l.soil_soil.surface_energy_j_m2;
        let mut spec = one_factor_spec(
            OneFactor {
                layer: &l.name,
                response: Response::FunnelAngle,
                factor: PARAMETER,
                current: gamma,
                range: [RANGE.0, RANGE.1],
                levels: LEVELS,
                seeds_per_level: self.design_seeds,
                verification_seeds: VERIFICATION_SEEDS,
                seed: 1,
                common_random_numbers: !self.independent_seeds,
            },
            MeasuredAngle {
                angle_deg: Some(simulated),
                repeats_deg: angles.clone(),
                placeholder: false,
                source: "simulated at Table 1 (round trip)".into(),
            },
        );
        spec.description = format!("Table 1 round trip of {}", l.name);
        spec.soil_model = self.soil_model.clone();
        spec.particle_radius_mm = self.radius_mm;
        let setup =
            CalibrationSetup::new(spec, model.clone(), &format!("table1 --check ({})", l.name))?;
        let report = calibrate(&setup, scenario, cache, observer)?;
        let recovered = report
            .solution
            .values
            .get(PARAMETER.as_str())
            .copied()
            .ok_or_else(|| Error::Input {
                file: setup.source.clone(),
                message: format!("the calibration's solution has no value of {PARAMETER}"),
            })?;
        let signed_error = (recovered - gamma) / gamma;
        let interval = report.solution.interval_95;
        let covers = interval.is_some_and(|[lo, hi]| lo <= gamma && gamma <= hi);
        Ok(LayerCheck {
            layer: l.name.clone(),
            simulated_angle_deg: simulated,
            simulated_angles_deg: angles,
            recovered_surface_energy: recovered,
            table1_surface_energy: gamma,
            signed_error,
            rel_error: signed_error.abs(),
            interval_95: interval,
            interval_covers_table1: covers,
            pass: signed_error.abs() <= TOLERANCE && report.solution.in_range && covers,
            verification_angles_deg: report.verification.angles_deg.clone(),
            verification_error_deg: report.verification.error_deg,
            particle_radius_mm: report.particle_radius_mm,
            runs_evaluated: report.runs_evaluated,
            runs_cached: report.runs_cached,
            warnings,
            report,
        })
    }
}

/// Angles of the funnel tests of `layer` at the model's values for `seeds`, through the cache,
/// and the runs left out (no angle: the heap not a cone, say); fewer than [`MIN_MEASURED`]
/// angles is an error.
pub fn measured_angles(
    scenario: &(impl AngleOfRepose + Sync),
    cache: &RunCache,
    model: &SoilModel,
    layer: usize,
    seeds: &[u64],
) -> Result<(Vec<f64>, Vec<String>)> {
    if !cache.executor().is_local() {
        // The missing runs to the cluster first (the other methods guard the same way).
        let to_fill: Vec<_> = seeds.iter().map(|&s| (model.clone(), layer, s)).collect();
        crate::calibration::case::fill(cache, scenario, &to_fill, &|_| {})?;
    }
    let runs: Vec<(Result<f64>, Vec<String>)> = seeds
        .par_iter()
        .map(|&seed| {
            let warnings = std::sync::Mutex::new(Vec::new());
            let warn = |w: String| warnings.lock().map(|mut v| v.push(w)).unwrap_or(());
            let r = RunKey::new(model, layer, scenario.key(), seed).and_then(|key| {
                cache
                    .get_or_run(&key, || scenario.angle_deg(model, layer, seed, &warn), warn)
                    .map(|(a, _)| a)
            });
            (r, warnings.into_inner().unwrap_or_default())
        })
        .collect();
    let mut angles = Vec::new();
    let mut left_out = Vec::new();
    for (seed, (r, warnings)) in seeds.iter().zip(runs) {
        left_out.extend(warnings.into_iter().map(|w| format!("seed {seed}: {w}")));
        match r {
            Ok(a) => angles.push(a),
            Err(e) => left_out.push(format!("seed {seed} left out: {e}")),
        }
    }
    if angles.len() < MIN_MEASURED {
        return Err(Error::Input {
            file: format!("funnel tests of {} at Table 1", model.layers[layer].name),
            message: format!(
                "only {} of {} runs gave an angle (need {MIN_MEASURED}): {}",
                angles.len(),
                seeds.len(),
                left_out.join("; ")
            ),
        });
    }
    Ok((angles, left_out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_that_cannot_give_an_answer_are_refused() {
        let ok = RoundTrip {
            seeds: 5,
            design_seeds: 3,
            independent_seeds: false,
            radius_mm: None,
            soil_model: "table1.json".into(),
        };
        assert!(ok.validate().is_ok());
        for (bad, field) in [
            (
                RoundTrip {
                    seeds: 2,
                    ..ok.clone()
                },
                "seeds",
            ),
            (
                RoundTrip {
                    design_seeds: 0,
                    ..ok.clone()
                },
                "design_seeds",
            ),
            (
                RoundTrip {
                    radius_mm: Some(-4.0),
                    ..ok.clone()
                },
                "radius_mm",
            ),
        ] {
            match bad.validate() {
                Err(Error::InvalidField { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }
}
