//! The stepping pipeline: the one place that orders the stages of a time step.
//!
//! Velocity Verlet: half kick → drift (+ mesh motion) → neighbour check → pair forces →
//! per-particle gather with wall/mesh contacts → half kick → boundary force records. The
//! gather also does the next step's half kick and drift into the kernel's packed records
//! (see `Predicted`), so a step makes two passes over the particles, not three.
//!
//! One stage per file, the way rapier splits its pipeline: `integrate` (kicks, drift, the
//! drift's guards), `crate::dem::neighbor` (the list and when to rebuild it), `pairs` (the
//! pair kernel of `crate::dem::kernel` and the overlap guard), `gather` (per-particle sums,
//! closing kick, next opening kick), `boundaries` (wall and mesh contacts, their records).
//! This file keeps the state, its mutators, the order of the stages and the settings' guards.
//! The pair kernel adds in-block pairs to both particles and leaves a share per
//! block-crossing pair, gathered per particle in a fixed order, so the parallel loops need no
//! atomics and results do not depend on the thread count.

use crate::dem::contact::{self, LawConstants, mindlin::TangentialModel, rolling::RollingModel};
use crate::dem::kernel::{Motion, PairToJ, Sphere, packed};
use crate::dem::material::{MaterialSet, rayleigh_time_step};
use crate::dem::mesh::Vec3;
use crate::dem::neighbor::NeighborList;
use crate::dem::particles::Particles;
use crate::dem::surface::{MovingMesh, PlaneWall};
use crate::dem::vector_units::VectorUnits;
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
    /// Which spin the rolling friction opposes between particles (EDEM's own-spin standard
    /// by default; against walls and meshes the two models agree).
    pub rolling_model: RollingModel,
    /// Which rule bounds the tangential force (EDEM's by default; LIGGGHTS's for cross-code
    /// checks). Left out of the config's own serialised form, whose JSON keys the result
    /// cache's passes (a pass key adds it where it is not EDEM's); the checkpoint stores it
    /// beside the config (format 6; older files read EDEM's, which they ran).
    #[serde(skip)]
    pub tangential_model: TangentialModel,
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
            rolling_model: RollingModel::OwnSpin,
            tangential_model: TangentialModel::Edem,
        }
    }
}

/// Time step as `fraction` of the Rayleigh step of the smallest particle of each material
/// (`docs/physics.md#time-step`); refuses fractions outside [1 %, 40 %].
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

mod boundaries;
mod gather;
mod integrate;
mod pairs;
mod stored;

pub use boundaries::WallSlot;
use boundaries::{BoundaryForce, EMPTY, PLANE};
use integrate::Predicted;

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

/// A DEM system: particles, boundaries, materials and the integrator state. Saved and
/// loaded through its versioned stored form (`stored.rs`), not field for field.
#[derive(Debug, Clone)]
pub struct Simulation {
    // Every field is private: the mutators below keep what depends on it (forces, the
    // neighbour list, the next step's head start, the wall contacts' keys) in step.
    config: SimConfig,
    materials: MaterialSet,
    /// Particle state at the end of the last step (read with [`Simulation::particles`]).
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    /// Simulated time, s.
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    forces_valid: bool,
    /// Which vector paths the steps take: how the state is computed, not part of it (not
    /// stored; the same bits either way).
    vector_units: VectorUnits,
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
            forces_valid: false,
            vector_units: VectorUnits::default(),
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

    /// Settings of the run.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Chooses the rolling model of the coming steps (see [`RollingModel`]): a pass may apply
    /// rolling friction as dry friction on a bed prepared with the explicit torque. Forces are
    /// evaluated afresh (the limits of the implicit model come with them).
    pub fn set_rolling_model(&mut self, model: RollingModel) {
        if model == self.config.rolling_model {
            return;
        }
        self.config.rolling_model = model;
        self.forces_valid = false;
        self.scratch.predicted = None;
        self.particles.rolling_limit.fill(0.0);
    }

    /// Sets the time step, s (a pass may step finer than the bed was prepared with); checked
    /// against the Rayleigh step like the initial one. Contact histories are displacements, so
    /// they carry over.
    pub fn set_time_step(&mut self, dt: f64) -> Result<()> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::field("settings", "time_step", "must be > 0 s"));
        }
        let before = self.config.time_step;
        self.config.time_step = dt;
        if let Err(e) = self.check_settings() {
            self.config.time_step = before;
            return Err(e);
        }
        Ok(())
    }

    /// Sets the overlap guard (fraction of the smaller radius beyond which a step fails); a
    /// guard only stops a run, so nothing else depends on it.
    pub fn set_max_overlap_fraction(&mut self, fraction: f64) {
        self.config.max_overlap_fraction = fraction;
    }

    /// Which vector paths the steps take ([`VectorUnits::Detect`] unless set).
    pub fn vector_units(&self) -> VectorUnits {
        self.vector_units
    }

    /// Chooses the vector paths of the coming steps: the results are the same bits either
    /// way, only the speed differs.
    pub fn set_vector_units(&mut self, units: VectorUnits) {
        self.vector_units = units;
    }

    /// Materials and pair coefficients.
    pub fn materials(&self) -> &MaterialSet {
        &self.materials
    }

    /// Replaces the pair coefficients (e.g. frictionless walls while a layer is compacted).
    /// The materials must be the same in number and density: the particles' masses and
    /// inertias are derived from them. Forces are recomputed at the next step.
    pub fn set_materials(&mut self, materials: MaterialSet) -> Result<()> {
        let same = materials.len() == self.materials.len()
            && (0..materials.len())
                .all(|m| materials.material(m).density == self.materials.material(m).density);
        if !same {
            return Err(Error::Input {
                file: "materials".into(),
                message: format!(
                    "the new material set ({} materials) differs from the system's ({}) in count or density; \
                     particles keep the masses of their material, so only coefficients may change",
                    materials.len(),
                    self.materials.len()
                ),
            });
        }
        self.materials = materials;
        self.forces_valid = false;
        Ok(())
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// Sets the clock (e.g. zero when a prepared bed starts its own run); the state is kept.
    pub fn set_clock(&mut self, time_s: f64, steps: u64) {
        self.time = time_s;
        self.step_count = steps;
    }

    /// The plane walls, with the force each received in the last step.
    pub fn walls(&self) -> &[PlaneWall] {
        &self.walls
    }

    /// Moves wall `i` (a piston, a shifted frame) to pass through `point` between steps: the
    /// next step sees it there (which particles may touch a wall is recomputed when one
    /// moved). Its normal, material and force record are the simulation's. Add and remove
    /// walls with [`Simulation::add_wall`] and [`Simulation::remove_wall`].
    pub fn move_wall(&mut self, i: usize, point: Vec3) -> Result<()> {
        let n = self.walls.len();
        let wall = self
            .walls
            .get_mut(i)
            .ok_or_else(|| Error::field("wall", "point", format!("wall {i} of {n}")))?;
        wall.point = point;
        Ok(())
    }

    /// Removes wall `i`; the walls after it move down one index, and so do the particles'
    /// remembered contacts with them (a contact with wall `i` is forgotten). Forces are
    /// recomputed at the next step.
    pub fn remove_wall(&mut self, i: usize) {
        if i >= self.walls.len() {
            return;
        }
        self.walls.remove(i);
        let i = i as u64;
        for (slots, count) in self.slots.iter_mut().zip(self.slot_count.iter_mut()) {
            let n = *count as usize;
            let mut kept = 0;
            for k in 0..n {
                let mut s = slots[k];
                if s.key & PLANE != 0 {
                    let w = s.key & !PLANE;
                    if w == i {
                        continue;
                    }
                    if w > i {
                        s.key = PLANE | (w - 1);
                    }
                }
                slots[kept] = s;
                kept += 1;
            }
            for s in slots.iter_mut().take(n).skip(kept) {
                *s = EMPTY;
            }
            *count = kept as u8;
        }
        self.forces_valid = false;
    }

    /// Keeps the first `n` walls (see [`Simulation::remove_wall`]).
    pub fn truncate_walls(&mut self, n: usize) {
        while self.walls.len() > n {
            self.remove_wall(self.walls.len() - 1);
        }
    }

    /// The moving meshes, with their force records.
    pub fn meshes(&self) -> &[MovingMesh] {
        &self.meshes
    }

    /// Changes mesh `i`'s motion from the next step on (the neighbour list follows a mesh's
    /// displacement; add meshes with [`Simulation::add_mesh`]). Its force records stay the
    /// simulation's own.
    pub fn set_mesh_motion(&mut self, i: usize, motion: crate::dem::surface::Motion) -> Result<()> {
        let n = self.meshes.len();
        let mesh = self
            .meshes
            .get_mut(i)
            .ok_or_else(|| Error::field("mesh", "motion", format!("mesh {i} of {n}")))?;
        mesh.motion = motion;
        Ok(())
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

    /// After an edit of the particles between steps: the forces, the next step's head start
    /// (see `Predicted`) and the wall flags came from the particles as they were, and are
    /// recomputed at the next step.
    fn particles_edited(&mut self) {
        self.forces_valid = false;
        self.scratch.predicted = None;
        self.scratch.wall_reach.invalidate();
        self.scratch.largest_radius = None;
        self.scratch.one_material = None;
    }

    /// Index check of the particle edits.
    fn particle(&self, i: usize, what: &str) -> Result<()> {
        if i < self.particles.len() {
            Ok(())
        } else {
            Err(Error::field(
                "particle",
                what,
                format!("particle {i} of {}", self.particles.len()),
            ))
        }
    }

    /// Sets particle `i`'s velocity, m/s (initial conditions, a test's kick).
    pub fn set_velocity(&mut self, i: usize, velocity: Vec3) -> Result<()> {
        self.particle(i, "velocity")?;
        self.particles.velocity[i] = velocity;
        self.particles_edited();
        Ok(())
    }

    /// Sets particle `i`'s angular velocity, rad/s.
    pub fn set_spin(&mut self, i: usize, omega: Vec3) -> Result<()> {
        self.particle(i, "omega")?;
        self.particles.omega[i] = omega;
        self.particles_edited();
        Ok(())
    }

    /// Sets particle `i`'s tag (a scenario's layer, marker or group: no physics, but an
    /// edit like any other, so that a run with it steps as one without).
    pub fn set_tag(&mut self, i: usize, tag: u32) -> Result<()> {
        self.particle(i, "tag")?;
        self.particles.tag[i] = tag;
        self.particles_edited();
        Ok(())
    }

    /// Gives particle `i` another material; its mass follows the new density.
    pub fn set_material(&mut self, i: usize, material: usize) -> Result<()> {
        self.particle(i, "material")?;
        if material >= self.materials.len() {
            return Err(Error::field(
                "particle",
                "material",
                format!(
                    "index {material} but only {} materials are defined",
                    self.materials.len()
                ),
            ));
        }
        let r = self.particles.radius[i];
        self.particles.material[i] = material as u16;
        self.particles.mass[i] =
            crate::dem::particles::sphere_mass(self.materials.material(material).density, r);
        self.particles_edited();
        Ok(())
    }

    /// Moves every particle by `shift`, m (a frame shifted with its walls: contacts and
    /// their histories are unchanged).
    pub fn translate_particles(&mut self, shift: Vec3) {
        for p in &mut self.particles.position {
            *p += shift;
        }
        self.particles_edited();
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
        // Only under implicit rolling, so that a run under the explicit models hashes as before.
        if self.config.rolling_model.is_implicit() {
            p.rolling_limit
                .iter()
                .for_each(|l| h.bytes(&l.to_le_bytes()));
        }
        h.value()
    }

    /// Neighbour-list builds so far.
    pub fn neighbor_builds(&self) -> u64 {
        self.neighbors.builds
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
        self.neighbors
            .build(&self.scratch.sphere, &self.meshes, self.vector_units.avx2());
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
            self.neighbors
                .build(&self.scratch.sphere, &self.meshes, self.vector_units.avx2());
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

    /// Pair kernel, then per-particle gather with walls and meshes, then boundary records,
    /// for the state in the packed records. `dt_history` is the increment of the tangential
    /// springs (0 in setup); `gap` the largest JKR cut-off gap. `integrate`: as soon as a
    /// particle's force is known, the gather ends its step (closing half kick, the result
    /// stored in the particles) and makes the next step's opening kick and drift.
    fn compute_forces(&mut self, dt_history: f64, gap: f64, integrate: bool) -> Result<()> {
        self.pair_forces(dt_history, gap)?;
        self.gather(dt_history, gap, integrate)?;
        self.record_boundary_forces();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::material::PairCoefficients;
    use crate::dem::mesh::TriMesh;
    use crate::dem::surface::Motion;

    fn one_grain_and_a_plate() -> Simulation {
        let set = crate::dem::material::test_soil(PairCoefficients {
            restitution: 0.5,
            static_friction: 0.5,
            rolling_friction: 0.05,
            surface_energy: 0.0,
        });
        let config = SimConfig::new(1e-6, 1e-3, Vec3::repeat(-0.1), Vec3::repeat(0.1));
        let mut sim = Simulation::new(config, set).unwrap();
        sim.add_particle(Vec3::zeros(), 0.0025, 0, 0).unwrap();
        let plate = TriMesh::cuboid(Vec3::new(0.01, -0.01, -0.01), Vec3::new(0.02, 0.01, 0.01));
        sim.add_mesh(MovingMesh::new(
            "plate",
            plate,
            0,
            Motion::Fixed,
            Vec3::zeros(),
        ));
        sim.run(2).unwrap();
        sim
    }

    #[test]
    fn the_state_hash_sees_a_mesh_triangle_force() {
        let a = one_grain_and_a_plate();
        let mut b = a.clone();
        assert_eq!(a.state_hash(), b.state_hash());
        b.meshes[0].triangle_force[3].x += 1e-3;
        assert_ne!(a.state_hash(), b.state_hash());
    }

    #[test]
    fn the_state_hash_sees_a_wall_force_and_a_wall_moves_only_by_index() {
        let mut a = one_grain_and_a_plate();
        a.add_wall(PlaneWall::new(Vec3::new(0.0, 0.0, -0.0025), Vec3::z(), 0));
        a.run(2).unwrap();
        let mut b = a.clone();
        b.walls[0].force.z = b.walls[0].force.z.next_down();
        assert_ne!(a.state_hash(), b.state_hash(), "a wall force one ulp off");
        let e = a.move_wall(1, Vec3::zeros()).unwrap_err().to_string();
        assert!(e.contains("wall 1 of 1"), "{e}");
        a.move_wall(0, Vec3::new(0.0, 0.0, -0.003)).unwrap();
        assert_eq!(a.walls()[0].point.z, -0.003);
    }

    #[test]
    fn a_typed_edit_checks_its_particle_and_keeps_the_mass_with_the_material() {
        let mut sim = one_grain_and_a_plate();
        let e = sim.set_velocity(1, Vec3::zeros()).unwrap_err().to_string();
        assert!(e.contains("particle 1 of 1"), "{e}");
        assert!(sim.set_material(0, sim.materials().len()).is_err());
        assert!(sim.set_mesh_motion(1, Motion::Fixed).is_err());
        let m = sim.materials().len() - 1;
        sim.set_material(0, m).unwrap();
        let r = sim.particles().radius()[0];
        let expected =
            sim.materials().material(m).density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        assert_eq!(sim.particles().mass()[0], expected);
        let before = sim.particles().position()[0];
        sim.translate_particles(Vec3::new(0.0, 0.0, 0.001));
        assert_eq!(
            sim.particles().position()[0],
            before + Vec3::new(0.0, 0.0, 0.001)
        );
    }
}
