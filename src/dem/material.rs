//! Materials and per-pair interaction coefficients.
//!
//! The core knows only "material i" and "material j"; what they stand for (soil layers,
//! steel) is the caller's business. Pair coefficients are symmetric.

use crate::error::{Error, Result};

/// Bulk properties of one material (SI).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// Name used in messages and files.
    pub name: String,
    /// Particle (solid) density, kg/m³.
    pub density: f64,
    /// Shear modulus G, Pa.
    pub shear_modulus: f64,
    /// Poisson's ratio ν.
    pub poisson_ratio: f64,
}

impl Material {
    /// Young's modulus `E = 2G(1+ν)`, Pa.
    pub fn youngs_modulus(&self) -> f64 {
        2.0 * self.shear_modulus * (1.0 + self.poisson_ratio)
    }

    /// Checks physical ranges; `source` names the file for the message.
    pub fn validate(&self, source: &str) -> Result<()> {
        let f = |field: &str| format!("{}.{}", self.name, field);
        if !(self.density.is_finite() && self.density > 0.0) {
            return Err(Error::field(
                source,
                f("density"),
                format!("must be > 0 kg/m³, got {}", self.density),
            ));
        }
        if !(self.shear_modulus.is_finite() && self.shear_modulus > 0.0) {
            return Err(Error::field(
                source,
                f("shear_modulus"),
                format!("must be > 0 Pa, got {}", self.shear_modulus),
            ));
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return Err(Error::field(
                source,
                f("poisson_ratio"),
                format!("must lie in (-1, 0.5), got {}", self.poisson_ratio),
            ));
        }
        Ok(())
    }
}

/// Interaction coefficients of one material pair.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairCoefficients {
    /// Coefficient of restitution e, (0, 1].
    pub restitution: f64,
    /// Coulomb (static) friction μ_s ≥ 0.
    pub static_friction: f64,
    /// Rolling friction μ_r ≥ 0.
    pub rolling_friction: f64,
    /// JKR surface energy γ ≥ 0, J/m² (0 = Hertz–Mindlin).
    pub surface_energy: f64,
}

impl PairCoefficients {
    /// Checks ranges; `what` names the pair for the message.
    pub fn validate(&self, source: &str, what: &str) -> Result<()> {
        if !(self.restitution > 0.0 && self.restitution <= 1.0) {
            return Err(Error::field(
                source,
                format!("{what}.restitution"),
                format!("must lie in (0, 1], got {}", self.restitution),
            ));
        }
        for (name, v) in [
            ("static_friction", self.static_friction),
            ("rolling_friction", self.rolling_friction),
            ("surface_energy", self.surface_energy),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::field(
                    source,
                    format!("{what}.{name}"),
                    format!("must be >= 0, got {v}"),
                ));
            }
        }
        Ok(())
    }

    /// Mean of two pairs' coefficients (the default rule between two soil layers).
    pub fn mean(&self, other: &PairCoefficients) -> PairCoefficients {
        PairCoefficients {
            restitution: 0.5 * (self.restitution + other.restitution),
            static_friction: 0.5 * (self.static_friction + other.static_friction),
            rolling_friction: 0.5 * (self.rolling_friction + other.rolling_friction),
            surface_energy: 0.5 * (self.surface_energy + other.surface_energy),
        }
    }
}

/// Precomputed, radius-independent constants of a material pair, used in the force loop.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairConstants {
    /// Effective Young's modulus E*, Pa.
    pub e_star: f64,
    /// Effective shear modulus G*, Pa.
    pub g_star: f64,
    /// Damping factor `2 √(5/6) |β|`, with `β = ln e / √(ln² e + π²)`.
    pub damping: f64,
    /// Coulomb friction μ_s.
    pub static_friction: f64,
    /// Rolling friction μ_r.
    pub rolling_friction: f64,
    /// Surface energy γ, J/m².
    pub surface_energy: f64,
}

/// `β = ln e / √(ln² e + π²)` (negative for e < 1, zero for e = 1).
pub fn damping_ratio(restitution: f64) -> f64 {
    let l = restitution.ln();
    l / (l * l + std::f64::consts::PI.powi(2)).sqrt()
}

impl PairConstants {
    /// Constants for materials `a`, `b` with coefficients `c`
    /// (`docs/physics.md#pair-coefficients`).
    pub fn new(a: &Material, b: &Material, c: &PairCoefficients) -> Self {
        let (ea, eb) = (a.youngs_modulus(), b.youngs_modulus());
        let (na, nb) = (a.poisson_ratio, b.poisson_ratio);
        let e_star = 1.0 / ((1.0 - na * na) / ea + (1.0 - nb * nb) / eb);
        let g_star = 1.0 / ((2.0 - na) / a.shear_modulus + (2.0 - nb) / b.shear_modulus);
        PairConstants {
            e_star,
            g_star,
            damping: 2.0 * (5.0f64 / 6.0).sqrt() * damping_ratio(c.restitution).abs(),
            static_friction: c.static_friction,
            rolling_friction: c.rolling_friction,
            surface_energy: c.surface_energy,
        }
    }
}

/// All materials of a simulation and the symmetric table of their pair coefficients.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MaterialSet {
    materials: Vec<Material>,
    coefficients: Vec<PairCoefficients>,
    constants: Vec<PairConstants>,
}

impl MaterialSet {
    /// Builds the set; `pair(i, j)` gives the coefficients of every pair i ≤ j.
    pub fn new(
        materials: Vec<Material>,
        source: &str,
        mut pair: impl FnMut(usize, usize) -> Result<PairCoefficients>,
    ) -> Result<Self> {
        if materials.is_empty() {
            return Err(Error::Input {
                file: source.into(),
                message: "no materials defined".into(),
            });
        }
        if materials.len() > u16::MAX as usize {
            return Err(Error::Input {
                file: source.into(),
                message: "too many materials".into(),
            });
        }
        for m in &materials {
            m.validate(source)?;
        }
        let n = materials.len();
        let mut coefficients = vec![None; n * n];
        for i in 0..n {
            for j in i..n {
                let c = pair(i, j)?;
                c.validate(
                    source,
                    &format!("{}–{}", materials[i].name, materials[j].name),
                )?;
                coefficients[i * n + j] = Some(c);
                coefficients[j * n + i] = Some(c);
            }
        }
        let coefficients: Vec<PairCoefficients> = coefficients.into_iter().flatten().collect();
        let constants = (0..n * n)
            .map(|k| PairConstants::new(&materials[k / n], &materials[k % n], &coefficients[k]))
            .collect();
        Ok(MaterialSet {
            materials,
            coefficients,
            constants,
        })
    }

    /// Number of materials.
    pub fn len(&self) -> usize {
        self.materials.len()
    }

    /// True when there are no materials (never, after `new`).
    pub fn is_empty(&self) -> bool {
        self.materials.is_empty()
    }

    /// Material `i`.
    pub fn material(&self, i: usize) -> &Material {
        &self.materials[i]
    }

    /// All materials.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// Index of the material called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.materials.iter().position(|m| m.name == name)
    }

    /// Coefficients of pair (i, j).
    pub fn coefficients(&self, i: usize, j: usize) -> &PairCoefficients {
        &self.coefficients[i * self.materials.len() + j]
    }

    /// Precomputed constants of pair (i, j).
    #[inline]
    pub fn constants(&self, i: usize, j: usize) -> &PairConstants {
        &self.constants[i * self.materials.len() + j]
    }
}

/// Rayleigh time step `T_R = π R √(ρ/G) / (0.1631 ν + 0.8766)` (`docs/physics.md#time-step`).
pub fn rayleigh_time_step(radius: f64, m: &Material) -> f64 {
    std::f64::consts::PI * radius * (m.density / m.shear_modulus).sqrt()
        / (0.1631 * m.poisson_ratio + 0.8766)
}

/// A one-material set for the core's own tests: a soil grain (2500 kg/m³, G = 10 MPa,
/// ν = 0.3) with `coefficients` for every pair.
#[cfg(test)]
pub(crate) fn test_soil(coefficients: PairCoefficients) -> MaterialSet {
    let m = Material {
        name: "soil".into(),
        density: 2500.0,
        shear_modulus: 1e7,
        poisson_ratio: 0.3,
    };
    MaterialSet::new(vec![m], "test", |_, _| Ok(coefficients)).expect("a valid test material")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn soil() -> Material {
        Material {
            name: "plough_layer".into(),
            density: 2580.0,
            shear_modulus: 1e8,
            poisson_ratio: 0.3,
        }
    }

    #[test]
    fn rayleigh_step_of_table1_plough_layer_is_6_82e_5() {
        let t = rayleigh_time_step(0.004, &soil());
        assert!((t - 6.82e-5).abs() / 6.82e-5 < 0.02, "T_R = {t}");
        // The peer deck quotes 6.8965e-5 s for the same material.
        assert!((t - 6.8965e-5).abs() / 6.8965e-5 < 1e-4, "T_R = {t}");
    }

    #[test]
    fn effective_moduli_follow_spec_2_2() {
        let a = soil();
        let c = PairCoefficients {
            restitution: 0.5,
            static_friction: 0.5,
            rolling_friction: 0.0,
            surface_energy: 0.0,
        };
        let k = PairConstants::new(&a, &a, &c);
        let e = 2.6e8;
        assert!((k.e_star - e / (2.0 * (1.0 - 0.09))).abs() / k.e_star < 1e-12);
        assert!((k.g_star - 1e8 / (2.0 * 1.7)).abs() / k.g_star < 1e-12);
        assert!((damping_ratio(1.0)).abs() < 1e-15);
        assert!((damping_ratio(0.5) - (-0.2154)).abs() < 1e-4);
    }

    #[test]
    fn invalid_materials_name_the_field() {
        let mut m = soil();
        m.poisson_ratio = 0.5;
        let e = m.validate("table1.json").unwrap_err().to_string();
        assert!(
            e.contains("table1.json") && e.contains("poisson_ratio"),
            "{e}"
        );
        let c = PairCoefficients {
            restitution: 1.2,
            static_friction: 0.5,
            rolling_friction: 0.0,
            surface_energy: 0.0,
        };
        let e = c.validate("f.json", "a–b").unwrap_err().to_string();
        assert!(e.contains("restitution"), "{e}");
    }
}
