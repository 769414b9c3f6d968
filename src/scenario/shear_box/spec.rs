//! The shear-box settings file (`calibration/shear_box.json`): lengths in particle diameters so
//! one file serves every radius, speeds in mm/s, stresses in kPa.

use crate::dem::contact::rolling::RollingModel;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The direct-shear test's settings as written in `calibration/shear_box.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShearBoxSpec {
    /// What this setup is.
    pub description: String,
    /// Free notes (defaults, provenance, choices).
    #[serde(default)]
    pub notes: Vec<String>,
    /// Inner length and width of the box (both halves), in nominal particle diameters.
    pub plan_diameters: f64,
    /// Height of the sample as filled (both halves), in nominal particle diameters; the
    /// particle count is this volume at the layer's bulk density.
    pub height_diameters: f64,
    /// Vertical gap between the lower box and the upper frame, in nominal diameters (< 1,
    /// so no particle fits through).
    pub gap_diameters: f64,
    /// Static friction between the soil and the box (walls, floor, lid); 0 = smooth walls, the
    /// usual DEM choice: rough walls carry part of the lid load and the frame's push into the
    /// sample's height. Rolling friction with the box is 0.
    pub wall_friction: f64,
    /// Solid fraction of the random cloud the sample rains from.
    pub generation_solid_fraction: f64,
    /// Longest settling time after the rain, s.
    pub settle_max_s: f64,
    /// Normal stresses the lid holds, kPa (one shear test each, at least two).
    pub normal_stresses_kpa: Vec<f64>,
    /// Time constant the lid servo aims at, s (see the module notes).
    pub servo_time_constant_s: f64,
    /// Fastest lid speed, mm/s (also the approach speed before the lid first carries load).
    pub servo_max_speed_mm_s: f64,
    /// Consolidation lasts at least this long, s.
    pub consolidation_min_s: f64,
    /// ... and at most this long (a warning if the lid has not reached its stress by then), s.
    pub consolidation_max_s: f64,
    /// Consolidated when the lid stress is within this many per cent of its target.
    pub consolidation_tolerance_percent: f64,
    /// Speed of the upper frame, mm/s.
    pub shear_speed_mm_s: f64,
    /// Shear displacement at the end of the test, in nominal diameters.
    pub max_shear_displacement_diameters: f64,
    /// One curve point per this much displacement (forces averaged over it), in diameters.
    pub record_interval_diameters: f64,
    /// Peak: the largest centred moving average over this many curve points.
    pub peak_smoothing_points: usize,
    /// Residual: the mean over this last fraction of the displacement.
    pub residual_window_fraction: f64,
    /// Time step as a fraction of the Rayleigh step of the smallest particle.
    pub time_step_fraction: f64,
    /// Rolling model between particles (`own_spin`, the explicit torque and the default, or
    /// `own_spin_implicit`, the same torque as dry friction: `docs/physics.md#rolling-friction`).
    /// Left out of the file (and of the run cache's key) when it is the default.
    #[serde(default, skip_serializing_if = "RollingModel::is_default")]
    pub rolling_model: RollingModel,
}

impl ShearBoxSpec {
    /// Reads and validates a shear-box file.
    pub fn load(path: &Path) -> Result<Self> {
        let spec: ShearBoxSpec = crate::io::json::read_json(path)?;
        spec.validate(&path.display().to_string())?;
        Ok(spec)
    }

    /// Checks every field's range; errors name the source and the field and say what to do.
    pub fn validate(&self, source: &str) -> Result<()> {
        let positive = [
            ("plan_diameters", self.plan_diameters),
            ("height_diameters", self.height_diameters),
            ("settle_max_s", self.settle_max_s),
            ("servo_time_constant_s", self.servo_time_constant_s),
            ("servo_max_speed_mm_s", self.servo_max_speed_mm_s),
            ("consolidation_max_s", self.consolidation_max_s),
            (
                "consolidation_tolerance_percent",
                self.consolidation_tolerance_percent,
            ),
            ("shear_speed_mm_s", self.shear_speed_mm_s),
            (
                "max_shear_displacement_diameters",
                self.max_shear_displacement_diameters,
            ),
            ("record_interval_diameters", self.record_interval_diameters),
            ("time_step_fraction", self.time_step_fraction),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::field(
                    source,
                    field,
                    format!("is {v}; it must be a positive number"),
                ));
            }
        }
        if self.plan_diameters < 4.0 || self.height_diameters < 4.0 {
            return Err(Error::field(
                source,
                if self.plan_diameters < 4.0 {
                    "plan_diameters"
                } else {
                    "height_diameters"
                },
                "must be at least 4 particle diameters: a smaller box holds no shear band",
            ));
        }
        if !(0.0..1.0).contains(&self.gap_diameters) {
            return Err(Error::field(
                source,
                "gap_diameters",
                format!(
                    "is {}; it must lie in [0, 1) diameters (a wider gap lets particles out; 0.5 is usual)",
                    self.gap_diameters
                ),
            ));
        }
        if !(self.generation_solid_fraction > 0.0 && self.generation_solid_fraction <= 0.3) {
            return Err(Error::field(
                source,
                "generation_solid_fraction",
                format!(
                    "is {}; it must lie in (0, 0.3] (random placement jams above about 0.38)",
                    self.generation_solid_fraction
                ),
            ));
        }
        if !(self.wall_friction.is_finite() && (0.0..=1.0).contains(&self.wall_friction)) {
            return Err(Error::field(
                source,
                "wall_friction",
                format!(
                    "is {}; it must lie in [0, 1] (0 for smooth walls)",
                    self.wall_friction
                ),
            ));
        }
        if self.normal_stresses_kpa.is_empty() {
            return Err(Error::field(
                source,
                "normal_stresses_kpa",
                "is empty; list 3–4 normal stresses in kPa, e.g. [1, 4, 7, 10]",
            ));
        }
        if let Some(s) = self
            .normal_stresses_kpa
            .iter()
            .find(|s| !(s.is_finite() && **s > 0.0))
        {
            return Err(Error::field(
                source,
                "normal_stresses_kpa",
                format!("holds {s}; every normal stress must be a positive number of kPa"),
            ));
        }
        let mut distinct = self.normal_stresses_kpa.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        if distinct.len() < 2 {
            return Err(Error::field(
                source,
                "normal_stresses_kpa",
                format!(
                    "holds {} distinct value(s); a c–φ line needs at least two (3–4 for error bars)",
                    distinct.len()
                ),
            ));
        }
        if self.max_shear_displacement_diameters > 0.5 * self.plan_diameters {
            return Err(Error::field(
                source,
                "max_shear_displacement_diameters",
                format!(
                    "is {}; it must not exceed half of plan_diameters ({}): the halves would barely overlap",
                    self.max_shear_displacement_diameters, self.plan_diameters
                ),
            ));
        }
        let points = self.max_shear_displacement_diameters / self.record_interval_diameters;
        if points < 10.0 {
            return Err(Error::field(
                source,
                "record_interval_diameters",
                format!(
                    "gives only {points:.0} curve points over the displacement; make it at most a tenth of max_shear_displacement_diameters"
                ),
            ));
        }
        if self.peak_smoothing_points == 0 || self.peak_smoothing_points as f64 > 0.5 * points {
            return Err(Error::field(
                source,
                "peak_smoothing_points",
                format!(
                    "is {}; it must lie in [1, half the curve points ({:.0})]",
                    self.peak_smoothing_points,
                    0.5 * points
                ),
            ));
        }
        if !(self.residual_window_fraction > 0.0 && self.residual_window_fraction <= 0.5) {
            return Err(Error::field(
                source,
                "residual_window_fraction",
                format!(
                    "is {}; it must lie in (0, 0.5]",
                    self.residual_window_fraction
                ),
            ));
        }
        if !(self.consolidation_min_s >= 0.0 && self.consolidation_min_s < self.consolidation_max_s)
        {
            return Err(Error::field(
                source,
                "consolidation_min_s",
                format!(
                    "is {}; it must lie in [0, consolidation_max_s = {})",
                    self.consolidation_min_s, self.consolidation_max_s
                ),
            ));
        }
        Ok(())
    }
}
