//! How much of a bed is moving: the share of particles above speed thresholds, overall and in
//! slabs along the travel direction measured from the tool's front. It says where a pass's cost
//! goes and how far ahead of the tool the soil is disturbed.

use crate::dem::Simulation;
use serde::Serialize;

/// Speed thresholds, m/s: a particle counts as moving above one when its speed or its spin
/// times its radius (the speed of its surface) is larger.
pub const THRESHOLDS_M_S: [f64; 4] = [1e-3, 3e-3, 1e-2, 3e-2];

/// One slab of the bed along travel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Slab {
    /// Start of the slab, mm from the tool's front (negative: behind it).
    pub from_mm: f64,
    /// End of the slab, mm.
    pub to_mm: f64,
    /// Particles whose centre lies in the slab.
    pub particles: usize,
    /// Share of them moving above each of [`THRESHOLDS_M_S`].
    pub moving: [f64; 4],
    /// Their mean velocity, mm/s (x = travel, z = up): a coherent drift shows here.
    pub mean_velocity_mm_s: [f64; 3],
}

/// The motion of a state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionProfile {
    /// Simulated time of the state, s.
    pub time_s: f64,
    /// Particles.
    pub particles: usize,
    /// Front of the first mesh along travel, m (none without a mesh: slabs then start at x = 0).
    pub tool_front_m: Option<f64>,
    /// Share of all particles moving above each of [`THRESHOLDS_M_S`].
    pub moving: [f64; 4],
    /// Slabs of `slab_mm` along travel, from the rearmost particle to the foremost.
    pub slabs: Vec<Slab>,
}

impl MotionProfile {
    /// The profile of `sim` in slabs of `slab_mm` (> 0) along x.
    pub fn of(sim: &Simulation, slab_mm: f64) -> Self {
        let p = sim.particles();
        let n = p.len();
        let front = sim.meshes().first().map(|m| {
            m.mesh
                .vertices
                .iter()
                .fold(f64::NEG_INFINITY, |a, v| a.max(v.x))
        });
        let origin = front.unwrap_or(0.0);
        let slab = slab_mm.max(1e-3) * 1e-3;
        let speed = |i: usize| p.velocity[i].norm().max(p.omega[i].norm() * p.radius[i]);
        let above = |v: f64| THRESHOLDS_M_S.map(|t| (v > t) as usize);
        let mut total = [0usize; 4];
        let mut slabs: std::collections::BTreeMap<i64, (usize, [usize; 4], [f64; 3])> =
            Default::default();
        for i in 0..n {
            let a = above(speed(i));
            let k = ((p.position[i].x - origin) / slab).floor() as i64;
            let e = slabs.entry(k).or_insert((0, [0; 4], [0.0; 3]));
            e.0 += 1;
            for t in 0..4 {
                total[t] += a[t];
                e.1[t] += a[t];
            }
            for c in 0..3 {
                e.2[c] += p.velocity[i][c];
            }
        }
        let share = |c: [usize; 4], of: usize| c.map(|c| c as f64 / of.max(1) as f64);
        MotionProfile {
            time_s: sim.time(),
            particles: n,
            tool_front_m: front,
            moving: share(total, n),
            slabs: slabs
                .into_iter()
                .map(|(k, (count, moving, v))| Slab {
                    from_mm: k as f64 * slab_mm,
                    to_mm: (k + 1) as f64 * slab_mm,
                    particles: count,
                    moving: share(moving, count),
                    mean_velocity_mm_s: v.map(|v| v / count as f64 * 1e3),
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::{Material, MaterialSet, PairCoefficients, SimConfig, Vec3};

    #[test]
    fn moving_shares_count_speed_and_surface_speed_by_slab() {
        let steel = Material {
            name: "s".into(),
            density: 7800.0,
            poisson_ratio: 0.3,
            shear_modulus: 7.9e10,
        };
        let c = PairCoefficients {
            restitution: 0.5,
            static_friction: 0.5,
            rolling_friction: 0.0,
            surface_energy: 0.0,
        };
        let set = MaterialSet::new(vec![steel], "test", |_, _| Ok(c)).unwrap();
        let mut sim = Simulation::new(
            SimConfig::new(1e-6, 1e-3, Vec3::repeat(-1.0), Vec3::repeat(1.0)),
            set,
        )
        .unwrap();
        // At x = 5, 15, 25, 35 mm: at rest, 2 mm/s, spinning at 5 mm/s surface speed, 0.1 m/s.
        let r = 0.002;
        for (k, (v, w)) in [(0.0, 0.0), (0.002, 0.0), (0.0, 0.005 / r), (0.1, 0.0)]
            .into_iter()
            .enumerate()
        {
            let x = Vec3::new(0.005 + 0.01 * k as f64, 0.0, 0.0);
            let i = sim.add_particle(x, r, 0, 0).unwrap();
            sim.set_velocity(i, Vec3::new(v, 0.0, 0.0)).unwrap();
            sim.set_spin(i, Vec3::new(0.0, w, 0.0)).unwrap();
        }
        let m = MotionProfile::of(&sim, 20.0);
        assert_eq!(m.particles, 4);
        assert_eq!(m.tool_front_m, None);
        // Above 1 mm/s: three of four; 3 mm/s: two; 1 cm/s: one; 3 cm/s: one.
        assert_eq!(m.moving, [0.75, 0.5, 0.25, 0.25]);
        assert_eq!(m.slabs.len(), 2);
        assert_eq!((m.slabs[0].from_mm, m.slabs[0].particles), (0.0, 2));
        assert_eq!(m.slabs[0].moving, [0.5, 0.0, 0.0, 0.0]);
        assert_eq!(m.slabs[1].moving, [1.0, 1.0, 0.5, 0.5]);
        assert!((m.slabs[1].mean_velocity_mm_s[0] - 50.0).abs() < 1e-9);
    }
}
