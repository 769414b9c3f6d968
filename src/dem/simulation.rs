//! The stepping pipeline: the one place that orders the stages of a time step.
//!
//! Velocity Verlet: half kick → drift (+ mesh motion) → neighbour check → pair forces →
//! per-particle gather with wall/mesh contacts → half kick → boundary force records. The
//! gather also does the next step's half kick and drift into the kernel's packed records
//! (see `Predicted`), so a step makes two passes over the particles, not three.
//! The pair kernel (`kernel.rs`) adds in-block pairs to both particles and leaves a share per
//! block-crossing pair, gathered per particle in a fixed order, so the parallel loops need no
//! atomics and results do not depend on the thread count.

use crate::dem::contact::{
    self, ContactGeometry, LawConstants, PairFactors, rolling::rolling_torque,
};
use crate::dem::kernel::{
    Motion, PairKernel, PairToJ, Sphere, fill_inverse_spins, packed, packed_without_spin,
};
use crate::dem::material::{MaterialSet, rayleigh_time_step};
use crate::dem::mesh::Vec3;
use crate::dem::neighbor::NeighborList;
use crate::dem::particles::Particles;
use crate::dem::surface::{MovingMesh, PlaneWall, closest_point_on_triangle};
use crate::dem::wall_reach::WallReach;
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Largest allowed time step as a fraction of the Rayleigh step.
pub const MAX_STEP_FRACTION: f64 = 0.40;
/// Smallest allowed time step as a fraction of the Rayleigh step.
pub const MIN_STEP_FRACTION: f64 = 0.01;
/// Simultaneous wall/triangle contacts kept per particle (more are computed without history).
pub const WALL_SLOTS: usize = 6;

/// Settings of a run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SimConfig {
    /// Time step, s.
    pub time_step: f64,
    /// Gravitational acceleration, m/s².
    pub gravity: Vec3,
    /// Neighbour-list skin, m.
    pub skin: f64,
    /// Particles outside this box stop the run, m.
    pub domain_min: Vec3,
    /// Upper corner of the domain, m.
    pub domain_max: Vec3,
    /// Overlap beyond this fraction of the smaller radius stops the run.
    pub max_overlap_fraction: f64,
}

impl SimConfig {
    /// Defaults: gravity −9.81 ẑ, overlap guard 5 %, the given step, skin and domain.
    pub fn new(time_step: f64, skin: f64, domain_min: Vec3, domain_max: Vec3) -> Self {
        SimConfig {
            time_step,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            skin,
            domain_min,
            domain_max,
            max_overlap_fraction: 0.05,
        }
    }
}

/// Time step as `fraction` of the Rayleigh step of the smallest particle of each material
/// (SPEC §2.1); refuses fractions outside [1 %, 40 %].
pub fn time_step_from_fraction(
    materials: &MaterialSet,
    smallest_radius: &[(usize, f64)],
    fraction: f64,
) -> Result<f64> {
    if !(MIN_STEP_FRACTION..=MAX_STEP_FRACTION).contains(&fraction) {
        return Err(Error::field(
            "settings",
            "time_step_fraction",
            format!(
                "is {fraction}: it must lie in [{MIN_STEP_FRACTION}, {MAX_STEP_FRACTION}] of the Rayleigh step; above 40 % \
                 Hertz contacts are not resolved and the packing explodes"
            ),
        ));
    }
    let t = smallest_radius
        .iter()
        .map(|&(m, r)| rayleigh_time_step(r, materials.material(m)))
        .fold(f64::INFINITY, f64::min);
    if !t.is_finite() {
        return Err(Error::Input {
            file: "settings".into(),
            message: "no particles to size the time step from".into(),
        });
    }
    Ok(fraction * t)
}

/// One wall or triangle contact remembered by a particle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WallSlot {
    /// Which boundary: `PLANE | wall` or `(mesh << 32) | triangle`.
    pub key: u64,
    /// Tangential displacement, m.
    pub history: Vec3,
    /// Force on the boundary in the last step, N.
    pub force: Vec3,
    /// Contact point, m.
    pub point: Vec3,
}

const PLANE: u64 = 1 << 63;
const EMPTY: WallSlot = WallSlot {
    key: u64::MAX,
    history: Vec3::new(0.0, 0.0, 0.0),
    force: Vec3::new(0.0, 0.0, 0.0),
    point: Vec3::new(0.0, 0.0, 0.0),
};

/// What a particle's wall or triangle contact gave its boundary in the last step, as the
/// gather lists it for the boundary sums.
#[derive(Debug, Clone, Copy)]
struct BoundaryForce {
    key: u64,
    force: Vec3,
    point: Vec3,
}

/// Former per-pair output, kept only so the checkpoint layout is unchanged (always empty now).
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
struct PairOut {
    force: Vec3,
    torque_i: Vec3,
    torque_j: Vec3,
}

/// Buffers reused from step to step (not part of the state: rebuilt on demand).
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// Shares of block-crossing pairs for their second particle, by share slot.
    shares: Vec<PairToJ>,
    /// What the pair kernel reads of each particle, packed (see [`Sphere`]).
    sphere: Vec<Sphere>,
    motion: Vec<Motion>,
    /// The next step's opening half kick and drift, done by the last gather (see
    /// [`Predicted`]); `sphere` and `motion` then hold the drifted state.
    predicted: Option<Predicted>,
    laws: Vec<LawConstants>,
    /// The wall-slot counts being written by the gather (swapped with the state's).
    slot_count_next: Vec<u8>,
    /// Which particles the gather tests against the plane walls.
    wall_reach: WallReach,
    /// The boundary forces of each gather chunk's particles, in particle order.
    boundary_forces: Vec<Vec<BoundaryForce>>,
    /// The largest radius (`None`: not known since the particles last changed).
    largest_radius: Option<f64>,
    /// The material of every particle, when they share one (`None`: not known since the
    /// particles last changed).
    one_material: Option<Option<u16>>,
}

impl Scratch {
    /// The packed records of `n` particles, to write in parallel.
    fn records_mut(
        &mut self,
        n: usize,
    ) -> impl IndexedParallelIterator<Item = (usize, (&mut Sphere, &mut Motion))> {
        self.sphere.resize(n, Sphere::default());
        self.motion.resize(n, Motion::default());
        self.sphere
            .par_iter_mut()
            .zip(self.motion.par_iter_mut())
            .enumerate()
    }
}

/// The opening half kick and drift of the coming step, done by the gather of the last step
/// as soon as a particle's force was known (one pass over the particles fewer per step):
/// the drifted state sits in the packed records, the particles keep the state at the end
/// of the step. Dropped by `particles_mut` and by the set-up that follows any change of the
/// particle set or boundaries (`setup` packs the records afresh); used only with the
/// settings it was made with.
#[derive(Debug, Clone, Copy)]
struct Predicted {
    /// Time step and domain it was made with.
    dt: f64,
    domain: (Vec3, Vec3),
    /// First particle that left the domain or is not finite (`usize::MAX`: none).
    bad: usize,
    /// Largest squared displacement since the neighbour build (`None`: no valid build).
    moved2: Option<f64>,
}

/// A DEM system: particles, boundaries, materials and the integrator state.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Simulation {
    /// Settings.
    pub config: SimConfig,
    /// Materials and pair coefficients.
    pub materials: MaterialSet,
    /// Particle state at the end of the last step (read with [`Simulation::particles`]).
    particles: Particles,
    /// Plane walls.
    pub walls: Vec<PlaneWall>,
    /// Moving meshes.
    pub meshes: Vec<MovingMesh>,
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    /// Always empty (see [`PairOut`]).
    pair_out: Vec<PairOut>,
    forces_valid: bool,
    #[serde(skip)]
    scratch: Scratch,
}

impl Simulation {
    /// An empty system.
    pub fn new(config: SimConfig, materials: MaterialSet) -> Result<Self> {
        if !(config.time_step.is_finite() && config.time_step > 0.0) {
            return Err(Error::field("settings", "time_step", "must be > 0 s"));
        }
        if !(config.skin.is_finite() && config.skin > 0.0) {
            return Err(Error::field("settings", "skin", "must be > 0 m"));
        }
        let skin = config.skin;
        Ok(Simulation {
            config,
            materials,
            particles: Particles::default(),
            walls: Vec::new(),
            meshes: Vec::new(),
            time: 0.0,
            step_count: 0,
            neighbors: NeighborList::new(skin),
            slot_count: Vec::new(),
            slots: Vec::new(),
            pair_out: Vec::new(),
            forces_valid: false,
            scratch: Scratch::default(),
        })
    }

    /// Adds a sphere at rest; returns its index.
    pub fn add_particle(
        &mut self,
        position: Vec3,
        radius: f64,
        material: usize,
        tag: u32,
    ) -> Result<usize> {
        let i = self
            .particles
            .push(&self.materials, position, radius, material, tag)?;
        self.slot_count.push(0);
        self.slots.push([EMPTY; WALL_SLOTS]);
        self.scratch.largest_radius = None;
        self.scratch.one_material = None;
        self.neighbors.invalidate();
        self.forces_valid = false;
        Ok(i)
    }

    /// Removes the particles with `keep[i] == false`. Contact histories are reset.
    pub fn retain_particles(&mut self, keep: &[bool]) -> Result<()> {
        if keep.len() != self.particles.len() {
            return Err(Error::Input {
                file: "retain".into(),
                message: "mask length differs from particle count".into(),
            });
        }
        self.particles.retain(keep);
        self.scratch.largest_radius = None;
        self.scratch.one_material = None;
        self.forget_contacts();
        Ok(())
    }

    /// After particles were removed or reordered: every contact history (pairs, walls) goes,
    /// and forces are recomputed at the next step.
    fn forget_contacts(&mut self) {
        let n = self.particles.len();
        self.slot_count = vec![0; n];
        self.slots = vec![[EMPTY; WALL_SLOTS]; n];
        self.neighbors.clear();
        self.forces_valid = false;
    }

    /// Stores the particles along a Morton (Z-order) curve through cells one particle
    /// diameter wide, so that neighbours in space sit close in memory in all three directions;
    /// ids are kept. Like [`Simulation::retain_particles`] it resets contact histories: call
    /// it on a new system, before any index is kept elsewhere.
    pub fn sort_spatially(&mut self) {
        let p = &self.particles;
        if p.is_empty() {
            return;
        }
        let cell = 2.0 * p.radius_range().1;
        let lo = p
            .position
            .iter()
            .fold(Vec3::repeat(f64::INFINITY), |a, x| a.inf(x));
        let key = |x: &Vec3| {
            let c = (x - lo) / cell;
            morton(c.x as u64, c.y as u64, c.z as u64)
        };
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by_key(|&k| key(&p.position[k]));
        self.particles.permute(&order);
        self.forget_contacts();
    }

    /// Adds a plane wall; returns its index.
    pub fn add_wall(&mut self, wall: PlaneWall) -> usize {
        self.walls.push(wall);
        self.forces_valid = false;
        self.walls.len() - 1
    }

    /// Adds a moving mesh; returns its index.
    pub fn add_mesh(&mut self, mesh: MovingMesh) -> usize {
        self.meshes.push(mesh);
        self.neighbors.invalidate();
        self.forces_valid = false;
        self.meshes.len() - 1
    }

    /// The particles, as of the end of the last step.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// The particles, to edit between steps (initial conditions, tags, a test's set-up).
    pub fn particles_mut(&mut self) -> &mut Particles {
        // The next step's head start (see `Predicted`) came from the particles as they were,
        // and the wall flags from their radii.
        self.scratch.predicted = None;
        self.scratch.wall_reach.invalidate();
        self.scratch.largest_radius = None;
        self.scratch.one_material = None;
        &mut self.particles
    }

    /// Pairs currently in the neighbour list.
    pub fn neighbor_pairs(&self) -> usize {
        self.neighbors.pair_count()
    }

    /// Pairs of the neighbour list whose spheres touch or overlap (within touching distance
    /// plus the largest JKR cut-off gap): a statistic, computed on demand.
    pub fn pairs_in_contact(&self) -> usize {
        let p = &self.particles;
        let gap = self.largest_cutoff_gap();
        let nl = &self.neighbors;
        (0..nl.pair_count())
            .filter(|&k| {
                let (i, j) = (nl.pair_i[k] as usize, nl.pair_j[k] as usize);
                let reach = p.radius[i] + p.radius[j] + gap;
                (p.position[i] - p.position[j]).norm_squared() < reach * reach
            })
            .count()
    }

    /// A fingerprint of the state, bit for bit: FNV-1a over the particles' positions,
    /// velocities, spins, forces and torques and every wall's and mesh's force record (mesh
    /// torque and per-triangle forces included). Equal fingerprints after the same steps
    /// mean the same run; it is how a change that must not alter results is checked, and
    /// how 1 and 2 threads are seen to agree.
    pub fn state_hash(&self) -> u64 {
        let mut h = crate::dem::Fingerprint::default();
        let mut add = |v: &Vec3| h.vec3(v);
        let p = &self.particles;
        for c in [&p.position, &p.velocity, &p.omega, &p.force, &p.torque] {
            c.iter().for_each(&mut add);
        }
        self.walls.iter().for_each(|w| add(&w.force));
        for m in &self.meshes {
            add(&m.force);
            add(&m.torque);
            m.triangle_force.iter().for_each(&mut add);
        }
        h.value()
    }

    /// Neighbour-list builds so far.
    pub fn neighbor_builds(&self) -> u64 {
        self.neighbors.builds
    }

    /// Sets velocities of particles (e.g. initial conditions) and marks forces stale.
    pub fn invalidate_forces(&mut self) {
        self.forces_valid = false;
    }

    /// Largest JKR cut-off gap of any pair present, m (0 without cohesion).
    fn largest_cutoff_gap(&self) -> f64 {
        self.cutoff_gap_for(self.particles.radius_range().1)
    }

    /// [`Simulation::largest_cutoff_gap`] for the largest radius `r_max`.
    fn cutoff_gap_for(&self, r_max: f64) -> f64 {
        let n = self.materials.len();
        let mut gap: f64 = 0.0;
        for a in 0..n {
            for b in 0..n {
                let k = self.materials.constants(a, b);
                if k.surface_energy > 0.0 {
                    // |δ_c| grows with R*; bound it with the largest R* (a wall: R* = r_max).
                    let dc = contact::jkr::cutoff_overlap(k.e_star, r_max, k.surface_energy);
                    gap = gap.max(-dc);
                }
            }
        }
        gap
    }

    /// Checks the time step against the Rayleigh step and the skin against the JKR range.
    fn check_settings(&self) -> Result<()> {
        let p = &self.particles;
        let t_r = (0..p.len())
            .map(|i| {
                rayleigh_time_step(p.radius[i], self.materials.material(p.material[i] as usize))
            })
            .fold(f64::INFINITY, f64::min);
        if t_r.is_finite() && self.config.time_step > MAX_STEP_FRACTION * t_r * (1.0 + 1e-9) {
            return Err(Error::field(
                "settings",
                "time_step",
                format!(
                    "{:.3e} s is {:.0} % of the Rayleigh step {:.3e} s of the smallest particle; at most 40 % is allowed \
                     (choose a smaller time-step fraction)",
                    self.config.time_step,
                    100.0 * self.config.time_step / t_r,
                    t_r
                ),
            ));
        }
        let gap = self.largest_cutoff_gap();
        if self.config.skin <= 2.0 * gap {
            return Err(Error::field(
                "settings",
                "skin",
                format!(
                    "{:.3e} m does not exceed twice the JKR cut-off gap {:.3e} m: attraction across the gap would be missed",
                    self.config.skin, gap
                ),
            ));
        }
        Ok(())
    }

    /// Computes forces without advancing (first step, or after the system changed).
    fn setup(&mut self) -> Result<()> {
        self.check_settings()?;
        self.neighbors.skin = self.config.skin;
        self.pack_records();
        self.neighbors.build(&self.scratch.sphere, &self.meshes);
        // dt = 0: evaluate forces without adding to the tangential springs.
        let gap = self.largest_cutoff_gap();
        self.compute_forces(0.0, gap, false)?;
        self.forces_valid = true;
        Ok(())
    }

    /// Advances `n` steps.
    pub fn run(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Advances one time step.
    pub fn step(&mut self) -> Result<()> {
        if !self.forces_valid {
            self.setup()?;
        }
        let dt = self.config.time_step;
        // Two parallel passes per step (pair kernel; gather + closing kick + the next
        // step's opening kick and drift): each fork-join is a chance for a worker to lose
        // its core on a shared machine. The opening kick and drift has a pass of its own
        // only after the particles were edited.
        let domain = (self.config.domain_min, self.config.domain_max);
        let predicted = match self.scratch.predicted.take() {
            Some(p)
                if p.dt == dt
                    && p.domain == domain
                    && self.scratch.sphere.len() == self.particles.len() =>
            {
                p
            }
            _ => self.kick_drift(0.5 * dt, dt),
        };
        self.check_drift(&predicted)?;
        let moved = predicted.moved2.map(f64::sqrt);
        for m in &mut self.meshes {
            m.advance(dt);
        }
        // The largest radius is remembered until the particles change: scanning every
        // radius each step was a third of the step's serial part.
        let p = &self.particles;
        let r_max = *self
            .scratch
            .largest_radius
            .get_or_insert_with(|| p.radius_range().1);
        let gap = self.cutoff_gap_for(r_max);
        let margin = self.config.skin - 2.0 * gap;
        if self
            .neighbors
            .needs_rebuild_after(moved, self.particles.len(), &self.meshes, margin)
        {
            self.neighbors.build(&self.scratch.sphere, &self.meshes);
        }
        self.compute_forces(dt, gap, true)?;
        self.time += dt;
        self.step_count += 1;
        Ok(())
    }

    /// The packed records of the particles as they are (before a force evaluation that is
    /// not part of a step).
    fn pack_records(&mut self) {
        let p = &self.particles;
        self.scratch
            .records_mut(p.len())
            .with_min_len(4096)
            .for_each(|(i, (s, m))| {
                (*s, *m) = packed(
                    p.position[i],
                    p.radius[i],
                    p.velocity[i],
                    p.mass[i],
                    p.omega[i],
                )
            });
        self.scratch.predicted = None;
    }

    /// The opening half kick and drift of a step in a pass of its own (after the particles
    /// were edited): packed records of the drifted state, particles unchanged.
    fn kick_drift(&mut self, h: f64, dt: f64) -> Predicted {
        let domain = (self.config.domain_min, self.config.domain_max);
        let limits = Domain::new(domain);
        let p = &self.particles;
        let reference = self.neighbors.reference_positions(p.len());
        let (bad, moved2) = self
            .scratch
            .records_mut(p.len())
            .with_min_len(2048)
            .map(|(i, (s, m))| {
                (*s, *m) = drifted(
                    p.position[i],
                    p.velocity[i],
                    p.omega[i],
                    &p.force[i],
                    &p.torque[i],
                    p.mass[i],
                    p.radius[i],
                    h,
                    dt,
                );
                fill_inverse_spins(std::slice::from_mut(m));
                drift_check(i, &s.x, &limits, reference.map(|r| &r[i]))
            })
            .reduce(|| (usize::MAX, 0.0), merge_drift);
        Predicted {
            dt,
            domain,
            bad,
            moved2: reference.map(|_| moved2),
        }
    }

    /// The error of a drift that took a particle out of the domain or made it non-finite.
    fn check_drift(&self, d: &Predicted) -> Result<()> {
        if d.bad == usize::MAX {
            return Ok(());
        }
        let (lo, hi) = d.domain;
        let x = self.scratch.sphere[d.bad].x;
        let v = self.scratch.motion[d.bad].v;
        let id = self.particles.id[d.bad];
        let message = if x.iter().all(|c| c.is_finite()) {
            format!(
                "particle {} left the domain at ({:.4}, {:.4}, {:.4}) m with speed {:.3} m/s (domain {:?}..{:?}); \
                 an ejection usually means overlaps too large for the stiffness: reduce the time-step fraction, \
                 or check the initial packing and the boundaries",
                id,
                x.x,
                x.y,
                x.z,
                v.norm(),
                lo.as_slice(),
                hi.as_slice()
            )
        } else {
            format!(
                "particle {} has a non-finite position or velocity: the time step is probably too large for the \
                 contact stiffness (reduce the time-step fraction of the Rayleigh step)",
                id
            )
        };
        Err(Error::Simulation {
            step: self.step_count,
            time_s: self.time,
            message,
        })
    }

    /// Pair kernel, then per-particle gather with walls and meshes, then boundary records,
    /// for the state in the packed records. `dt_history` is the increment of the tangential
    /// springs (0 in setup); `gap` the largest JKR cut-off gap. `integrate`: as soon as a
    /// particle's force is known, the gather ends its step (closing half kick, the result
    /// stored in the particles) and makes the next step's opening kick and drift.
    fn compute_forces(&mut self, dt_history: f64, gap: f64, integrate: bool) -> Result<()> {
        if !self.pair_out.is_empty() {
            // Left by a checkpoint of the former layout: no longer used.
            self.pair_out = Vec::new();
        }
        let p = &self.particles;
        let one_material = *self.scratch.one_material.get_or_insert_with(|| {
            let (&first, rest) = p.material.split_first()?;
            rest.iter().all(|&m| m == first).then_some(first)
        });
        let materials = &self.materials;
        let n_mat = materials.len();
        let scratch = &mut self.scratch;
        scratch.laws.clear();
        scratch.laws.extend((0..n_mat * n_mat).map(|k| {
            let c = materials.constants(k / n_mat, k % n_mat);
            LawConstants::new(c, &PairFactors::new(c))
        }));
        let p = &self.particles;
        let nl = &mut self.neighbors;
        nl.ensure_cross(p.len());
        scratch.shares.resize(nl.cross_count(), PairToJ::default());

        // 1. Pair kernel over blocks of rows, each block's pairs as one stream in list order:
        // a particle's force and torque are summed in a fixed order (gravity first, then its
        // pairs in list order) and the share of a block-crossing pair's second particle is
        // left in `shares`. Blocks are split recursively into disjoint slices, so there is no
        // sharing and no allocation.
        let mut out_force = std::mem::take(&mut self.particles.force);
        let mut out_torque = std::mem::take(&mut self.particles.torque);
        let p = &self.particles;
        let view = nl.kernel_view();
        let ctx = PairKernel {
            laws: &scratch.laws,
            n_mat,
            sphere: &scratch.sphere,
            motion: &scratch.motion,
            material: &p.material,
            row_start: view.row_start,
            pair_i: view.pair_i,
            pair_j: view.pair_j,
            cross_slot: view.cross_slot,
            block_slot_start: view.block_slot_start,
            one_law: one_material.map(|m| (m as usize * (n_mat + 1)) as u32),
            gap,
            dt: dt_history,
            gravity: self.config.gravity,
            watch: self.config.max_overlap_fraction * (1.0 - 1e-9),
        };
        let n = p.len();
        let worst = ctx.rows(
            0,
            n,
            view.history,
            &mut scratch.shares,
            &mut out_force,
            &mut out_torque,
        );
        self.particles.force = out_force;
        self.particles.torque = out_torque;
        let p = &self.particles;
        if worst.0 > self.config.max_overlap_fraction {
            let (i, j) = (nl.pair_i[worst.1] as usize, nl.pair_j[worst.1] as usize);
            let x = self.scratch.sphere[i].x;
            return Err(Error::Simulation {
                step: self.step_count,
                time_s: self.time,
                message: format!(
                    "particles {} and {} overlap by {:.1} % of a radius near ({:.4}, {:.4}, {:.4}) m (limit {:.0} %): \
                     the time step is too large for the stiffness, or particles were created overlapping",
                    p.id[i],
                    p.id[j],
                    100.0 * worst.0,
                    x.x,
                    x.y,
                    x.z,
                    100.0 * self.config.max_overlap_fraction
                ),
            });
        }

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
                let (qf, qt) = (&mut q.f[..n], &mut q.t[..n]);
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
                    let (mut force, mut torque) = (qf[k], qt[k]);
                    let pairs = nl.cross_shares(i);
                    if !pairs.is_empty() {
                        (force, torque) = add_second_shares(force, torque, pairs, shares);
                    }
                    if !bounds.nothing_near(i, s, new[k]) {
                        let (slots, count) = (&mut slots[k], &mut new[k]);
                        let m = &motion[k];
                        let worst =
                            bounds.contacts(i, s, m, p, slots, count, &mut force, &mut torque);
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
                }
                if integrate {
                    let q = StateChunk {
                        x: qx,
                        v: qv,
                        w: qw,
                        f: qf,
                        t: qt,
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

        // 3. Boundary force records, summed in particle order (deterministic), from the
        // gather's lists: the particles' slot arrays are cold by now, and few have any.
        for w in &mut self.walls {
            w.force = Vec3::zeros();
        }
        for m in &mut self.meshes {
            m.force = Vec3::zeros();
            m.torque = Vec3::zeros();
            m.triangle_force.iter_mut().for_each(|f| *f = Vec3::zeros());
        }
        for s in self.scratch.boundary_forces.iter().flatten() {
            if s.key & PLANE != 0 {
                self.walls[(s.key & !PLANE) as usize].force += s.force;
            } else {
                let m = &mut self.meshes[(s.key >> 32) as usize];
                m.force += s.force;
                m.torque += (s.point - m.torque_reference).cross(&s.force);
                m.triangle_force[(s.key & 0xffff_ffff) as usize] += s.force;
            }
        }
        Ok(())
    }

    /// Saves the complete state (contact histories included) to `path`.
    pub fn save_checkpoint(&self, path: &std::path::Path) -> Result<()> {
        crate::dem::checkpoint::save(self, path)
    }

    /// Loads a state saved by [`Simulation::save_checkpoint`].
    pub fn load_checkpoint(path: &std::path::Path) -> Result<Self> {
        crate::dem::checkpoint::load(path)
    }
}

/// Interleaves the low 21 bits of three cell coordinates (Morton order).
fn morton(x: u64, y: u64, z: u64) -> u64 {
    fn spread(v: u64) -> u64 {
        let mut v = v & 0x1f_ffff;
        v = (v | v << 32) & 0x1f_0000_0000_ffff;
        v = (v | v << 16) & 0x1f_0000_ff00_00ff;
        v = (v | v << 8) & 0x100f_00f0_0f00_f00f;
        v = (v | v << 4) & 0x10c3_0c30_c30c_30c3;
        (v | v << 2) & 0x1249_2492_4924_9249
    }
    spread(x) | spread(y) << 1 | spread(z) << 2
}

/// The particle arrays a gather writes, moved out of [`Particles`] so that the rest can be
/// read alongside.
struct State {
    position: Vec<Vec3>,
    velocity: Vec<Vec3>,
    omega: Vec<Vec3>,
    force: Vec<Vec3>,
    torque: Vec<Vec3>,
}

/// Consecutive particles' entries of a [`State`].
struct StateChunk<'a> {
    x: &'a mut [Vec3],
    v: &'a mut [Vec3],
    w: &'a mut [Vec3],
    f: &'a mut [Vec3],
    t: &'a mut [Vec3],
}

impl State {
    fn par_chunks_mut(&mut self, n: usize) -> impl IndexedParallelIterator<Item = StateChunk<'_>> {
        self.position
            .par_chunks_mut(n)
            .zip(self.velocity.par_chunks_mut(n))
            .zip(self.omega.par_chunks_mut(n))
            .zip(self.force.par_chunks_mut(n))
            .zip(self.torque.par_chunks_mut(n))
            .map(|((((x, v), w), f), t)| StateChunk { x, v, w, f, t })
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

/// Opening half kick and drift of one particle, as packed records: v + F/m · h,
/// ω + T/I · h, x + v · dt (1/|ω| for the rolling torques is left to [`fill_inverse_spins`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn drifted(
    x: Vec3,
    v: Vec3,
    w: Vec3,
    force: &Vec3,
    torque: &Vec3,
    mass: f64,
    radius: f64,
    h: f64,
    dt: f64,
) -> (Sphere, Motion) {
    let v = v + force * (h / mass);
    let w = w + torque * (h / (0.4 * mass * radius * radius));
    let x = x + v * dt;
    packed_without_spin(x, radius, v, mass, w)
}

/// The gather's second loop over particles `i0..`: closing half kick of the step into the
/// state `q` (from its forces), then the next step's opening kick and drift into the
/// records, and the drift check of each (see [`drift_check`]), merged.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn kick_and_drift(
    i0: usize,
    q: StateChunk<'_>,
    sphere: &mut [Sphere],
    motion: &mut [Motion],
    reference: Option<&[Vec3]>,
    limits: &Domain,
    h: f64,
    dt: f64,
) -> (usize, f64) {
    let n = sphere.len();
    let (motion, qx, qv, qw) = (
        &mut motion[..n],
        &mut q.x[..n],
        &mut q.v[..n],
        &mut q.w[..n],
    );
    let (qf, qt) = (&q.f[..n], &q.t[..n]);
    let reference = reference.map(|r| &r[i0..i0 + n]);
    let (mut bad, mut moved2) = (usize::MAX, 0.0f64);
    for k in 0..n {
        let (s, m) = (&mut sphere[k], &mut motion[k]);
        let (force, torque) = (&qf[k], &qt[k]);
        let (x, mass, r) = (s.x, m.m, s.r);
        let v = m.v + force * (h / mass);
        let w = m.w + torque * (h / (0.4 * mass * r * r));
        (qx[k], qv[k], qw[k]) = (x, v, w);
        (*s, *m) = drifted(x, v, w, force, torque, mass, r, h, dt);
        let (b, d2) = drift_check(i0 + k, &s.x, limits, reference.map(|r| &r[k]));
        bad = bad.min(b);
        moved2 = moved2.max(d2);
    }
    (bad, moved2)
}

/// Whether particle `i`, drifted to `x`, is finite and inside the domain (`usize::MAX` if so,
/// else `i`), and its squared displacement since the neighbour build (from `reference`, its
/// position then).
#[inline(always)]
fn drift_check(i: usize, x: &Vec3, domain: &Domain, reference: Option<&Vec3>) -> (usize, f64) {
    let (lo, hi) = (&domain.lo, &domain.hi);
    // Inside finite bounds is finite (a NaN fails every comparison).
    let ok = (domain.finite || x.iter().all(|c| c.is_finite()))
        && x.x >= lo.x
        && x.y >= lo.y
        && x.z >= lo.z
        && x.x <= hi.x
        && x.y <= hi.y
        && x.z <= hi.z;
    let moved2 = reference.map_or(0.0, |r| (*x - r).norm_squared());
    (if ok { usize::MAX } else { i }, moved2)
}

/// The domain's bounds as [`drift_check`] reads them.
struct Domain {
    lo: Vec3,
    hi: Vec3,
    /// Both bounds finite.
    finite: bool,
}

impl Domain {
    fn new((lo, hi): (Vec3, Vec3)) -> Self {
        let finite = lo.iter().chain(hi.iter()).all(|c| c.is_finite());
        Domain { lo, hi, finite }
    }
}

/// Combines two [`drift_check`] results: the first bad particle, the largest displacement.
fn merge_drift(a: (usize, f64), b: (usize, f64)) -> (usize, f64) {
    (a.0.min(b.0), a.1.max(b.1))
}

/// Adds the shares a particle receives as the second of its block-crossing pairs, in pair
/// order. Kept out of line so the sums stay in registers (inlined into the gather they were
/// spilled).
#[inline(never)]
fn add_second_shares(
    mut force: Vec3,
    mut torque: Vec3,
    pairs: &[u32],
    shares: &[PairToJ],
) -> (Vec3, Vec3) {
    for &k in pairs {
        let o = &shares[k as usize];
        force -= o.force;
        torque += o.torque_j;
    }
    (force, torque)
}

/// A candidate wall/triangle contact found for one particle.
#[derive(Clone, Copy)]
struct Touch {
    key: u64,
    point: Vec3,
    dist: f64,
    face: bool,
    velocity: Vec3,
    material: u16,
}

/// What wall and mesh contacts read besides the particle.
struct Boundaries<'a> {
    /// Law constants per material pair, `laws[a * n_mat + b]` (the kernel's table): a wall
    /// contact would otherwise take three square roots per step to remake its factors.
    laws: &'a [LawConstants],
    n_mat: usize,
    /// Which particles may touch a wall.
    reach: &'a WallReach,
    walls: &'a [PlaneWall],
    meshes: &'a [MovingMesh],
    nl: &'a NeighborList,
    /// Increment of the tangential springs, s.
    dt: f64,
    /// Largest JKR cut-off gap, m.
    gap: f64,
}

impl Boundaries<'_> {
    /// True when particle `i` (its record `s`, `count` remembered wall contacts) is near no
    /// wall or mesh and remembers none: the common case inside a bed, decided inline so
    /// that [`Boundaries::contacts`] can stay out of line and the gather small.
    #[inline(always)]
    fn nothing_near(&self, i: usize, s: &Sphere, count: u8) -> bool {
        // Attraction may act across a small gap: look a little beyond touching.
        let range = s.r + self.gap;
        count == 0
            && self.nl.triangles(i).is_empty()
            && (!self.reach.may_touch(i)
                || self
                    .walls
                    .iter()
                    .all(|wall| (s.x - wall.point).dot(&wall.normal) >= range))
    }

    /// Wall and mesh contacts of particle `i`: finds them (one per smooth surface), carries
    /// histories, adds forces to `force`/`torque`, records the reaction in `slots`. Returns
    /// the worst overlap ratio.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn contacts(
        &self,
        i: usize,
        s: &Sphere,
        m: &Motion,
        p: &Particles,
        slots: &mut [WallSlot; WALL_SLOTS],
        count: &mut u8,
        force: &mut Vec3,
        torque: &mut Vec3,
    ) -> f64 {
        let (x, r, velocity, omega) = (s.x, s.r, m.v, m.w);
        let mat = p.material[i] as usize;
        let range = r + self.gap;
        let cands = self.nl.triangles(i);
        let mut touches: [Option<Touch>; 16] = [None; 16];
        let mut nt = 0usize;
        for (w, wall) in self.walls.iter().enumerate() {
            let dist = (x - wall.point).dot(&wall.normal);
            if dist < range && nt < touches.len() {
                touches[nt] = Some(Touch {
                    key: PLANE | w as u64,
                    point: x - wall.normal * dist,
                    dist,
                    face: true,
                    velocity: Vec3::zeros(),
                    material: wall.material,
                });
                nt += 1;
            }
        }
        let mut start = 0;
        while start < cands.len() {
            // One mesh at a time: a smooth surface gives one contact per local distance minimum.
            let mesh_id = cands[start].mesh;
            let mut end = start;
            while end < cands.len() && cands[end].mesh == mesh_id {
                end += 1;
            }
            let mesh = &self.meshes[mesh_id as usize];
            let first = nt;
            for c in &cands[start..end] {
                let [a, b, cc] = mesh.mesh.corners(c.triangle as usize);
                let (q, face) = closest_point_on_triangle(&x, &a, &b, &cc);
                let dist = (x - q).norm();
                if dist < range && nt < touches.len() {
                    touches[nt] = Some(Touch {
                        key: ((mesh_id as u64) << 32) | c.triangle as u64,
                        point: q,
                        dist,
                        face,
                        velocity: mesh.velocity(),
                        material: mesh.material,
                    });
                    nt += 1;
                }
            }
            dedupe_mesh_touches(&mut touches[first..nt], mesh, r);
            start = end;
        }

        // Carry histories: same key first, else inherit from a vanished contact on the same mesh
        // (a particle sliding across a shared edge keeps its spring).
        // Slots past `count` are empty: only the used ones are copied (the slot arrays are cold;
        // the gather prefetches them), one by one over the fixed slot count, so that the copy
        // stays inline instead of a call into the C library's memcpy.
        let old_n = *count as usize;
        let mut old = [EMPTY; WALL_SLOTS];
        for k in 0..WALL_SLOTS {
            if k < old_n {
                old[k] = slots[k];
            }
        }
        let mut used = [false; WALL_SLOTS];
        let mut new_n = 0usize;
        let mut worst: f64 = 0.0;
        for t in touches[..nt].iter().flatten() {
            let mut hist = Vec3::zeros();
            if let Some(k) = (0..old_n).find(|&k| !used[k] && old[k].key == t.key) {
                used[k] = true;
                hist = old[k].history;
            } else if t.key & PLANE == 0
                && let Some(k) = (0..old_n).find(|&k| {
                    !used[k]
                        && old[k].key & PLANE == 0
                        && old[k].key >> 32 == t.key >> 32
                        && !touches[..nt].iter().flatten().any(|u| u.key == old[k].key)
                })
            {
                used[k] = true;
                hist = old[k].history;
            }
            let n = (x - t.point) / t.dist.max(1e-300);
            let delta = r - t.dist;
            let arm = t.dist;
            let v_rel = velocity - (omega * arm).cross(&n) - t.velocity;
            let g = ContactGeometry {
                overlap: delta,
                normal: n,
                relative_velocity: v_rel,
                r_star: r,
                // The record's copy of the mass: the particle array is cold here.
                m_star: m.m,
            };
            let lc = &self.laws[mat * self.n_mat + t.material as usize];
            if let Some(c) = contact::pair_force_with(&lc.pair, &lc.factors, &g, &mut hist, self.dt)
            {
                *force += c.force;
                *torque += -n.cross(&c.tangential) * arm
                    + rolling_torque(lc.pair.rolling_friction, c.repulsive_normal, arm, &omega);
                worst = worst.max(delta / r);
                if new_n < WALL_SLOTS {
                    slots[new_n] = WallSlot {
                        key: t.key,
                        history: hist,
                        force: -c.force,
                        point: t.point,
                    };
                    new_n += 1;
                }
            }
        }
        for s in slots.iter_mut().take(old_n).skip(new_n) {
            *s = EMPTY;
        }
        *count = new_n as u8;
        worst
    }
}

/// Keeps one contact per local distance minimum of one mesh. An edge or vertex point q is
/// a true minimum only if every triangle containing q also finds q as its closest point; if
/// some triangle containing q has a closer point elsewhere, that triangle's own contact is
/// the minimum and q is dropped. Contacts at coinciding points are kept once. This is what
/// stops a sphere on a shared edge, a shared vertex or near a convex corner from being
/// pushed twice.
fn dedupe_mesh_touches(touches: &mut [Option<Touch>], mesh: &MovingMesh, radius: f64) {
    if touches.len() < 2 {
        return;
    }
    touches.sort_by(|a, b| {
        let (a, b) = (
            a.as_ref().map(|t| (!t.face, t.dist)),
            b.as_ref().map(|t| (!t.face, t.dist)),
        );
        a.partial_cmp(&b).unwrap_or(std::cmp::Ordering::Equal)
    });
    let eps = 1e-9 + 1e-7 * radius;
    // The touches as found (all present on entry), on the stack: this runs for most
    // particles near a mesh every step.
    let mut found = [None; 16];
    for (k, f) in found.iter_mut().enumerate() {
        // One by one, to stay inline (see `contacts`).
        if let Some(t) = touches.get(k) {
            *f = *t;
        }
    }
    let all = found[..touches.len()].iter().flatten();
    for k in 0..touches.len() {
        let Some(t) = touches[k] else { continue };
        let duplicate = touches[..k]
            .iter()
            .flatten()
            .any(|kept| (kept.point - t.point).norm() <= eps);
        let not_minimum = !t.face
            && all.clone().any(|u| {
                if (u.point - t.point).norm() <= eps {
                    return false;
                }
                let [a, b, c] = mesh.mesh.corners((u.key & 0xffff_ffff) as usize);
                let (q, _) = closest_point_on_triangle(&t.point, &a, &b, &c);
                (q - t.point).norm() <= eps
            });
        if duplicate || not_minimum {
            touches[k] = None;
        }
    }
}
