//! The speed benchmark bed: the box the peer deck (`shared/peers/liggghts`) pours and
//! settles — 4 mm spheres (95–105 %), Table 1 plough-layer properties, gravity, five walls,
//! time step 20 % of Rayleigh — optionally with a flat plate dragged through it at 5 km/h.

use crate::dem::mesh::{TriMesh, Vec3};
use crate::dem::simulation::{SimConfig, Simulation, time_step_from_fraction};
use crate::dem::surface::{Motion, MovingMesh, PlaneWall};
use crate::error::{Error, Result};
use crate::observe::{Event, Observer};
use crate::scenario::packing::{LatticeFill, fill_lattice};
use crate::scenario::soil_bin::bed::settling;
use crate::soil::SoilModel;
use crate::stats::{MeanSe, batch_means};
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Box footprint of the peer deck for a particle count (20k: 0.25 × 0.25 m, 80k: 0.5 × 0.28 m;
/// other counts scale the 20k box by area).
pub fn box_footprint(particles: usize) -> (f64, f64) {
    match particles {
        20_000 => (0.25, 0.25),
        80_000 => (0.5, 0.28),
        n => {
            let s = (n as f64 / 20_000.0).sqrt();
            (0.25 * s, 0.25 * s)
        }
    }
}

/// Height of the peer deck's box, m (the domain reaches twice as high).
const BOX_HEIGHT: f64 = 0.6;

/// Plate-drag speed, m/s (5 km/h).
pub const PLATE_SPEED: f64 = 5.0 / 3.6;

/// Contact model name used in reports.
pub fn model_name(cohesion: bool) -> &'static str {
    if cohesion { "hm+jkr+cdt" } else { "hm+cdt" }
}

/// `model` reduced to plain Hertz–Mindlin for a cross-code check of the tool force: no
/// cohesion, no rolling friction, and walls and tool of the first layer's own material (its
/// modulus, Poisson ratio and soil–soil restitution and friction; a wall's density does not
/// enter its contacts), as a one-type peer deck has.
pub fn plain_hertz_mindlin(model: &SoilModel) -> SoilModel {
    let mut m = model.clone();
    let layer = &mut m.layers[0];
    layer.soil_soil.surface_energy_j_m2 = 0.0;
    layer.soil_soil.rolling_friction = 0.0;
    layer.soil_steel = layer.soil_soil;
    m.steel.shear_modulus_pa = layer.shear_modulus_pa;
    m.steel.poisson_ratio = layer.poisson_ratio;
    m
}

/// Builds (or loads from `cache_dir`) the settled bed of `particles` spheres.
pub fn settled_bed(
    model: &SoilModel,
    particles: usize,
    seed: u64,
    cache_dir: &Path,
    mut observer: impl Observer<Event>,
) -> Result<Simulation> {
    let path = cache_path(cache_dir, particles, seed);
    if path.exists() {
        match Simulation::load_checkpoint(&path) {
            Ok(sim) if sim.particles().len() == particles => return Ok(sim),
            _ => observer.observe(Event::Warning(format!(
                "{} is unreadable or stale; preparing the bed again",
                path.display()
            ))),
        }
    }
    let (lx, ly) = box_footprint(particles);
    let (mut sim, radius, spread) = empty_box(model, lx, ly)?;
    let r_max = radius * (1.0 + spread);
    let fill = LatticeFill {
        lo: Vec3::repeat(1.02 * r_max),
        hi: Vec3::new(lx - 1.02 * r_max, ly - 1.02 * r_max, 2.0 * BOX_HEIGHT),
        radius,
        spread,
        material: 0,
        pitch_factor: 1.04,
        fcc_packing_fraction: None,
        max_count: particles,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let placed = fill_lattice(&mut sim, &fill, &mut rng, |_, _| true, |_| 0)?;
    if placed < particles {
        return Err(Error::Input {
            file: "bench".into(),
            message: format!("only {placed} of {particles} particles fit the box"),
        });
    }
    // Settle until the mean speed is below 5 mm/s, or 1 s of simulated time.
    let mass = sim.particles().mass.iter().sum::<f64>() / particles as f64;
    let ke_rest = 0.5 * mass * 0.005f64.powi(2) * particles as f64;
    let chunk = (0.01 / sim.config().time_step).ceil() as u64;
    while sim.time() < 1.0 {
        sim.run(chunk)?;
        let ke = sim.particles().kinetic_energy();
        observer.observe(settling(sim.time(), 1.0, ke / particles as f64));
        if sim.time() > 0.15 && ke < ke_rest {
            break;
        }
    }
    sim.save_checkpoint(&path)?;
    Ok(sim)
}

/// The peer deck's box `lx × ly` (five steel walls, no particles), with the plough layer's
/// time step (20 % of Rayleigh for the smallest radius) and skin; returns the nominal radius
/// and the radius spread fraction alongside.
fn empty_box(model: &SoilModel, lx: f64, ly: f64) -> Result<(Simulation, f64, f64)> {
    let layer = &model.layers[0];
    let radius = layer.particle_radius_mm * 1e-3;
    let spread = model.radius_spread_percent / 100.0;
    let set = model.material_set()?;
    let dt = time_step_from_fraction(&set, &[(0, radius * (1.0 - spread))], 0.2)?;
    let cfg = SimConfig::new(
        dt,
        0.25 * radius * (1.0 - spread),
        Vec3::new(-0.05, -0.05, -0.05),
        Vec3::new(lx + 0.05, ly + 0.05, 2.0 * BOX_HEIGHT),
    );
    let mut sim = Simulation::new(cfg, set)?;
    let steel = model.steel_index();
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), steel));
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::x(), steel));
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::y(), steel));
    sim.add_wall(PlaneWall::new(Vec3::new(lx, ly, 0.0), -Vec3::x(), steel));
    sim.add_wall(PlaneWall::new(Vec3::new(lx, ly, 0.0), -Vec3::y(), steel));
    Ok((sim, radius, spread))
}

/// The peer's own settled bed, read from its plain particle list (`bed_<size>.dump`, LAMMPS
/// text dump with columns `id radius x y z vx vy vz`, SI units): the identical spheres in the
/// identical box, with Table 1 plough-layer properties. Angular velocities start at zero.
pub fn bed_from_dump(model: &SoilModel, path: &Path) -> Result<Simulation> {
    let bad = |message: String| Error::Input {
        file: path.display().to_string(),
        message,
    };
    let text =
        std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read the peer bed: {e}")))?;
    let lines: Vec<&str> = text.lines().collect();
    let find = |item: &str| {
        lines
            .iter()
            .position(|l| l.starts_with(item))
            .ok_or_else(|| bad(format!("no `{item}` line: not a LAMMPS/LIGGGHTS text dump")))
    };
    let nums = |line: &str| -> Result<Vec<f64>> {
        line.split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| bad(format!("`{line}`: {e}")))
    };
    let b = find("ITEM: BOX BOUNDS")?;
    let bound = |k: usize| -> Result<f64> {
        let v = nums(lines.get(b + 1 + k).copied().unwrap_or(""))?;
        match v.as_slice() {
            [lo, hi, ..] if *lo == 0.0 && hi > lo => Ok(*hi),
            _ => Err(bad(format!(
                "box bound {k} must run from 0 to a positive size"
            ))),
        }
    };
    let (lx, ly) = (bound(0)?, bound(1)?);
    let a = find("ITEM: ATOMS")?;
    let columns: Vec<&str> = lines[a].split_whitespace().skip(2).collect();
    let want = ["id", "radius", "x", "y", "z", "vx", "vy", "vz"];
    if columns != want {
        return Err(bad(format!(
            "atom columns are {columns:?}; expected {want:?} (the peer deck's write_dump)"
        )));
    }
    let (mut sim, _, _) = empty_box(model, lx, ly)?;
    let mut rows: Vec<Vec<f64>> = lines[a + 1..]
        .iter()
        .filter(|l| !l.trim().is_empty())
        .map(|l| nums(l))
        .collect::<Result<_>>()?;
    if rows.iter().any(|r| r.len() != want.len()) {
        return Err(bad("an atom line does not have 8 columns".into()));
    }
    // Peer ids order the particles (the dump lists them in its processors' order).
    rows.sort_by(|p, q| p[0].total_cmp(&q[0]));
    for r in &rows {
        let i = sim.add_particle(Vec3::new(r[2], r[3], r[4]), r[1], 0, 0)?;
        sim.set_velocity(i, Vec3::new(r[5], r[6], r[7]))?;
    }
    if sim.particles().is_empty() {
        return Err(bad("the dump holds no atoms".into()));
    }
    // The dump lists spheres in pouring order, scattered in space; LIGGGHTS itself re-sorts
    // its atoms spatially every 1000 steps (atom_modify sort).
    sim.sort_spatially();
    Ok(sim)
}

fn cache_path(dir: &Path, particles: usize, seed: u64) -> PathBuf {
    dir.join(format!("bench-{particles}-{seed}.bed"))
}

/// Adds a steel plate (10 mm thick, half the box wide, reaching 60 mm deep into the bed)
/// moving along +x at 5 km/h; particles in its way are removed.
pub fn add_plate(sim: &mut Simulation, steel: usize) -> Result<()> {
    let (lo_b, hi_b) = bed_extent(sim);
    let (ly, top) = (hi_b.y - lo_b.y, hi_b.z);
    let x0 = lo_b.x + 0.2 * (hi_b.x - lo_b.x);
    let lo = Vec3::new(x0, lo_b.y + 0.25 * ly, top - 0.06);
    let hi = Vec3::new(x0 + 0.01, lo_b.y + 0.75 * ly, top + 0.05);
    let r = sim.particles().radius_range().1;
    let keep: Vec<bool> = sim
        .particles()
        .position
        .iter()
        .map(|p| {
            let d = (lo - p).sup(&(p - hi)).sup(&Vec3::zeros());
            d.norm() > 1.01 * r
        })
        .collect();
    sim.retain_particles(&keep)?;
    // As in a tool pass: a prescribed tool can jam soil against itself.
    sim.set_max_overlap_fraction(crate::scenario::soil_bin::tool_pass::TOOL_PASS_OVERLAP_LIMIT);
    let plate = TriMesh::cuboid(lo, hi);
    sim.add_mesh(MovingMesh::new(
        "plate",
        plate,
        steel,
        Motion::ConstantVelocity(Vec3::new(PLATE_SPEED, 0.0, 0.0)),
        (lo + hi) / 2.0,
    ));
    Ok(())
}

fn bed_extent(sim: &Simulation) -> (Vec3, Vec3) {
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for p in &sim.particles().position {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

/// One timed configuration.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchResult {
    /// Particles in the bed.
    pub particles: usize,
    /// Rayon threads.
    pub threads: usize,
    /// Timed steps.
    pub steps: u64,
    /// Wall time of the timed steps, s.
    pub wall_s: f64,
    /// particles × steps / wall time.
    pub particle_steps_per_s: f64,
    /// Contact model (`hm+jkr+cdt` or `hm+cdt`).
    pub model: String,
    /// `settled` or `plate` (plate dragged at 5 km/h).
    pub case: String,
    /// Which bed: `subsoil` (ours, settled by `settled_bed`) or the peer dump's path.
    pub bed: String,
    /// Neighbour-list builds during the timed steps.
    pub neighbor_builds: u64,
    /// Neighbour-list pairs per particle at the end (each pair counted once).
    pub pairs_per_particle: f64,
    /// Pairs in contact per particle at the end (each pair counted once).
    pub contacts_per_particle: f64,
    /// [`Simulation::state_hash`] after the timed steps, hex: equal for the same bed, case,
    /// model and step counts at any thread count, and across changes that keep results.
    pub state_hash: String,
    /// The vector paths that ran: `avx2` or `portable` (see [`crate::dem::VectorUnits`]).
    pub vector_path: String,
    /// The tool's force along travel (x), N, over the timed steps (one sample a step; batch-
    /// means standard error); `None` without a tool.
    pub tool_force_x_n: Option<MeanSe>,
    /// The same force's means over consecutive blocks of 500 steps, N (how it develops).
    pub tool_force_x_blocks_n: Vec<f64>,
}

/// Times `steps` steps after `warmup` untimed ones on `threads` threads.
pub fn time_steps(
    sim: &mut Simulation,
    warmup: u64,
    steps: u64,
    threads: usize,
    model: &str,
    case: &str,
    bed: &str,
) -> Result<BenchResult> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Input {
            file: "bench".into(),
            message: format!("cannot start {threads} threads: {e}"),
        })?;
    pool.install(|| -> Result<BenchResult> {
        sim.run(warmup)?;
        let builds = sim.neighbor_builds();
        let mut tool_x = Vec::new();
        let t = Instant::now();
        if sim.meshes().is_empty() {
            sim.run(steps)?;
        } else {
            tool_x.reserve(steps as usize);
            for _ in 0..steps {
                sim.step()?;
                tool_x.push(sim.meshes()[0].force.x);
            }
        }
        let wall = t.elapsed().as_secs_f64();
        Ok(BenchResult {
            particles: sim.particles().len(),
            threads,
            steps,
            wall_s: wall,
            particle_steps_per_s: sim.particles().len() as f64 * steps as f64 / wall,
            model: model.into(),
            case: case.into(),
            bed: bed.into(),
            neighbor_builds: sim.neighbor_builds() - builds,
            pairs_per_particle: sim.neighbor_pairs() as f64 / sim.particles().len() as f64,
            contacts_per_particle: sim.pairs_in_contact() as f64 / sim.particles().len() as f64,
            state_hash: format!("{:016x}", sim.state_hash()),
            vector_path: if sim.vector_units().avx2() {
                "avx2"
            } else {
                "portable"
            }
            .into(),
            tool_force_x_n: if tool_x.is_empty() {
                None
            } else {
                Some(batch_means(&tool_x)?)
            },
            tool_force_x_blocks_n: tool_x.chunks(500).map(crate::stats::mean).collect(),
        })
    })
}
