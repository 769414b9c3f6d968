//! The test itself: the split box, the rained sample, the lid servo, the shear and its curve.

use super::fit::{MohrCoulombFit, mohr_coulomb_fit};
use super::spec::ShearBoxSpec;
use crate::dem::mesh::{TriMesh, Vec3};
use crate::dem::simulation::{SimConfig, Simulation, time_step_from_fraction};
use crate::dem::surface::{Motion, MovingMesh, PlaneWall};
use crate::error::{Error, Result};
use crate::observe::Observer;
use crate::scenario::packing::{fill_random, mean_sphere_volume};
use crate::soil::SoilModel;
use rand::SeedableRng;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::Mutex;
use std::time::Instant;

/// Lid servo: the lid speed is updated after every this many steps, from the mean lid force
/// over them.
const SERVO_STEPS: u64 = 20;
/// Consolidated when the lid stress stayed within tolerance for this many servo updates in a row.
const CONSOLIDATED_UPDATES: usize = 25;
/// The lid starts this many diameters above the highest particle, and the lid's edges stay
/// this many diameters clear of the frame (no particle fits through).
const LID_CLEARANCE_DIAMETERS: f64 = 0.05;
/// The servo stops approaching at full speed once the lid has carried this fraction of its load.
const APPROACH_UNTIL_FRACTION: f64 = 0.5;
/// The servo's gain grows by this factor per update while its error keeps its sign (outside
/// the dead band), and halves when the error changes sign.
const GAIN_GROWTH: f64 = 1.05;
/// Errors within this fraction of the target leave the gain alone.
const GAIN_DEAD_BAND: f64 = 0.02;
/// The gain grows at most to this multiple of its start (a loose sample first yields far more
/// than the Hertzian estimate says).
const MAX_GAIN_FACTOR: f64 = 1000.0;
/// Triangles of the upper frame's four sides (the flange's follow): the sample's forces on the
/// upper half are those on the sides and the lid; the flange touches only the lower half.
const FRAME_SIDE_TRIANGLES: usize = 8;
/// Mesh indices in a test's simulation.
const LOWER: usize = 0;
const FRAME: usize = 1;
const LID: usize = 2;

/// Where a test stands, for progress bars: the shear test's event, to an [`Observer`].
#[derive(Debug, Clone, PartialEq)]
pub struct ShearProgress {
    /// Fraction of the whole test done, in [0, 1].
    pub fraction: f64,
    /// What is running.
    pub stage: String,
}

/// One point of a shear curve (forces averaged over the record interval).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurvePoint {
    /// Shear displacement of the upper frame, mm.
    pub displacement_mm: f64,
    /// Shear force the sample puts on the upper half (frame + lid), along x, N.
    pub shear_force_n: f64,
    /// Normal force across the shear plane: lid load + weight of the particles above the plane
    /// (the smooth frame carries no vertical load), N.
    pub normal_force_n: f64,
    /// Overlap area of the halves, L × (L − displacement), m².
    pub area_m2: f64,
    /// Shear stress on the overlap, kPa.
    pub shear_stress_kpa: f64,
    /// Normal stress on the overlap, kPa.
    pub normal_stress_kpa: f64,
    /// Lid height above its height at the start of shear (dilation > 0), mm.
    pub lid_rise_mm: f64,
}

/// One normal stress: consolidation and shear of its own copy of the sample.
#[derive(Debug, Clone, Serialize)]
pub struct StressTest {
    /// Normal stress the lid servo holds on the overlap area, kPa.
    pub target_normal_stress_kpa: f64,
    /// The lid reached its stress within tolerance before `consolidation_max_s`.
    pub consolidated: bool,
    /// Simulated consolidation time, s.
    pub consolidation_s: f64,
    /// Sample height (lid above the floor) at the start of shear, mm.
    pub sample_height_mm: f64,
    /// Bulk density of the consolidated sample (all particles over the lid height), kg/m³.
    pub bulk_density_kg_m3: f64,
    /// Weight of the particles above the shear plane at the start of shear, N.
    pub upper_weight_n: f64,
    /// Peak shear stress (largest moving average), kPa.
    pub peak_shear_stress_kpa: f64,
    /// Normal stress on the plane at the peak (same average), kPa.
    pub peak_normal_stress_kpa: f64,
    /// Displacement at the peak, mm.
    pub peak_displacement_mm: f64,
    /// Residual shear stress (mean over the last window), kPa.
    pub residual_shear_stress_kpa: f64,
    /// Normal stress on the plane over the residual window, kPa.
    pub residual_normal_stress_kpa: f64,
    /// Lid rise at the end of shear, mm (dilation > 0).
    pub final_lid_rise_mm: f64,
    /// Particles outside both halves at the end (escaped through the gap or over the shelf).
    pub escaped: usize,
    /// Wall-clock time of this stress's consolidation and shear, s.
    pub wall_s: f64,
    /// The shear curve.
    pub curve: Vec<CurvePoint>,
}

/// What a shear-box test gives: c and φ with their fits, and every stress's curve.
#[derive(Debug, Clone, Serialize)]
pub struct ShearResult {
    /// Layer tested.
    pub layer: String,
    /// Nominal particle radius, m.
    pub particle_radius_m: f64,
    /// Seed of the fill.
    pub seed: u64,
    /// Cohesion from the peak line, kPa.
    pub cohesion_kpa: f64,
    /// Its standard error, kPa.
    pub cohesion_se_kpa: f64,
    /// Its 95 % interval, kPa.
    pub cohesion_ci95_kpa: (f64, f64),
    /// Friction angle from the peak line, degrees.
    pub friction_angle_deg: f64,
    /// Its standard error, degrees.
    pub friction_angle_se_deg: f64,
    /// Its 95 % interval, degrees.
    pub friction_angle_ci95_deg: (f64, f64),
    /// R² of the peak line.
    pub r_squared: f64,
    /// The peak line in full.
    pub peak_fit: MohrCoulombFit,
    /// The residual line.
    pub residual_fit: MohrCoulombFit,
    /// Particles in the sample.
    pub particles: usize,
    /// Particles that escaped, summed over the stresses.
    pub escaped: usize,
    /// Inner length (= width) of the box, m.
    pub box_length_m: f64,
    /// Shear plane (middle of the gap) above the floor, m.
    pub shear_plane_m: f64,
    /// Sample height after the rain settled, m.
    pub settled_height_m: f64,
    /// Bulk density after the rain settled, kg/m³.
    pub settled_bulk_density_kg_m3: f64,
    /// Time step, s.
    pub time_step_s: f64,
    /// Simulated settling time, s.
    pub settle_s: f64,
    /// Wall-clock time of the whole test (fill, settle, every stress), s.
    pub wall_s: f64,
    /// Anything the user should know (a lid that never reached its stress, escapes).
    pub warnings: Vec<String>,
    /// Every stress's test, in the order of `normal_stresses_kpa`.
    pub tests: Vec<StressTest>,
}

/// The settled sample shared by every stress.
#[derive(Clone)]
struct Sample {
    sim: Simulation,
    /// Box length, m.
    length: f64,
    /// Nominal diameter, m.
    d: f64,
    /// Shear plane height, m.
    plane: f64,
    settled_height: f64,
    settled_density: f64,
    settle_s: f64,
    /// Soil–soil E*, Pa (for the servo's stiffness estimate).
    e_star: f64,
}

/// Runs the direct-shear test of layer `layer` of `model` (see the module docs): one fill,
/// then each normal stress of `spec` consolidated and sheared from its own copy, in parallel;
/// peak and residual lines fitted. `radius_m` overrides the layer's radius; `observer` receives
/// a [`ShearProgress`] as the test goes (from the worker threads, one at a time).
pub fn shear_test(
    model: &SoilModel,
    layer: usize,
    spec: &ShearBoxSpec,
    radius_m: Option<f64>,
    seed: u64,
    observer: impl Observer<ShearProgress> + Send,
) -> Result<ShearResult> {
    spec.validate("shear box settings")?;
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
            format!("is {} mm; it must be > 0", radius * 1e3),
        ));
    }
    let start = Instant::now();
    let n = spec.normal_stresses_kpa.len();
    let parts = (n + 1) as f64;
    let observer = Mutex::new(observer);
    let done = Mutex::new(vec![0.0; n + 1]);
    let report = |part: usize, f: f64, stage: String| {
        let fraction = {
            let mut d = done.lock().unwrap_or_else(|e| e.into_inner());
            d[part] = f.clamp(0.0, 1.0);
            d.iter().sum::<f64>() / parts
        };
        let mut o = observer.lock().unwrap_or_else(|e| e.into_inner());
        o.observe(ShearProgress { fraction, stage });
    };

    let sample = prepare_sample(model, layer, spec, radius, seed, &mut |f| {
        report(0, f, "rain and settle".into())
    })?;
    let tests: Vec<StressTest> = spec
        .normal_stresses_kpa
        .par_iter()
        .enumerate()
        .map(|(k, &s)| {
            run_stress(&sample, spec, s, &mut |f| {
                report(k + 1, f, format!("σn = {s} kPa"))
            })
        })
        .collect::<Result<_>>()?;

    let sig = |f: fn(&StressTest) -> f64| tests.iter().map(f).collect::<Vec<f64>>();
    let peak_fit = mohr_coulomb_fit(
        &sig(|t| t.peak_normal_stress_kpa),
        &sig(|t| t.peak_shear_stress_kpa),
    )?;
    let residual_fit = mohr_coulomb_fit(
        &sig(|t| t.residual_normal_stress_kpa),
        &sig(|t| t.residual_shear_stress_kpa),
    )?;
    let mut warnings = Vec::new();
    for t in &tests {
        if !t.consolidated {
            warnings.push(format!(
                "σn = {} kPa: the lid did not hold its stress within {} % by consolidation_max_s = {} s; sheared anyway",
                t.target_normal_stress_kpa,
                spec.consolidation_tolerance_percent,
                spec.consolidation_max_s
            ));
        }
    }
    let escaped: usize = tests.iter().map(|t| t.escaped).sum();
    let particles = sample.sim.particles().len();
    if escaped * 100 > particles {
        warnings.push(format!(
            "{escaped} particles escaped over all stresses (more than 1 % of {particles}); narrow gap_diameters"
        ));
    }
    Ok(ShearResult {
        layer: soil.name.clone(),
        particle_radius_m: radius,
        seed,
        cohesion_kpa: peak_fit.cohesion_kpa,
        cohesion_se_kpa: peak_fit.cohesion_se_kpa,
        cohesion_ci95_kpa: peak_fit.cohesion_ci95_kpa,
        friction_angle_deg: peak_fit.friction_angle_deg,
        friction_angle_se_deg: peak_fit.friction_angle_se_deg,
        friction_angle_ci95_deg: peak_fit.friction_angle_ci95_deg,
        r_squared: peak_fit.r_squared,
        peak_fit,
        residual_fit,
        particles,
        escaped,
        box_length_m: sample.length,
        shear_plane_m: sample.plane,
        settled_height_m: sample.settled_height,
        settled_bulk_density_kg_m3: sample.settled_density,
        time_step_s: sample.sim.config().time_step,
        settle_s: sample.settle_s,
        wall_s: start.elapsed().as_secs_f64(),
        warnings,
        tests,
    })
}

/// A flat quadrilateral (two triangles) through four corners in order.
fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> TriMesh {
    TriMesh::new(vec![a, b, c, d], vec![[0, 1, 2], [0, 2, 3]])
}

/// The four vertical sides of an open box over `[x0, x1] × [y0, y1]`, from `z0` to `z1`.
fn sides(x0: f64, x1: f64, y0: f64, y1: f64, z0: f64, z1: f64) -> TriMesh {
    let p = Vec3::new;
    let mut m = quad(p(x0, y0, z0), p(x0, y1, z0), p(x0, y1, z1), p(x0, y0, z1));
    m.append(&quad(
        p(x1, y0, z0),
        p(x1, y0, z1),
        p(x1, y1, z1),
        p(x1, y1, z0),
    ));
    m.append(&quad(
        p(x0, y0, z0),
        p(x0, y0, z1),
        p(x1, y0, z1),
        p(x1, y0, z0),
    ));
    m.append(&quad(
        p(x0, y1, z0),
        p(x1, y1, z0),
        p(x1, y1, z1),
        p(x0, y1, z1),
    ));
    m
}

/// A horizontal rectangle at height `z`.
fn plate(x0: f64, x1: f64, y0: f64, y1: f64, z: f64) -> TriMesh {
    let p = Vec3::new;
    quad(p(x0, y0, z), p(x1, y0, z), p(x1, y1, z), p(x0, y1, z))
}

/// Fills the box by rain, settles it, and puts in the split box's meshes.
fn prepare_sample(
    model: &SoilModel,
    layer: usize,
    spec: &ShearBoxSpec,
    radius: f64,
    seed: u64,
    progress: &mut dyn FnMut(f64),
) -> Result<Sample> {
    let soil = &model.layers[layer];
    // The box's walls, floor and lid: static friction `wall_friction`, no rolling friction, the
    // soil–steel restitution and surface energy of the layer.
    let mut boxed = model.clone();
    let steel_pair = &mut boxed.layers[layer].soil_steel;
    steel_pair.static_friction = spec.wall_friction;
    steel_pair.rolling_friction = 0.0;
    let set = boxed.material_set()?;
    let steel = model.steel_index();
    let spread = model.radius_spread_percent / 100.0;
    let (rmin, rmax) = (radius * (1.0 - spread), radius * (1.0 + spread));
    let dt = time_step_from_fraction(&set, &[(layer, rmin)], spec.time_step_fraction)?;
    let d = 2.0 * radius;
    let length = spec.plan_diameters * d;
    let height = spec.height_diameters * d;
    let shear = spec.max_shear_displacement_diameters * d;
    let mean_volume = mean_sphere_volume(radius, spread);
    let phi = soil.bulk_density_kg_m3 / soil.particle_density_kg_m3;
    let count = (phi * length * length * height / mean_volume).round() as usize;
    let (lo, hi) = (1.02 * rmax, length - 1.02 * rmax);
    let cloud = count as f64 * mean_volume / (spec.generation_solid_fraction * (hi - lo).powi(2));
    let z_cloud = (lo, lo + cloud);
    let margin = 4.0 * d;
    let mut cfg = SimConfig::new(
        dt,
        0.25 * rmin,
        Vec3::new(-shear - margin, -margin, -margin),
        Vec3::new(length + shear + margin, length + margin, z_cloud.1 + margin),
    );
    // Raining particles land at about 1 m/s; 10 % still catches a blow-up at once.
    cfg.max_overlap_fraction = 0.10;
    cfg.rolling_model = spec.rolling_model;
    let mut sim = Simulation::new(cfg, set)?;
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), steel));
    for (point, normal) in [
        (Vec3::zeros(), Vec3::x()),
        (Vec3::new(length, 0.0, 0.0), -Vec3::x()),
        (Vec3::zeros(), Vec3::y()),
        (Vec3::new(0.0, length, 0.0), -Vec3::y()),
    ] {
        sim.add_wall(PlaneWall::new(point, normal, steel));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    fill_random(
        &mut sim,
        Vec3::new(lo, lo, z_cloud.0),
        Vec3::new(hi, hi, z_cloud.1),
        radius,
        spread,
        layer,
        count,
        &mut rng,
        |_| layer as u32,
    )?;
    settle(&mut sim, spec.settle_max_s, 0.1, progress)?;
    let settle_s = sim.time();

    let settled_height = median_column_top(&sim, 2.0 * d);
    let highest = highest_top(&sim);
    let plane = 0.5 * settled_height;
    let gap = spec.gap_diameters * d;
    let frame_top = highest + 3.0 * d;
    // The side walls go; the split box's meshes stand where they stood.
    sim.truncate_walls(1);
    let (lower_top, frame_bottom) = (plane - 0.5 * gap, plane + 0.5 * gap);
    let mut lower = sides(0.0, length, 0.0, length, 0.0, lower_top);
    // A shelf on the leading side catches what the upper half carries past the lower box.
    lower.append(&plate(
        length,
        length + shear + 2.0 * d,
        -d,
        length + d,
        lower_top,
    ));
    let mut frame = sides(0.0, length, 0.0, length, frame_bottom, frame_top);
    // A flange on the trailing side covers the part of the lower box the frame uncovers.
    frame.append(&plate(-shear - 2.0 * d, 0.0, -d, length + d, frame_bottom));
    let centre = Vec3::new(0.5 * length, 0.5 * length, plane);
    let k = sim.add_mesh(MovingMesh::new(
        "lower box",
        lower,
        steel,
        Motion::Fixed,
        centre,
    ));
    debug_assert_eq!(k, LOWER);
    let k = sim.add_mesh(MovingMesh::new(
        "upper frame",
        frame,
        steel,
        Motion::Fixed,
        centre,
    ));
    debug_assert_eq!(k, FRAME);
    let e_star = sim.materials().constants(layer, layer).e_star;
    let mass: f64 = sim.particles().mass.iter().sum();
    Ok(Sample {
        sim,
        length,
        d,
        plane,
        settled_height,
        settled_density: mass / (length * length * settled_height),
        settle_s,
        e_star,
    })
}

/// Consolidates a copy of the sample under `sigma_kpa` and shears it.
fn run_stress(
    sample: &Sample,
    spec: &ShearBoxSpec,
    sigma_kpa: f64,
    progress: &mut dyn FnMut(f64),
) -> Result<StressTest> {
    let start = Instant::now();
    let mut sim = sample.sim.clone();
    let (l, d) = (sample.length, sample.d);
    let sigma = sigma_kpa * 1e3;
    let dt = sim.config().time_step;
    let inset = LID_CLEARANCE_DIAMETERS * d;
    let lid_z = highest_top(&sim) + inset;
    let steel = sim.meshes()[FRAME].material as usize;
    let lid = sim.add_mesh(MovingMesh::new(
        "lid",
        plate(inset, l - inset, inset, l - inset, lid_z),
        steel,
        Motion::Fixed,
        Vec3::new(0.5 * l, 0.5 * l, lid_z),
    ));
    debug_assert_eq!(lid, LID);
    let v_max = spec.servo_max_speed_mm_s * 1e-3;
    // The servo: v_z = (σ_measured − σ_target) · h / (M τ), clamped to ±v_max, with M a
    // Hertzian estimate of the packing's modulus at the target stress, E*^(2/3) σ^(1/3), so
    // that a lid on an elastic sample of height h closes its error with time constant τ.
    let modulus = sample.e_star.powf(2.0 / 3.0) * sigma.powf(1.0 / 3.0);
    let area = |shift: f64| l * (l - shift);
    let mut servo = Servo::new(sigma, 1.0 / (modulus * spec.servo_time_constant_s), v_max);

    // Consolidation.
    let t0 = sim.time();
    let tol = spec.consolidation_tolerance_percent / 100.0;
    let mut in_tolerance = 0;
    let mut consolidated = false;
    while sim.time() - t0 < spec.consolidation_max_s {
        let (f_lid, _) = steps(&mut sim, SERVO_STEPS)?;
        let s = f_lid.z / area(0.0);
        let vz = servo.speed(s, lid_height(&sim));
        sim.set_mesh_motion(LID, Motion::ConstantVelocity(Vec3::new(0.0, 0.0, vz)))?;
        in_tolerance = if (s - sigma).abs() <= tol * sigma {
            in_tolerance + 1
        } else {
            0
        };
        progress(0.1 * (sim.time() - t0) / spec.consolidation_max_s);
        if sim.time() - t0 >= spec.consolidation_min_s && in_tolerance >= CONSOLIDATED_UPDATES {
            consolidated = true;
            break;
        }
    }
    let consolidation_s = sim.time() - t0;
    progress(0.1);

    // Shear.
    let g = sim.config().gravity.norm();
    let p = sim.particles();
    let upper_weight: f64 = (0..p.len())
        .filter(|&i| p.position[i].z > sample.plane)
        .map(|i| p.mass[i] * g)
        .sum();
    let mass: f64 = p.mass.iter().sum();
    let h0 = lid_height(&sim);
    let v = spec.shear_speed_mm_s * 1e-3;
    let total = spec.max_shear_displacement_diameters * d;
    let per_record = ((spec.record_interval_diameters * d / (v * dt) / SERVO_STEPS as f64).round()
        as u64)
        .max(1);
    sim.set_mesh_motion(FRAME, Motion::ConstantVelocity(Vec3::new(v, 0.0, 0.0)))?;
    let mut vz = match sim.meshes()[LID].motion {
        Motion::ConstantVelocity(u) => u.z,
        Motion::Fixed => 0.0,
    };
    let mut curve = Vec::new();
    while sim.meshes()[FRAME].displacement.x < total {
        let x_start = sim.meshes()[FRAME].displacement.x;
        let (mut force_sum, mut normal_sum) = (0.0, 0.0);
        for _ in 0..per_record {
            sim.set_mesh_motion(LID, Motion::ConstantVelocity(Vec3::new(v, 0.0, vz)))?;
            let (f_lid, f_frame) = steps(&mut sim, SERVO_STEPS)?;
            let shift = sim.meshes()[FRAME].displacement.x;
            vz = servo.speed(f_lid.z / area(shift), lid_height(&sim));
            force_sum -= f_lid.x + f_frame.x;
            normal_sum += f_lid.z + upper_weight;
        }
        let x_end = sim.meshes()[FRAME].displacement.x;
        let shift = 0.5 * (x_start + x_end);
        let (shear_force, normal_force) = (
            force_sum / per_record as f64,
            normal_sum / per_record as f64,
        );
        let a = area(shift);
        curve.push(CurvePoint {
            displacement_mm: shift * 1e3,
            shear_force_n: shear_force,
            normal_force_n: normal_force,
            area_m2: a,
            shear_stress_kpa: shear_force / a * 1e-3,
            normal_stress_kpa: normal_force / a * 1e-3,
            lid_rise_mm: (lid_height(&sim) - h0) * 1e3,
        });
        progress(0.1 + 0.9 * x_end / total);
    }
    let shift = sim.meshes()[FRAME].displacement.x;
    let escaped = escaped_count(&sim, l, shift, sample.plane);

    let k = spec.peak_smoothing_points.min(curve.len()).max(1);
    let (mut peak, mut peak_at) = (f64::NEG_INFINITY, 0);
    for s in 0..=curve.len() - k {
        let m = curve[s..s + k]
            .iter()
            .map(|c| c.shear_stress_kpa)
            .sum::<f64>()
            / k as f64;
        if m > peak {
            (peak, peak_at) = (m, s);
        }
    }
    let window = &curve[peak_at..peak_at + k];
    let mean = |pts: &[CurvePoint], f: fn(&CurvePoint) -> f64| {
        pts.iter().map(f).sum::<f64>() / pts.len().max(1) as f64
    };
    let from = (1.0 - spec.residual_window_fraction) * total * 1e3;
    let residual: Vec<CurvePoint> = curve
        .iter()
        .filter(|c| c.displacement_mm >= from)
        .cloned()
        .collect();
    Ok(StressTest {
        target_normal_stress_kpa: sigma_kpa,
        consolidated,
        consolidation_s,
        sample_height_mm: h0 * 1e3,
        bulk_density_kg_m3: mass / (l * l * h0),
        upper_weight_n: upper_weight,
        peak_shear_stress_kpa: peak,
        peak_normal_stress_kpa: mean(window, |c| c.normal_stress_kpa),
        peak_displacement_mm: mean(window, |c| c.displacement_mm),
        residual_shear_stress_kpa: mean(&residual, |c| c.shear_stress_kpa),
        residual_normal_stress_kpa: mean(&residual, |c| c.normal_stress_kpa),
        final_lid_rise_mm: curve.last().map_or(0.0, |c| c.lid_rise_mm),
        escaped,
        wall_s: start.elapsed().as_secs_f64(),
        curve,
    })
}

/// The lid's speed controller (see the module notes): proportional, with a gain that adapts.
struct Servo {
    /// Target stress, Pa.
    target: f64,
    /// Starting (and smallest) gain: 1 / (M τ), 1/(Pa s).
    gain0: f64,
    /// Current gain, 1/(Pa s).
    gain: f64,
    /// Speed limit, m/s.
    v_max: f64,
    /// The lid has carried half its load once (the approach at full speed is over).
    loaded: bool,
    /// Sign of the last error.
    last_sign: f64,
}

impl Servo {
    fn new(target: f64, gain0: f64, v_max: f64) -> Self {
        Servo {
            target,
            gain0,
            gain: gain0,
            v_max,
            loaded: false,
            last_sign: 0.0,
        }
    }

    /// Vertical lid speed for the measured stress `sigma` (Pa) on a sample `height` m tall.
    fn speed(&mut self, sigma: f64, height: f64) -> f64 {
        if sigma >= APPROACH_UNTIL_FRACTION * self.target {
            self.loaded = true;
        }
        if !self.loaded {
            return -self.v_max;
        }
        let e = sigma - self.target;
        let sign = e.signum();
        if sign != self.last_sign {
            // Crossing the target: the gain was too high, or the load changed.
            self.gain = (self.gain * 0.5).max(self.gain0);
        } else if e.abs() > GAIN_DEAD_BAND * self.target {
            self.gain = (self.gain * GAIN_GROWTH).min(MAX_GAIN_FACTOR * self.gain0);
        }
        self.last_sign = sign;
        (e * height * self.gain).clamp(-self.v_max, self.v_max)
    }
}

/// Runs `n` steps; the mean force on the lid and on the frame's sides over them, N.
fn steps(sim: &mut Simulation, n: u64) -> Result<(Vec3, Vec3)> {
    let (mut lid, mut frame) = (Vec3::zeros(), Vec3::zeros());
    for _ in 0..n {
        sim.step()?;
        lid += sim.meshes()[LID].force;
        frame += sim.meshes()[FRAME].triangle_force[..FRAME_SIDE_TRIANGLES]
            .iter()
            .sum::<Vec3>();
    }
    Ok((lid / n as f64, frame / n as f64))
}

/// Height of the lid above the floor, m.
fn lid_height(sim: &Simulation) -> f64 {
    sim.meshes()[LID].mesh.vertices[0].z
}

/// Particles outside both halves: below the shear plane outside the lower box's plan, above it
/// outside the (shifted) frame's, or beside the box.
fn escaped_count(sim: &Simulation, l: f64, shift: f64, plane: f64) -> usize {
    sim.particles()
        .position
        .iter()
        .filter(|p| {
            let x0 = if p.z > plane { shift } else { 0.0 };
            p.x < x0 || p.x > x0 + l || p.y < 0.0 || p.y > l
        })
        .count()
}

/// Runs until the kinetic energy per particle is that of 5 mm/s (after at least `min_t`) or for
/// `max_t`; reports the fraction of `max_t` used.
fn settle(
    sim: &mut Simulation,
    max_t: f64,
    min_t: f64,
    progress: &mut dyn FnMut(f64),
) -> Result<()> {
    let n = sim.particles().len().max(1) as f64;
    let mass = sim.particles().mass.iter().sum::<f64>() / n;
    let ke_rest = 0.5 * mass * 0.005f64.powi(2) * n;
    let chunk = (0.01 / sim.config().time_step).ceil() as u64;
    let t0 = sim.time();
    while sim.time() - t0 < max_t {
        sim.run(chunk)?;
        progress((sim.time() - t0) / max_t);
        if sim.time() - t0 > min_t.min(max_t) && sim.particles().kinetic_energy() < ke_rest {
            break;
        }
    }
    progress(1.0);
    Ok(())
}

/// Top of the highest particle, m.
fn highest_top(sim: &Simulation) -> f64 {
    let p = sim.particles();
    p.position
        .iter()
        .zip(&p.radius)
        .map(|(x, r)| x.z + r)
        .fold(0.0, f64::max)
}

/// Median over (cell × cell) columns of the highest particle top, m.
fn median_column_top(sim: &Simulation, cell: f64) -> f64 {
    use std::collections::BTreeMap;
    let p = sim.particles();
    let mut tops: BTreeMap<(i64, i64), f64> = BTreeMap::new();
    for (x, r) in p.position.iter().zip(&p.radius) {
        let key = ((x.x / cell).floor() as i64, (x.y / cell).floor() as i64);
        let t = tops.entry(key).or_insert(f64::NEG_INFINITY);
        *t = t.max(x.z + r);
    }
    let mut v: Vec<f64> = tops.into_values().collect();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}
