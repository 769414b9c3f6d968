//! The calibration input file `calibration/<layer>.json` (`docs/calibration.md`): which soil model
//! and layer, the measured angle of repose, the factors and their ranges, the fixed parameters and
//! the design.
//!
//! [`CalibrationSpec`] is the file as written; [`CalibrationSetup`] is the file resolved against
//! its soil model (layer found, fixed parameters and the particle-radius override applied), which
//! is what [`crate::calibration::pipeline::calibrate`] runs.

use crate::error::{Error, Result};
use crate::response_surface::doe::{BOX_BEHNKEN_DEFAULT_CENTER_POINTS, CcdAlpha, Factor};
use crate::soil::{SoilModel, SoilParameter};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The measured angle of repose of the layer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredAngle {
    /// Mean measured angle, degrees; may be left out when `repeats_deg` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_deg: Option<f64>,
    /// The individual repeats, degrees (the funnel method takes 5), when known.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub repeats_deg: Vec<f64>,
    /// `true` while the angle is a stand-in (not a measurement): reports then say so.
    #[serde(default)]
    pub placeholder: bool,
    /// Where the value comes from.
    #[serde(default)]
    pub source: String,
}

impl MeasuredAngle {
    /// The angle to calibrate to, degrees: `angle_deg`, or the mean of the repeats.
    pub fn target_deg(&self) -> f64 {
        match self.angle_deg {
            Some(a) => a,
            None => self.repeats_deg.iter().sum::<f64>() / self.repeats_deg.len().max(1) as f64,
        }
    }
}

/// What was measured: which virtual test gives the response the factors are calibrated to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Response {
    /// Angle of repose from the metered-pour funnel, degrees (the study's test).
    #[default]
    FunnelAngle,
    /// Angle of repose from the lifted cylinder, degrees.
    CylinderAngle,
    /// Cohesion c of the direct-shear box's peak line, kPa (the `*_deg` fields of `measured` then
    /// hold kPa).
    ShearCohesionKpa,
    /// Friction angle φ of the direct-shear box's peak line, degrees.
    ShearFrictionAngleDeg,
}

impl Response {
    /// The name as written in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Response::FunnelAngle => "funnel_angle",
            Response::CylinderAngle => "cylinder_angle",
            Response::ShearCohesionKpa => "shear_cohesion_kpa",
            Response::ShearFrictionAngleDeg => "shear_friction_angle_deg",
        }
    }

    /// Whether the response is an angle (0–90°) rather than a stress.
    pub fn is_angle(self) -> bool {
        !matches!(self, Response::ShearCohesionKpa)
    }
}

/// A factor as written: a soil parameter and its range in file units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FactorSpec {
    /// The parameter (e.g. `soil_soil.rolling_friction`).
    pub name: SoilParameter,
    /// Value at coded −1.
    pub low: f64,
    /// Value at coded +1.
    pub high: f64,
}

/// Axial distance of a central composite design as written: `"rotatable"`, `"face_centred"` or a
/// number.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AlphaSpec {
    /// A given α > 0.
    Value(f64),
    /// `"rotatable"` or `"face_centred"`.
    Named(AlphaName),
}

/// Named axial distances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlphaName {
    /// α = (2^k)^(1/4).
    Rotatable,
    /// α = 1.
    FaceCentred,
}

impl AlphaSpec {
    /// As the design module's type.
    pub fn to_ccd(self) -> CcdAlpha {
        match self {
            AlphaSpec::Value(a) => CcdAlpha::Value(a),
            AlphaSpec::Named(AlphaName::Rotatable) => CcdAlpha::Rotatable,
            AlphaSpec::Named(AlphaName::FaceCentred) => CcdAlpha::FaceCentred,
        }
    }
}

fn default_center_points() -> usize {
    BOX_BEHNKEN_DEFAULT_CENTER_POINTS
}
fn default_sa_steps() -> usize {
    6
}
fn default_sa_coded_step() -> f64 {
    0.5
}
fn default_levels() -> usize {
    5
}
fn default_alpha() -> AlphaSpec {
    AlphaSpec::Named(AlphaName::FaceCentred)
}

/// The design of experiments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum DesignSpec {
    /// 12-run Plackett–Burman screening (1–11 factors), linear model.
    PlackettBurman,
    /// Plackett–Burman screening, then steps along its main-effect direction from the centre
    /// until the angle brackets the measured one.
    SteepestAscent {
        /// Most steps along the path.
        #[serde(default = "default_sa_steps")]
        max_steps: usize,
        /// Step of the factor with the largest main effect, coded units.
        #[serde(default = "default_sa_coded_step")]
        coded_step: f64,
    },
    /// Box–Behnken (3–5 factors), quadratic model.
    BoxBehnken {
        /// Centre points.
        #[serde(default = "default_center_points")]
        center_points: usize,
    },
    /// Central composite (2–8 factors), quadratic model.
    CentralComposite {
        /// Axial distance.
        #[serde(default = "default_alpha")]
        alpha: AlphaSpec,
        /// Centre points.
        #[serde(default = "default_center_points")]
        center_points: usize,
    },
    /// One factor at equally spaced levels from low to high, quadratic model.
    Levels {
        /// Number of levels (≥ 3).
        #[serde(default = "default_levels")]
        levels: usize,
    },
}

impl DesignSpec {
    /// The `type` name as written in files.
    pub fn name(&self) -> &'static str {
        match self {
            DesignSpec::PlackettBurman => "plackett_burman",
            DesignSpec::SteepestAscent { .. } => "steepest_ascent",
            DesignSpec::BoxBehnken { .. } => "box_behnken",
            DesignSpec::CentralComposite { .. } => "central_composite",
            DesignSpec::Levels { .. } => "levels",
        }
    }
}

fn default_one() -> usize {
    1
}
fn default_three() -> usize {
    3
}
fn default_seed() -> u64 {
    1
}
fn default_true() -> bool {
    true
}

/// A calibration input file, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSpec {
    /// What this calibration is.
    #[serde(default)]
    pub description: String,
    /// Free notes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
    /// Soil model file; a relative path is relative to this file's folder.
    pub soil_model: PathBuf,
    /// Layer of the soil model to calibrate.
    pub layer: String,
    /// The test whose response was measured (default: the funnel angle).
    #[serde(default)]
    pub response: Response,
    /// The measured angle of repose.
    pub measured: MeasuredAngle,
    /// One response fixes one factor: more factors than responses have a surface of solutions,
    /// and the calibration refuses them unless this is set (the study's way: the solution nearest
    /// the design centre or the prior, reported as one point of that surface).
    #[serde(default)]
    pub accept_unidentifiable: bool,
    /// Factors varied by the design.
    pub factors: Vec<FactorSpec>,
    /// Parameters set before the design runs, overriding the model.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub fixed: BTreeMap<SoilParameter, f64>,
    /// The design.
    pub design: DesignSpec,
    /// Funnel tests per design run, each with its own seed; every test is one observation.
    #[serde(default = "default_one")]
    pub seeds_per_run: usize,
    /// Funnel tests at the solution.
    #[serde(default = "default_three")]
    pub verification_seeds: usize,
    /// First seed; run `i`, repeat `s` uses `seed + i·seeds_per_run + s` (distinct seeds, so
    /// centre points give pure error) unless `common_random_numbers`.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Every run uses the same seeds `seed … seed + seeds_per_run − 1` (common random numbers:
    /// less noise between runs, but replicated points then agree exactly).
    #[serde(default)]
    pub common_random_numbers: bool,
    /// A prior guess of the factors (real units): the inverse solve takes the solution nearest it
    /// instead of the design centre.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<BTreeMap<SoilParameter, f64>>,
    /// Nominal particle radius to simulate with, mm (coarse graining); absent: the layer's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particle_radius_mm: Option<f64>,
    /// Report the runs in a seeded random order (as a physical experiment would be run).
    #[serde(default = "default_true")]
    pub randomise_order: bool,
    /// Refit without terms whose p-value exceeds this (hierarchy kept); absent: keep the full model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop_insignificant_alpha: Option<f64>,
}

fn field(source: &str, name: impl Into<String>, message: impl Into<String>) -> Error {
    Error::field(source, name, message)
}

fn check_angle(source: &str, at: &str, a: f64) -> Result<()> {
    if a.is_finite() && a > 0.0 && a < 90.0 {
        Ok(())
    } else {
        Err(field(
            source,
            at,
            format!("is {a}°; an angle of repose lies strictly between 0° and 90°"),
        ))
    }
}

impl CalibrationSpec {
    /// Parses `text` (from `source`, used in errors) and checks what needs no soil model.
    pub fn from_json(text: &str, source: &str) -> Result<Self> {
        let spec: CalibrationSpec = crate::io::json::from_json(text, source)?;
        spec.validate(source)?;
        Ok(spec)
    }

    /// Checks names, ranges, angles and design sizes; errors name `source` and the field.
    pub fn validate(&self, source: &str) -> Result<()> {
        let m = &self.measured;
        if m.angle_deg.is_none() && m.repeats_deg.is_empty() {
            return Err(field(
                source,
                "measured",
                "needs `angle_deg` or `repeats_deg` (the measured angle of repose)",
            ));
        }
        let check = |at: &str, v: f64| {
            if self.response.is_angle() {
                check_angle(source, at, v)
            } else if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(field(source, at, format!("is {v} kPa; a cohesion is ≥ 0")))
            }
        };
        if let Some(a) = m.angle_deg {
            check("measured.angle_deg", a)?;
        }
        for (i, a) in m.repeats_deg.iter().enumerate() {
            check(&format!("measured.repeats_deg[{i}]"), *a)?;
        }
        if !m.placeholder && m.repeats_deg.len() < 2 {
            return Err(field(
                source,
                "measured.repeats_deg",
                format!(
                    "has {} value(s); give the individual repeats of the measurement (the funnel \
                     method takes 5), so its noise enters the interval of the result — or mark a \
                     stand-in value with `placeholder: true`",
                    m.repeats_deg.len()
                ),
            ));
        }
        if self.factors.is_empty() {
            return Err(field(source, "factors", "must list at least one factor"));
        }
        if self.factors.len() > 1 && !self.accept_unidentifiable {
            return Err(field(
                source,
                "factors",
                format!(
                    "lists {} factors ({}) for one response ({}): one measured response fixes one \
                     factor, the rest stay free (a surface of solutions). Calibrate one factor and \
                     hold the others in `fixed`, or set `accept_unidentifiable: true` to take the \
                     solution nearest the design centre as the study did",
                    self.factors.len(),
                    self.factors
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                    self.response.as_str()
                ),
            ));
        }
        for (i, f) in self.factors.iter().enumerate() {
            let at = format!("factors[{i}]");
            if !(f.low.is_finite() && f.high.is_finite() && f.low < f.high) {
                return Err(field(
                    source,
                    format!("{at} ({})", f.name),
                    format!(
                        "has low = {}, high = {}; low must be below high and both finite",
                        f.low, f.high
                    ),
                ));
            }
            if self.factors[..i].iter().any(|o| o.name == f.name) {
                return Err(field(source, format!("{at}.name"), "repeats a factor"));
            }
            if self.fixed.contains_key(&f.name) {
                return Err(field(
                    source,
                    format!("fixed.{}", f.name),
                    "is also a factor; a parameter is either varied or fixed",
                ));
            }
        }
        for (name, v) in &self.fixed {
            if !v.is_finite() {
                return Err(field(source, format!("fixed.{name}"), "must be finite"));
            }
        }
        if let Some(prior) = &self.prior {
            for f in &self.factors {
                match prior.get(&f.name) {
                    Some(v) if v.is_finite() => {}
                    _ => {
                        return Err(field(
                            source,
                            format!("prior.{}", f.name),
                            "is missing or not finite; a prior gives a value for every factor",
                        ));
                    }
                }
            }
            if let Some(extra) = prior
                .keys()
                .find(|k| !self.factors.iter().any(|f| &f.name == *k))
            {
                return Err(field(source, format!("prior.{extra}"), "is not a factor"));
            }
        }
        if let Some(r) = self.particle_radius_mm
            && !(r.is_finite() && r > 0.0)
        {
            return Err(field(
                source,
                "particle_radius_mm",
                format!("is {r}; must be > 0"),
            ));
        }
        if self.particle_radius_mm.is_some()
            && (self.fixed.contains_key(&SoilParameter::ParticleRadius)
                || self
                    .factors
                    .iter()
                    .any(|f| f.name == SoilParameter::ParticleRadius))
        {
            return Err(field(
                source,
                "particle_radius_mm",
                "is given twice (also in `fixed` or `factors`)",
            ));
        }
        if self.seeds_per_run == 0 {
            return Err(field(source, "seeds_per_run", "must be at least 1"));
        }
        if self.verification_seeds == 0 {
            return Err(field(source, "verification_seeds", "must be at least 1"));
        }
        if let Some(a) = self.drop_insignificant_alpha
            && !(a > 0.0 && a < 1.0)
        {
            return Err(field(
                source,
                "drop_insignificant_alpha",
                format!("is {a}; must lie in (0, 1)"),
            ));
        }
        let k = self.factors.len();
        let bad_k = |allowed: &str| {
            field(
                source,
                "design.type",
                format!(
                    "{} takes {allowed} factors; the file lists {k}",
                    self.design.name()
                ),
            )
        };
        match &self.design {
            DesignSpec::PlackettBurman if k > 11 => return Err(bad_k("1 to 11")),
            DesignSpec::SteepestAscent {
                max_steps,
                coded_step,
            } => {
                if k > 11 {
                    return Err(bad_k("1 to 11"));
                }
                if *max_steps == 0 {
                    return Err(field(source, "design.max_steps", "must be at least 1"));
                }
                if !(coded_step.is_finite() && *coded_step > 0.0) {
                    return Err(field(source, "design.coded_step", "must be > 0"));
                }
            }
            DesignSpec::BoxBehnken { .. } if !(3..=5).contains(&k) => {
                return Err(bad_k("3 to 5"));
            }
            DesignSpec::CentralComposite { alpha, .. } => {
                if !(2..=8).contains(&k) {
                    return Err(bad_k("2 to 8"));
                }
                if let AlphaSpec::Value(a) = alpha
                    && !(a.is_finite() && *a > 0.0)
                {
                    return Err(field(source, "design.alpha", "must be > 0"));
                }
            }
            DesignSpec::Levels { levels } => {
                if k != 1 {
                    return Err(bad_k("exactly 1"));
                }
                if *levels < 3 {
                    return Err(field(
                        source,
                        "design.levels",
                        format!("is {levels}; a quadratic in one factor needs at least 3 levels"),
                    ));
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The factors in the design module's form.
    pub fn design_factors(&self) -> Vec<Factor> {
        self.factors
            .iter()
            .map(|f| Factor {
                name: f.name.to_string(),
                low: f.low,
                high: f.high,
            })
            .collect()
    }
}

/// A calibration file resolved against its soil model: what the pipeline runs.
#[derive(Debug, Clone)]
pub struct CalibrationSetup {
    /// The file's contents.
    pub spec: CalibrationSpec,
    /// Where it came from (for errors and reports).
    pub source: String,
    /// The soil model with the fixed parameters and the radius override applied.
    pub model: SoilModel,
    /// Index of the calibrated layer in `model`.
    pub layer: usize,
}

impl CalibrationSetup {
    /// Reads a calibration file and its soil model (a relative `soil_model` path is taken from the
    /// calibration file's folder).
    pub fn load(path: &Path) -> Result<Self> {
        let source = path.display().to_string();
        let text = crate::io::builtin::read_text(path)?;
        let spec = CalibrationSpec::from_json(&text, &source)?;
        let model = SoilModel::load_named_in(path, &spec.soil_model)?;
        Self::new(spec, model, &source)
    }

    /// Resolves `spec` against `model`: finds the layer, applies the fixed parameters and the radius
    /// override, and checks that every factor's range gives a valid model at both ends.
    pub fn new(spec: CalibrationSpec, mut model: SoilModel, source: &str) -> Result<Self> {
        spec.validate(source)?;
        let layer = model
            .layers
            .iter()
            .position(|l| l.name == spec.layer)
            .ok_or_else(|| {
                let known: Vec<&str> = model.layers.iter().map(|l| l.name.as_str()).collect();
                field(
                    source,
                    "layer",
                    format!(
                        "names unknown layer {:?}; the soil model has {}",
                        spec.layer,
                        known.join(", ")
                    ),
                )
            })?;
        for (name, v) in &spec.fixed {
            model.set_parameter(layer, *name, *v);
        }
        if let Some(r) = spec.particle_radius_mm {
            model.set_parameter(layer, SoilParameter::ParticleRadius, r);
        }
        model
            .validate(source)
            .map_err(|e| field(source, "fixed", format!("gives an invalid soil model: {e}")))?;
        for (i, f) in spec.factors.iter().enumerate() {
            for (end, v) in [("low", f.low), ("high", f.high)] {
                let mut m = model.clone();
                m.set_parameter(layer, f.name, v);
                m.validate(source).map_err(|e| {
                    field(
                        source,
                        format!("factors[{i}] ({}).{end}", f.name),
                        format!("= {v} gives an invalid soil model: {e}"),
                    )
                })?;
            }
        }
        Ok(CalibrationSetup {
            spec,
            source: source.into(),
            model,
            layer,
        })
    }

    /// The measured angle to calibrate to, degrees.
    pub fn target_deg(&self) -> f64 {
        self.spec.measured.target_deg()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table1() -> SoilModel {
        SoilModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/table1.json"))
            .unwrap()
    }

    const GOOD: &str = r#"{
        "soil_model": "table1.json", "layer": "plough_pan",
        "measured": { "repeats_deg": [34.0, 36.0, 35.0] },
        "factors": [ { "name": "soil_soil.rolling_friction", "low": 0.05, "high": 0.2 } ],
        "design": { "type": "levels" }
    }"#;

    #[test]
    fn defaults_and_mean_of_repeats() {
        let s = CalibrationSpec::from_json(GOOD, "x.json").unwrap();
        assert!((s.measured.target_deg() - 35.0).abs() < 1e-12);
        assert_eq!(s.design, DesignSpec::Levels { levels: 5 });
        assert_eq!((s.seeds_per_run, s.verification_seeds, s.seed), (1, 3, 1));
        let setup = CalibrationSetup::new(s, table1(), "x.json").unwrap();
        assert_eq!(setup.layer, 1);
    }

    #[test]
    fn central_composite_alpha_forms() {
        let t = GOOD.replace(
            r#"{ "type": "levels" }"#,
            r#"{ "type": "central_composite", "alpha": 1.5 }"#,
        );
        let t = t.replace(
            r#"[ { "name": "soil_soil.rolling_friction", "low": 0.05, "high": 0.2 } ]"#,
            r#"[ { "name": "soil_soil.rolling_friction", "low": 0.05, "high": 0.2 },
                 { "name": "soil_soil.static_friction", "low": 0.3, "high": 0.7 } ],
               "accept_unidentifiable": true"#,
        );
        let s = CalibrationSpec::from_json(&t, "x.json").unwrap();
        assert_eq!(
            s.design,
            DesignSpec::CentralComposite {
                alpha: AlphaSpec::Value(1.5),
                center_points: 5
            }
        );
        let t2 = t.replace("1.5", r#""rotatable""#);
        let s2 = CalibrationSpec::from_json(&t2, "x.json").unwrap();
        assert!(matches!(
            s2.design,
            DesignSpec::CentralComposite {
                alpha: AlphaSpec::Named(AlphaName::Rotatable),
                ..
            }
        ));
    }

    #[test]
    fn factor_end_that_breaks_the_model_names_the_field() {
        let t = GOOD.replace("0.05, \"high\": 0.2", "-0.5, \"high\": 0.2");
        let s = CalibrationSpec::from_json(&t, "x.json").unwrap();
        let e = CalibrationSetup::new(s, table1(), "x.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.json") && e.contains("factors[0]") && e.contains("low"),
            "{e}"
        );
    }
}
