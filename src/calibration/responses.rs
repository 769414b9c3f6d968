//! The virtual tests as calibration responses: heap tests (`docs/repose.md`: metered funnel or
//! lifted cylinder) give an angle, the direct-shear box c or φ, each through [`AngleOfRepose`]
//! (the pipeline's "one run → one number" problem; the name is historical).

use crate::calibration::case::ScenarioCase;
use crate::calibration::pipeline::AngleOfRepose;
use crate::error::{Error, Result};
use crate::scenario::repose::{HeapTest, HeapTestSpec, Outcome};
use crate::soil::SoilModel;

/// A heap test as a calibration scenario. Its geometry is in particle diameters, so the same
/// settings serve every radius; the radius is the layer's (part of every run's cache key).
#[derive(Debug, Clone)]
pub struct FunnelAngle {
    /// The test's settings (`calibration/funnel.json` or `calibration/cylinder.json`).
    pub spec: HeapTestSpec,
    /// A run that hits the time limit before the heap is at rest is an error (default), rather
    /// than an angle of a heap still moving.
    pub require_settled: bool,
    /// Outcome classes whose angle is accepted (default: cones only).
    pub accept: Vec<Outcome>,
}

impl FunnelAngle {
    /// The test as written, settled cones required.
    pub fn new(spec: HeapTestSpec) -> Self {
        FunnelAngle {
            spec,
            require_settled: true,
            accept: vec![Outcome::Cone],
        }
    }
}

impl AngleOfRepose for FunnelAngle {
    fn angle_deg(
        &self,
        model: &SoilModel,
        layer: usize,
        seed: u64,
        warn: &dyn Fn(String),
    ) -> Result<f64> {
        let test = HeapTest {
            model: model.clone(),
            layer,
            spec: self.spec.clone(),
            radius_m: None,
            seed,
        };
        let r = test.run(|_| {})?;
        let fail = |why: String| Error::Input {
            file: format!("{} test", self.spec.test.as_str()),
            message: format!(
                "layer {} seed {seed}: {why} (after {:.2} s simulated); warnings: {}",
                r.layer,
                r.sim_time_s,
                r.warnings.join("; ")
            ),
        };
        if !self.accept.contains(&r.outcome) {
            return Err(fail(format!(
                "the heap is a {} (accepted: {})",
                r.outcome,
                self.accept
                    .iter()
                    .map(|o| o.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        if self.require_settled && !r.settled {
            return Err(fail("the heap was not at rest at the time limit".into()));
        }
        if !r.angle_deg.is_finite() {
            return Err(fail("the heap's angle could not be measured".into()));
        }
        r.warnings.iter().for_each(|w| warn(w.clone()));
        Ok(r.angle_deg)
    }

    fn key(&self) -> String {
        // Descriptive and output-only fields do not change the angle.
        let mut v = serde_json::to_value(&self.spec).unwrap_or(serde_json::Value::Null);
        if let Some(obj) = v.as_object_mut() {
            for k in ["description", "notes", "save_vtk", "save_plot"] {
                obj.remove(k);
            }
        }
        format!(
            "heap/v2 {} require_settled={} accept={:?}",
            v, self.require_settled, self.accept
        )
    }

    fn case(&self) -> Option<ScenarioCase> {
        Some(ScenarioCase::Heap {
            spec: self.spec.clone(),
            require_settled: self.require_settled,
            accept: self.accept.clone(),
        })
    }
}

/// Which number of a shear test is the response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShearQuantity {
    /// Mohr–Coulomb cohesion of the peak line, kPa.
    CohesionKpa,
    /// Friction angle of the peak line, degrees.
    FrictionAngleDeg,
}

/// The virtual direct-shear box (`docs/shear_box.md`) as a calibration response: c or φ of one
/// layer.
#[derive(Debug, Clone)]
pub struct ShearResponse {
    /// The box's settings (`calibration/shear_box.json`).
    pub spec: crate::scenario::shear_box::ShearBoxSpec,
    /// Which number.
    pub quantity: ShearQuantity,
}

impl AngleOfRepose for ShearResponse {
    fn angle_deg(
        &self,
        model: &SoilModel,
        layer: usize,
        seed: u64,
        warn: &dyn Fn(String),
    ) -> Result<f64> {
        let r =
            crate::scenario::shear_box::shear_test(model, layer, &self.spec, None, seed, |_| {})?;
        r.warnings.iter().for_each(|w| warn(w.clone()));
        let v = match self.quantity {
            ShearQuantity::CohesionKpa => r.cohesion_kpa,
            ShearQuantity::FrictionAngleDeg => r.friction_angle_deg,
        };
        if v.is_finite() {
            Ok(v)
        } else {
            Err(Error::Input {
                file: "shear box".into(),
                message: format!("layer {} seed {seed}: the c–φ fit gave no value", r.layer),
            })
        }
    }

    fn key(&self) -> String {
        let mut v = serde_json::to_value(&self.spec).unwrap_or(serde_json::Value::Null);
        if let Some(obj) = v.as_object_mut() {
            for k in ["description", "notes"] {
                obj.remove(k);
            }
        }
        format!("shear/v1 {:?} {}", self.quantity, v)
    }

    fn case(&self) -> Option<ScenarioCase> {
        Some(ScenarioCase::Shear {
            spec: self.spec.clone(),
            quantity: self.quantity,
        })
    }
}
