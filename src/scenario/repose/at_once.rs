//! The at-once fill of a funnel test (`fill: "at_once"`, `docs/repose.md`): every particle placed
//! at `t = 0` on a jittered simple cubic lattice inside the funnel, bottom rows first, and in a
//! feed tube of the top diameter on the rim as tall as the count needs. Released with the orifice
//! open, this is the funnel test as it was before the metered pour; it stays for the cross-code
//! check, where both codes start from the very same particles (`initial.csv`).

use super::geometry::FunnelGeometry;
use crate::dem::mesh::Vec3;
use crate::error::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Lattice pitch in largest diameters: the jitter (±2 % of a diameter per axis) never makes two
/// neighbours overlap.
const PITCH_FACTOR: f64 = 1.04;
/// Centres stay this multiple of the largest radius away from the shell.
const CLEARANCE_FACTOR: f64 = 1.05;
/// Tube heights tried before giving up (each 1.3 × the last, plus a lattice row).
const ATTEMPTS: usize = 12;

/// The particles of an at-once fill and the funnel with the feed tube they need.
#[derive(Debug, Clone)]
pub struct AtOnceFill {
    /// The funnel, its `tube_height` set.
    pub geometry: FunnelGeometry,
    /// Centres and radii, m, lowest rows first.
    pub particles: Vec<(Vec3, f64)>,
}

/// Places `total` particles of nominal radius `radius` (radii uniform in ± `spread`) in `funnel`
/// (its `tube_height` is ignored and chosen here). Same seed, same particles.
pub fn at_once_fill(
    funnel: FunnelGeometry,
    total: usize,
    radius: f64,
    spread: f64,
    seed: u64,
) -> Result<AtOnceFill> {
    let r_max = radius * (1.0 + spread);
    let pitch = 2.0 * r_max * PITCH_FACTOR;
    let clearance = CLEARANCE_FACTOR * r_max;
    // First guess: the tube holds what the cone cannot, at the lattice's density.
    let mut g = FunnelGeometry {
        tube_height: 0.0,
        ..funnel
    };
    let site_volume = pitch.powi(3);
    let tube_area = std::f64::consts::PI * (g.top_radius - clearance).max(r_max).powi(2);
    let spare = total as f64 * site_volume - 0.8 * g.volume();
    g.tube_height = (spare / (0.8 * tube_area)).max(0.0);
    for _ in 0..ATTEMPTS {
        let sites = lattice(&g, total, radius, spread, pitch, clearance, seed);
        if sites.len() == total {
            return Ok(AtOnceFill {
                geometry: g,
                particles: sites,
            });
        }
        g.tube_height = 1.3 * g.tube_height + pitch;
    }
    Err(Error::Input {
        file: "heap test".into(),
        message: format!(
            "the at-once fill could not place {total} particles in the funnel and a feed tube \
             {:.3} m tall; lower heap_height_diameters or set `particles`",
            g.tube_height
        ),
    })
}

/// Up to `total` lattice sites inside `g`, z-major (bottom rows first), with their radii.
fn lattice(
    g: &FunnelGeometry,
    total: usize,
    radius: f64,
    spread: f64,
    pitch: f64,
    clearance: f64,
    seed: u64,
) -> Vec<(Vec3, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let r_max = radius * (1.0 + spread);
    let jitter = 0.5 * (pitch - 2.0 * r_max);
    let half = (g.top_radius / pitch).ceil() as i64;
    let rows = ((g.top_z() - g.orifice_height) / pitch).ceil() as i64 + 1;
    let mut out = Vec::with_capacity(total);
    for k in 0..rows {
        for j in -half..=half {
            for i in -half..=half {
                if out.len() == total {
                    return out;
                }
                // Draw radius and jitter for every site, kept or not, so a taller tube leaves
                // the lower rows as they were.
                let r = radius * rng.random_range(1.0 - spread..=1.0 + spread);
                let p = Vec3::new(
                    i as f64 * pitch + rng.random_range(-jitter..=jitter),
                    j as f64 * pitch + rng.random_range(-jitter..=jitter),
                    g.orifice_height
                        + clearance
                        + k as f64 * pitch
                        + rng.random_range(0.0..=jitter),
                );
                if g.holds(&p, clearance) {
                    out.push((p, r));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn funnel() -> FunnelGeometry {
        // calibration/funnel.json at d = 8 mm: orifice 6 d, top 24 d, 30°, 32 d above the plate.
        let d = 0.008;
        FunnelGeometry {
            top_radius: 12.0 * d,
            orifice_radius: 3.0 * d,
            half_angle: 30f64.to_radians(),
            orifice_height: 32.0 * d,
            plate_radius: 50.0 * d,
            tube_height: 0.0,
        }
    }

    #[test]
    fn places_the_count_inside_the_shell_without_overlaps() {
        let f = at_once_fill(funnel(), 2840, 0.004, 0.05, 7).unwrap();
        assert_eq!(f.particles.len(), 2840);
        // 2840 particles need more than the cone (≈ 3100 d³ at 0.45 solid fraction): a tube.
        assert!(f.geometry.tube_height > 0.0);
        let r_max = 0.004 * 1.05;
        for (p, r) in &f.particles {
            assert!((0.95 * 0.004 - 1e-12..=r_max + 1e-12).contains(r));
            assert!(f.geometry.holds(p, r_max), "{p:?} outside");
        }
        for (a, (p, r)) in f.particles.iter().enumerate() {
            for (q, s) in &f.particles[a + 1..] {
                assert!((p - q).norm() >= r + s, "overlap at {p:?}");
            }
        }
        // Bottom rows first.
        assert!(f.particles[0].0.z < f.particles[2839].0.z);
    }

    #[test]
    fn same_seed_same_particles_other_seed_other_particles() {
        let a = at_once_fill(funnel(), 500, 0.004, 0.05, 1).unwrap();
        let b = at_once_fill(funnel(), 500, 0.004, 0.05, 1).unwrap();
        let c = at_once_fill(funnel(), 500, 0.004, 0.05, 2).unwrap();
        assert_eq!(a.particles, b.particles);
        assert_ne!(a.particles, c.particles);
        // 500 fit in the cone: no tube.
        assert_eq!(a.geometry.tube_height, 0.0);
    }
}
