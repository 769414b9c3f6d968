//! Generic particle placement: a jittered lattice filling a box, with radii uniform in a
//! band — loose enough never to overlap, dense enough to settle quickly.

use crate::dem::mesh::Vec3;
use crate::dem::simulation::Simulation;
use crate::error::Result;
use rand::Rng;

/// Where and what to place.
#[derive(Debug, Clone)]
pub struct LatticeFill {
    /// Lower corner of the region particle centres may occupy, m.
    pub lo: Vec3,
    /// Upper corner, m.
    pub hi: Vec3,
    /// Nominal radius, m.
    pub radius: f64,
    /// Radii uniform in radius × (1 ± spread).
    pub spread: f64,
    /// Material index.
    pub material: usize,
    /// Lattice pitch as a multiple of the largest diameter (≥ 1; 1.05 is dense and safe).
    /// Used for the simple cubic lattice.
    pub pitch_factor: f64,
    /// If set, use a face-centred cubic lattice spaced to this solid fraction instead (an
    /// FCC arrangement does not lock into a metastable column stack as a cubic one can).
    pub fcc_packing_fraction: Option<f64>,
    /// Stop after this many particles (`usize::MAX` = fill the region).
    pub max_count: usize,
}

/// Fills the region in z-major order (bottom layers first) with `tag(position)` tags,
/// skipping lattice sites where `keep(position, radius)` is false. Returns the count placed.
pub fn fill_lattice(
    sim: &mut Simulation,
    fill: &LatticeFill,
    rng: &mut impl Rng,
    mut keep: impl FnMut(&Vec3, f64) -> bool,
    mut tag: impl FnMut(&Vec3) -> u32,
) -> Result<usize> {
    let r_max = fill.radius * (1.0 + fill.spread);
    if let Some(phi) = fill.fcc_packing_fraction {
        return fill_fcc(sim, fill, phi, rng, keep, tag);
    }
    let pitch = 2.0 * r_max * fill.pitch_factor.max(1.0);
    let jitter = 0.5 * (pitch - 2.0 * r_max);
    let lo = fill.lo;
    let n = |a: f64, b: f64| (((b - a) / pitch).floor() as i64 + 1).max(0) as usize;
    let (nx, ny, nz) = (n(lo.x, fill.hi.x), n(lo.y, fill.hi.y), n(lo.z, fill.hi.z));
    let mut placed = 0;
    'outer: for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if placed >= fill.max_count {
                    break 'outer;
                }
                let r = if fill.spread > 0.0 {
                    fill.radius * rng.random_range(1.0 - fill.spread..=1.0 + fill.spread)
                } else {
                    fill.radius
                };
                let mut p = lo + Vec3::new(i as f64, j as f64, k as f64) * pitch;
                if jitter > 0.0 {
                    p += Vec3::new(
                        rng.random_range(-jitter..jitter),
                        rng.random_range(-jitter..jitter),
                        rng.random_range(-jitter..jitter),
                    );
                }
                if !keep(&p, r) {
                    continue;
                }
                sim.add_particle(p, r, fill.material, tag(&p))?;
                placed += 1;
            }
        }
    }
    Ok(placed)
}

/// Mean sphere volume for radii uniform in r × (1 ± spread).
pub fn mean_sphere_volume(radius: f64, spread: f64) -> f64 {
    let (a, b) = (radius * (1.0 - spread), radius * (1.0 + spread));
    let m3 = if b > a {
        (b.powi(4) - a.powi(4)) / (4.0 * (b - a))
    } else {
        a.powi(3)
    };
    4.0 / 3.0 * std::f64::consts::PI * m3
}

fn fill_fcc(
    sim: &mut Simulation,
    fill: &LatticeFill,
    phi: f64,
    rng: &mut impl Rng,
    mut keep: impl FnMut(&Vec3, f64) -> bool,
    mut tag: impl FnMut(&Vec3) -> u32,
) -> Result<usize> {
    let r_max = fill.radius * (1.0 + fill.spread);
    // Four spheres per cubic cell: a³ φ = 4 v̄. Never closer than touching.
    let cell = (4.0 * mean_sphere_volume(fill.radius, fill.spread) / phi.clamp(1e-3, 0.74))
        .cbrt()
        .max(2.0 * r_max * std::f64::consts::SQRT_2 * 1.001);
    let nn = cell / std::f64::consts::SQRT_2;
    let jitter = 0.5 * (nn - 2.0 * r_max);
    let offsets = [
        Vec3::zeros(),
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::new(0.5, 0.0, 0.5),
        Vec3::new(0.0, 0.5, 0.5),
    ];
    let n = |a: f64, b: f64| (((b - a) / cell).floor() as i64 + 1).max(0) as usize;
    let (nx, ny, nz) = (
        n(fill.lo.x, fill.hi.x),
        n(fill.lo.y, fill.hi.y),
        n(fill.lo.z, fill.hi.z),
    );
    let mut placed = 0;
    for k in 0..nz {
        for half in [0usize, 1] {
            for j in 0..ny {
                for i in 0..nx {
                    for (o, off) in offsets.iter().enumerate() {
                        // Bottom half-layer (offsets with z = 0) before the upper one.
                        if (off.z > 0.0) != (half == 1) {
                            continue;
                        }
                        if placed >= fill.max_count {
                            return Ok(placed);
                        }
                        let mut p =
                            fill.lo + (Vec3::new(i as f64, j as f64, k as f64) + off) * cell;
                        if p.x > fill.hi.x || p.y > fill.hi.y || p.z > fill.hi.z {
                            continue;
                        }
                        let r = if fill.spread > 0.0 {
                            fill.radius * rng.random_range(1.0 - fill.spread..=1.0 + fill.spread)
                        } else {
                            fill.radius
                        };
                        if jitter > 0.0 {
                            p += Vec3::new(
                                rng.random_range(-jitter..jitter),
                                rng.random_range(-jitter..jitter),
                                rng.random_range(-jitter..jitter),
                            );
                        }
                        let _ = o;
                        // Jitter never carries a centre outside the allowed box.
                        p = p.sup(&fill.lo).inf(&fill.hi);
                        if !keep(&p, r) {
                            continue;
                        }
                        sim.add_particle(p, r, fill.material, tag(&p))?;
                        placed += 1;
                    }
                }
            }
        }
    }
    Ok(placed)
}

/// Random sequential addition: `count` non-overlapping spheres (radii uniform in
/// radius × (1 ± spread)) at uniformly random centres in the box `lo..hi`, clear of the
/// particles already in `sim`. A random arrangement settles into a disordered packing,
/// where a lattice collapses into a denser, partly ordered one. Keep the solid fraction of
/// the box well below the RSA jamming limit (≈ 0.38); errors if a particle finds no room.
#[allow(clippy::too_many_arguments)]
pub fn fill_random(
    sim: &mut Simulation,
    lo: Vec3,
    hi: Vec3,
    radius: f64,
    spread: f64,
    material: usize,
    count: usize,
    rng: &mut impl Rng,
    mut tag: impl FnMut(&Vec3) -> u32,
) -> Result<usize> {
    use std::collections::HashMap;
    let r_max = radius * (1.0 + spread);
    let cell = 2.0 * r_max;
    let key = |p: &Vec3| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<(Vec3, f64)>> = HashMap::new();
    for (p, &r) in sim.particles().position.iter().zip(&sim.particles().radius) {
        if (0..3).all(|c| p[c] > lo[c] - 2.0 * r_max && p[c] < hi[c] + 2.0 * r_max) {
            grid.entry(key(p)).or_default().push((*p, r));
        }
    }
    const TRIES: usize = 10_000;
    for placed in 0..count {
        let r = if spread > 0.0 {
            radius * rng.random_range(1.0 - spread..=1.0 + spread)
        } else {
            radius
        };
        let mut found = None;
        for _ in 0..TRIES {
            let p = Vec3::new(
                rng.random_range(lo.x..=hi.x),
                rng.random_range(lo.y..=hi.y),
                rng.random_range(lo.z..=hi.z),
            );
            let (kx, ky, kz) = key(&p);
            let clear = (-1..=1).all(|dx| {
                (-1..=1).all(|dy| {
                    (-1..=1).all(|dz| {
                        grid.get(&(kx + dx, ky + dy, kz + dz)).is_none_or(|v| {
                            v.iter()
                                .all(|(q, rq)| (p - q).norm_squared() > (r + rq).powi(2) * 1.0001)
                        })
                    })
                })
            });
            if clear {
                found = Some(p);
                break;
            }
        }
        let Some(p) = found else {
            return Err(crate::error::Error::Input {
                file: "particle placement".into(),
                message: format!(
                    "no room for particle {} of {count} after {TRIES} random tries; give the particles a taller region",
                    placed + 1
                ),
            });
        };
        sim.add_particle(p, r, material, tag(&p))?;
        grid.entry(key(&p)).or_default().push((p, r));
    }
    Ok(count)
}
