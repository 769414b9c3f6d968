//! Stage: the per-particle gather: row sums, shares as second particle, wall and mesh
//! contacts (`boundaries`), then (integrating) the closing half kick and the next step's
//! opening kick and drift (`integrate`).

use super::Simulation;
use super::boundaries::{Boundaries, BoundaryForce, WallSlot};
use super::integrate::{Domain, Predicted, State, StateChunk, kick_and_drift};
use crate::dem::kernel::{Motion, PairToJ, fill_inverse_spins};
use crate::dem::mesh::Vec3;
use crate::dem::simulation::WALL_SLOTS;
use crate::error::{Error, Result};
use rayon::prelude::*;

impl Simulation {
    /// The gather over all particles for the forces the pair kernel left; `integrate`: end
    /// the step and make the next step's opening kick and drift (see [`Predicted`]).
    pub(super) fn gather(&mut self, dt_history: f64, gap: f64, integrate: bool) -> Result<()> {
        let n_mat = self.materials.len();
        // 2. Gather per particle: the row sums, then pairs as second particle, walls, meshes;
        // then (integrating) the closing half kick into the particles, and the next step's
        // opening kick and drift into the packed records.
        let nl = &self.neighbors;
        let scratch = &mut self.scratch;
        let skin = nl.skin;
        let (sphere, walls) = (&scratch.sphere, &self.walls);
        scratch
            .wall_reach
            .refresh(sphere, walls, gap, skin, nl.builds, |i| {
                !nl.triangles(i).is_empty() || !nl.cross_shares(i).is_empty()
            });
        let shares = &scratch.shares;
        let bounds = Boundaries {
            laws: &scratch.laws,
            n_mat,
            reach: &scratch.wall_reach,
            walls: &self.walls,
            meshes: &self.meshes,
            nl,
            dt: dt_history,
            gap,
        };
        let max_overlap = self.config.max_overlap_fraction;
        let domain = (self.config.domain_min, self.config.domain_max);
        let limits = Domain::new(domain);
        let (h, dt) = (0.5 * dt_history, dt_history);
        let n = self.particles.len();
        // Move the outputs out so the inputs can be borrowed alongside them.
        let mut state = State {
            position: std::mem::take(&mut self.particles.position),
            velocity: std::mem::take(&mut self.particles.velocity),
            omega: std::mem::take(&mut self.particles.omega),
            force: std::mem::take(&mut self.particles.force),
            torque: std::mem::take(&mut self.particles.torque),
            rolling_limit: std::mem::take(&mut self.particles.rolling_limit),
        };
        let p = &self.particles;
        let reference = nl.reference_positions(n);
        // The old wall-slot counts stay readable during the gather (new ones go to a second
        // buffer): a particle with wall contacts a few places ahead has its slots prefetched,
        // since few particles have any and their slot arrays are cold.
        let old_count = std::mem::take(&mut self.slot_count);
        let mut new_count = std::mem::take(&mut scratch.slot_count_next);
        new_count.clear();
        new_count.resize(old_count.len(), 0);
        let slots_at = self.slots.as_ptr() as usize;
        const AHEAD: usize = 32;
        const CHUNK: usize = 512;
        scratch
            .boundary_forces
            .resize_with(n.div_ceil(CHUNK), Vec::new);
        let report = state
            .par_chunks_mut(CHUNK)
            .zip(scratch.sphere.par_chunks_mut(CHUNK))
            .zip(scratch.motion.par_chunks_mut(CHUNK))
            .zip(self.slots.par_chunks_mut(CHUNK))
            .zip(new_count.par_chunks_mut(CHUNK))
            .zip(scratch.boundary_forces.par_iter_mut())
            .enumerate()
            .map(|(c, (((((q, sphere), motion), slots), new), listed))| {
                // A plain loop per chunk: the report stays in registers. Every slice cut to
                // the chunk's length, so that indexing them needs no bounds checks.
                let mut report = GatherReport::NONE;
                let n = sphere.len();
                let i0 = c * CHUNK;
                let (motion, slots, new) = (&mut motion[..n], &mut slots[..n], &mut new[..n]);
                let (qx, qv, qw) = (&mut q.x[..n], &mut q.v[..n], &mut q.w[..n]);
                let (qf, qt, ql) = (&mut q.f[..n], &mut q.t[..n], &mut q.l[..n]);
                let old = &old_count[i0..i0 + n];
                // Forces first, then (integrating) the kicks and drift in a loop of their
                // own: straight-line code, with no call inside to spill its registers.
                new.copy_from_slice(old);
                listed.clear();
                for k in 0..n {
                    let i = i0 + k;
                    // Looked ahead from every particle, busy or not: particles with wall
                    // contacts come in short runs, and one looked ahead from its busy
                    // neighbours only was often reached before its slots were.
                    if let Some(&c) = old_count.get(i + AHEAD)
                        && c > 0
                    {
                        let at =
                            slots_at + (i + AHEAD) * std::mem::size_of::<[WallSlot; WALL_SLOTS]>();
                        let end = at + c as usize * std::mem::size_of::<WallSlot>();
                        // Every line of the slots in use: one slot (80 bytes) spans two or three.
                        for line in (at & !63..end).step_by(64) {
                            crate::dem::prefetch(line as *const u8);
                        }
                        if let Some(m) = motion.get(k + AHEAD) {
                            crate::dem::prefetch((m as *const Motion).cast());
                        }
                    }
                    // Most particles need nothing here: no wall near, no mesh, no share.
                    if old[k] == 0 && !bounds.reach.busy(i) {
                        continue;
                    }
                    let s = &sphere[k];
                    // The rolling limit stays zero under the explicit models (every share and
                    // contact adds zero).
                    let (mut force, mut torque, mut rolling) = (qf[k], qt[k], ql[k]);
                    let pairs = nl.cross_shares(i);
                    if !pairs.is_empty() {
                        (force, torque, rolling) =
                            add_second_shares(force, torque, rolling, pairs, shares);
                    }
                    if !bounds.nothing_near(i, s, new[k]) {
                        let (slots, count) = (&mut slots[k], &mut new[k]);
                        let m = &motion[k];
                        let sums = (&mut force, &mut torque, &mut rolling);
                        let worst = bounds.contacts(i, s, m, p, slots, count, sums);
                        if worst > report.worst {
                            (report.worst, report.worst_at) = (worst, i);
                        }
                        listed.extend(slots[..*count as usize].iter().map(|s| BoundaryForce {
                            key: s.key,
                            force: s.force,
                            point: s.point,
                        }));
                    }
                    qf[k] = force;
                    qt[k] = torque;
                    ql[k] = rolling;
                }
                if integrate {
                    let q = StateChunk {
                        x: qx,
                        v: qv,
                        w: qw,
                        f: qf,
                        t: qt,
                        l: ql,
                    };
                    let (bad, moved2) =
                        kick_and_drift(i0, q, sphere, motion, reference, &limits, h, dt);
                    report.bad = report.bad.min(bad);
                    report.moved2 = report.moved2.max(moved2);
                    fill_inverse_spins(motion);
                }
                report
            })
            .reduce(|| GatherReport::NONE, GatherReport::merge);
        let (worst_wall, bad, moved2) =
            ((report.worst, report.worst_at), report.bad, report.moved2);
        scratch.predicted = integrate.then(|| Predicted {
            dt,
            domain,
            bad,
            moved2: reference.map(|_| moved2),
        });
        self.particles.position = state.position;
        self.particles.velocity = state.velocity;
        self.particles.omega = state.omega;
        self.particles.force = state.force;
        self.particles.torque = state.torque;
        self.particles.rolling_limit = state.rolling_limit;
        self.slot_count = new_count;
        scratch.slot_count_next = old_count;
        if worst_wall.0 > max_overlap {
            let i = worst_wall.1;
            let x = self.particles.position[i];
            return Err(Error::Simulation {
                step: self.step_count,
                time_s: self.time,
                message: format!(
                    "particle {} overlaps a wall or mesh by {:.1} % of its radius at ({:.4}, {:.4}, {:.4}) m (limit {:.0} %): \
                     the time step is too large for the stiffness, the tool moves too fast for the step, or a particle \
                     was created inside a boundary",
                    self.particles.id[i],
                    100.0 * worst_wall.0,
                    x.x,
                    x.y,
                    x.z,
                    100.0 * max_overlap
                ),
            });
        }
        Ok(())
    }
}

/// What a gather reports: the worst wall or mesh overlap ratio and its particle (the first
/// on ties), and the drift check (see [`drift_check`]).
#[derive(Clone, Copy)]
struct GatherReport {
    worst: f64,
    worst_at: usize,
    bad: usize,
    moved2: f64,
}

impl GatherReport {
    const NONE: Self = GatherReport {
        worst: 0.0,
        worst_at: usize::MAX,
        bad: usize::MAX,
        moved2: 0.0,
    };

    /// Reports of consecutive particle ranges, `a` before `b`.
    fn merge(a: Self, b: Self) -> Self {
        let (worst, worst_at) = if b.worst > a.worst {
            (b.worst, b.worst_at)
        } else {
            (a.worst, a.worst_at)
        };
        GatherReport {
            worst,
            worst_at,
            bad: a.bad.min(b.bad),
            moved2: a.moved2.max(b.moved2),
        }
    }
}

/// Adds the shares a particle receives as the second of its block-crossing pairs, in pair
/// order. Kept out of line so the sums stay in registers (inlined into the gather they were
/// spilled).
#[inline(never)]
fn add_second_shares(
    mut force: Vec3,
    mut torque: Vec3,
    mut rolling: f64,
    pairs: &[u32],
    shares: &[PairToJ],
) -> (Vec3, Vec3, f64) {
    for &k in pairs {
        let o = &shares[k as usize];
        force -= o.force;
        torque += o.torque_j;
        rolling += o.rolling_j;
    }
    (force, torque, rolling)
}
