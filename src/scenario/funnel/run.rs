//! The funnel test itself (SPEC §4): spec file, particle generation, discharge until the heap is
//! at rest, clog detection, and the angle measured with [`angle_of_repose`].
//!
//! Method:
//! 1. Particles of one soil layer (radii uniform in nominal × (1 ± spread)) are placed on a jittered
//!    lattice filling the funnel and, when the funnel is too small, the feed tube above it, clear of
//!    the shell. The orifice is open from the start: the fill is released at `t = 0` under gravity.
//! 2. Every `check_interval_s` the kinetic energy per particle is computed; particles whose centre is
//!    beyond the plate's radius are removed (they would fall off a real plate; removal resets the
//!    contact springs of all particles, which is why it is done only when it happens).
//! 3. The heap is at rest when, after `min_time_s`, the kinetic energy per particle is below
//!    `rest_kinetic_energy_per_particle_j` and the count of particles in the funnel did not change
//!    over the last interval; otherwise the run stops at `time_limit_s` with `settled = false`.
//! 4. Particles left in the funnel are normal when the heap has grown up to the orifice (the
//!    fixed-funnel method: the heap's apex closes the orifice). They mean a clog (an arch) when the
//!    heap's top stays below the orifice: `clogged = true` and a warning.
//! 5. The angle is measured from the particles below the orifice plane (the heap).

use crate::dem::mesh::{TriMesh, Vec3};
use crate::dem::simulation::{SimConfig, Simulation, time_step_from_fraction};
use crate::dem::surface::{Motion, MovingMesh};
use crate::error::{Error, Result};
use crate::scenario::funnel::geometry::FunnelGeometry;
use crate::scenario::funnel::repose_angle::{Heap, ReposeAngle, ReposeConfig, angle_of_repose};
use crate::scenario::packing::{LatticeFill, fill_lattice};
use crate::soil::SoilModel;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::Path;
use std::time::Instant;

/// Neighbour-list skin as a fraction of the smallest radius (as the bench bed).
const SKIN_FRACTION: f64 = 0.25;
/// Particles are created at least this multiple of the largest radius away from the shell.
const CLEARANCE_FACTOR: f64 = 1.05;
/// Attempts at growing a computed feed tube until the particles fit.
const FILL_ATTEMPTS: usize = 6;

/// The funnel test's settings as written in `calibration/funnel.json` (lengths in mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FunnelSpec {
    /// What this setup is.
    pub description: String,
    /// Free notes (defaults, provenance, choices).
    #[serde(default)]
    pub notes: Vec<String>,
    /// Inner diameter of the cone's top rim (and of the feed tube), mm.
    pub top_diameter_mm: f64,
    /// Orifice diameter, mm.
    pub orifice_diameter_mm: f64,
    /// Cone half-angle from the vertical, degrees.
    pub cone_half_angle_deg: f64,
    /// Height of the orifice above the plate, mm.
    pub orifice_height_mm: f64,
    /// Plate diameter, mm.
    pub plate_diameter_mm: f64,
    /// Feed tube above the rim, mm; absent: as tall as the particles need.
    #[serde(default)]
    pub feed_tube_height_mm: Option<f64>,
    /// Facets around the shell.
    pub mesh_segments: usize,
    /// Largest facet row along the wall, mm.
    pub mesh_row_mm: f64,
    /// Particle count; absent: sized from the heap (see `heap_height_diameters`).
    #[serde(default)]
    pub particles: Option<usize>,
    /// Sizing: the heap should be this many particle diameters high (capped at the orifice height).
    pub heap_height_diameters: f64,
    /// Sizing: flank angle assumed for the heap's volume, degrees (a low one gives a heap at least
    /// this high for every steeper material; the surplus stays in the funnel).
    pub sizing_angle_deg: f64,
    /// Sizing: solid fraction of the heap.
    pub sizing_packing_fraction: f64,
    /// Lattice pitch of the initial fill, in largest diameters (≥ 1).
    pub lattice_pitch_factor: f64,
    /// Time step as a fraction of the Rayleigh step.
    pub time_step_fraction: f64,
    /// Simulated-time limit, s.
    pub time_limit_s: f64,
    /// The heap is not tested for rest before this time, s.
    pub min_time_s: f64,
    /// Interval between rest checks (and progress reports), s.
    pub check_interval_s: f64,
    /// At rest below this kinetic energy (translational + rotational) per particle, J.
    pub rest_kinetic_energy_per_particle_j: f64,
    /// Angle extraction settings.
    #[serde(default)]
    pub repose: ReposeConfig,
    /// Write a `.vtp` of the heap and the funnel.
    pub save_vtk: bool,
    /// Write the profile PNG.
    pub save_plot: bool,
}

impl FunnelSpec {
    /// Reads and validates a funnel spec file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let spec: FunnelSpec = serde_json::from_str(&text).map_err(|e| Error::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        spec.validate(&path.display().to_string())?;
        Ok(spec)
    }

    /// Checks every field's range; errors name the source and the field.
    pub fn validate(&self, source: &str) -> Result<()> {
        let positive = [
            ("top_diameter_mm", self.top_diameter_mm),
            ("orifice_diameter_mm", self.orifice_diameter_mm),
            ("orifice_height_mm", self.orifice_height_mm),
            ("plate_diameter_mm", self.plate_diameter_mm),
            ("mesh_row_mm", self.mesh_row_mm),
            ("heap_height_diameters", self.heap_height_diameters),
            ("time_limit_s", self.time_limit_s),
            ("check_interval_s", self.check_interval_s),
            (
                "rest_kinetic_energy_per_particle_j",
                self.rest_kinetic_energy_per_particle_j,
            ),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::field(source, field, format!("is {v}; must be > 0")));
            }
        }
        if self.orifice_diameter_mm >= self.top_diameter_mm {
            return Err(Error::field(
                source,
                "orifice_diameter_mm",
                format!(
                    "is {} mm; must be smaller than top_diameter_mm ({} mm)",
                    self.orifice_diameter_mm, self.top_diameter_mm
                ),
            ));
        }
        if self.plate_diameter_mm <= self.top_diameter_mm {
            return Err(Error::field(
                source,
                "plate_diameter_mm",
                format!(
                    "is {} mm; must exceed top_diameter_mm ({} mm) so the heap has room",
                    self.plate_diameter_mm, self.top_diameter_mm
                ),
            ));
        }
        for (field, v) in [
            ("cone_half_angle_deg", self.cone_half_angle_deg),
            ("sizing_angle_deg", self.sizing_angle_deg),
        ] {
            if !(v > 0.0 && v < 90.0) {
                return Err(Error::field(
                    source,
                    field,
                    format!("is {v}°; must lie in (0°, 90°)"),
                ));
            }
        }
        if let Some(h) = self.feed_tube_height_mm
            && !(h.is_finite() && h >= 0.0)
        {
            return Err(Error::field(
                source,
                "feed_tube_height_mm",
                format!("is {h}; must be ≥ 0 (or absent to size it from the particle count)"),
            ));
        }
        if self.particles == Some(0) {
            return Err(Error::field(
                source,
                "particles",
                "is 0; give a positive count, or leave it out to size it from the heap height",
            ));
        }
        if self.mesh_segments < 16 {
            return Err(Error::field(
                source,
                "mesh_segments",
                format!("is {}; need at least 16 facets around", self.mesh_segments),
            ));
        }
        if !(self.sizing_packing_fraction > 0.0 && self.sizing_packing_fraction <= 0.74) {
            return Err(Error::field(
                source,
                "sizing_packing_fraction",
                format!("is {}; must lie in (0, 0.74]", self.sizing_packing_fraction),
            ));
        }
        if !(self.lattice_pitch_factor >= 1.0 && self.lattice_pitch_factor <= 2.0) {
            return Err(Error::field(
                source,
                "lattice_pitch_factor",
                format!(
                    "is {}; must lie in [1, 2] largest diameters (below 1 particles overlap)",
                    self.lattice_pitch_factor
                ),
            ));
        }
        if !(self.min_time_s.is_finite()
            && self.min_time_s >= 0.0
            && self.min_time_s < self.time_limit_s)
        {
            return Err(Error::field(
                source,
                "min_time_s",
                format!(
                    "is {}; must lie in [0, time_limit_s = {})",
                    self.min_time_s, self.time_limit_s
                ),
            ));
        }
        self.repose.validate()
    }

    /// The same test with every length multiplied by `factor` (for coarser particles).
    pub fn scaled(&self, factor: f64) -> FunnelSpec {
        let mut s = self.clone();
        s.top_diameter_mm *= factor;
        s.orifice_diameter_mm *= factor;
        s.orifice_height_mm *= factor;
        s.plate_diameter_mm *= factor;
        s.mesh_row_mm *= factor;
        s.feed_tube_height_mm = s.feed_tube_height_mm.map(|h| h * factor);
        s
    }

    /// The boundaries, SI, with a feed tube of `tube_height` m.
    pub fn geometry(&self, tube_height: f64) -> FunnelGeometry {
        FunnelGeometry {
            top_radius: 0.5e-3 * self.top_diameter_mm,
            orifice_radius: 0.5e-3 * self.orifice_diameter_mm,
            half_angle: self.cone_half_angle_deg.to_radians(),
            orifice_height: 1e-3 * self.orifice_height_mm,
            plate_radius: 0.5e-3 * self.plate_diameter_mm,
            tube_height,
        }
    }

    /// Particle count for nominal radius `radius` (m) and radius spread `spread`: the given one,
    /// or a cone of the target height at the sizing angle and packing fraction.
    pub fn particle_count(&self, radius: f64, spread: f64) -> usize {
        if let Some(n) = self.particles {
            return n;
        }
        let height = (self.heap_height_diameters * 2.0 * radius).min(1e-3 * self.orifice_height_mm);
        let tan = self.sizing_angle_deg.to_radians().tan();
        let heap_volume = PI * height.powi(3) / (3.0 * tan * tan);
        // Mean of r³ for r uniform in radius·(1 ± spread).
        let mean_volume = 4.0 / 3.0 * PI * radius.powi(3) * (1.0 + spread * spread);
        (self.sizing_packing_fraction * heap_volume / mean_volume).ceil() as usize
    }
}

/// One funnel test: a layer of a soil model, optionally at another particle radius, with a seed.
#[derive(Debug, Clone)]
pub struct FunnelRun {
    /// The soil model (materials of all layers and steel).
    pub model: SoilModel,
    /// Index of the layer whose particles are tested.
    pub layer: usize,
    /// The test's settings.
    pub spec: FunnelSpec,
    /// Nominal particle radius, m; `None`: the layer's.
    pub radius_m: Option<f64>,
    /// Seed of the radii and the lattice jitter.
    pub seed: u64,
}

impl FunnelRun {
    /// Runs the test (see [`run_funnel`]).
    pub fn run(&self, progress: impl FnMut(f64, f64)) -> Result<FunnelResult> {
        run_funnel(
            &self.model,
            self.layer,
            &self.spec,
            self.radius_m,
            self.seed,
            progress,
        )
    }
}

/// What a funnel test gives.
#[derive(Debug, Clone, Serialize)]
pub struct FunnelResult {
    /// Layer tested.
    pub layer: String,
    /// Nominal particle radius, m.
    pub particle_radius_m: f64,
    /// Seed.
    pub seed: u64,
    /// Angle of repose, degrees (NaN, written as `null`, when the heap could not be measured).
    pub angle_deg: f64,
    /// Spread of the flank angles, degrees (NaN when not measured).
    pub spread_deg: f64,
    /// Particles generated.
    pub particles: usize,
    /// Particles in the heap (below the orifice, on the plate) at the end.
    pub particles_in_heap: usize,
    /// Particles still inside the funnel or tube at the end.
    pub particles_in_funnel: usize,
    /// Particles that left the plate over its edge (removed).
    pub fell_off_plate: usize,
    /// The rest criterion was met before the time limit.
    pub settled: bool,
    /// At rest with particles held in the funnel above a heap that does not reach the orifice.
    pub clogged: bool,
    /// The heap's top reached the orifice (the fixed-funnel end state; material may stay inside).
    pub heap_reaches_orifice: bool,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall-clock time of the simulation, s.
    pub wall_s: f64,
    /// Time steps taken.
    pub steps: u64,
    /// Time step, s.
    pub time_step_s: f64,
    /// Kinetic energy per particle at the end, J.
    pub kinetic_energy_per_particle_j: f64,
    /// Height of the feed tube used, m.
    pub feed_tube_height_m: f64,
    /// The full measurement (flank fits), when the heap could be measured.
    pub repose: Option<ReposeAngle>,
    /// Anything the user should know about this run (clog, time limit, undersized heap).
    pub warnings: Vec<String>,
    /// Final centres of all particles, m (in the `.vtp`, not in `result.json`).
    #[serde(skip)]
    pub positions: Vec<[f64; 3]>,
    /// Final radii of all particles, m.
    #[serde(skip)]
    pub radii: Vec<f64>,
    /// Final velocities of all particles, m/s.
    #[serde(skip)]
    pub velocities: Vec<[f64; 3]>,
    /// Whether each particle belongs to the measured heap.
    #[serde(skip)]
    pub in_heap: Vec<bool>,
    /// The funnel shell, m.
    #[serde(skip)]
    pub shell: TriMesh,
    /// The plate as a disc (pictures only), m.
    #[serde(skip)]
    pub plate: TriMesh,
}

impl FunnelResult {
    /// Centres and radii of the heap's particles (what the angle was measured on).
    pub fn heap_particles(&self) -> (Vec<[f64; 3]>, Vec<f64>) {
        let idx = (0..self.positions.len()).filter(|&i| self.in_heap[i]);
        (
            idx.clone().map(|i| self.positions[i]).collect(),
            idx.map(|i| self.radii[i]).collect(),
        )
    }
}

/// Runs the funnel test for layer `layer` of `model` (see the module docs). `radius_m` overrides
/// the layer's nominal radius; `progress(t, ke)` is called every check interval with the simulated
/// time (s) and the kinetic energy per particle (J).
pub fn run_funnel(
    model: &SoilModel,
    layer: usize,
    spec: &FunnelSpec,
    radius_m: Option<f64>,
    seed: u64,
    mut progress: impl FnMut(f64, f64),
) -> Result<FunnelResult> {
    spec.validate("funnel spec")?;
    let soil = model.layers.get(layer).ok_or_else(|| Error::Input {
        file: "soil model".into(),
        message: format!(
            "layer index {layer} but the model has {} layers",
            model.layers.len()
        ),
    })?;
    let radius = radius_m.unwrap_or(soil.particle_radius_mm * 1e-3);
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Error::field(
            "command line",
            "radius_mm",
            format!("is {} mm; must be > 0", radius * 1e3),
        ));
    }
    let spread = model.radius_spread_percent / 100.0;
    let (r_min, r_max) = (radius * (1.0 - spread), radius * (1.0 + spread));
    let n_wanted = spec.particle_count(radius, spread);
    let mut warnings = Vec::new();
    let d = 2.0 * radius;
    let orifice_height = 1e-3 * spec.orifice_height_mm;
    if spec.heap_height_diameters * d > orifice_height * (1.0 + 1e-9) && spec.particles.is_none() {
        warnings.push(format!(
            "the orifice is only {:.1} particle diameters above the plate: the heap cannot reach the \
             {} diameters asked for (sized for {:.1})",
            orifice_height / d,
            spec.heap_height_diameters,
            orifice_height / d
        ));
    }
    let orifice_ratio = 1e-3 * spec.orifice_diameter_mm / d;
    if orifice_ratio < 5.0 {
        warnings.push(format!(
            "the orifice is {orifice_ratio:.1} particle diameters wide; below about 5 diameters \
             funnels tend to clog (arches), more so with cohesion"
        ));
    }

    let materials = model.material_set()?;
    let steel = model.steel_index();
    let dt = time_step_from_fraction(&materials, &[(layer, r_min)], spec.time_step_fraction)?;
    let pitch = 2.0 * r_max * spec.lattice_pitch_factor;
    let clearance = CLEARANCE_FACTOR * r_max;

    // Build and fill; grow a computed feed tube until everything fits.
    let base = spec.geometry(0.0);
    let mut tube_height = match spec.feed_tube_height_mm {
        Some(h) => 1e-3 * h,
        None => initial_tube_height(&base, n_wanted, pitch, clearance),
    };
    let mut attempt = 0;
    let (mut sim, geometry) = loop {
        let geometry = spec.geometry(tube_height);
        let mut sim = build_simulation(&geometry, materials.clone(), steel, dt, r_min, spec)?;
        let fill = LatticeFill {
            lo: Vec3::new(
                -geometry.top_radius,
                -geometry.top_radius,
                orifice_height + clearance,
            ),
            hi: Vec3::new(geometry.top_radius, geometry.top_radius, geometry.top_z()),
            radius,
            spread,
            material: layer,
            pitch_factor: spec.lattice_pitch_factor,
            fcc_packing_fraction: None,
            max_count: n_wanted,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let placed = fill_lattice(
            &mut sim,
            &fill,
            &mut rng,
            |p, _| geometry.holds(p, clearance),
            |_| 0,
        )?;
        if placed >= n_wanted {
            break (sim, geometry);
        }
        attempt += 1;
        if spec.feed_tube_height_mm.is_some() || attempt >= FILL_ATTEMPTS {
            return Err(Error::Input {
                file: "funnel spec".into(),
                message: format!(
                    "only {placed} of {n_wanted} particles fit the funnel and a {:.0} mm feed tube; \
                     make feed_tube_height_mm larger (or leave it out to size it), or ask for fewer particles",
                    tube_height * 1e3
                ),
            });
        }
        let per_layer = lattice_sites_per_layer(geometry.top_radius, pitch, clearance);
        let missing_layers = ((n_wanted - placed) as f64 / per_layer).ceil() + 2.0;
        tube_height += missing_layers * pitch;
    };

    let start = Instant::now();
    let plate_radius = geometry.plate_radius;
    let chunk = ((spec.check_interval_s / dt).round() as u64).max(1);
    let mut fell_off = 0usize;
    let mut in_funnel_before = usize::MAX;
    let mut settled = false;
    let mut ke = 0.0;
    while sim.time < spec.time_limit_s {
        sim.run(chunk)?;
        // Off the plate's edge: gone (a real plate would let them fall).
        let keep: Vec<bool> = sim
            .particles()
            .position
            .iter()
            .map(|p| p.x.hypot(p.y) <= plate_radius)
            .collect();
        let gone = keep.iter().filter(|k| !**k).count();
        if gone > 0 {
            sim.retain_particles(&keep)?;
            fell_off += gone;
        }
        let n = sim.particles().len().max(1);
        ke = sim.particles().kinetic_energy() / n as f64;
        progress(sim.time, ke);
        let in_funnel = count_in_funnel(&sim, &geometry);
        if sim.time >= spec.min_time_s
            && ke < spec.rest_kinetic_energy_per_particle_j
            && in_funnel == in_funnel_before
        {
            settled = true;
            break;
        }
        in_funnel_before = in_funnel;
    }
    let wall_s = start.elapsed().as_secs_f64();

    let p = &sim.particles();
    let positions: Vec<[f64; 3]> = p.position.iter().map(|x| [x.x, x.y, x.z]).collect();
    let in_funnel_mask: Vec<bool> = p.position.iter().map(|x| geometry.is_inside(x)).collect();
    let in_heap: Vec<bool> = p
        .position
        .iter()
        .zip(&in_funnel_mask)
        .map(|(x, &inside)| !inside && x.z < orifice_height)
        .collect();
    let particles_in_funnel = in_funnel_mask.iter().filter(|b| **b).count();
    let heap_top = (0..p.len())
        .filter(|&i| in_heap[i])
        .map(|i| p.position[i].z + p.radius[i])
        .fold(0.0, f64::max);
    // Particles hanging under an arch at the orifice lip are not a heap reaching it: a heap
    // whose top is at the orifice holds at least half a 45° cone of that height.
    let heap_count = in_heap.iter().filter(|b| **b).count();
    let cone_45 = std::f64::consts::PI * orifice_height.powi(3) / 3.0;
    let needed = 0.5 * spec.sizing_packing_fraction * cone_45
        / crate::scenario::packing::mean_sphere_volume(radius, spread);
    let heap_reaches_orifice = heap_top >= orifice_height - radius
        && heap_count >= spec.repose.min_particles
        && heap_count as f64 >= needed;
    let clogged = settled && particles_in_funnel > 0 && !heap_reaches_orifice;
    if clogged {
        warnings.push(format!(
            "CLOGGED: {particles_in_funnel} particles are held in the funnel by an arch while the heap's top \
             is {:.1} mm below the orifice; the heap is incomplete and its angle is not the material's \
             (widen the orifice relative to the particles, or use finer particles)",
            (orifice_height - heap_top) * 1e3
        ));
    }
    if !settled {
        warnings.push(format!(
            "NOT SETTLED: the time limit {} s was reached with {:.2e} J per particle ({} still in the funnel); \
             the angle is of a heap still forming",
            spec.time_limit_s, ke, particles_in_funnel
        ));
    }

    let (heap_pos, heap_rad): (Vec<[f64; 3]>, Vec<f64>) = (0..p.len())
        .filter(|&i| in_heap[i])
        .map(|i| (positions[i], p.radius[i]))
        .unzip();
    let heap = Heap {
        positions: &heap_pos,
        radii: &heap_rad,
        plate_z: 0.0,
    };
    let repose = match angle_of_repose(&heap, &spec.repose) {
        Ok(r) => Some(r),
        Err(e) if clogged || !settled => {
            warnings.push(format!("no angle measured: {e}"));
            None
        }
        Err(e) => {
            return Err(Error::Input {
                file: "funnel test".into(),
                message: format!(
                    "{e} ({} of {n_wanted} particles fell off the plate's edge, {particles_in_funnel} stayed in \
                     the funnel, {} s simulated)",
                    fell_off, sim.time
                ),
            });
        }
    };
    if let Some(r) = &repose
        && r.heap_height_m < spec.heap_height_diameters.min(orifice_height / d) * d * 0.8
    {
        warnings.push(format!(
            "the heap is only {:.1} particle diameters high (asked for {}); more particles give a \
             cleaner flank",
            r.heap_height_m / d,
            spec.heap_height_diameters
        ));
    }

    Ok(FunnelResult {
        layer: soil.name.clone(),
        particle_radius_m: radius,
        seed,
        angle_deg: repose.as_ref().map_or(f64::NAN, |r| r.angle_deg),
        spread_deg: repose.as_ref().map_or(f64::NAN, |r| r.spread_deg),
        particles: n_wanted,
        particles_in_heap: heap_pos.len(),
        particles_in_funnel,
        fell_off_plate: fell_off,
        settled,
        clogged,
        heap_reaches_orifice,
        sim_time_s: sim.time,
        wall_s,
        steps: sim.step_count,
        time_step_s: dt,
        kinetic_energy_per_particle_j: ke,
        feed_tube_height_m: geometry.tube_height,
        repose,
        warnings,
        positions,
        radii: p.radius.clone(),
        velocities: p.velocity.iter().map(|v| [v.x, v.y, v.z]).collect(),
        in_heap,
        shell: sim.meshes[0].mesh.clone(),
        plate: geometry.plate_mesh(spec.mesh_segments),
    })
}

/// An empty simulation with the plate wall and the funnel shell.
fn build_simulation(
    geometry: &FunnelGeometry,
    materials: crate::dem::MaterialSet,
    steel: usize,
    dt: f64,
    r_min: f64,
    spec: &FunnelSpec,
) -> Result<Simulation> {
    let reach = geometry.plate_radius + 0.05;
    let config = SimConfig::new(
        dt,
        SKIN_FRACTION * r_min,
        Vec3::new(-reach, -reach, -0.05),
        Vec3::new(reach, reach, geometry.top_z() + 0.1),
    );
    let mut sim = Simulation::new(config, materials)?;
    sim.add_wall(geometry.plate_wall(steel));
    let shell = geometry.shell_mesh(spec.mesh_segments, 1e-3 * spec.mesh_row_mm);
    sim.add_mesh(MovingMesh::new(
        "funnel",
        shell,
        steel,
        Motion::Fixed,
        Vec3::new(0.0, 0.0, geometry.orifice_height),
    ));
    Ok(sim)
}

fn count_in_funnel(sim: &Simulation, geometry: &FunnelGeometry) -> usize {
    sim.particles()
        .position
        .iter()
        .filter(|p| geometry.is_inside(p))
        .count()
}

/// Lattice sites in one horizontal layer of the tube (an estimate).
fn lattice_sites_per_layer(top_radius: f64, pitch: f64, clearance: f64) -> f64 {
    let r = (top_radius - clearance).max(0.0);
    (PI * r * r / (pitch * pitch)).max(1.0)
}

/// First guess of the tube height that holds `n` particles beyond what the cone holds.
fn initial_tube_height(base: &FunnelGeometry, n: usize, pitch: f64, clearance: f64) -> f64 {
    let cone_sites = 0.8 * base.volume() / pitch.powi(3);
    if (n as f64) <= cone_sites {
        return 0.0;
    }
    let per_layer = lattice_sites_per_layer(base.top_radius, pitch, clearance);
    ((n as f64 - cone_sites) / per_layer).ceil() * pitch + pitch
}
