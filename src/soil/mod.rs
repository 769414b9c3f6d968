//! The layered soil model (Table 1, `docs/physics.md#soil-model`) as data: soil layers, the tool
//! steel, and the rule for pairs between layers. Turns into a DEM `MaterialSet`; scenarios use it,
//! the DEM core does not know it. Beside it, the soil as continuum mechanics sees it: layer
//! strengths ([`strength`]) and the analytic soil–tool force model built on them ([`tool_force`]).

pub mod strength;
pub mod tool_force;

use crate::dem::material::{Material, MaterialSet, PairCoefficients};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Interaction coefficients as written in files (surface energy with its unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interaction {
    /// Coefficient of restitution.
    pub restitution: f64,
    /// Static (Coulomb) friction.
    pub static_friction: f64,
    /// Rolling friction.
    pub rolling_friction: f64,
    /// JKR surface energy, J/m².
    pub surface_energy_j_m2: f64,
}

impl Interaction {
    /// As DEM pair coefficients.
    pub fn coefficients(&self) -> PairCoefficients {
        PairCoefficients {
            restitution: self.restitution,
            static_friction: self.static_friction,
            rolling_friction: self.rolling_friction,
            surface_energy: self.surface_energy_j_m2,
        }
    }
}

/// One soil layer: its particles and their interactions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoilLayer {
    /// Layer name (`plough_layer`, `plough_pan`, `subsoil`).
    pub name: String,
    /// Nominal particle radius, mm.
    pub particle_radius_mm: f64,
    /// Particle (solid) density, kg/m³.
    pub particle_density_kg_m3: f64,
    /// Poisson's ratio.
    pub poisson_ratio: f64,
    /// Shear modulus, Pa.
    pub shear_modulus_pa: f64,
    /// Measured bulk density of the layer, kg/m³.
    pub bulk_density_kg_m3: f64,
    /// Particle count of the study's bin (informative).
    #[serde(default)]
    pub particles_in_bin: Option<u64>,
    /// Soil–soil interaction within the layer.
    pub soil_soil: Interaction,
    /// Soil–steel interaction.
    pub soil_steel: Interaction,
    /// How these values were obtained, when not from Table 1.
    #[serde(default)]
    pub provenance: Option<String>,
}

/// Tool steel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Steel {
    /// Name.
    pub name: String,
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Poisson's ratio.
    pub poisson_ratio: f64,
    /// Shear modulus, Pa.
    pub shear_modulus_pa: f64,
}

/// A layered soil model file (e.g. `calibration/table1.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoilModel {
    /// What this model is and where it comes from.
    pub description: String,
    /// Particle radii are uniform in nominal × (1 ± spread/100).
    pub radius_spread_percent: f64,
    /// Rule for pairs of different layers; only `"mean"` is defined.
    pub between_layers: String,
    /// Free notes (defaults, provenance).
    #[serde(default)]
    pub notes: Vec<String>,
    /// Layers, top down.
    pub layers: Vec<SoilLayer>,
    /// Tool material.
    pub steel: Steel,
}

/// A calibratable per-layer parameter; its serde name is the one calibration files use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum SoilParameter {
    /// Soil–soil coefficient of restitution.
    #[serde(rename = "soil_soil.restitution")]
    SoilSoilRestitution,
    /// Soil–soil static friction.
    #[serde(rename = "soil_soil.static_friction")]
    SoilSoilStaticFriction,
    /// Soil–soil rolling friction.
    #[serde(rename = "soil_soil.rolling_friction")]
    SoilSoilRollingFriction,
    /// Soil–soil surface energy, J/m².
    #[serde(rename = "soil_soil.surface_energy_j_m2")]
    SoilSoilSurfaceEnergy,
    /// Soil–steel coefficient of restitution.
    #[serde(rename = "soil_steel.restitution")]
    SoilSteelRestitution,
    /// Soil–steel static friction.
    #[serde(rename = "soil_steel.static_friction")]
    SoilSteelStaticFriction,
    /// Soil–steel rolling friction.
    #[serde(rename = "soil_steel.rolling_friction")]
    SoilSteelRollingFriction,
    /// Nominal particle radius, mm.
    #[serde(rename = "particle_radius_mm")]
    ParticleRadius,
}

impl SoilParameter {
    /// Every parameter, in the files' order.
    pub const ALL: [SoilParameter; 8] = [
        Self::SoilSoilRestitution,
        Self::SoilSoilStaticFriction,
        Self::SoilSoilRollingFriction,
        Self::SoilSoilSurfaceEnergy,
        Self::SoilSteelRestitution,
        Self::SoilSteelStaticFriction,
        Self::SoilSteelRollingFriction,
        Self::ParticleRadius,
    ];

    /// The name calibration files use.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::SoilSoilRestitution => "soil_soil.restitution",
            Self::SoilSoilStaticFriction => "soil_soil.static_friction",
            Self::SoilSoilRollingFriction => "soil_soil.rolling_friction",
            Self::SoilSoilSurfaceEnergy => "soil_soil.surface_energy_j_m2",
            Self::SoilSteelRestitution => "soil_steel.restitution",
            Self::SoilSteelStaticFriction => "soil_steel.static_friction",
            Self::SoilSteelRollingFriction => "soil_steel.rolling_friction",
            Self::ParticleRadius => "particle_radius_mm",
        }
    }

    /// Every name, comma-separated (for error messages).
    pub fn known() -> String {
        Self::ALL.map(Self::as_str).join(", ")
    }
}

impl std::fmt::Display for SoilParameter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for SoilParameter {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.as_str() == name)
            .ok_or_else(|| Error::Input {
                file: "parameter".into(),
                message: format!("unknown soil parameter {name:?}; known: {}", Self::known()),
            })
    }
}

impl SoilModel {
    /// Loads the soil model a settings file `file` names as `soil_model`: an absolute path as it
    /// is, a relative one from `file`'s folder.
    pub fn load_named_in(file: &Path, soil_model: &Path) -> Result<Self> {
        if soil_model.is_absolute() {
            Self::load(soil_model)
        } else {
            Self::load(&file.parent().unwrap_or(Path::new(".")).join(soil_model))
        }
    }

    /// Reads and validates a soil model file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::io::builtin::read_text(path)?;
        let model: SoilModel = serde_json::from_str(&text).map_err(|e| Error::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        model.validate(&path.display().to_string())?;
        Ok(model)
    }

    /// Writes the model as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
    }

    /// Checks every field's range; errors name the file and field.
    pub fn validate(&self, source: &str) -> Result<()> {
        if self.layers.is_empty() {
            return Err(Error::field(
                source,
                "layers",
                "must list at least one soil layer",
            ));
        }
        if self.between_layers != "mean" {
            return Err(Error::field(
                source,
                "between_layers",
                format!("must be \"mean\", got {:?}", self.between_layers),
            ));
        }
        if !(0.0..50.0).contains(&self.radius_spread_percent) {
            return Err(Error::field(
                source,
                "radius_spread_percent",
                "must lie in [0, 50)",
            ));
        }
        self.material_set_named(source).map(|_| ())?;
        for (k, l) in self.layers.iter().enumerate() {
            let f = |name: &str| format!("layers[{k}] ({}).{name}", l.name);
            if !(l.particle_radius_mm.is_finite() && l.particle_radius_mm > 0.0) {
                return Err(Error::field(
                    source,
                    f("particle_radius_mm"),
                    format!("must be > 0, got {}", l.particle_radius_mm),
                ));
            }
            if !(l.bulk_density_kg_m3 > 0.0 && l.bulk_density_kg_m3 < l.particle_density_kg_m3) {
                return Err(Error::field(
                    source,
                    f("bulk_density_kg_m3"),
                    format!(
                        "must lie in (0, particle density {}), got {}",
                        l.particle_density_kg_m3, l.bulk_density_kg_m3
                    ),
                ));
            }
            if self.layers[..k].iter().any(|o| o.name == l.name) {
                return Err(Error::field(source, f("name"), "is used by two layers"));
            }
        }
        Ok(())
    }

    /// Index of the layer called `name`, or an error listing the known layers.
    pub fn layer_index(&self, name: &str) -> Result<usize> {
        self.layers
            .iter()
            .position(|l| l.name == name)
            .ok_or_else(|| {
                let known: Vec<&str> = self.layers.iter().map(|l| l.name.as_str()).collect();
                Error::Input {
                    file: "soil model".into(),
                    message: format!("unknown layer {name:?}; known layers: {}", known.join(", ")),
                }
            })
    }

    /// DEM materials: the layers in order, then steel (index `layers.len()`).
    pub fn material_set(&self) -> Result<MaterialSet> {
        self.material_set_named("soil model")
    }

    fn material_set_named(&self, source: &str) -> Result<MaterialSet> {
        let mut mats: Vec<Material> = self
            .layers
            .iter()
            .map(|l| Material {
                name: l.name.clone(),
                density: l.particle_density_kg_m3,
                shear_modulus: l.shear_modulus_pa,
                poisson_ratio: l.poisson_ratio,
            })
            .collect();
        mats.push(Material {
            name: self.steel.name.clone(),
            density: self.steel.density_kg_m3,
            shear_modulus: self.steel.shear_modulus_pa,
            poisson_ratio: self.steel.poisson_ratio,
        });
        let n = self.layers.len();
        MaterialSet::new(mats, source, |i, j| {
            Ok(match (i < n, j < n) {
                (true, true) if i == j => self.layers[i].soil_soil.coefficients(),
                (true, true) => self.layers[i]
                    .soil_soil
                    .coefficients()
                    .mean(&self.layers[j].soil_soil.coefficients()),
                (true, false) => self.layers[i].soil_steel.coefficients(),
                (false, true) => self.layers[j].soil_steel.coefficients(),
                // Steel never touches steel in our scenarios; any valid value will do.
                (false, false) => PairCoefficients {
                    restitution: 0.5,
                    static_friction: 0.5,
                    rolling_friction: 0.0,
                    surface_energy: 0.0,
                },
            })
        })
    }

    /// Index of steel in [`SoilModel::material_set`].
    pub fn steel_index(&self) -> usize {
        self.layers.len()
    }

    /// Reads a calibratable parameter of layer `layer`.
    pub fn parameter(&self, layer: usize, p: SoilParameter) -> f64 {
        let l = &self.layers[layer];
        match p {
            SoilParameter::SoilSoilRestitution => l.soil_soil.restitution,
            SoilParameter::SoilSoilStaticFriction => l.soil_soil.static_friction,
            SoilParameter::SoilSoilRollingFriction => l.soil_soil.rolling_friction,
            SoilParameter::SoilSoilSurfaceEnergy => l.soil_soil.surface_energy_j_m2,
            SoilParameter::SoilSteelRestitution => l.soil_steel.restitution,
            SoilParameter::SoilSteelStaticFriction => l.soil_steel.static_friction,
            SoilParameter::SoilSteelRollingFriction => l.soil_steel.rolling_friction,
            SoilParameter::ParticleRadius => l.particle_radius_mm,
        }
    }

    /// Sets a calibratable parameter of layer `layer`.
    pub fn set_parameter(&mut self, layer: usize, p: SoilParameter, value: f64) {
        let l = &mut self.layers[layer];
        let slot = match p {
            SoilParameter::SoilSoilRestitution => &mut l.soil_soil.restitution,
            SoilParameter::SoilSoilStaticFriction => &mut l.soil_soil.static_friction,
            SoilParameter::SoilSoilRollingFriction => &mut l.soil_soil.rolling_friction,
            SoilParameter::SoilSoilSurfaceEnergy => &mut l.soil_soil.surface_energy_j_m2,
            SoilParameter::SoilSteelRestitution => &mut l.soil_steel.restitution,
            SoilParameter::SoilSteelStaticFriction => &mut l.soil_steel.static_friction,
            SoilParameter::SoilSteelRollingFriction => &mut l.soil_steel.rolling_friction,
            SoilParameter::ParticleRadius => &mut l.particle_radius_mm,
        };
        *slot = value;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table1() -> SoilModel {
        SoilModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/table1.json"))
            .unwrap()
    }

    #[test]
    fn table1_loads_with_three_layers_and_mean_rule() {
        let m = table1();
        assert_eq!(m.layers.len(), 3);
        let set = m.material_set().unwrap();
        assert_eq!(set.len(), 4);
        let between = set.coefficients(0, 1);
        assert!((between.surface_energy - 0.5 * (2.79 + 4.52)).abs() < 1e-12);
        assert!((between.rolling_friction - 0.09).abs() < 1e-12);
        assert_eq!(set.coefficients(2, 3).static_friction, 0.50);
        assert_eq!(set.coefficients(0, 3).surface_energy, 0.0);
    }

    #[test]
    fn invalid_values_name_the_field() {
        let mut m = table1();
        m.layers[1].poisson_ratio = 0.7;
        let e = m.validate("x.json").unwrap_err().to_string();
        assert!(e.contains("x.json") && e.contains("poisson_ratio"), "{e}");
        let mut m = table1();
        m.layers[0].soil_soil.static_friction = -0.1;
        assert!(
            m.validate("x.json")
                .unwrap_err()
                .to_string()
                .contains("static_friction")
        );
        assert!(
            table1()
                .layer_index("topsoil")
                .unwrap_err()
                .to_string()
                .contains("plough_layer")
        );
    }
}
