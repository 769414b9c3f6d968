//! The soil-bin definition (`calibration/soil_bin.json`): bin size, layers, particle size,
//! time step and output intervals per preset. Millimetres in the file, metres in code.

use super::symmetry::SymmetryWall;
use crate::dem::contact::rolling::RollingModel;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One preset as written in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BinPreset {
    /// What the preset is for and why it is sized as it is.
    pub note: String,
    /// Soil model file, relative to the project root (the bin file's parent's parent).
    pub soil_model: String,
    /// Bin length along travel, mm.
    pub length_mm: f64,
    /// Bin width, mm.
    pub width_mm: f64,
    /// Bin depth, mm.
    pub depth_mm: f64,
    /// Bottom depth of each soil layer below the surface, mm (the last is the bin depth).
    pub layer_bottoms_mm: Vec<f64>,
    /// Nominal particle radius, mm (overrides the soil model's).
    pub particle_radius_mm: f64,
    /// Solid fraction of the random cloud each layer is generated in above the bed (its
    /// particles rain down from it); low enough for random placement (≤ 0.35).
    pub generation_solid_fraction: f64,
    /// Speed of the piston that compacts each settled layer to its target bulk density, mm/s.
    pub compaction_speed_mm_s: f64,
    /// Time step as a fraction of the Rayleigh step.
    pub time_step_fraction: f64,
    /// Force-record interval, s.
    pub save_interval_s: f64,
    /// VTK output interval, s.
    pub vtk_interval_s: f64,
    /// Gap between the tool's front and the bin's entry wall at the start, mm.
    pub tool_start_clearance_mm: f64,
    /// The run ends when the tool's front is this close to the far wall, mm.
    pub far_wall_margin_mm: f64,
    /// Longest tool pass, s.
    pub max_duration_s: f64,
    /// Longest bed settling, s.
    pub settle_max_s: f64,
    /// Marker columns in the plough layer every this many mm in x and y.
    pub marker_spacing_mm: f64,
    /// Interval of resumable checkpoints during a tool pass, s.
    pub checkpoint_interval_s: f64,
}

/// The bin file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BinFile {
    /// What the file is.
    pub description: String,
    /// Presets by name.
    pub presets: BTreeMap<String, PresetEntry>,
}

/// A preset as the file writes it: the bed's values and, apart from them, how a tool pass
/// runs on the bed and how a comparison replicates it (kept out of [`BinPreset`], which every
/// saved bed carries: a pass setting must not invalidate a bed). [`BinSpec::load`] sorts the
/// entry into [`BedSpec`], [`PassSettings`] and [`ComparisonPlan`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PresetEntry {
    /// The bed's values (unknown fields refused there).
    #[serde(flatten)]
    pub preset: BinPreset,
    /// Time step of a tool pass as a fraction of the Rayleigh step, when it differs from the
    /// bed's `time_step_fraction` (the bed is prepared with that); absent: the bed's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pass_time_step_fraction: Option<f64>,
    /// How rolling friction is applied in the bed and its passes: `own_spin` (the explicit
    /// torque) when absent, `own_spin_implicit` as dry friction, which holds a grain at any
    /// step (`docs/physics.md#rolling-friction`). A bed value ([`BedSpec::rolling_model`]),
    /// written beside [`BinPreset`]'s so that presets without it keep their values.
    #[serde(default, skip_serializing_if = "RollingModel::is_default")]
    pub rolling_model: RollingModel,
    /// Rolling model of a tool pass when it differs from the bed's `rolling_model` (a pass
    /// on a bed prepared with the other); absent: the bed's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pass_rolling_model: Option<RollingModel>,
    /// The beds (their seeds) a comparison pulls every design through, as replicates;
    /// absent: one bed, seed 1 (or the command line's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bed_seeds: Option<Vec<u64>>,
    /// A pass ends once it is steady (`docs/convergence.md`) and its draft's standard error is
    /// small enough, or at the travel limit; absent: it runs to the travel limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until_steady: Option<UntilSteady>,
    /// Passes run on half the bin against a symmetry wall on the plane of travel, with half
    /// the tool (`soil_bin::symmetry`); forces reported for the whole tool. Absent: false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub symmetry_plane: bool,
    /// How the symmetry wall holds the grains (absent: frictionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetry_wall: Option<SymmetryWall>,
    /// On a symmetry plane, the half bed cut to a slab this wide (mm) beside the plane, with a
    /// second wall like the symmetry wall on its far face: plane strain for a blade spanning
    /// the slab (`docs/validation.md#2-d-blade`). Absent: the whole half.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slab_width_mm: Option<f64>,
    /// Soil–steel surface energy of a tool pass, J/m², for every layer; absent: the soil
    /// model's. It acts on every steel surface during the pass (the tool and the bin's walls);
    /// the bed was prepared with the soil model's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pass_soil_steel_surface_energy_j_m2: Option<f64>,
    /// The bed is another preset's bed repeated in plan (a study-size bin without the hours of
    /// raining and pressing a bed that large); absent: the bed is prepared layer by layer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tiled_from: Option<TiledFrom>,
}

/// A bed made of `nx` × `ny` copies of another preset's bed (`docs/physics.md#soil-bin`): the
/// copies are laid side by side in plan, the walls between them removed, and the whole settled
/// briefly. The preset's plan must be the source's times the counts, its depth, layers and
/// particle size the source's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiledFrom {
    /// The bin file of the source preset, relative to the project root; absent: this file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bin: Option<String>,
    /// The source preset.
    pub preset: String,
    /// Copies along travel.
    pub nx: u32,
    /// Copies across.
    pub ny: u32,
    /// Shift of the copies across, as a fraction of one copy's width (0 to 1; absent: 0). With
    /// two copies and 0.5 one whole copy lies on the plane of travel and the seams at a quarter
    /// of the bin's width either side, off the tool's path; the copies at the side walls are
    /// cut there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_y_fraction: Option<f64>,
}

/// When a pass may end before its travel limit (`docs/convergence.md`): once a window ending
/// at the tool passes the steady rule and the draft's standard error over it is at most
/// `se_fraction` of its mean.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UntilSteady {
    /// Largest standard error of the steady draft, as a fraction of it (*default* 0.02).
    #[serde(default = "UntilSteady::default_se_fraction")]
    pub se_fraction: f64,
}

impl UntilSteady {
    fn default_se_fraction() -> f64 {
        0.02
    }

    /// Checks that the fraction lies in (0, 0.5].
    pub fn validate(&self, source: &str) -> Result<()> {
        if !(self.se_fraction.is_finite() && self.se_fraction > 0.0 && self.se_fraction <= 0.5) {
            return Err(Error::field(
                source,
                "until_steady.se_fraction",
                format!(
                    "is {}; must lie in (0, 0.5] (0.02: a standard error of 2 % of the draft)",
                    self.se_fraction
                ),
            ));
        }
        Ok(())
    }
}

impl Default for UntilSteady {
    fn default() -> Self {
        Self {
            se_fraction: Self::default_se_fraction(),
        }
    }
}

/// A resolved [`TiledFrom`], stored with the bed it made: what the copies were made of, how
/// many and how shifted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tiling {
    /// The source preset's bed.
    pub source: Box<BedSpec>,
    /// Copies along travel.
    pub nx: u32,
    /// Copies across.
    pub ny: u32,
    /// Shift of the copies across, a fraction of a copy's width ([`TiledFrom`]).
    pub offset_y_fraction: f64,
}

impl Tiling {
    /// Whether `self` and `other` tile the same bed the same way.
    pub fn same_bed(&self, other: &Tiling) -> bool {
        self.source.same_bed(&other.source)
            && (self.nx, self.ny, self.offset_y_fraction)
                == (other.nx, other.ny, other.offset_y_fraction)
    }
}

// By hand: serde's `flatten` would switch off `BinPreset`'s refusal of unknown fields.
impl<'de> Deserialize<'de> for PresetEntry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error as _;
        let mut map = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
        // A pass setting, taken out before the bed's values are read.
        fn take<T: serde::de::DeserializeOwned, E: serde::de::Error>(
            map: &mut serde_json::Map<String, serde_json::Value>,
            key: &str,
        ) -> std::result::Result<Option<T>, E> {
            map.remove(key)
                .map(serde_json::from_value)
                .transpose()
                .map_err(|e| E::custom(format!("{key}: {e}")))
        }
        // Settings of mechanisms this build does not have: say so, not "unknown field".
        for gone in ["sleep", "active_window"] {
            if map.contains_key(gone) {
                return Err(D::Error::custom(format!(
                    "`{gone}`: this build has no sleeping particles or frozen far field; remove the field"
                )));
            }
        }
        let pass_time_step_fraction = take(&mut map, "pass_time_step_fraction")?;
        let pass_rolling_model = take(&mut map, "pass_rolling_model")?;
        let rolling_model = take(&mut map, "rolling_model")?.unwrap_or_default();
        let bed_seeds = take(&mut map, "bed_seeds")?;
        let until_steady = take(&mut map, "until_steady")?;
        let symmetry_plane = take(&mut map, "symmetry_plane")?.unwrap_or(false);
        let symmetry_wall = take(&mut map, "symmetry_wall")?;
        let slab_width_mm = take(&mut map, "slab_width_mm")?;
        let pass_soil_steel_surface_energy_j_m2 =
            take(&mut map, "pass_soil_steel_surface_energy_j_m2")?;
        let tiled_from = take(&mut map, "tiled_from")?;
        let preset =
            serde_json::from_value(serde_json::Value::Object(map)).map_err(D::Error::custom)?;
        Ok(Self {
            preset,
            pass_time_step_fraction,
            rolling_model,
            pass_rolling_model,
            bed_seeds,
            until_steady,
            symmetry_plane,
            symmetry_wall,
            slab_width_mm,
            pass_soil_steel_surface_energy_j_m2,
            tiled_from,
        })
    }
}

/// What a bed is and how it was made: stored with the bed, so that a bed file says what it
/// is and a bed is reused only for the values that made it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BedSpec {
    /// The preset the bed was made for (a bed loaded for another preset of the same values is
    /// labelled with the asking preset's name).
    pub name: String,
    /// The file values.
    pub preset: BinPreset,
    /// Soil model path.
    pub soil_model_path: PathBuf,
    /// The bed's rolling model (its simulation holds it too: [`super::bed::Bed::load`] takes
    /// it from there, for beds saved before the spec stored it).
    pub rolling_model: RollingModel,
    /// How the bed repeats another preset's; `None`: prepared layer by layer.
    pub tiling: Option<Tiling>,
}

// By hand: bed files of checkpoint format 5 and older stored only the first three fields
// (a positional format: a reader must know which fields the file has).
impl<'de> Deserialize<'de> for BedSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Format5 {
            name: String,
            preset: BinPreset,
            soil_model_path: PathBuf,
        }
        #[derive(Deserialize)]
        struct Format6 {
            name: String,
            preset: BinPreset,
            soil_model_path: PathBuf,
            rolling_model: RollingModel,
            tiling: Option<Tiling>,
        }
        if crate::dem::checkpoint::reading_version() <= 5 {
            let f = Format5::deserialize(d)?;
            return Ok(BedSpec {
                name: f.name,
                preset: f.preset,
                soil_model_path: f.soil_model_path,
                rolling_model: RollingModel::default(),
                tiling: None,
            });
        }
        let f = Format6::deserialize(d)?;
        Ok(BedSpec {
            name: f.name,
            preset: f.preset,
            soil_model_path: f.soil_model_path,
            rolling_model: f.rolling_model,
            tiling: f.tiling,
        })
    }
}

/// How a tool is pulled through a bed: none of it changes the bed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PassSettings {
    /// The pass's own time-step fraction, when it differs from the bed's.
    pub time_step_fraction: Option<f64>,
    /// The pass's own rolling model, when it differs from the bed's.
    pub rolling_model: Option<RollingModel>,
    /// When the pass may end before its travel limit.
    pub until_steady: Option<UntilSteady>,
    /// Half the bin against a symmetry wall of this kind on the plane of travel; absent: the
    /// whole bin.
    pub symmetry: Option<SymmetryWall>,
    /// On a symmetry plane, the half cut to a slab this wide beside the plane, m, its far face
    /// held by a second wall like the symmetry wall; absent: the whole half.
    pub slab_width: Option<f64>,
    /// The pass's own soil–steel surface energy, J/m², every layer; absent: the bed's.
    pub soil_steel_surface_energy: Option<f64>,
}

/// How a comparison uses the preset's beds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ComparisonPlan {
    /// The replicate beds' seeds; absent: one bed, seed 1 (or the command line's).
    pub bed_seeds: Option<Vec<u64>>,
}

/// A preset resolved: its bed, its passes and its comparison plan, each a type of its own.
#[derive(Debug, Clone)]
pub struct BinSpec {
    /// The bed (what a bed file stores).
    pub bed: BedSpec,
    /// How passes run on it.
    pub pass: PassSettings,
    /// How a comparison replicates it.
    pub plan: ComparisonPlan,
}

impl BinPreset {
    /// Whether a bed made with `self` is the bed `other` would make: every value but the
    /// descriptive note.
    pub fn same_bed(&self, other: &BinPreset) -> bool {
        BinPreset {
            note: String::new(),
            ..self.clone()
        } == BinPreset {
            note: String::new(),
            ..other.clone()
        }
    }
}

impl BinSpec {
    /// Loads preset `name` from `path` and validates it.
    pub fn load(path: &Path, name: &str) -> Result<Self> {
        let text = crate::io::builtin::read_text(path)?;
        let file: BinFile = serde_json::from_str(&text).map_err(|e| Error::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        let entry = file
            .presets
            .get(name)
            .cloned()
            .ok_or_else(|| Error::Input {
                file: path.display().to_string(),
                message: format!(
                    "no preset {name:?}; presets: {}",
                    file.presets.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            })?;
        let root = path
            .parent()
            .and_then(|p| p.parent())
            .unwrap_or(Path::new("."));
        let PresetEntry {
            preset,
            pass_time_step_fraction,
            rolling_model,
            pass_rolling_model,
            bed_seeds,
            until_steady,
            symmetry_plane,
            symmetry_wall,
            slab_width_mm,
            pass_soil_steel_surface_energy_j_m2,
            tiled_from,
        } = entry;
        if let Some(s) = slab_width_mm {
            let half = 0.5 * preset.width_mm;
            if !(symmetry_plane && s.is_finite() && s > 0.0 && s < half) {
                return Err(Error::field(
                    path.display().to_string(),
                    format!("presets.{name}.slab_width_mm"),
                    format!(
                        "is {s}; a slab is cut from the half bin beside a symmetry plane: set symmetry_plane to true and give a width in (0, {half}) mm"
                    ),
                ));
            }
        }
        if let Some(seeds) = &bed_seeds {
            let mut sorted = seeds.clone();
            sorted.sort_unstable();
            sorted.dedup();
            if seeds.is_empty() || sorted.len() != seeds.len() {
                return Err(Error::field(
                    path.display().to_string(),
                    format!("presets.{name}.bed_seeds"),
                    format!("is {seeds:?}; give one or more distinct seeds"),
                ));
            }
        }
        if let Some(u) = &until_steady {
            u.validate(&path.display().to_string())?;
        }
        if let Some(f) = pass_time_step_fraction
            && !(f.is_finite() && f > 0.0 && f <= 0.4)
        {
            return Err(Error::field(
                path.display().to_string(),
                "pass_time_step_fraction",
                format!("is {f}; must lie in (0, 0.4] of the Rayleigh step"),
            ));
        }
        if let Some(g) = pass_soil_steel_surface_energy_j_m2
            && !(g.is_finite() && g >= 0.0)
        {
            return Err(Error::field(
                path.display().to_string(),
                format!("presets.{name}.pass_soil_steel_surface_energy_j_m2"),
                format!("is {g}; give a surface energy of 0 J/m² or more"),
            ));
        }
        let mut bed = BedSpec {
            name: name.into(),
            soil_model_path: root.join(&preset.soil_model),
            preset,
            rolling_model,
            tiling: None,
        };
        bed.validate(&path.display().to_string())?;
        if let Some(t) = tiled_from {
            bed.tiling = Some(bed.resolve_tiling(path, root, &t)?);
        }
        Ok(BinSpec {
            bed,
            pass: PassSettings {
                time_step_fraction: pass_time_step_fraction,
                rolling_model: pass_rolling_model,
                until_steady,
                symmetry: symmetry_plane.then(|| symmetry_wall.unwrap_or_default()),
                slab_width: slab_width_mm.map(|s| s * 1e-3),
                soil_steel_surface_energy: pass_soil_steel_surface_energy_j_m2,
            },
            plan: ComparisonPlan { bed_seeds },
        })
    }

    /// The preset's name.
    pub fn name(&self) -> &str {
        &self.bed.name
    }

    /// The same preset with another soil model (a calibrated material file): the preset's name
    /// becomes `<preset>+<file stem>`, so its bed and results are kept apart from the preset's own.
    pub fn with_soil_model(mut self, path: &Path) -> Result<Self> {
        // Loading it here makes a missing or malformed file an error now, not after a bed.
        crate::soil::SoilModel::load(path)?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "soil".into());
        let bed = &mut self.bed;
        bed.name = format!("{}+{stem}", bed.name);
        bed.preset.soil_model = path.display().to_string();
        bed.soil_model_path = path.to_path_buf();
        Ok(self)
    }
}

impl BedSpec {
    /// Whether a bed made with `self` is the bed `other` would make: every value but the
    /// preset's name and note, and the soil file's path (its contents are compared where a
    /// bed is reused: a copy of the file elsewhere makes the same bed).
    pub fn same_bed(&self, other: &BedSpec) -> bool {
        self.preset.same_bed(&other.preset)
            && self.rolling_model == other.rolling_model
            && match (&self.tiling, &other.tiling) {
                (None, None) => true,
                (Some(a), Some(b)) => a.same_bed(b),
                _ => false,
            }
    }

    /// Loads the source preset of a tiled bed and checks that the copies make this bin.
    fn resolve_tiling(&self, path: &Path, root: &Path, t: &TiledFrom) -> Result<Tiling> {
        let file = path.display().to_string();
        let field = |f: &str| format!("presets.{}.tiled_from.{f}", self.name);
        let bin = t.bin.as_ref().map_or(path.to_path_buf(), |b| root.join(b));
        if t.nx == 0 || t.ny == 0 || t.nx * t.ny < 2 {
            return Err(Error::field(
                &file,
                field("nx"),
                format!(
                    "nx = {}, ny = {}: give at least one copy each way and two in all",
                    t.nx, t.ny
                ),
            ));
        }
        if bin == path && t.preset == self.name {
            return Err(Error::field(
                &file,
                field("preset"),
                "names the preset itself",
            ));
        }
        let source = BinSpec::load(&bin, &t.preset)?.bed;
        if source.tiling.is_some() {
            return Err(Error::field(
                &file,
                field("preset"),
                format!("{} is tiled itself; tile a prepared bed", t.preset),
            ));
        }
        let (p, s) = (&self.preset, &source.preset);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(1.0);
        let mismatch = [
            ("length_mm", p.length_mm, s.length_mm * f64::from(t.nx)),
            ("width_mm", p.width_mm, s.width_mm * f64::from(t.ny)),
            ("depth_mm", p.depth_mm, s.depth_mm),
            (
                "particle_radius_mm",
                p.particle_radius_mm,
                s.particle_radius_mm,
            ),
            (
                "time_step_fraction",
                p.time_step_fraction,
                s.time_step_fraction,
            ),
        ]
        .into_iter()
        .find(|&(_, a, b)| !close(a, b));
        if let Some((name, a, b)) = mismatch {
            return Err(Error::field(
                &file,
                format!("presets.{}.{name}", self.name),
                format!("is {a}; {} copies of {} make {b}", t.nx * t.ny, t.preset),
            ));
        }
        if p.layer_bottoms_mm != s.layer_bottoms_mm
            || self.soil_model_path != source.soil_model_path
            || self.rolling_model != source.rolling_model
        {
            return Err(Error::field(
                &file,
                format!("presets.{}", self.name),
                format!(
                    "its layers, soil model and rolling model must be those of {}, the preset it tiles",
                    t.preset
                ),
            ));
        }
        let offset = t.offset_y_fraction.unwrap_or(0.0);
        if !(0.0..1.0).contains(&offset) {
            return Err(Error::field(
                file,
                "tiled_from.offset_y_fraction",
                format!("is {offset}; must lie in [0, 1) of a copy's width"),
            ));
        }
        Ok(Tiling {
            source: Box::new(source),
            nx: t.nx,
            ny: t.ny,
            offset_y_fraction: offset,
        })
    }

    fn validate(&self, file: &str) -> Result<()> {
        let p = &self.preset;
        let f = |field: &str| format!("presets.{}.{field}", self.name);
        for (field, v) in [
            ("length_mm", p.length_mm),
            ("width_mm", p.width_mm),
            ("depth_mm", p.depth_mm),
            ("particle_radius_mm", p.particle_radius_mm),
            ("save_interval_s", p.save_interval_s),
            ("vtk_interval_s", p.vtk_interval_s),
            ("max_duration_s", p.max_duration_s),
            ("settle_max_s", p.settle_max_s),
            ("compaction_speed_mm_s", p.compaction_speed_mm_s),
            ("marker_spacing_mm", p.marker_spacing_mm),
            ("checkpoint_interval_s", p.checkpoint_interval_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::field(
                    file,
                    f(field),
                    format!("must be > 0, got {v}"),
                ));
            }
        }
        if !(p.generation_solid_fraction > 0.0 && p.generation_solid_fraction <= 0.35) {
            return Err(Error::field(
                file,
                f("generation_solid_fraction"),
                format!(
                    "must lie in (0, 0.35] (random placement jams near 0.38), got {}",
                    p.generation_solid_fraction
                ),
            ));
        }
        if p.layer_bottoms_mm.is_empty()
            || p.layer_bottoms_mm.windows(2).any(|w| w[1] <= w[0])
            || p.layer_bottoms_mm[0] <= 0.0
        {
            return Err(Error::field(
                file,
                f("layer_bottoms_mm"),
                "must be increasing depths > 0",
            ));
        }
        if (p.layer_bottoms_mm.last().copied().unwrap_or(0.0) - p.depth_mm).abs() > 1e-9 {
            return Err(Error::field(
                file,
                f("layer_bottoms_mm"),
                "the last layer must end at depth_mm",
            ));
        }
        if 10.0 * p.particle_radius_mm > p.width_mm.min(p.depth_mm) {
            return Err(Error::field(
                file,
                f("particle_radius_mm"),
                "the bin must be at least 5 particle diameters wide and deep",
            ));
        }
        Ok(())
    }

    /// Bin length, m.
    pub fn length(&self) -> f64 {
        self.preset.length_mm * 1e-3
    }
    /// Bin width, m.
    pub fn width(&self) -> f64 {
        self.preset.width_mm * 1e-3
    }
    /// Bin depth, m.
    pub fn depth(&self) -> f64 {
        self.preset.depth_mm * 1e-3
    }
    /// Particle radius, m.
    pub fn radius(&self) -> f64 {
        self.preset.particle_radius_mm * 1e-3
    }
    /// Layer bands as (top, bottom) depths below the surface, m.
    pub fn layer_bands(&self) -> Vec<(f64, f64)> {
        let mut top = 0.0;
        self.preset
            .layer_bottoms_mm
            .iter()
            .map(|&b| {
                let band = (top, b * 1e-3);
                top = b * 1e-3;
                band
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file_with(extra: &str) -> String {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/soil_bin.json"),
        )
        .unwrap();
        text.replacen("\"tiny\": {", &format!("\"tiny\": {{ {extra}"), 1)
    }

    fn load(text: &str) -> Result<BinSpec> {
        // One folder per call: the tests run in parallel.
        static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("subsoil-spec-{}-{n}", std::process::id()));
        std::fs::create_dir_all(dir.join("calibration")).unwrap();
        let path = dir.join("calibration/soil_bin.json");
        std::fs::write(&path, text).unwrap();
        BinSpec::load(&path, "tiny")
    }

    #[test]
    fn every_shipped_bin_preset_loads_and_validates() {
        // The bin files are data that only long runs read: a slip in one must fail here.
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        for file in [
            "calibration/soil_bin.json",
            "calibration/soil_bin_sensitivity.json",
            "calibration/soil_bin_convergence.json",
            "calibration/soil_bin_validation.json",
        ] {
            let text = std::fs::read_to_string(root.join(file)).unwrap();
            let parsed: BinFile = serde_json::from_str(&text).unwrap();
            assert!(parsed.presets.len() >= 2, "{file}");
            for name in parsed.presets.keys() {
                let spec = BinSpec::load(&root.join(file), name)
                    .unwrap_or_else(|e| panic!("{file} preset {name}: {e}"));
                assert_eq!(spec.name(), name);
                assert!(spec.bed.soil_model_path.exists(), "{file} preset {name}");
                if name.ends_with("-adhesive-steel") {
                    assert!(spec.pass.soil_steel_surface_energy.is_some_and(|g| g > 0.0));
                }
            }
        }
    }

    #[test]
    fn a_misspelt_field_and_a_removed_mechanism_are_refused_by_name() {
        let typo = load(&file_with(r#""lenght_mm": 5.0,"#)).unwrap_err();
        assert!(typo.to_string().contains("lenght_mm"), "{typo}");
        for gone in ["sleep", "active_window"] {
            let e = load(&file_with(&format!(r#""{gone}": {{}},"#)))
                .unwrap_err()
                .to_string();
            assert!(e.contains(gone) && e.contains("remove the field"), "{e}");
        }
    }

    #[test]
    fn the_rolling_models_sit_beside_the_bed_values() {
        let plain = load(&file_with("")).unwrap();
        assert_eq!(plain.bed.rolling_model, RollingModel::OwnSpin);
        assert_eq!(plain.pass.rolling_model, None);
        let dry = load(&file_with(
            r#""rolling_model": "own_spin_implicit", "pass_rolling_model": "own_spin","#,
        ))
        .unwrap();
        assert_eq!(dry.bed.rolling_model, RollingModel::OwnSpinImplicit);
        assert_eq!(dry.pass.rolling_model, Some(RollingModel::OwnSpin));
        // The stored preset values (and so a bed file's format) do not change; the bed's
        // simulation carries its model, which `prepared_bed` compares.
        assert_eq!(dry.bed.preset, plain.bed.preset);
        let bad = load(&file_with(r#""rolling_model": "sticky","#)).unwrap_err();
        assert!(bad.to_string().contains("rolling_model"), "{bad}");
    }

    #[test]
    fn replicate_bed_seeds_are_a_comparison_setting_checked_on_load() {
        let plain = load(&file_with("")).unwrap();
        assert_eq!(plain.plan.bed_seeds, None);
        let two = load(&file_with(r#""bed_seeds": [1, 2],"#)).unwrap();
        assert_eq!(two.plan.bed_seeds, Some(vec![1, 2]));
        assert_eq!(two.bed.preset, plain.bed.preset);
        for bad in [r#""bed_seeds": [],"#, r#""bed_seeds": [3, 3],"#] {
            let e = load(&file_with(bad)).unwrap_err();
            assert!(e.to_string().contains("bed_seeds"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_pass_time_step_is_a_pass_setting_checked_on_load() {
        let plain = load(&file_with("")).unwrap();
        let finer = load(&file_with(r#""pass_time_step_fraction": 0.05,"#)).unwrap();
        assert_eq!(finer.pass.time_step_fraction, Some(0.05));
        assert_eq!(finer.bed.preset, plain.bed.preset);
        let e = load(&file_with(r#""pass_time_step_fraction": 0.9,"#))
            .unwrap_err()
            .to_string();
        assert!(e.contains("pass_time_step_fraction"), "{e}");
        // A bed made under another note is the same bed.
        let mut renamed = plain.bed.preset.clone();
        renamed.note = "another note".into();
        assert!(renamed.same_bed(&plain.bed.preset));
        renamed.length_mm += 1.0;
        assert!(!renamed.same_bed(&plain.bed.preset));
    }

    #[test]
    fn a_bed_spec_reads_back_with_its_tiling_and_from_files_before_it_was_stored() {
        use crate::dem::checkpoint;
        let dir = std::env::temp_dir().join(format!("subsoil-bedspec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let two = r#"{ "preset": "half", "nx": 2, "ny": 1, "offset_y_fraction": 0.25 }"#;
        let mut tiled = load(&tiled_file(200.0, two)).unwrap().bed;
        tiled.rolling_model = RollingModel::OwnSpinImplicit;
        let path = dir.join("now.state");
        checkpoint::save_state(&tiled, &path).unwrap();
        let back: BedSpec = checkpoint::load_state(&path).unwrap();
        assert_eq!(back, tiled);
        assert!(back.same_bed(&tiled));
        // Format 5 stored the name, the values and the soil path only.
        #[derive(Serialize)]
        struct Format5<'a> {
            name: &'a str,
            preset: &'a BinPreset,
            soil_model_path: &'a Path,
        }
        let old = dir.join("v5.state");
        let written = Format5 {
            name: &tiled.name,
            preset: &tiled.preset,
            soil_model_path: &tiled.soil_model_path,
        };
        checkpoint::save_state_as(&written, &old, 5).unwrap();
        let read: BedSpec = checkpoint::load_state(&old).unwrap();
        assert_eq!((read.preset, read.tiling), (tiled.preset, None));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The bin file with `tiny` tiled from `half`, tiny's values at `length_mm` (the tiling
    /// `tiled` written into tiny).
    fn tiled_file(length_mm: f64, tiled: &str) -> String {
        let text = file_with("");
        let file: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut half = file["presets"]["tiny"].clone();
        half["length_mm"] = serde_json::json!(length_mm);
        text.replacen(
            "\"tiny\": {",
            &format!("\"half\": {half}, \"tiny\": {{ \"tiled_from\": {tiled},"),
            1,
        )
    }

    #[test]
    fn a_tiled_bed_names_a_source_whose_copies_make_the_bin() {
        let two = r#"{ "preset": "half", "nx": 2, "ny": 1 }"#;
        let spec = load(&tiled_file(200.0, two)).unwrap();
        let t = spec.bed.tiling.as_ref().expect("tiled");
        assert_eq!((t.source.name.as_str(), t.nx, t.ny), ("half", 2, 1));
        assert_eq!(t.source.preset.length_mm, 200.0);
        // The same values untiled are another bed: the tiling is stored with the bed.
        let untiled = load(&file_with("")).unwrap();
        assert_eq!(spec.bed.preset, untiled.bed.preset);
        assert!(!spec.bed.same_bed(&untiled.bed));
        assert!(spec.bed.same_bed(&spec.bed.clone()));
        let mut shifted = spec.bed.clone();
        shifted.tiling.as_mut().unwrap().offset_y_fraction = 0.5;
        assert!(!shifted.same_bed(&spec.bed));
        for (length, tiled, says) in [
            (250.0, two, "length_mm"),
            (200.0, r#"{ "preset": "half", "nx": 1, "ny": 1 }"#, "nx"),
            (200.0, r#"{ "preset": "tiny", "nx": 2, "ny": 1 }"#, "itself"),
            (200.0, r#"{ "preset": "none", "nx": 2, "ny": 1 }"#, "none"),
            (200.0, r#"{ "preset": "half", "nx": 2 }"#, "ny"),
        ] {
            let e = load(&tiled_file(length, tiled)).unwrap_err().to_string();
            assert!(e.contains(says), "{tiled}: {e}");
        }
    }
}
