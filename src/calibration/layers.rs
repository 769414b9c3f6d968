//! A whole soil profile calibrated from measurements: one file lists, per layer, the measured
//! repeats of one response (e.g. five funnel angles, as the study took them) and names the one
//! factor they calibrate; each layer becomes a one-factor [`CalibrationSpec`] around its current
//! value, and the calibrated values go into one material file that `till`, `compare` and
//! `optimise` accept (`--soil FILE`). The Table 1 round trip builds its specs the same way.

use crate::calibration::spec::{CalibrationSpec, DesignSpec, FactorSpec, MeasuredAngle, Response};
use crate::error::{Error, Result};
use crate::soil::{SoilModel, SoilParameter};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One layer's measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerMeasurement {
    /// The individual repeats (degrees for angles, kPa for a cohesion).
    pub repeats: Vec<f64>,
    /// Where they come from.
    #[serde(default)]
    pub source: String,
}

/// The file `calibration/example_measured.json` and its kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredProfile {
    /// What this is.
    #[serde(default)]
    pub description: String,
    /// Free notes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
    /// Soil model the calibration starts from (relative to this file's folder).
    pub soil_model: PathBuf,
    /// What was measured.
    #[serde(default)]
    pub response: Response,
    /// The factor calibrated in every layer (the others keep the model's values).
    pub factor: SoilParameter,
    /// The factor's range, as multiples of each layer's current value.
    pub range_factor: [f64; 2],
    /// Levels of the one-factor design.
    pub levels: usize,
    /// Virtual tests per level.
    pub seeds_per_level: usize,
    /// Virtual tests at the solution.
    pub verification_seeds: usize,
    /// Nominal particle radius to simulate every layer with, mm (coarse graining); absent: each
    /// layer's own. The calibrated material file then has this radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particle_radius_mm: Option<f64>,
    /// Measurements by layer name (every layer of the model, or a subset).
    pub layers: BTreeMap<String, LayerMeasurement>,
}

impl MeasuredProfile {
    /// Reads a profile file; `None` when the file is not one (a single-layer calibration file).
    pub fn load(path: &Path) -> Result<Option<(Self, SoilModel)>> {
        let value: serde_json::Value = crate::io::json::read_json(path)?;
        if value.get("layers").is_none() {
            return Ok(None);
        }
        let p: MeasuredProfile = crate::io::json::from_value(value, &path.display().to_string())?;
        let source = path.display().to_string();
        let model = SoilModel::load_named_in(path, &p.soil_model)?;
        p.validate(&source, &model)?;
        Ok(Some((p, model)))
    }

    fn validate(&self, source: &str, model: &SoilModel) -> Result<()> {
        if self.layers.is_empty() {
            return Err(Error::field(source, "layers", "lists no layer"));
        }
        for name in self.layers.keys() {
            model
                .layer_index(name)
                .map_err(|e| Error::field(source, format!("layers.{name}"), e.to_string()))?;
        }
        let [lo, hi] = self.range_factor;
        if !(lo > 0.0 && lo < 1.0 && hi > 1.0 && hi.is_finite()) {
            return Err(Error::field(
                source,
                "range_factor",
                format!("is [{lo}, {hi}]; need 0 < low < 1 < high so the range brackets the value"),
            ));
        }
        if self.levels < 3 || self.seeds_per_level == 0 {
            return Err(Error::field(
                source,
                "levels",
                "needs at least 3 levels (a quadratic) and seeds_per_level ≥ 1",
            ));
        }
        // Each layer's spec checks its repeats, names and ranges.
        for name in self.layers.keys() {
            self.layer_spec(model, name, 1)?.validate(source)?;
        }
        Ok(())
    }

    /// The one-factor calibration of layer `name`, first design seed `seed`.
    pub fn layer_spec(&self, model: &SoilModel, name: &str, seed: u64) -> Result<CalibrationSpec> {
        let layer = model.layer_index(name)?;
        let current = model.parameter(layer, self.factor);
        let m = &self.layers[name];
        let mut spec = one_factor_spec(
            OneFactor {
                layer: name,
                response: self.response,
                factor: self.factor,
                current,
                range: self.range_factor,
                levels: self.levels,
                seeds_per_level: self.seeds_per_level,
                verification_seeds: self.verification_seeds,
                seed,
                common_random_numbers: true,
            },
            MeasuredAngle {
                angle_deg: None,
                repeats_deg: m.repeats.clone(),
                placeholder: false,
                source: m.source.clone(),
            },
        );
        spec.particle_radius_mm = self.particle_radius_mm;
        Ok(spec)
    }
}

/// A one-factor calibration of one layer around its current value.
#[derive(Debug, Clone, Copy)]
pub struct OneFactor<'a> {
    /// Layer name.
    pub layer: &'a str,
    /// Measured response.
    pub response: Response,
    /// Calibrated parameter.
    pub factor: SoilParameter,
    /// Its current value (the range is relative to it).
    pub current: f64,
    /// Range as multiples of `current`.
    pub range: [f64; 2],
    /// Design levels.
    pub levels: usize,
    /// Tests per level.
    pub seeds_per_level: usize,
    /// Tests at the solution.
    pub verification_seeds: usize,
    /// First design seed.
    pub seed: u64,
    /// The same seeds at every level (common random numbers: differences between levels carry
    /// less noise, but one draw of those seeds shifts the whole fitted curve); false: fresh
    /// seeds per level, as the fit's interval assumes.
    pub common_random_numbers: bool,
}

/// The [`CalibrationSpec`] of a one-factor calibration (levels design, runs in standard order).
pub fn one_factor_spec(f: OneFactor, measured: MeasuredAngle) -> CalibrationSpec {
    CalibrationSpec {
        description: format!("{} of {} from {}", f.factor, f.layer, f.response.as_str()),
        notes: Vec::new(),
        soil_model: PathBuf::new(),
        layer: f.layer.into(),
        response: f.response,
        accept_unidentifiable: false,
        measured,
        factors: vec![FactorSpec {
            name: f.factor,
            low: f.range[0] * f.current,
            high: f.range[1] * f.current,
        }],
        fixed: BTreeMap::new(),
        design: DesignSpec::Levels { levels: f.levels },
        seeds_per_run: f.seeds_per_level,
        verification_seeds: f.verification_seeds,
        seed: f.seed,
        common_random_numbers: f.common_random_numbers,
        prior: None,
        particle_radius_mm: None,
        randomise_order: false,
        drop_insignificant_alpha: None,
    }
}
