//! Settings of a heap test as written in `calibration/funnel.json` or `calibration/cylinder.json`.
//! Lengths are in particle diameters (`*_diameters`), so one file serves every particle radius.

use super::geometry::{FunnelGeometry, TubeGeometry};
use super::silhouette::ReposeConfig;
use crate::dem::contact::rolling::RollingModel;
use crate::error::{Error, Result};
use crate::scenario::packing::mean_sphere_volume;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::Path;

/// Which virtual test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TestKind {
    /// Metered pour through a conical funnel onto a plate (the study's method).
    Funnel,
    /// A tube on the plate filled by a metered pour, then lifted.
    Cylinder,
}

impl TestKind {
    /// The name as written in files.
    pub fn as_str(self) -> &'static str {
        match self {
            TestKind::Funnel => "funnel",
            TestKind::Cylinder => "cylinder",
        }
    }
}

/// How the particles enter a funnel test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FillMode {
    /// Generated over time in the feed zone above the rim (the study's way and the default).
    #[default]
    Metered,
    /// All placed at `t = 0` on a jittered lattice filling the funnel (and a feed tube on its rim
    /// as tall as they need), released with the orifice open: the funnel test as it was before the
    /// metered pour, kept for the cross-code check (`docs/lammps.md`). Funnel only.
    AtOnce,
}

impl FillMode {
    /// Whether this is the default (then it is left out of files and of the run cache's key).
    pub fn is_metered(&self) -> bool {
        *self == FillMode::Metered
    }
}

/// The funnel (`docs/repose.md`), in particle diameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FunnelShape {
    /// Orifice diameter.
    pub orifice_diameters: f64,
    /// Inner diameter of the cone's top rim.
    pub top_diameters: f64,
    /// Cone half-angle from the vertical, degrees.
    pub cone_half_angle_deg: f64,
    /// Height of the orifice above the plate.
    pub orifice_height_diameters: f64,
}

/// The lifted cylinder (`docs/repose.md`), in particle diameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderShape {
    /// Inner diameter of the tube.
    pub inner_diameters: f64,
    /// Height of the tube.
    pub height_diameters: f64,
    /// Height the tube is filled to (sets the particle count when `particles` is absent).
    pub fill_height_diameters: f64,
    /// Lift speed, mm/s.
    pub lift_speed_mm_s: f64,
    /// The lift ends when the tube's bottom is this far above the top of the material.
    pub lift_clearance_diameters: f64,
}

/// The metered feed (see `scenario::feed`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedSettings {
    /// Particles generated per second.
    pub rate_per_s: f64,
    /// Height of the feed zone, particle diameters.
    pub zone_height_diameters: f64,
    /// Downward speed the particles are generated with, m/s.
    pub inlet_speed_m_s: f64,
}

/// A heap test's settings (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeapTestSpec {
    /// What this setup is.
    pub description: String,
    /// Free notes (defaults, provenance, measurements behind the defaults).
    #[serde(default)]
    pub notes: Vec<String>,
    /// Which test.
    pub test: TestKind,
    /// The funnel (for `test: funnel`).
    #[serde(default)]
    pub funnel: Option<FunnelShape>,
    /// The tube (for `test: cylinder`).
    #[serde(default)]
    pub cylinder: Option<CylinderShape>,
    /// Plate diameter; particles beyond its edge are removed (they fall off).
    pub plate_diameters: f64,
    /// The metered feed.
    pub feed: FeedSettings,
    /// Particle count; absent: from the heap sizing (funnel) or the fill height (cylinder).
    #[serde(default)]
    pub particles: Option<usize>,
    /// Sizing (funnel): a cone this many diameters high...
    pub heap_height_diameters: f64,
    /// ...with this flank angle, degrees...
    pub sizing_angle_deg: f64,
    /// ...and this solid fraction (also the cylinder's fill).
    pub sizing_packing_fraction: f64,
    /// Facets around the funnel or tube.
    pub mesh_segments: usize,
    /// Largest facet row along the wall, particle diameters.
    pub mesh_row_diameters: f64,
    /// Time step as a fraction of the Rayleigh step.
    pub time_step_fraction: f64,
    /// Simulated-time limit, s.
    pub time_limit_s: f64,
    /// Rest is not tested until this long after the feed (or the lift) ended, s.
    pub min_rest_time_s: f64,
    /// Interval between rest checks, feed calls and progress reports, s.
    pub check_interval_s: f64,
    /// At rest below this kinetic energy per particle, as a fraction of `m g d` of a nominal
    /// particle (so the criterion means the same at every radius).
    pub rest_kinetic_energy_ratio: f64,
    /// Angle extraction and outcome classes.
    #[serde(default)]
    pub repose: ReposeConfig,
    /// Write a `.vtp` of the heap and the boundaries.
    pub save_vtk: bool,
    /// Write the silhouette PNG.
    pub save_plot: bool,
    /// Rolling model between particles (`own_spin`, EDEM's standard and the default, or
    /// `relative`, for cross-code checks: `docs/lammps.md`). Left out of the file (and of the
    /// run cache's key) when it is the default.
    #[serde(default, skip_serializing_if = "RollingModel::is_default")]
    pub rolling_model: RollingModel,
    /// How the particles enter (funnel only): `metered` (the default, left out of files and keys)
    /// or `at_once`.
    #[serde(default, skip_serializing_if = "FillMode::is_metered")]
    pub fill: FillMode,
}

impl HeapTestSpec {
    /// Reads and validates a heap test file.
    pub fn load(path: &Path) -> Result<Self> {
        let spec: HeapTestSpec = crate::io::json::read_json(path)?;
        spec.validate(&path.display().to_string())?;
        Ok(spec)
    }

    /// The funnel section (errors when the file is not a funnel test).
    pub fn funnel_shape(&self, source: &str) -> Result<&FunnelShape> {
        self.funnel.as_ref().ok_or_else(|| {
            Error::field(
                source,
                "funnel",
                "is missing; a `test: funnel` file needs a `funnel` section",
            )
        })
    }

    /// The cylinder section (errors when the file is not a cylinder test).
    pub fn cylinder_shape(&self, source: &str) -> Result<&CylinderShape> {
        self.cylinder.as_ref().ok_or_else(|| {
            Error::field(
                source,
                "cylinder",
                "is missing; a `test: cylinder` file needs a `cylinder` section",
            )
        })
    }

    /// Checks every field's range; errors name the source and the field.
    pub fn validate(&self, source: &str) -> Result<()> {
        let bad = |field: &str, message: String| Err(Error::field(source, field, message));
        let mut positive = vec![
            ("plate_diameters", self.plate_diameters),
            ("feed.rate_per_s", self.feed.rate_per_s),
            (
                "feed.zone_height_diameters",
                self.feed.zone_height_diameters,
            ),
            ("heap_height_diameters", self.heap_height_diameters),
            ("mesh_row_diameters", self.mesh_row_diameters),
            ("time_step_fraction", self.time_step_fraction),
            ("time_limit_s", self.time_limit_s),
            ("check_interval_s", self.check_interval_s),
            ("rest_kinetic_energy_ratio", self.rest_kinetic_energy_ratio),
        ];
        if self.fill == FillMode::AtOnce && self.test != TestKind::Funnel {
            return bad(
                "fill",
                "is \"at_once\", which only the funnel test has; leave it out for the cylinder \
                 (its tube is filled by a metered pour)"
                    .into(),
            );
        }
        match self.test {
            TestKind::Funnel => {
                let f = self.funnel_shape(source)?;
                positive.extend([
                    ("funnel.top_diameters", f.top_diameters),
                    (
                        "funnel.orifice_height_diameters",
                        f.orifice_height_diameters,
                    ),
                ]);
                if !(f.orifice_diameters.is_finite() && f.orifice_diameters >= 3.0) {
                    return bad(
                        "funnel.orifice_diameters",
                        format!(
                            "is {}; an orifice under 3 particle diameters cannot pass particles \
                             (arches form over it) — use 6 or more",
                            f.orifice_diameters
                        ),
                    );
                }
                if f.top_diameters <= f.orifice_diameters {
                    return bad(
                        "funnel.top_diameters",
                        format!(
                            "is {}; must exceed orifice_diameters ({})",
                            f.top_diameters, f.orifice_diameters
                        ),
                    );
                }
                if self.plate_diameters <= f.top_diameters {
                    return bad(
                        "plate_diameters",
                        format!(
                            "is {}; must exceed the funnel's top_diameters ({}) so the heap has room",
                            self.plate_diameters, f.top_diameters
                        ),
                    );
                }
                if !(f.cone_half_angle_deg > 0.0 && f.cone_half_angle_deg < 90.0) {
                    return bad(
                        "funnel.cone_half_angle_deg",
                        format!("is {}°; must lie in (0°, 90°)", f.cone_half_angle_deg),
                    );
                }
            }
            TestKind::Cylinder => {
                let c = self.cylinder_shape(source)?;
                positive.extend([
                    ("cylinder.inner_diameters", c.inner_diameters),
                    ("cylinder.height_diameters", c.height_diameters),
                    ("cylinder.fill_height_diameters", c.fill_height_diameters),
                    ("cylinder.lift_speed_mm_s", c.lift_speed_mm_s),
                    (
                        "cylinder.lift_clearance_diameters",
                        c.lift_clearance_diameters,
                    ),
                ]);
                if c.inner_diameters < 4.0 {
                    return bad(
                        "cylinder.inner_diameters",
                        format!(
                            "is {}; use at least 4 particle diameters",
                            c.inner_diameters
                        ),
                    );
                }
                if self.plate_diameters <= c.inner_diameters {
                    return bad(
                        "plate_diameters",
                        format!(
                            "is {}; must exceed the tube's inner_diameters ({})",
                            self.plate_diameters, c.inner_diameters
                        ),
                    );
                }
            }
        }
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("is {v}; must be a positive number"));
            }
        }
        if !(self.feed.inlet_speed_m_s.is_finite() && self.feed.inlet_speed_m_s >= 0.0) {
            return bad(
                "feed.inlet_speed_m_s",
                format!("is {}; must be ≥ 0 m/s", self.feed.inlet_speed_m_s),
            );
        }
        if !(self.sizing_angle_deg > 0.0 && self.sizing_angle_deg < 90.0) {
            return bad(
                "sizing_angle_deg",
                format!("is {}°; must lie in (0°, 90°)", self.sizing_angle_deg),
            );
        }
        if !(self.sizing_packing_fraction > 0.0 && self.sizing_packing_fraction <= 0.74) {
            return bad(
                "sizing_packing_fraction",
                format!("is {}; must lie in (0, 0.74]", self.sizing_packing_fraction),
            );
        }
        if self.particles == Some(0) {
            return bad(
                "particles",
                "is 0; give a positive count, or leave it out to size it".into(),
            );
        }
        if self.mesh_segments < 16 {
            return bad(
                "mesh_segments",
                format!("is {}; need at least 16 facets around", self.mesh_segments),
            );
        }
        if !(self.min_rest_time_s.is_finite() && self.min_rest_time_s >= 0.0) {
            return bad(
                "min_rest_time_s",
                format!("is {}; must be ≥ 0 s", self.min_rest_time_s),
            );
        }
        self.repose.validate()
    }

    /// The particle count for nominal radius `radius` (m) and radius spread `spread`.
    pub fn particle_count(&self, radius: f64, spread: f64) -> usize {
        if let Some(n) = self.particles {
            return n;
        }
        let d = 2.0 * radius;
        let volume = match (self.test, &self.cylinder) {
            (TestKind::Cylinder, Some(c)) => {
                PI * (0.5 * c.inner_diameters * d).powi(2) * c.fill_height_diameters * d
            }
            _ => {
                let h = self.heap_height_diameters * d;
                let r = h / self.sizing_angle_deg.to_radians().tan();
                PI * r * r * h / 3.0
            }
        };
        (self.sizing_packing_fraction * volume / mean_sphere_volume(radius, spread)).ceil() as usize
    }

    /// The funnel in SI units for particles of diameter `d` (m).
    pub fn funnel_geometry(&self, f: &FunnelShape, d: f64) -> FunnelGeometry {
        FunnelGeometry {
            top_radius: 0.5 * f.top_diameters * d,
            orifice_radius: 0.5 * f.orifice_diameters * d,
            half_angle: f.cone_half_angle_deg.to_radians(),
            orifice_height: f.orifice_height_diameters * d,
            plate_radius: 0.5 * self.plate_diameters * d,
            tube_height: 0.0,
        }
    }

    /// The tube in SI units for particles of diameter `d` (m).
    pub fn tube_geometry(&self, c: &CylinderShape, d: f64) -> TubeGeometry {
        TubeGeometry {
            radius: 0.5 * c.inner_diameters * d,
            height: c.height_diameters * d,
            plate_radius: 0.5 * self.plate_diameters * d,
        }
    }
}
