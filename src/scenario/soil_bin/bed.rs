//! Bed preparation (`docs/physics.md#soil-bin`): the three layers generated bottom-up with the
//! particle count of their target bulk densities, rained down and settled under gravity, compacted
//! by a piston to the target density, trimmed flat at the surface (z = 0), marker columns
//! tagged in the plough layer, checkpointed and reused by every tool pass of that preset
//! and seed.

use super::spec::{BedSpec, Tiling};
use crate::dem::checkpoint;
use crate::dem::material::MaterialSet;
use crate::dem::mesh::Vec3;
use crate::dem::simulation::{SimConfig, Simulation, time_step_from_fraction};
use crate::dem::surface::PlaneWall;
use crate::error::{Error, Result};
use crate::observe::{Event, Observer};
use crate::scenario::packing::{fill_random, mean_sphere_volume};
use crate::soil::SoilModel;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Tag bit marking a marker particle; the low byte holds the layer index.
pub const MARKER_BIT: u32 = 1 << 8;

/// Soil friction (soil–soil and soil–steel) while the piston compacts a layer.
pub const COMPACTION_FRICTION: f64 = 0.2;
/// The piston stops at this pressure even if the layer is still looser than its target
/// (the layer is then jammed; the report shows the density it reached), Pa.
pub const MAX_COMPACTION_PRESSURE_PA: f64 = 50e3;

/// Layer index of a particle tag.
#[inline]
pub fn layer_of(tag: u32) -> u8 {
    (tag & 0xff) as u8
}

/// What one layer of the prepared bed achieved.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LayerReport {
    /// Layer name.
    pub name: String,
    /// Particles in the layer.
    pub particles: usize,
    /// Depth band of the layer after settling (top, bottom), m below the surface.
    pub depth_m: (f64, f64),
    /// Target bulk density, kg/m³.
    pub target_bulk_density_kg_m3: f64,
    /// Achieved bulk density (particle mass / band volume), kg/m³.
    pub bulk_density_kg_m3: f64,
    /// Piston travel that compacted the layer after it rained down and settled, mm.
    pub compaction_mm: f64,
}

/// A prepared bed: the settled simulation plus what it is.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Bed {
    /// What it is and how it was made.
    pub spec: BedSpec,
    /// Soil model used (radius overridden by the preset).
    pub model: SoilModel,
    /// Seed of the particle placement.
    pub seed: u64,
    /// The settled state (walls: floor, entry, far, two sides; surface at z = 0).
    pub sim: Simulation,
    /// Per-layer report.
    pub layers: Vec<LayerReport>,
    /// Bed depth after trimming, m (the bin depth unless the bed settled below it).
    pub bed_depth_m: f64,
    /// Simulated settling time, s.
    pub settle_time_s: f64,
}

impl Bed {
    /// Path of the cached bed of a preset and seed.
    pub fn cache_path(dir: &Path, preset: &str, seed: u64) -> PathBuf {
        dir.join(format!("{preset}-{seed}.bed"))
    }

    /// Loads a bed file.
    pub fn load(path: &Path) -> Result<Self> {
        if !path.exists() {
            return Err(Error::Input {
                file: path.display().to_string(),
                message: "bed file not found; prepare it with `subsoil bed --preset <name>` (till and compare do so on demand)"
                    .into(),
            });
        }
        let mut bed: Bed = checkpoint::load_state(path)?;
        // The simulation holds the rolling model; beds saved before the spec stored it too
        // read it from there.
        bed.spec.rolling_model = bed.sim.config().rolling_model;
        Ok(bed)
    }

    /// Saves the bed.
    pub fn save(&self, path: &Path) -> Result<()> {
        checkpoint::save_state(self, path)
    }
}

/// Loads the cached bed or prepares it; `observer` hears the settling's progress (simulated
/// seconds) and any note (a bed made for other settings, a resumed preparation).
pub fn prepared_bed(
    spec: &BedSpec,
    seed: u64,
    dir: &Path,
    mut observer: impl Observer<Event>,
) -> Result<Bed> {
    prepared_bed_with(spec, seed, dir, &mut |e| observer.observe(e))
}

/// [`prepared_bed`] with the observer behind a reference: a tiled bed prepares its source
/// through the same function.
fn prepared_bed_with(
    spec: &BedSpec,
    seed: u64,
    dir: &Path,
    mut observer: &mut dyn FnMut(Event),
) -> Result<Bed> {
    let path = Bed::cache_path(dir, &spec.name, seed);
    if !path.exists()
        && let Some(other) = same_bed_elsewhere(spec, seed, dir)?
    {
        // Another preset with the same bed values (one that changes only the pass): its bed,
        // linked under this preset's name so that the next run finds it at once.
        observer.observe(Event::Note(format!(
            "{}: the bed of {} has this preset's values; using it",
            spec.name,
            other.display()
        )));
        #[cfg(unix)]
        if let Some(name) = other.file_name() {
            let _ = std::os::unix::fs::symlink(name, &path);
        }
        let mut bed = Bed::load(&other)?;
        bed.spec.name = spec.name.clone();
        return Ok(bed);
    }
    if path.exists() {
        match Bed::load(&path) {
            // The soil file's contents count too: an edited material makes another bed.
            Ok(mut bed) if bed.spec.same_bed(spec) && bed.model == bed_model(spec)? => {
                // A preset that only changes the pass may use another's bed (a link to its
                // file): results then carry the preset asked for, not the bed's.
                bed.spec.name = spec.name.clone();
                return Ok(bed);
            }
            Ok(_) => observer.observe(Event::Note(format!(
                "{} was made for other preset values or another soil model; preparing it again",
                path.display()
            ))),
            Err(e) => observer.observe(Event::Warning(format!("{e}; preparing the bed again"))),
        }
    }
    if let Some(t) = &spec.tiling {
        let source = prepared_bed_with(&t.source, seed, dir, observer)?;
        let bed = tile_bed(&source, spec, t, &mut observer)?;
        bed.save(&path)?;
        return Ok(bed);
    }
    let partial = path.with_extension("bed.partial");
    let bed = prepare_bed(spec, seed, Some(&partial), observer)?;
    bed.save(&path)?;
    if partial.exists() {
        // The finished bed is saved: the per-layer checkpoint has served.
        let _ = std::fs::remove_file(&partial);
    }
    Ok(bed)
}

/// A saved bed of seed `seed` in `dir` made under another preset name with `spec`'s bed
/// values, rolling model and soil model, if there is one. Only beds whose stored preset has
/// the same values are opened whole (a bed file is large).
fn same_bed_elsewhere(spec: &BedSpec, seed: u64, dir: &Path) -> Result<Option<PathBuf>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(None);
    };
    let suffix = format!("-{seed}.bed");
    let mut candidates: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(&suffix))
                && !p.is_symlink()
        })
        .collect();
    // The same search in the same order on every machine.
    candidates.sort();
    /// A bed file's first field.
    #[derive(Deserialize)]
    struct Head {
        spec: BedSpec,
    }
    let model = bed_model(spec)?;
    for c in candidates {
        let same_values = checkpoint::load_head::<Head>(&c, 1 << 16)
            .is_ok_and(|h| h.spec.preset.same_bed(&spec.preset));
        if same_values
            && let Ok(bed) = Bed::load(&c)
            && bed.spec.same_bed(spec)
            && bed.model == model
        {
            return Ok(Some(c));
        }
    }
    Ok(None)
}

/// The state of a bed preparation after its last finished layer.
#[derive(Serialize, Deserialize)]
struct PartialBed {
    preset: super::spec::BinPreset,
    seed: u64,
    layers_done: usize,
    compaction_m: Vec<f64>,
    sim: Simulation,
}

/// The soil model a bed of `spec` is made of: the preset's soil file at the preset's radius.
fn bed_model(spec: &BedSpec) -> Result<SoilModel> {
    let mut model = SoilModel::load(&spec.soil_model_path)?;
    for l in &mut model.layers {
        l.particle_radius_mm = spec.preset.particle_radius_mm;
    }
    Ok(model)
}

/// Generates, settles, compacts and trims a bed; with `checkpoint`, the state is saved
/// there after each finished layer and a preparation cut off midway resumes from it.
///
/// Bottom-up, each layer gets the particle count of its target bulk density over its band
/// volume, placed at random in a loose cloud above the bed; it rains down and settles with
/// its own (Table 1) material, which leaves it looser than the target; a steel piston then
/// presses it until its bulk density reaches the target, and is removed. Compacting the
/// upper layers also loads the lower ones, which is what a real soil profile sees.
pub fn prepare_bed(
    spec: &BedSpec,
    seed: u64,
    checkpoint: Option<&Path>,
    mut observer: impl Observer<Event>,
) -> Result<Bed> {
    let model = bed_model(spec)?;
    let bands = spec.layer_bands();
    if bands.len() != model.layers.len() {
        return Err(Error::Input {
            file: spec.soil_model_path.display().to_string(),
            message: format!(
                "the bin has {} layers but the soil model {}",
                bands.len(),
                model.layers.len()
            ),
        });
    }
    let set = model.material_set()?;
    let r = spec.radius();
    let spread = model.radius_spread_percent / 100.0;
    let (rmin, rmax) = (r * (1.0 - spread), r * (1.0 + spread));
    let smallest: Vec<(usize, f64)> = (0..model.layers.len()).map(|k| (k, rmin)).collect();
    let dt = time_step_from_fraction(&set, &smallest, spec.preset.time_step_fraction)?;
    let (l, w, depth) = (spec.length(), spec.width(), spec.depth());
    let gen_phi = spec.preset.generation_solid_fraction;
    // Room above the bin for the loosest cloud: the whole bed at the generation fraction.
    let cloud_room = depth * 0.6 / gen_phi;
    let lo = Vec3::new(-0.5, -0.5 * w - 0.5, -depth - 0.05);
    let hi = Vec3::new(l + 0.5, 0.5 * w + 0.5, cloud_room + 0.5);
    let mut cfg = SimConfig::new(dt, 0.25 * rmin, lo, hi);
    // Raining particles and tool impacts reach a few m/s; 10 % still catches a blow-up at once.
    cfg.max_overlap_fraction = 0.10;
    cfg.rolling_model = spec.rolling_model;
    let mut sim = Simulation::new(cfg, set.clone())?;
    let steel = model.steel_index();
    let floor_z = -depth;
    sim.add_wall(PlaneWall::new(
        Vec3::new(0.0, 0.0, floor_z),
        Vec3::z(),
        steel,
    ));
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::x(), steel));
    sim.add_wall(PlaneWall::new(Vec3::new(l, 0.0, 0.0), -Vec3::x(), steel));
    sim.add_wall(PlaneWall::new(
        Vec3::new(0.0, -0.5 * w, 0.0),
        Vec3::y(),
        steel,
    ));
    sim.add_wall(PlaneWall::new(
        Vec3::new(0.0, 0.5 * w, 0.0),
        -Vec3::y(),
        steel,
    ));

    let mean_volume = mean_sphere_volume(r, spread);
    let (x0, x1) = (1.02 * rmax, l - 1.02 * rmax);
    let (y0, y1) = (-0.5 * w + 1.02 * rmax, 0.5 * w - 1.02 * rmax);
    let mut compaction = vec![0.0; bands.len()];
    let mut layers_done = 0;
    if let Some(path) = checkpoint.filter(|p| p.exists()) {
        match checkpoint::load_state::<PartialBed>(path) {
            Ok(p)
                if p.preset == spec.preset
                    && p.seed == seed
                    && p.sim.config().rolling_model == spec.rolling_model =>
            {
                observer.observe(Event::Note(format!(
                    "resuming the bed from {} ({} of {} layers done)",
                    path.display(),
                    p.layers_done,
                    bands.len()
                )));
                sim = p.sim;
                layers_done = p.layers_done;
                compaction = p.compaction_m;
            }
            Ok(_) => observer.observe(Event::Note(format!(
                "{} is for other settings; starting afresh",
                path.display()
            ))),
            Err(e) => observer.observe(Event::Warning(format!("{e}; starting the bed afresh"))),
        }
    }
    for (k, &(top, bottom)) in bands.iter().enumerate().rev().skip(layers_done) {
        // One random stream per layer, so a resumed preparation places the same particles.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(k as u64);
        let layer = &model.layers[k];
        let phi = layer.bulk_density_kg_m3 / layer.particle_density_kg_m3;
        let count = (phi * l * w * (bottom - top) / mean_volume).round() as usize;
        let z0 = highest_top(&sim).unwrap_or(floor_z) + 1.02 * rmax;
        let height = count as f64 * mean_volume / (gen_phi * (x1 - x0) * (y1 - y0));
        if z0 + height > hi.z - rmax {
            return Err(Error::Input {
                file: "soil bin".into(),
                message: format!(
                    "the generation cloud of layer {} ({:.0} mm tall) does not fit above the bed; raise generation_solid_fraction",
                    layer.name,
                    height * 1e3
                ),
            });
        }
        fill_random(
            &mut sim,
            Vec3::new(x0, y0, z0),
            Vec3::new(x1, y1, z0 + height),
            r,
            spread,
            k,
            count,
            &mut rng,
            |_| k as u32,
        )?;
        settle(&mut sim, spec.preset.settle_max_s, 0.1, &mut observer)?;
        let target = layer.bulk_density_kg_m3;
        compaction[k] = compact_layer(
            &mut sim,
            k,
            target,
            l * w,
            floor_z,
            spec.preset.compaction_speed_mm_s * 1e-3,
            steel,
            (&lubricated_set(&model, k)?, &set),
            &mut observer,
        )?;
        settle(&mut sim, spec.preset.settle_max_s, 0.05, &mut observer)?;
        layers_done += 1;
        if let Some(path) = checkpoint {
            let partial = PartialBed {
                preset: spec.preset.clone(),
                seed,
                layers_done,
                compaction_m: compaction.clone(),
                sim,
            };
            checkpoint::save_state(&partial, path)?;
            sim = partial.sim;
        }
    }

    // Surface: the median of the column tops (the last piston left it flat); particles
    // lying wholly above it (strays) go, and the bed is shifted so that the surface is z = 0.
    let surface = median_column_top(&sim, 4.0 * r);
    let p = &sim.particles();
    let keep: Vec<bool> = (0..p.len())
        .map(|i| p.position[i].z - p.radius[i] <= surface)
        .collect();
    sim.retain_particles(&keep)?;
    // The trim reset the contact histories anyway: store the bed in space order, so that
    // every pass through it finds neighbours close in memory (layers were placed at random).
    sim.sort_spatially();
    let surface = median_column_top(&sim, 4.0 * r);
    let shift = Vec3::new(0.0, 0.0, -surface);
    sim.translate_particles(shift);
    for i in 0..sim.walls().len() {
        let point = sim.walls()[i].point + shift;
        sim.move_wall(i, point)?;
    }
    let bed_depth = surface - floor_z;
    settle(&mut sim, 0.05, 0.05, &mut observer)?;

    mark_columns(&mut sim, spec.preset.marker_spacing_mm * 1e-3, r)?;

    let mut layers = layer_report(&sim, &model, l * w, 4.0 * r, -bed_depth);
    for (report, c) in layers.iter_mut().zip(compaction) {
        report.compaction_mm = c * 1e3;
    }
    let settle_time_s = sim.time();
    sim.set_clock(0.0, 0);
    Ok(Bed {
        spec: spec.clone(),
        model,
        seed,
        sim,
        layers,
        bed_depth_m: bed_depth,
        settle_time_s,
    })
}

/// Tags the marker columns in the plough layer: the particles within a radius `r` of a grid
/// line every `spacing` in x and in y (the column at the entry wall left out).
fn mark_columns(sim: &mut Simulation, spacing: f64, r: f64) -> Result<()> {
    for i in 0..sim.particles().len() {
        let p = sim.particles().position[i];
        let near = |c: f64| {
            let m = (c / spacing).round() * spacing;
            (c - m).abs() < r
        };
        if layer_of(sim.particles().tag[i]) == 0 && near(p.x) && near(p.y) && p.x > spacing * 0.5 {
            let tag = sim.particles().tag[i] | MARKER_BIT;
            sim.set_tag(i, tag)?;
        }
    }
    Ok(())
}

/// The bed of `spec` made of `nx` × `ny` copies of `source` laid side by side in plan: every
/// particle copied at rest (contact histories start afresh, as after the trim), the walls
/// between the copies gone, marker columns tagged on the larger grid, then settled for at most
/// the preset's `settle_max_s` (at least 0.05 s) so that the seams close. Where two copies
/// meet, both faces were packed against a wall: the seam is a plane slightly looser than the
/// bulk, reported in the layers' densities like any other looseness. With the tiling's
/// `offset_y_fraction` the copies are shifted across and cut at the side walls, so that the
/// seams can be kept off the tool's path.
pub fn tile_bed(
    source: &Bed,
    spec: &BedSpec,
    tiling: &Tiling,
    observer: &mut dyn Observer<Event>,
) -> Result<Bed> {
    let (nx, ny) = (tiling.nx, tiling.ny);
    let (l, w) = (source.spec.length(), source.spec.width());
    let (big_l, big_w) = (l * f64::from(nx), w * f64::from(ny));
    let cfg = source.sim.config();
    let mut big = cfg.clone();
    big.domain_min.x = cfg.domain_min.x.min(-0.5);
    big.domain_max.x = cfg.domain_max.x + big_l - l;
    big.domain_min.y = cfg.domain_min.y - 0.5 * (big_w - w);
    big.domain_max.y = cfg.domain_max.y + 0.5 * (big_w - w);
    let mut sim = Simulation::new(big, source.sim.materials().clone())?;
    for wall in source.sim.walls() {
        let mut wall = wall.clone();
        wall.force = Vec3::zeros();
        // The entry wall (normal +x) and the floor stay; the far and side walls move out.
        if wall.normal.x < -0.5 {
            wall.point.x = big_l;
        } else if wall.normal.y > 0.5 {
            wall.point.y = -0.5 * big_w;
        } else if wall.normal.y < -0.5 {
            wall.point.y = 0.5 * big_w;
        }
        sim.add_wall(wall);
    }
    let p = source.sim.particles();
    // Shifted copies: one more across, each grain kept where it lies wholly inside the bin
    // (the copies at the side walls are cut there; their cut faces settle against the walls).
    let offset = tiling.offset_y_fraction * w;
    let columns: Vec<i64> = if offset > 0.0 {
        (-1..i64::from(ny)).collect()
    } else {
        (0..i64::from(ny)).collect()
    };
    for i in 0..nx {
        for &j in &columns {
            let shift = Vec3::new(
                f64::from(i) * l,
                -0.5 * big_w + (j as f64 + 0.5) * w + offset,
                0.0,
            );
            for k in 0..p.len() {
                let at = p.position[k] + shift;
                if offset > 0.0 && at.y.abs() > 0.5 * big_w - p.radius[k] {
                    continue;
                }
                sim.add_particle(
                    at,
                    p.radius[k],
                    usize::from(p.material[k]),
                    p.tag[k] & !MARKER_BIT,
                )?;
            }
        }
    }
    sim.sort_spatially();
    observer.observe(Event::Note(format!(
        "{}: {} particles, {nx} × {ny} copies of the {} bed (seed {}), settling the seams",
        spec.name,
        sim.particles().len(),
        source.spec.name,
        source.seed
    )));
    settle(&mut sim, spec.preset.settle_max_s.max(0.05), 0.05, observer)?;
    let r = spec.radius();
    mark_columns(&mut sim, spec.preset.marker_spacing_mm * 1e-3, r)?;
    let mut layers = layer_report(
        &sim,
        &source.model,
        big_l * big_w,
        4.0 * r,
        -source.bed_depth_m,
    );
    for (report, from) in layers.iter_mut().zip(&source.layers) {
        report.compaction_mm = from.compaction_mm;
    }
    let settle_time_s = source.settle_time_s + sim.time();
    sim.set_clock(0.0, 0);
    Ok(Bed {
        spec: spec.clone(),
        model: source.model.clone(),
        seed: source.seed,
        sim,
        layers,
        bed_depth_m: source.bed_depth_m,
        settle_time_s,
    })
}

/// Layer `k`'s contacts lubricated for its compaction (friction [`COMPACTION_FRICTION`], no
/// rolling friction, cohesion kept): this stands in for the vibration that lets real soil
/// consolidate. With Table 1 friction the rained-down pack jams near a solid fraction of
/// 0.50, below the pan's 0.54, and more pressure only builds overlaps. The layers below
/// keep their own contacts, so they resist being compacted a second time.
fn lubricated_set(model: &SoilModel, k: usize) -> Result<MaterialSet> {
    let mut m = model.clone();
    let l = &mut m.layers[k];
    for c in [&mut l.soil_soil, &mut l.soil_steel] {
        c.static_friction = c.static_friction.min(COMPACTION_FRICTION);
        c.rolling_friction = 0.0;
    }
    m.material_set()
}

/// The progress of a settling or compacting bed: simulated time of at most `t_end`, s, and
/// the kinetic energy per particle, J.
pub fn settling(t: f64, t_end: f64, ke_per_particle: f64) -> Event {
    Event::Progress {
        done: t,
        total: t_end,
        status: format!("KE/particle {ke_per_particle:.2e} J"),
    }
}

/// Runs until the kinetic energy per particle is that of 5 mm/s (after at least `min_t`)
/// or for `max_t`.
pub(super) fn settle(
    sim: &mut Simulation,
    max_t: f64,
    min_t: f64,
    observer: &mut dyn Observer<Event>,
) -> Result<()> {
    let n = sim.particles().len().max(1) as f64;
    let mass = sim.particles().mass.iter().sum::<f64>() / n;
    let ke_rest = 0.5 * mass * 0.005f64.powi(2) * n;
    let chunk = (0.01 / sim.config().time_step).ceil() as u64;
    let t_end = sim.time() + max_t;
    let t_min = sim.time() + min_t.min(max_t);
    while sim.time() < t_end {
        sim.run(chunk)?;
        let ke = sim.particles().kinetic_energy();
        observer.observe(settling(sim.time(), t_end, ke / n));
        if sim.time() > t_min && ke < ke_rest {
            break;
        }
    }
    Ok(())
}

/// Presses layer `k` (the top one) with a steel piston moving down at `speed` until its
/// bulk density reaches `target`, holds briefly, and removes the piston. Returns the piston
/// travel after it first touched the layer, m (0 if the layer already was as dense).
#[allow(clippy::too_many_arguments)]
fn compact_layer(
    sim: &mut Simulation,
    k: usize,
    target: f64,
    area: f64,
    floor_z: f64,
    speed: f64,
    steel: usize,
    (lubricated, materials): (&MaterialSet, &MaterialSet),
    observer: &mut dyn Observer<Event>,
) -> Result<f64> {
    let layer_mass: f64 = (0..sim.particles().len())
        .filter(|&i| layer_of(sim.particles().tag[i]) as usize == k)
        .map(|i| sim.particles().mass[i])
        .sum();
    let Some(top) = highest_top(sim) else {
        return Ok(0.0);
    };
    let cell = 4.0 * sim.particles().radius.iter().copied().fold(0.0, f64::max);
    // The layer's own top, capped by the piston; the layer below keeps its top.
    let bottom = layer_top(sim, k + 1, cell).unwrap_or(floor_z);
    let density = |sim: &Simulation, ceiling: f64| {
        let top = layer_top(sim, k, cell).unwrap_or(ceiling).min(ceiling);
        layer_mass / (area * (top - bottom).max(1e-12))
    };
    if density(sim, top) >= target {
        return Ok(0.0);
    }
    let dt = sim.config().time_step;
    sim.set_materials(lubricated.clone())?;
    let piston = sim.add_wall(PlaneWall::new(Vec3::new(0.0, 0.0, top), -Vec3::z(), steel));
    let check = (0.001 / dt).ceil().max(1.0) as u64;
    let t_limit = sim.time() + 2.0 * (top - floor_z) / speed;
    let mut touched: Option<f64> = None;
    loop {
        for _ in 0..check {
            let point = sim.walls()[piston].point - Vec3::new(0.0, 0.0, speed * dt);
            sim.move_wall(piston, point)?;
            sim.step()?;
        }
        let z = sim.walls()[piston].point.z;
        if touched.is_none() && sim.walls()[piston].force.z.abs() > 0.0 {
            touched = Some(z);
        }
        observer.observe(settling(
            sim.time(),
            t_limit,
            sim.particles().kinetic_energy() / sim.particles().len() as f64,
        ));
        if density(sim, z) >= target
            || sim.walls()[piston].force.z.abs() > MAX_COMPACTION_PRESSURE_PA * area
        {
            break;
        }
        if sim.time() > t_limit {
            return Err(Error::Simulation {
                step: sim.step_count(),
                time_s: sim.time(),
                message: format!(
                    "the piston did not bring layer {k} to {target:.0} kg/m³ (reached {:.0}); the layer may be leaking past it",
                    density(sim, z)
                ),
            });
        }
    }
    // Hold, so the layer relaxes against the piston, then again with the real contacts
    // before it lets go.
    sim.run((0.02 / dt).ceil() as u64)?;
    sim.set_materials(materials.clone())?;
    sim.run((0.02 / dt).ceil() as u64)?;
    let z = sim.walls()[piston].point.z;
    sim.remove_wall(piston);
    Ok(touched.map_or(0.0, |t| t - z))
}

/// Top of the highest particle, m.
fn highest_top(sim: &Simulation) -> Option<f64> {
    sim.particles()
        .position
        .iter()
        .zip(&sim.particles().radius)
        .map(|(p, r)| p.z + r)
        .max_by(|a, b| a.total_cmp(b))
}

/// Top of layer `k`: the median over (cell × cell) columns of its highest particle top
/// (`None` if the layer has no particles). The same definition serves while the layer is
/// the bed's surface and after others cover it, so a density measured under the piston
/// is the density reported later, unless the layers above compress it.
fn layer_top(sim: &Simulation, k: usize, cell: f64) -> Option<f64> {
    column_tops(sim, cell, |tag| layer_of(tag) as usize == k)
}

/// Median over (cell × cell) columns of the highest particle top, m.
fn median_column_top(sim: &Simulation, cell: f64) -> f64 {
    column_tops(sim, cell, |_| true).unwrap_or(0.0)
}

fn column_tops(sim: &Simulation, cell: f64, select: impl Fn(u32) -> bool) -> Option<f64> {
    use std::collections::HashMap;
    let p = &sim.particles();
    let mut tops: HashMap<(i64, i64), f64> = HashMap::new();
    for i in 0..p.len() {
        if !select(p.tag[i]) {
            continue;
        }
        let x = p.position[i];
        let key = ((x.x / cell).floor() as i64, (x.y / cell).floor() as i64);
        let t = tops.entry(key).or_insert(f64::NEG_INFINITY);
        *t = t.max(x.z + p.radius[i]);
    }
    let mut v: Vec<f64> = tops.into_values().collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied()
}

/// Density per layer between its top and the top of the layer below (or the floor).
fn layer_report(
    sim: &Simulation,
    model: &SoilModel,
    area: f64,
    cell: f64,
    floor_z: f64,
) -> Vec<LayerReport> {
    let nl = model.layers.len();
    let mut mass = vec![0.0; nl];
    let mut count = vec![0; nl];
    for i in 0..sim.particles().len() {
        let k = layer_of(sim.particles().tag[i]) as usize;
        if k < nl {
            mass[k] += sim.particles().mass[i];
            count[k] += 1;
        }
    }
    let tops: Vec<f64> = (0..nl)
        .map(|k| layer_top(sim, k, cell).unwrap_or(floor_z))
        .chain([floor_z])
        .collect();
    (0..nl)
        .map(|k| {
            let (top, bottom) = (tops[k], tops[k + 1]);
            let vol = area * (top - bottom).max(1e-12);
            LayerReport {
                name: model.layers[k].name.clone(),
                particles: count[k],
                depth_m: (-top, -bottom),
                target_bulk_density_kg_m3: model.layers[k].bulk_density_kg_m3,
                bulk_density_kg_m3: mass[k] / vol,
                compaction_mm: 0.0,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preparation_resumed_from_its_checkpoint_gives_the_same_bed() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut spec =
            super::super::spec::BinSpec::load(&root.join("calibration/soil_bin.json"), "tiny")
                .unwrap()
                .bed;
        // A quarter of the tiny bin (about 500 particles): resuming does not depend on the size,
        // and the whole tiny bed is built by the integration tests already.
        spec.preset.length_mm = 200.0;
        spec.preset.width_mm = 180.0;
        spec.preset.depth_mm = 150.0;
        spec.preset.layer_bottoms_mm = vec![50.0, 100.0, 150.0];
        let dir = std::env::temp_dir().join(format!("subsoil-bed-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let partial = dir.join("tiny-3.bed.partial");
        let mut progressed = 0;
        let fresh = prepare_bed(&spec, 3, Some(&partial), |e: Event| {
            progressed += matches!(e, Event::Progress { .. }) as usize
        })
        .unwrap();
        assert!(progressed > 0, "the settling reports its progress");
        let saved: PartialBed = checkpoint::load_state(&partial).unwrap();
        assert_eq!(saved.layers_done, 3);
        // Every layer is in the checkpoint: the resumed run only trims, tags and reports.
        let mut notes = Vec::new();
        let resumed = prepare_bed(&spec, 3, Some(&partial), |e: Event| {
            if let Event::Note(m) = e {
                notes.push(m)
            }
        })
        .unwrap();
        assert!(
            notes
                .iter()
                .any(|m| m.contains("resuming the bed") && m.contains("3 of 3")),
            "{notes:?}"
        );
        assert_eq!(
            resumed.sim.particles().position,
            fresh.sim.particles().position
        );
        assert_eq!(resumed.sim.particles().tag, fresh.sim.particles().tag);
        assert_eq!(resumed.bed_depth_m, fresh.bed_depth_m);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
