//! What a heap test produced, classified and reported, never silently (`docs/repose.md`): a cone
//! (the angle means what the photo method means), a mesa (a flat-topped plug with steep walls), a
//! clog (an arch holds material in the funnel) or a spread layer (no heap).

use super::silhouette::{Heap, HeapShape, ReposeAngle, ReposeConfig, angle_of_repose, heap_shape};
use serde::{Deserialize, Serialize};

/// Outcome class of a heap test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// A heap with flanks: the angle is the material's.
    Cone,
    /// Flat top: the top band of the height spans more than `mesa_width_fraction` of the foot
    /// radius.
    Mesa,
    /// At rest with material held in the funnel by an arch.
    Clogged,
    /// Lower than `spread_height_diameters`: no heap.
    Spread,
}

impl Outcome {
    /// The class's name as written in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Cone => "cone",
            Outcome::Mesa => "mesa",
            Outcome::Clogged => "clogged",
            Outcome::Spread => "spread",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Classifies a heap: `arch` is true when material is held in the funnel above a heap that does
/// not reach it; `shape` is `None` when too few particles reached the plate to measure one.
pub fn classify(shape: Option<&HeapShape>, arch: bool, config: &ReposeConfig) -> Outcome {
    if arch {
        return Outcome::Clogged;
    }
    let Some(s) = shape else {
        return Outcome::Spread;
    };
    if s.heap_height_m < config.spread_height_diameters * s.particle_diameter_m
        || s.foot_radius_m <= 0.0
    {
        return Outcome::Spread;
    }
    if s.top_half_width_m > config.mesa_width_fraction * s.foot_radius_m {
        Outcome::Mesa
    } else {
        Outcome::Cone
    }
}

/// The final particle set of a heap test, as [`read_heap`] needs it (SI units, plate top at
/// `z = 0`).
#[derive(Debug, Clone, Copy)]
pub struct FinalState<'a> {
    /// Particle centres, m.
    pub positions: &'a [[f64; 3]],
    /// Particle radii, m.
    pub radii: &'a [f64],
    /// Whether each particle is inside the funnel (or tube).
    pub inside: &'a [bool],
    /// Heap particles lie below this height, m (the orifice; infinite for the cylinder).
    pub heap_ceiling_m: f64,
    /// Height of the orifice above the plate, m (infinite for the cylinder).
    pub orifice_height_m: f64,
    /// Nominal particle radius, m.
    pub radius_m: f64,
    /// The run met its rest criterion.
    pub settled: bool,
}

/// What the end of a heap test reads as: the heap, its silhouettes and angle, and its class.
#[derive(Debug, Clone)]
pub struct HeapReading {
    /// Whether each particle belongs to the heap (on the plate, outside the boundary, below the
    /// ceiling).
    pub in_heap: Vec<bool>,
    /// Centres of the heap's particles, m.
    pub heap_positions: Vec<[f64; 3]>,
    /// Radii of the heap's particles, m.
    pub heap_radii: Vec<f64>,
    /// Particles inside the funnel (or tube).
    pub particles_in_funnel: usize,
    /// The silhouettes, when enough particles reached the plate.
    pub shape: Option<HeapShape>,
    /// The flank fits, when they could be made.
    pub repose: Option<ReposeAngle>,
    /// The heap grew up to the orifice.
    pub heap_reaches_orifice: bool,
    /// Material is held in the funnel above a heap that does not reach it.
    pub arch: bool,
    /// The class.
    pub outcome: Outcome,
    /// Notes for the user (heap at the orifice, clog, no angle).
    pub warnings: Vec<String>,
}

/// Reads the final state of a heap test: one path for our runs and for particle sets written by
/// other codes, so both are measured and classified alike.
pub fn read_heap(state: &FinalState, config: &ReposeConfig) -> HeapReading {
    let d = 2.0 * state.radius_m;
    let in_heap: Vec<bool> = state
        .positions
        .iter()
        .zip(state.inside)
        .map(|(x, &inside)| !inside && x[2] >= 0.0 && x[2] < state.heap_ceiling_m)
        .collect();
    let particles_in_funnel = state.inside.iter().filter(|b| **b).count();
    let (heap_positions, heap_radii): (Vec<[f64; 3]>, Vec<f64>) = (0..state.positions.len())
        .filter(|&i| in_heap[i])
        .map(|i| (state.positions[i], state.radii[i]))
        .unzip();
    let heap = Heap {
        positions: &heap_positions,
        radii: &heap_radii,
        plate_z: 0.0,
    };
    let shape = heap_shape(&heap, config).ok();
    let heap_top = shape.as_ref().map_or(0.0, |s| s.heap_height_m);
    let heap_reaches_orifice = heap_top >= state.orifice_height_m - state.radius_m;
    let arch = state.settled && particles_in_funnel > 0 && !heap_reaches_orifice;
    let outcome = classify(shape.as_ref(), arch, config);
    let mut warnings = Vec::new();
    if heap_reaches_orifice {
        warnings.push(
            "the heap grew up to the orifice: the pour ended on the heap's apex (raise \
             funnel.orifice_height_diameters or feed fewer particles for a free pour)"
                .into(),
        );
    }
    if arch {
        warnings.push(format!(
            "CLOGGED: {particles_in_funnel} particles are held in the funnel by an arch while the \
             heap's top is {:.1} diameters below the orifice",
            (state.orifice_height_m - heap_top) / d
        ));
    }
    let repose = match angle_of_repose(&heap, config) {
        Ok(r) => Some(r),
        Err(e) => {
            warnings.push(format!("no silhouette angle: {e}"));
            None
        }
    };
    HeapReading {
        in_heap,
        heap_positions,
        heap_radii,
        particles_in_funnel,
        shape,
        repose,
        heap_reaches_orifice,
        arch,
        outcome,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::repose::silhouette::{Heap, heap_shape};

    const R: f64 = 0.004;
    const D: f64 = 2.0 * R;

    /// Particles on a square lattice of pitch `D` filling the solid under the surface
    /// `height(ρ)` (m, 0 outside the heap), centred on the origin.
    fn solid(height: impl Fn(f64) -> f64, extent: f64) -> Vec<[f64; 3]> {
        let n = (extent / D).ceil() as i64;
        let mut out = Vec::new();
        for i in -n..=n {
            for j in -n..=n {
                let (x, y) = (i as f64 * D, j as f64 * D);
                let h = height(x.hypot(y));
                let mut z = R;
                while z + R <= h + 1e-12 {
                    out.push([x, y, z]);
                    z += D;
                }
            }
        }
        out
    }

    fn class(positions: &[[f64; 3]], arch: bool) -> Outcome {
        let radii = vec![R; positions.len()];
        let heap = Heap {
            positions,
            radii: &radii,
            plate_z: 0.0,
        };
        let config = ReposeConfig::default();
        classify(heap_shape(&heap, &config).ok().as_ref(), arch, &config)
    }

    #[test]
    fn a_cone_is_a_cone() {
        // 45°, 15 diameters high.
        let h = 15.0 * D;
        let p = solid(|rho| (h - rho).max(0.0), h);
        assert_eq!(class(&p, false), Outcome::Cone);
    }

    #[test]
    fn a_flat_topped_plug_is_a_mesa() {
        // A cylinder 12 d high and 10 d in radius with a steep 80° skirt.
        let (h, r) = (12.0 * D, 10.0 * D);
        let p = solid(
            |rho| {
                if rho <= r {
                    h
                } else {
                    (h - (rho - r) * 80f64.to_radians().tan()).max(0.0)
                }
            },
            r + 3.0 * D,
        );
        assert_eq!(class(&p, false), Outcome::Mesa);
    }

    #[test]
    fn a_scattered_layer_is_spread() {
        // Two layers of particles, no heap.
        let p = solid(|rho| if rho < 20.0 * D { 2.0 * D } else { 0.0 }, 20.0 * D);
        assert_eq!(class(&p, false), Outcome::Spread);
        // Too few particles to measure anything: spread too.
        assert_eq!(class(&p[..10], false), Outcome::Spread);
    }

    #[test]
    fn an_arch_is_a_clog_whatever_lies_below() {
        let h = 6.0 * D;
        let p = solid(|rho| (h - rho).max(0.0), h);
        assert_eq!(class(&p, true), Outcome::Clogged);
        assert_eq!(class(&[], true), Outcome::Clogged);
    }
}
