//! What a heap test produced, classified and reported, never silently (SPEC §4.1): a cone (the
//! angle means what the photo method means), a mesa (a flat-topped plug with steep walls), a clog
//! (an arch holds material in the funnel) or a spread layer (no heap).

use super::silhouette::{HeapShape, ReposeConfig};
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
