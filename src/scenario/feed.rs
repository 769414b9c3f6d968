//! Metered particle generation: particles appear over time in a feed zone at a set rate, the way
//! EDEM's dynamic factories and a real funnel's trickle feed do, instead of all at once.
//!
//! The zone is a vertical cylinder. Each call of [`MeteredFeed::feed`] inserts the particles that
//! are due by the simulation's clock (`rate × time since the feed started`), each at a uniformly
//! random centre in the zone that overlaps nothing already there (the simulation's particles or
//! this call's new ones), with radii uniform in nominal × (1 ± spread) and a set initial velocity.
//! A particle that finds no room within [`PLACEMENT_TRIES`] tries is not dropped: it stays due and
//! is tried again at the next call (the *backlog*). A backlog that persists means the zone is full,
//! so the feed rate exceeds what the system below it passes; the report says so.
//!
//! Deterministic: the same seed and the same simulation state give the same particles.

use crate::dem::mesh::Vec3;
use crate::dem::simulation::Simulation;
use crate::error::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Random centres tried per particle per call before it waits for the next call.
pub const PLACEMENT_TRIES: usize = 200;

/// What to generate, where, and how fast (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct FeedSpec {
    /// Centre of the zone's bottom disc, m.
    pub centre: Vec3,
    /// Radius of the zone that particle *centres* may occupy, m.
    pub zone_radius: f64,
    /// Height of the zone above `centre.z`, m.
    pub zone_height: f64,
    /// Nominal radius, m.
    pub radius: f64,
    /// Radii uniform in `radius × (1 ± spread)`.
    pub spread: f64,
    /// Material index.
    pub material: usize,
    /// Tag of the new particles.
    pub tag: u32,
    /// Particles per second.
    pub rate_per_s: f64,
    /// Particles to generate in all.
    pub total: usize,
    /// Velocity each particle starts with, m/s.
    pub velocity: Vec3,
}

impl FeedSpec {
    /// Checks the numbers; `source` names the input in errors.
    pub fn validate(&self, source: &str) -> Result<()> {
        let positive = [
            ("zone_radius", self.zone_radius),
            ("zone_height", self.zone_height),
            ("radius", self.radius),
            ("rate_per_s", self.rate_per_s),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::field(source, field, format!("is {v}; must be > 0")));
            }
        }
        if !(0.0..0.5).contains(&self.spread) {
            return Err(Error::field(
                source,
                "spread",
                format!("is {}; must lie in [0, 0.5)", self.spread),
            ));
        }
        if self.total == 0 {
            return Err(Error::field(
                source,
                "total",
                "is 0; feed at least one particle",
            ));
        }
        if self.zone_radius < self.radius * (1.0 + self.spread) {
            return Err(Error::field(
                source,
                "zone_radius",
                format!(
                    "is {:.2} mm, smaller than a particle ({:.2} mm); widen the feed zone",
                    self.zone_radius * 1e3,
                    self.radius * (1.0 + self.spread) * 1e3
                ),
            ));
        }
        Ok(())
    }
}

/// How the feed went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct FeedReport {
    /// Particles generated so far.
    pub fed: usize,
    /// Particles asked for.
    pub total: usize,
    /// Rate asked for, particles/s.
    pub rate_per_s: f64,
    /// Simulated time the feed started, s.
    pub start_s: f64,
    /// Simulated time the last particle was generated, s (NaN until then).
    pub end_s: f64,
    /// Largest number of particles that were due but found no room, at the end of a call.
    pub max_backlog: usize,
}

impl FeedReport {
    /// Achieved mean rate, particles/s (over the time the feed ran).
    pub fn achieved_rate_per_s(&self, now: f64) -> f64 {
        let end = if self.end_s.is_finite() {
            self.end_s
        } else {
            now
        };
        if end > self.start_s {
            self.fed as f64 / (end - self.start_s)
        } else {
            f64::NAN
        }
    }
}

/// A feed in progress (see the module docs).
#[derive(Debug, Clone)]
pub struct MeteredFeed {
    spec: FeedSpec,
    rng: ChaCha8Rng,
    report: FeedReport,
}

impl MeteredFeed {
    /// A feed that starts at the simulation time `start_s`, seeded with `seed`.
    pub fn new(spec: FeedSpec, seed: u64, start_s: f64) -> Result<Self> {
        spec.validate("feed")?;
        let report = FeedReport {
            total: spec.total,
            rate_per_s: spec.rate_per_s,
            start_s,
            end_s: f64::NAN,
            ..FeedReport::default()
        };
        Ok(MeteredFeed {
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed),
            report,
        })
    }

    /// Whether every particle has been generated.
    pub fn done(&self) -> bool {
        self.report.fed >= self.spec.total
    }

    /// The report so far.
    pub fn report(&self) -> FeedReport {
        self.report
    }

    /// The spec.
    pub fn spec(&self) -> &FeedSpec {
        &self.spec
    }

    /// Particles due by the simulation's time (never more than the total).
    fn due(&self, now: f64) -> usize {
        let n = ((now - self.report.start_s) * self.spec.rate_per_s).floor() + 1.0;
        (n.max(0.0) as usize).min(self.spec.total)
    }

    /// Inserts the particles due by `sim.time()`; returns how many were inserted.
    pub fn feed(&mut self, sim: &mut Simulation) -> Result<usize> {
        let due = self.due(sim.time());
        if due <= self.report.fed {
            return Ok(0);
        }
        let s = &self.spec;
        let r_max = s.radius * (1.0 + s.spread);
        // Obstacles: everything whose sphere can reach into the zone.
        let reach = s.zone_radius + 2.0 * r_max;
        let mut obstacles: Vec<(Vec3, f64)> = sim
            .particles()
            .position
            .iter()
            .zip(&sim.particles().radius)
            .filter(|(p, r)| {
                let d = *p - s.centre;
                d.x.hypot(d.y) < reach + **r
                    && d.z > -2.0 * r_max - **r
                    && d.z < s.zone_height + 2.0 * r_max + **r
            })
            .map(|(p, r)| (*p, *r))
            .collect();
        let mut inserted = 0;
        while self.report.fed < due {
            let r = if s.spread > 0.0 {
                s.radius * self.rng.random_range(1.0 - s.spread..=1.0 + s.spread)
            } else {
                s.radius
            };
            let mut found = None;
            for _ in 0..PLACEMENT_TRIES {
                // Uniform over the disc: radius from √u.
                let rho = s.zone_radius * self.rng.random::<f64>().sqrt();
                let phi = std::f64::consts::TAU * self.rng.random::<f64>();
                let z = s.zone_height * self.rng.random::<f64>();
                let p = s.centre + Vec3::new(rho * phi.cos(), rho * phi.sin(), z);
                if obstacles
                    .iter()
                    .all(|(q, rq)| (p - q).norm_squared() > (r + rq).powi(2) * 1.0001)
                {
                    found = Some(p);
                    break;
                }
            }
            let Some(p) = found else { break };
            let i = sim.add_particle(p, r, s.material, s.tag)?;
            sim.set_velocity(i, s.velocity)?;
            obstacles.push((p, r));
            self.report.fed += 1;
            inserted += 1;
        }
        self.report.max_backlog = self.report.max_backlog.max(due - self.report.fed);
        if self.done() && !self.report.end_s.is_finite() {
            self.report.end_s = sim.time();
        }
        Ok(inserted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::material::{Material, MaterialSet, PairCoefficients};
    use crate::dem::simulation::SimConfig;

    fn sim() -> Simulation {
        let m = Material {
            name: "grain".into(),
            density: 2600.0,
            poisson_ratio: 0.3,
            shear_modulus: 1e8,
        };
        let c = PairCoefficients {
            restitution: 0.5,
            static_friction: 0.5,
            rolling_friction: 0.05,
            surface_energy: 0.0,
        };
        let materials = MaterialSet::new(vec![m], "test", |_, _| Ok(c)).unwrap();
        let config = SimConfig::new(
            1e-5,
            1e-3,
            Vec3::new(-1.0, -1.0, -1.0),
            Vec3::new(1.0, 1.0, 1.0),
        );
        Simulation::new(config, materials).unwrap()
    }

    fn spec(rate: f64, total: usize) -> FeedSpec {
        FeedSpec {
            centre: Vec3::new(0.0, 0.0, 0.2),
            zone_radius: 0.05,
            zone_height: 0.03,
            radius: 0.004,
            spread: 0.05,
            material: 0,
            tag: 3,
            rate_per_s: rate,
            total,
            velocity: Vec3::new(0.0, 0.0, -0.5),
        }
    }

    /// Feeds on a clock advanced by hand (no dynamics: the zone only fills).
    fn feed_until(feed: &mut MeteredFeed, sim: &mut Simulation, t: f64) -> usize {
        sim.set_clock(t, sim.step_count());
        feed.feed(sim).unwrap()
    }

    #[test]
    fn count_follows_the_rate_and_stops_at_the_total() {
        let mut s = sim();
        let mut f = MeteredFeed::new(spec(1000.0, 25), 1, 0.0).unwrap();
        // Due by t: floor(1000 t) + 1 particles.
        assert_eq!(feed_until(&mut f, &mut s, 0.0), 1);
        assert_eq!(feed_until(&mut f, &mut s, 0.0049), 4);
        assert_eq!(feed_until(&mut f, &mut s, 0.0105), 6);
        assert_eq!(s.particles().len(), 11);
        assert!(!f.done());
        assert_eq!(feed_until(&mut f, &mut s, 1.0), 14);
        assert!(f.done());
        assert_eq!(f.report().end_s, 1.0);
        assert_eq!(feed_until(&mut f, &mut s, 2.0), 0);
        assert_eq!(s.particles().len(), 25);
        assert!(s.particles().tag.iter().all(|&t| t == 3));
        assert!(s.particles().velocity.iter().all(|v| v.z == -0.5));
    }

    #[test]
    fn new_particles_overlap_nothing_and_stay_in_the_zone() {
        let mut s = sim();
        let sp = spec(1e5, 300);
        let mut f = MeteredFeed::new(sp.clone(), 2, 0.0).unwrap();
        feed_until(&mut f, &mut s, 1.0);
        let p = s.particles();
        assert!(p.len() > 100, "{}", p.len());
        for i in 0..p.len() {
            let d = p.position[i] - sp.centre;
            assert!(d.x.hypot(d.y) <= sp.zone_radius + 1e-12);
            assert!(d.z >= 0.0 && d.z <= sp.zone_height);
            assert!(p.radius[i] >= 0.0038 - 1e-12 && p.radius[i] <= 0.0042 + 1e-12);
            for j in 0..i {
                let gap = (p.position[i] - p.position[j]).norm() - p.radius[i] - p.radius[j];
                assert!(gap > 0.0, "particles {i} and {j} overlap by {}", -gap);
            }
        }
    }

    #[test]
    fn a_full_zone_leaves_a_backlog_instead_of_overlaps() {
        let mut s = sim();
        // 300 particles cannot fit a zone of this size at random (RSA limit ≈ 0.38).
        let mut f = MeteredFeed::new(spec(1e5, 300), 2, 0.0).unwrap();
        feed_until(&mut f, &mut s, 1.0);
        let r = f.report();
        assert!(r.fed < 300 && r.fed == s.particles().len());
        assert_eq!(r.max_backlog, 300 - r.fed);
        assert!(!f.done() && r.end_s.is_nan());
    }

    #[test]
    fn same_seed_same_particles_other_seed_other_particles() {
        let run = |seed| {
            let mut s = sim();
            let mut f = MeteredFeed::new(spec(1000.0, 40), seed, 0.0).unwrap();
            feed_until(&mut f, &mut s, 1.0);
            s.particles().position.clone()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn bad_settings_name_the_field() {
        let mut sp = spec(0.0, 10);
        let e = MeteredFeed::new(sp.clone(), 1, 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate_per_s"), "{e}");
        sp.rate_per_s = 10.0;
        sp.total = 0;
        let e = MeteredFeed::new(sp.clone(), 1, 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("total"), "{e}");
        sp.total = 10;
        sp.zone_radius = 0.001;
        let e = MeteredFeed::new(sp, 1, 0.0).unwrap_err().to_string();
        assert!(e.contains("zone_radius"), "{e}");
    }
}
