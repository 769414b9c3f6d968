//! Stage: sleeping particles (`crate::dem::sleep`): switching them on and reading their state;
//! after the gather, each particle's sleep decision; before the pair kernel, the frozen forces
//! of pairs that start or stop being skipped.

use super::Simulation;
use crate::dem::kernel::{Motion, PairKernel};
use crate::dem::mesh::Vec3;
use crate::dem::sleep::{
    self, ASLEEP, AWAKE, ActiveRegion, Decision, Entry, Limits, Sleep, SleepSettings, SleepState,
};
use crate::error::Result;
use rayon::prelude::*;

impl Simulation {
    /// Sleeping particles with `settings` (every particle awake now), or none (`None`: every
    /// particle integrated every step, bit for bit as without the feature).
    pub fn set_sleep(&mut self, settings: Option<SleepSettings>) -> Result<()> {
        if let Some(s) = &settings {
            s.validate()?;
        }
        let x = &self.particles.position;
        self.sleep = settings.map(|settings| Sleep {
            settings,
            state: SleepState::awake(x),
            region: None,
            freeze_pending: false,
        });
        Ok(())
    }

    /// A frozen far field ([`ActiveRegion`]): from the next sleep stage on, particles inside
    /// `region` are awake; with `freeze_outside`, every particle outside falls asleep there
    /// (held until the region reaches it or a push departs its force, by the settings' wake
    /// threshold). The calm rule is not used while a region is set. Switches sleeping particles
    /// on with the default thresholds if they were off. `None` ends the region.
    pub fn set_active_region(&mut self, region: Option<ActiveRegion>, freeze_outside: bool) {
        if self.sleep.is_none() && region.is_some() {
            self.sleep = Some(Sleep {
                settings: SleepSettings::default(),
                state: SleepState::awake(&self.particles.position),
                region: None,
                freeze_pending: false,
            });
        }
        if let Some(s) = &mut self.sleep {
            s.region = region;
            s.freeze_pending = freeze_outside && region.is_some();
        }
    }

    /// The settings of sleeping particles, if they sleep.
    pub fn sleep_settings(&self) -> Option<&SleepSettings> {
        self.sleep.as_ref().map(|s| &s.settings)
    }

    /// Particles asleep now (0 without sleeping particles).
    pub fn asleep_count(&self) -> usize {
        self.sleep.as_ref().map_or(0, |s| s.state.asleep_count())
    }

    /// The net force on particle `i`, N: `particles().force[i]`, plus, for a sleeper, the
    /// constant force of its pairs with other sleepers (not evaluated while both sleep).
    pub fn net_force(&self, i: usize) -> Vec3 {
        let f = self.particles.force[i];
        match &self.sleep {
            Some(s) if s.state.status[i] == crate::dem::sleep::ASLEEP => f + s.state.frozen[i],
            _ => f,
        }
    }

    /// Whether particle `i` is asleep.
    pub fn is_asleep(&self, i: usize) -> bool {
        self.sleep
            .as_ref()
            .is_some_and(|s| s.state.status[i] == crate::dem::sleep::ASLEEP)
    }

    /// Wakes every particle (after an edit that a sleeper's frozen forces cannot follow).
    pub(super) fn wake_all(&mut self) {
        if let Some(s) = &mut self.sleep {
            s.state = SleepState::awake(&self.particles.position);
        }
    }

    /// The sleep decision of every particle from its end-of-step state (the gather has just
    /// made the forces and the closing kick). A particle that sleeps or falls asleep keeps its
    /// position with zero velocity and spin for the coming step: the gather's opening kick
    /// and drift of it are undone in the packed records ([`Simulation::hold_sleepers`]).
    pub(super) fn sleep_stage(&mut self) {
        let Some(sl) = &mut self.sleep else { return };
        let settings = sl.settings;
        let region = sl.region;
        let freeze = std::mem::take(&mut sl.freeze_pending);
        let g = self.config.gravity.norm();
        let window_s = f64::from(settings.calm_steps) * self.config.time_step;
        let nl = &self.neighbors;
        let p = &mut self.particles;
        let st = &mut sl.state;
        const CHUNK: usize = 2048;
        p.velocity
            .par_chunks_mut(CHUNK)
            .zip(p.omega.par_chunks_mut(CHUNK))
            .zip(st.status.par_chunks_mut(CHUNK))
            .zip(st.calm.par_chunks_mut(CHUNK))
            .zip(st.anchor.par_chunks_mut(CHUNK))
            .zip(st.force_sum.par_chunks_mut(CHUNK))
            .zip(st.spin_sum.par_chunks_mut(CHUNK))
            .zip(st.reference.par_chunks_mut(CHUNK))
            .zip(st.departure.par_chunks_mut(CHUNK))
            .zip(st.frozen.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, chunk)| {
                let (((((((v, w), status), calm), anchor), fsum), wsum), reference) = chunk.0.0;
                let departure = chunk.0.1;
                let frozen = chunk.1;
                let i0 = c * CHUNK;
                for k in 0..v.len() {
                    let i = i0 + k;
                    let (r, m) = (p.radius[i], p.mass[i]);
                    let entry = Entry {
                        asleep: status[k] == ASLEEP,
                        calm: &mut calm[k],
                        anchor: &mut anchor[k],
                        force_sum: &mut fsum[k],
                        spin_sum: &mut wsum[k],
                        reference: &mut reference[k],
                        departure: &mut departure[k],
                        frozen: &frozen[k],
                    };
                    let d = if let Some(region) = &region {
                        sleep::decide_by_region(
                            entry,
                            &p.position[i],
                            &p.force[i],
                            region,
                            freeze,
                            &Limits::new(&settings, g, r, m),
                            settings.calm_steps,
                        )
                    } else {
                        sleep::decide(
                            entry,
                            &p.position[i],
                            &w[k],
                            &p.force[i],
                            r,
                            &Limits::new(&settings, g, r, m),
                            settings.calm_steps,
                            window_s,
                            !nl.triangles(i).is_empty(),
                        )
                    };
                    status[k] = match d {
                        Decision::Awake => continue,
                        Decision::Wakes => {
                            // Integrated from this step's opening kick on, like any awake one.
                            frozen[k] = Vec3::zeros();
                            AWAKE
                        }
                        Decision::FallsAsleep | Decision::Asleep => ASLEEP,
                    };
                    if status[k] == ASLEEP {
                        (v[k], w[k]) = (Vec3::zeros(), Vec3::zeros());
                    }
                }
            });
        if let Some(mut predicted) = self.scratch.predicted.take() {
            self.hold_sleepers(&mut predicted);
            self.scratch.predicted = Some(predicted);
        }
    }

    /// Undoes the opening kick and drift of every sleeper in the packed records (it stays
    /// where it is, at rest) and takes the largest displacement since the neighbour build
    /// from the records as they now are, so that the neighbour list is rebuilt at the same
    /// step whether the kick came from the gather or (after a restart) from a pass of its own.
    pub(super) fn hold_sleepers(&mut self, predicted: &mut super::integrate::Predicted) {
        let Some(sl) = &self.sleep else { return };
        let (p, status) = (&self.particles, &sl.state.status);
        let reference = self.neighbors.reference_positions(p.len());
        let moved2 = self
            .scratch
            .records_mut(p.len())
            .with_min_len(4096)
            .map(|(i, (s, m))| {
                if status[i] == ASLEEP {
                    s.x = p.position[i];
                    *m = Motion {
                        v: Vec3::zeros(),
                        w: Vec3::zeros(),
                        s: 0.0,
                        ..*m
                    };
                }
                reference.map_or(0.0, |r| (s.x - r[i]).norm_squared())
            })
            .reduce(|| 0.0, f64::max);
        if predicted.moved2.is_some() {
            predicted.moved2 = Some(moved2);
        }
    }
}

/// Before the pair kernel: the frozen force of every pair that starts being skipped (both
/// particles asleep now, not both in the last evaluation) is added to its sleepers, and that
/// of every pair that stops being skipped is taken from the one still asleep; then the
/// statuses are those of this evaluation. The forces come from the law for the two at rest at
/// `position` (the particles' end-of-step positions, where every sleeper is held: a particle
/// that just woke is still there, though its record has moved on by a half kick), so that a
/// release takes back exactly what the freeze added.
/// Serial over the pairs that changed, in list order, so the sums do not depend on
/// the thread count.
pub(super) fn freeze_and_release(
    kernel: &PairKernel<'_>,
    pair_i: &[u32],
    pair_j: &[u32],
    history: &[Vec3],
    position: &[Vec3],
    st: &mut SleepState,
) {
    if !st.changed() {
        return;
    }
    let skipped = |s: &[u8], i: usize, j: usize| s[i] & s[j] == ASLEEP;
    let (status, evaluated) = (&st.status, &st.evaluated);
    let changed: Vec<usize> = (0..pair_i.len())
        .into_par_iter()
        .with_min_len(8192)
        .filter(|&k| {
            let (i, j) = (pair_i[k] as usize, pair_j[k] as usize);
            skipped(status, i, j) != skipped(evaluated, i, j)
        })
        .collect();
    for k in changed {
        let (i, j) = (pair_i[k] as usize, pair_j[k] as usize);
        let f = kernel.pair_force_at_rest(i, j, position[i], position[j], history[k]);
        if skipped(&st.status, i, j) {
            st.frozen[i] += f;
            st.frozen[j] -= f;
        } else {
            if st.status[i] == ASLEEP {
                st.frozen[i] -= f;
            }
            if st.status[j] == ASLEEP {
                st.frozen[j] += f;
            }
        }
    }
    st.evaluated.copy_from_slice(&st.status);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::material::{PairCoefficients, test_soil};
    use crate::dem::simulation::SimConfig;
    use crate::dem::sleep::SleepSettings;
    use crate::dem::surface::PlaneWall;

    /// A 4 × 4 × 4 block of cohesive, well damped grains settling on a floor.
    fn block() -> Simulation {
        let set = test_soil(PairCoefficients {
            restitution: 0.1,
            static_friction: 0.5,
            rolling_friction: 0.1,
            surface_energy: 0.5,
        });
        let r = 0.004;
        let config = SimConfig::new(2e-5, 0.2 * r, Vec3::repeat(-0.1), Vec3::repeat(0.1));
        let mut sim = Simulation::new(config, set).unwrap();
        for k in 0..64 {
            let (a, b, c) = (k % 4, k / 4 % 4, k / 16);
            // Staggered a little, so the block settles into a packing, not a column stack.
            let x = Vec3::new(a as f64, b as f64, c as f64) * 2.2 * r
                + Vec3::new(0.3 * r * (c % 2) as f64, 0.3 * r * (c % 2) as f64, 1.1 * r);
            sim.add_particle(x, r * (1.0 + 0.01 * (k % 5) as f64), 0, 0)
                .unwrap();
        }
        sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), 0));
        sim.run(6000).unwrap();
        sim
    }

    #[test]
    fn a_sleepers_evaluated_plus_frozen_force_is_its_net_force() {
        let mut sim = block();
        sim.set_sleep(Some(SleepSettings {
            calm_steps: 20,
            ..SleepSettings::default()
        }))
        .unwrap();
        sim.run(400).unwrap();
        let sleepers: Vec<usize> = (0..64).filter(|&i| sim.is_asleep(i)).collect();
        assert!(sleepers.len() > 32, "{} of 64 asleep", sleepers.len());
        // Every pair evaluated afresh, at the same positions.
        let mut all = sim.clone();
        all.sleep = None;
        all.forces_valid = false;
        all.setup().unwrap();
        let weight = sim.particles.mass[0] * 9.81;
        for &i in &sleepers {
            let (ours, full) = (sim.net_force(i), all.particles.force[i]);
            assert!(
                (ours - full).norm() < 1e-6 * weight,
                "particle {i}: {ours:?} vs {full:?}"
            );
            // The evaluated force alone misses the pairs with other sleepers.
        }
        let missing = sleepers
            .iter()
            .map(|&i| (sim.particles.force[i] - all.particles.force[i]).norm())
            .fold(0.0, f64::max);
        assert!(missing > 0.1 * weight, "{missing}");
    }
}
