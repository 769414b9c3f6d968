//! A soil-strength file (e.g. `calibration/soil_strength_table1_4mm.json`): each layer's
//! Mohr–Coulomb c and φ with their standard errors, bulk density, depth and soil–steel
//! friction, in named units; its conversion to the SI profile of [`super::tool_force`]; and the
//! propagation of the c, φ errors through any model of that profile by a seeded Monte Carlo.

use super::tool_force::{Layer, LayeredSoil};
use crate::error::{Error, Result};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Friction angles must lie strictly inside this range, degrees.
pub const FRICTION_ANGLE_RANGE_DEG: (f64, f64) = (0.0, 60.0);

/// One layer of a strength file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrengthLayer {
    /// Layer name.
    pub name: String,
    /// Depth of the layer's bottom below the surface, mm.
    pub layer_bottom_mm: f64,
    /// Cohesion, kPa.
    pub cohesion_kpa: f64,
    /// Its standard error, kPa.
    pub cohesion_se_kpa: f64,
    /// Friction angle, degrees.
    pub friction_angle_deg: f64,
    /// Its standard error, degrees.
    pub friction_angle_se_deg: f64,
    /// Correlation of the estimates of c and tan φ (a Mohr–Coulomb line fitted over positive
    /// stresses has a negative one).
    #[serde(default)]
    pub cohesion_tan_friction_correlation: f64,
    /// Bulk density, kg/m³.
    pub bulk_density_kg_m3: f64,
    /// Soil–steel (Coulomb) friction coefficient.
    pub soil_steel_friction: f64,
    /// Bulk density of the sample the strength was measured on, kg/m³ (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_sample_bulk_density_kg_m3: Option<f64>,
}

/// A soil-strength file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoilStrength {
    /// What the file is.
    pub description: String,
    /// Where each value comes from.
    #[serde(default)]
    pub provenance: Vec<String>,
    /// Depth/width ratio beyond which a tine fails the soil laterally.
    pub critical_depth_width_ratio: f64,
    /// Soil–steel adhesion, kPa.
    #[serde(default)]
    pub soil_steel_adhesion_kpa: f64,
    /// Surcharge on the soil surface, kPa.
    #[serde(default)]
    pub surcharge_kpa: f64,
    /// Layers, top down.
    pub layers: Vec<StrengthLayer>,
}

/// Mean, spread and 95 % interval of one Monte Carlo output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Sample mean.
    pub mean: f64,
    /// Sample standard deviation.
    pub sd: f64,
    /// 2.5 % quantile.
    pub lo95: f64,
    /// 97.5 % quantile.
    pub hi95: f64,
}

impl SoilStrength {
    /// Reads and validates a strength file; errors name the file and field.
    pub fn load(path: &Path) -> Result<Self> {
        let s: SoilStrength = crate::io::json::read_json(path)?;
        s.validate(&path.display().to_string())?;
        Ok(s)
    }

    /// Checks every field's range.
    pub fn validate(&self, source: &str) -> Result<()> {
        let (lo, hi) = FRICTION_ANGLE_RANGE_DEG;
        if !(self.critical_depth_width_ratio.is_finite() && self.critical_depth_width_ratio > 0.0) {
            return Err(Error::field(
                source,
                "critical_depth_width_ratio",
                format!("must be > 0, got {}", self.critical_depth_width_ratio),
            ));
        }
        for (field, v) in [
            ("soil_steel_adhesion_kpa", self.soil_steel_adhesion_kpa),
            ("surcharge_kpa", self.surcharge_kpa),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::field(source, field, format!("must be ≥ 0, got {v}")));
            }
        }
        if self.layers.is_empty() {
            return Err(Error::field(
                source,
                "layers",
                "must list at least one layer",
            ));
        }
        let mut top = 0.0;
        for (k, l) in self.layers.iter().enumerate() {
            let f = |name: &str| format!("layers[{k}] ({}).{name}", l.name);
            let check = |name: &str, ok: bool, what: &str, v: f64| {
                if ok {
                    Ok(())
                } else {
                    Err(Error::field(source, f(name), format!("{what}, got {v}")))
                }
            };
            check(
                "layer_bottom_mm",
                l.layer_bottom_mm.is_finite() && l.layer_bottom_mm > top,
                &format!("must lie below the layer above ({top} mm)"),
                l.layer_bottom_mm,
            )?;
            top = l.layer_bottom_mm;
            check(
                "cohesion_kpa",
                l.cohesion_kpa.is_finite() && l.cohesion_kpa >= 0.0,
                "must be ≥ 0 (a Mohr–Coulomb cohesion cannot be negative)",
                l.cohesion_kpa,
            )?;
            check(
                "friction_angle_deg",
                l.friction_angle_deg > lo && l.friction_angle_deg < hi,
                &format!("must lie in ({lo}°, {hi}°)"),
                l.friction_angle_deg,
            )?;
            check(
                "cohesion_se_kpa",
                l.cohesion_se_kpa.is_finite() && l.cohesion_se_kpa >= 0.0,
                "must be ≥ 0",
                l.cohesion_se_kpa,
            )?;
            check(
                "friction_angle_se_deg",
                l.friction_angle_se_deg.is_finite() && l.friction_angle_se_deg >= 0.0,
                "must be ≥ 0",
                l.friction_angle_se_deg,
            )?;
            check(
                "cohesion_tan_friction_correlation",
                (-1.0..=1.0).contains(&l.cohesion_tan_friction_correlation),
                "must lie in [−1, 1]",
                l.cohesion_tan_friction_correlation,
            )?;
            check(
                "bulk_density_kg_m3",
                l.bulk_density_kg_m3.is_finite() && l.bulk_density_kg_m3 > 0.0,
                "must be > 0",
                l.bulk_density_kg_m3,
            )?;
            check(
                "soil_steel_friction",
                l.soil_steel_friction.is_finite() && l.soil_steel_friction >= 0.0,
                "must be ≥ 0",
                l.soil_steel_friction,
            )?;
            if self.layers[..k].iter().any(|o| o.name == l.name) {
                return Err(Error::field(source, f("name"), "is used by two layers"));
            }
        }
        Ok(())
    }

    /// The profile at the files' nominal values, SI units.
    pub fn nominal(&self) -> LayeredSoil {
        self.profile(|_, l| (l.cohesion_kpa * 1e3, l.friction_angle_deg.to_radians()))
    }

    fn profile(&self, strength: impl Fn(usize, &StrengthLayer) -> (f64, f64)) -> LayeredSoil {
        LayeredSoil {
            layers: self
                .layers
                .iter()
                .enumerate()
                .map(|(k, l)| {
                    let (c, phi) = strength(k, l);
                    Layer {
                        bottom_m: l.layer_bottom_mm * 1e-3,
                        cohesion_pa: c,
                        friction_angle_rad: phi,
                        bulk_density_kg_m3: l.bulk_density_kg_m3,
                        steel_friction: l.soil_steel_friction,
                    }
                })
                .collect(),
            adhesion_pa: self.soil_steel_adhesion_kpa * 1e3,
            surcharge_pa: self.surcharge_kpa * 1e3,
        }
    }

    /// The profile with every layer's c and φ shifted by `kc` and `kphi` standard errors.
    pub fn shifted(&self, kc: f64, kphi: f64) -> LayeredSoil {
        let (lo, hi) = FRICTION_ANGLE_RANGE_DEG;
        self.profile(|_, l| {
            (
                (l.cohesion_kpa + kc * l.cohesion_se_kpa).max(0.0) * 1e3,
                (l.friction_angle_deg + kphi * l.friction_angle_se_deg)
                    .clamp(lo + 1e-6, hi - 1e-6)
                    .to_radians(),
            )
        })
    }

    /// Propagates the c and φ errors through `model` by Monte Carlo: `samples` profiles, each
    /// layer's (c, tan φ) drawn from a bivariate normal with the file's standard errors
    /// (`se(tan φ) = se(φ) sec² φ`) and correlation, independent between layers, seeded with
    /// `seed`; draws with c < 0 or φ outside the allowed range are drawn again. `model` maps a
    /// profile to a fixed number of outputs; the result has one [`Spread`] per output.
    pub fn monte_carlo(
        &self,
        samples: usize,
        seed: u64,
        model: impl Fn(&LayeredSoil) -> Result<Vec<f64>>,
    ) -> Result<Vec<Spread>> {
        if samples < 2 {
            return Err(Error::field(
                "command line",
                "samples",
                format!("must be at least 2, got {samples}"),
            ));
        }
        let (lo, hi) = FRICTION_ANGLE_RANGE_DEG;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut outputs: Vec<Vec<f64>> = Vec::new();
        for _ in 0..samples {
            let mut draws = Vec::with_capacity(self.layers.len());
            for l in &self.layers {
                let phi0 = l.friction_angle_deg.to_radians();
                let se_tan = l.friction_angle_se_deg.to_radians() / phi0.cos().powi(2);
                let r = l.cohesion_tan_friction_correlation;
                let (c, phi) = loop {
                    let z1: f64 = StandardNormal.sample(&mut rng);
                    let z2: f64 = StandardNormal.sample(&mut rng);
                    let c = l.cohesion_kpa + l.cohesion_se_kpa * z1;
                    let t = phi0.tan() + se_tan * (r * z1 + (1.0 - r * r).sqrt() * z2);
                    let phi = t.atan().to_degrees();
                    if c >= 0.0 && phi > lo && phi < hi {
                        break (c, phi);
                    }
                };
                draws.push((c * 1e3, phi.to_radians()));
            }
            let profile = self.profile(|k, _| draws[k]);
            let out = model(&profile)?;
            if let Some(first) = outputs.first()
                && first.len() != out.len()
            {
                return Err(Error::Input {
                    file: "monte carlo".into(),
                    message: "the model returned a varying number of outputs".into(),
                });
            }
            outputs.push(out);
        }
        let n_out = outputs[0].len();
        Ok((0..n_out)
            .map(|j| {
                let mut v: Vec<f64> = outputs.iter().map(|o| o[j]).collect();
                v.sort_by(f64::total_cmp);
                let n = v.len() as f64;
                let mean = crate::stats::mean(&v);
                let var = crate::stats::sample_variance(&v, mean);
                let q = |p: f64| {
                    let x = p * (n - 1.0);
                    let (i, f) = (x.floor() as usize, x - x.floor());
                    v[i] + f * (v[(i + 1).min(v.len() - 1)] - v[i])
                };
                Spread {
                    mean,
                    sd: var.sqrt(),
                    lo95: q(0.025),
                    hi95: q(0.975),
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file() -> SoilStrength {
        SoilStrength::load(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("calibration/soil_strength_table1_4mm.json"),
        )
        .unwrap()
    }

    #[test]
    fn the_table1_file_loads_in_si() {
        let s = file();
        assert_eq!(s.layers.len(), 3);
        let p = s.nominal();
        assert_eq!(p.layers[0].bottom_m, 0.26);
        assert_eq!(p.layers[1].cohesion_pa, 1180.0);
        assert!((p.layers[2].friction_angle_rad - 32.5f64.to_radians()).abs() < 1e-15);
        assert_eq!(p.layers[0].steel_friction, 0.57);
        assert_eq!(p.adhesion_pa, 0.0);
        p.validate().unwrap();
    }

    #[test]
    fn bad_values_are_refused_with_their_field() {
        let mut s = file();
        s.layers[1].cohesion_kpa = -0.2;
        let e = s.validate("x.json").unwrap_err().to_string();
        assert!(
            e.contains("x.json") && e.contains("plough_pan") && e.contains("cohesion_kpa"),
            "{e}"
        );
        for phi in [0.0, 60.0, 75.0, -3.0, f64::NAN] {
            let mut s = file();
            s.layers[0].friction_angle_deg = phi;
            let e = s.validate("x.json").unwrap_err().to_string();
            assert!(
                e.contains("friction_angle_deg") && e.contains("(0°, 60°)"),
                "{e}"
            );
        }
        let mut s = file();
        s.layers[2].layer_bottom_mm = 300.0;
        assert!(
            s.validate("x")
                .unwrap_err()
                .to_string()
                .contains("layer_bottom_mm")
        );
        let mut s = file();
        s.layers[0].cohesion_tan_friction_correlation = -1.5;
        assert!(
            s.validate("x")
                .unwrap_err()
                .to_string()
                .contains("correlation")
        );
        let missing = SoilStrength::load(Path::new("no/such/strength.json")).unwrap_err();
        assert!(
            missing.to_string().contains("no/such/strength.json"),
            "{missing}"
        );
    }

    #[test]
    fn monte_carlo_recovers_the_input_spread_and_is_seeded() {
        let s = file();
        let model = |p: &LayeredSoil| {
            Ok(vec![
                p.layers[0].cohesion_pa / 1e3,
                p.layers[1].friction_angle_rad.to_degrees(),
                p.layers[2].friction_angle_rad.tan(),
            ])
        };
        let a = s.monte_carlo(4000, 7, model).unwrap();
        assert!((a[0].mean - 0.96).abs() < 0.01, "{a:?}");
        assert!((a[0].sd - 0.11).abs() < 0.01, "{a:?}");
        assert!((a[1].mean - 30.1).abs() < 0.1, "{a:?}");
        assert!((a[1].sd - 1.0).abs() < 0.05, "{a:?}");
        assert!(a[0].lo95 < 0.96 && a[0].hi95 > 0.96);
        let b = s.monte_carlo(4000, 7, model).unwrap();
        assert_eq!(a, b);
        let c = s.monte_carlo(4000, 8, model).unwrap();
        assert_ne!(a, c);
        // The correlation carries through: c and tan φ of one layer move against each other.
        let seen = std::cell::RefCell::new(Vec::new());
        s.monte_carlo(4000, 3, |p| {
            let l = &p.layers[0];
            seen.borrow_mut()
                .push((l.cohesion_pa, l.friction_angle_rad.tan()));
            Ok(vec![0.0])
        })
        .unwrap();
        let v = seen.into_inner();
        let n = v.len() as f64;
        let (mc, mt) = (
            v.iter().map(|x| x.0).sum::<f64>() / n,
            v.iter().map(|x| x.1).sum::<f64>() / n,
        );
        let cov = |f: &dyn Fn(&(f64, f64)) -> f64| v.iter().map(f).sum::<f64>() / (n - 1.0);
        let corr = cov(&|x| (x.0 - mc) * (x.1 - mt))
            / (cov(&|x| (x.0 - mc).powi(2)) * cov(&|x| (x.1 - mt).powi(2))).sqrt();
        assert!((corr + 0.881).abs() < 0.03, "{corr}");
    }

    #[test]
    fn shifted_profiles_move_by_standard_errors() {
        let s = file();
        let up = s.shifted(1.0, -1.0);
        assert!((up.layers[2].cohesion_pa - 1460.0).abs() < 1e-9);
        assert!((up.layers[2].friction_angle_rad - 31.1f64.to_radians()).abs() < 1e-12);
    }
}
