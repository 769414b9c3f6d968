//! The tool pass (`docs/physics.md#soil-bin`): a design's mesh pulled through a prepared bed at a
//! set speed and working depth; forces recorded every save interval, steady window found,
//! disturbance measured on slabs behind the tool. Resumable from periodic checkpoints.

use super::bed::{Bed, MARKER_BIT, layer_of};
use super::disturbance::{DisturbanceConfig, DisturbanceReport, disturbance_metrics};
use super::spec::{BinPreset, PassSettings};
use super::steady_rule::{Steadiness, SteadyRule};
use super::steady_window::{SteadyWindow, SteadyWindowOptions, steady_window, window_over};
use super::symmetry;
use crate::dem::checkpoint;
use crate::dem::material::MaterialSet;
use crate::dem::mesh::{TriMesh, Vec3};
use crate::dem::simulation::Simulation;
use crate::dem::surface::{Motion, MovingMesh};
use crate::design::ToolPart;
use crate::error::{Error, Result};
use crate::observe::Event;
use crate::observe::Observer;
use crate::stats::batch_means;
use serde::{Deserialize, Serialize};
use std::path::Path;

mod key;
mod records;

pub use key::{PassIdentity, PassKey, pass_identity, pass_inputs};
use records::kinematic_records;
pub use records::{
    DraftStatistics, ForceSample, PartForce, PassEnd, PassTimes, TillResult, draft_statistics,
    travel_of,
};

/// Overlap guard during a tool pass (fraction of a radius).
pub const TOOL_PASS_OVERLAP_LIMIT: f64 = 0.25;

/// The resumable state of a pass.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PassState {
    /// Case identity (design, speed, preset, seed) so a stale state is not resumed.
    pub case: String,
    /// The simulation.
    pub sim: Simulation,
    /// Records so far.
    pub samples: Vec<ForceSample>,
    /// Per-triangle force summed over the mid-pass interval, and the step count in it.
    pub cloud: Vec<Vec3>,
    /// Steps accumulated in `cloud`.
    pub cloud_steps: u64,
    /// Wall time spent before the last checkpoint, s.
    pub wall_before_s: f64,
}

/// Everything a pass produced (the files are written by the caller).
pub struct TillOutcome {
    /// The summary.
    pub result: TillResult,
    /// Force records.
    pub samples: Vec<ForceSample>,
    /// The steady window.
    pub window: SteadyWindow,
    /// Disturbance details (slabs, a representative section raster).
    pub disturbance: DisturbanceReport,
    /// The final simulation (for pictures and VTK).
    pub sim: Simulation,
    /// Positions before the pass.
    pub before: Vec<Vec3>,
    /// Mean per-triangle force around the middle of the pass, N.
    pub force_cloud: Vec<Vec3>,
    /// Tool mesh at the time of the force cloud.
    pub cloud_mesh: TriMesh,
    /// Disturbance settings used.
    pub disturbance_config: DisturbanceConfig,
    /// Anything the user should know (a resume checkpoint that could not be read).
    pub warnings: Vec<String>,
}

/// What a tool pass reports while it runs, to an [`Observer`].
#[derive(Clone, Copy)]
pub enum PassEvent<'a> {
    /// A force sample was recorded (every save interval); the simulation is there for
    /// pictures (the CLI writes its VTK series from it).
    Sample {
        /// The pass's simulation at the sample.
        sim: &'a Simulation,
        /// The sample just recorded.
        sample: &'a ForceSample,
        /// When the pass ends, s of simulated time.
        t_end: f64,
    },
}

/// Where the tool sits and how far it goes.
struct Kinematics {
    speed: f64,
    start_shift: Vec3,
    length_x: f64,
    half_width: f64,
    /// When the tool is immersed and stops, and where its tip starts.
    times: PassTimes,
}

fn kinematics(
    bed: &Bed,
    mesh: &TriMesh,
    depth: f64,
    speed_kmh: f64,
    slab: Option<f64>,
) -> Result<Kinematics> {
    let p = &bed.spec.preset;
    if !(speed_kmh.is_finite() && speed_kmh > 0.0) {
        return Err(Error::field(
            "command line",
            "speed_kmh",
            format!("must be > 0 km/h, got {speed_kmh}"),
        ));
    }
    let d = 2.0 * bed.spec.radius();
    if depth > bed.bed_depth_m - 2.0 * d {
        return Err(Error::Input {
            file: "design".into(),
            message: format!(
                "working depth {:.0} mm is deeper than the {} bed allows ({:.0} mm bed, keep two particle diameters below the tine)",
                depth * 1e3,
                bed.spec.name,
                bed.bed_depth_m * 1e3
            ),
        });
    }
    let (lo, hi) = mesh.bounding_box();
    let width = hi.y - lo.y;
    // In a slab the tool spans it: a blade reaching both walls (plane strain).
    if let Some(s) = slab {
        if hi.y < s || lo.y > -s {
            return Err(Error::Input {
                file: "design".into(),
                message: format!(
                    "the tool spans y = {:.0} … {:.0} mm but the {} slab is {:.0} mm wide beside the plane of travel: a slab pass needs a tool that reaches its far wall (a 2-D blade), or a preset without slab_width_mm",
                    lo.y * 1e3,
                    hi.y * 1e3,
                    bed.spec.name,
                    s * 1e3
                ),
            });
        }
    } else if width > bed.spec.width() - 4.0 * d {
        return Err(Error::Input {
            file: "design".into(),
            message: format!(
                "the tool is {:.0} mm wide but the {} bin is {:.0} mm: it needs two particle diameters either side",
                width * 1e3,
                bed.spec.name,
                bed.spec.width() * 1e3
            ),
        });
    }
    let speed = speed_kmh / 3.6;
    let length_x = hi.x - lo.x;
    // Tool frame: soil surface z = 0, mid-plane y = 0 (the bin's too); front just outside
    // the entry wall.
    let start_shift = Vec3::new(-(hi.x + p.tool_start_clearance_mm * 1e-3), 0.0, 0.0);
    let times = PassTimes {
        // The tip's own start (the same as the preset's clearance but for rounding).
        start_tip_x_m: hi.x + start_shift.x,
        ..PassTimes::of(p, length_x, speed_kmh)
    };
    let t_end = times.end_s;
    if times.immersed_s >= 0.8 * t_end {
        return Err(Error::Input {
            file: "soil bin".into(),
            message: format!(
                "the {} bin is too short for a steady draft with a {:.0} mm long tool; use a longer preset",
                bed.spec.name,
                length_x * 1e3
            ),
        });
    }
    let k = Kinematics {
        speed,
        start_shift,
        length_x,
        half_width: 0.5 * width,
        times,
    };
    // Refused now, not after the pass: the tip's front starts the clearance outside the entry.
    disturbance_range(bed, &k, speed * t_end - p.tool_start_clearance_mm * 1e-3)?;
    Ok(k)
}

/// The stretch along travel whose soil the tool has wholly passed, clear of the entry, when
/// its tip's front is at `tip_x`: where the disturbance is measured.
fn disturbance_range(bed: &Bed, k: &Kinematics, tip_x: f64) -> Result<(f64, f64)> {
    let d = 2.0 * bed.spec.radius();
    let x_a = (k.length_x + 2.0 * d).max(0.25 * bed.spec.length());
    let x_b = tip_x - k.length_x - 2.0 * d;
    if x_b <= x_a + 2.0 * d {
        return Err(Error::Input {
            file: "soil bin".into(),
            message: format!(
                "the {} bin leaves no soil behind the tool to measure disturbance on ({:.0} mm of travel: the tool's {:.0} mm and {:.0} mm clear of the entry need more); use a longer preset or a longer max_duration_s",
                bed.spec.name,
                (tip_x + bed.spec.preset.tool_start_clearance_mm * 1e-3) * 1e3,
                k.length_x * 1e3,
                x_a * 1e3
            ),
        });
    }
    Ok((x_a, x_b))
}

/// Runs (or resumes) a tool pass. `parts` labels each triangle of `mesh` with its tool part
/// (empty: no split). `resume` is where the pass checkpoints; `None` disables it.
/// `observer` receives a [`PassEvent`] after every save interval.
///
/// Stages: [`kinematics`] → [`start_or_resume`] → [`advance`] (records until the travel limit,
/// or until steady where the preset asks) → [`draft_statistics`] → [`measure_disturbance`].
#[allow(clippy::too_many_arguments)]
pub fn run_tool_pass(
    bed: &Bed,
    pass: &PassSettings,
    design_name: &str,
    mesh: &TriMesh,
    parts: &[ToolPart],
    working_depth_m: f64,
    speed_kmh: f64,
    resume: Option<&Path>,
    mut observer: impl for<'s> Observer<PassEvent<'s>>,
) -> Result<TillOutcome> {
    if !parts.is_empty() && parts.len() != mesh.len() {
        return Err(Error::Input {
            file: format!("tool {design_name}"),
            message: format!(
                "{} part labels for {} triangles; label every triangle or none",
                parts.len(),
                mesh.len()
            ),
        });
    }
    let k = kinematics(bed, mesh, working_depth_m, speed_kmh, pass.slab_width)?;
    let inputs = pass_inputs(bed, pass, design_name, mesh, working_depth_m, speed_kmh);
    let case = format!(
        "{design_name}|{speed_kmh}|{}|{}|{}|{inputs}",
        bed.spec.name,
        bed.seed,
        mesh.len()
    );
    let started = std::time::Instant::now();
    let mut warnings = Vec::new();
    // On a symmetry plane the pass runs with the tool's +y half (the key is the whole tool's).
    let half = if pass.symmetry.is_some() {
        Some(symmetry::half_tool(design_name, mesh, parts)?)
    } else {
        None
    };
    let (mesh, parts) = match &half {
        Some((m, p)) => (m, p.as_slice()),
        None => (mesh, parts),
    };
    let (mut state, start) = start_or_resume(
        bed,
        pass,
        design_name,
        mesh,
        &k,
        case,
        resume,
        &mut warnings,
    )?;
    let wall_before = state.wall_before_s;
    let ended_by = advance(
        bed,
        pass,
        &k,
        parts,
        &mut state,
        resume,
        &mut |s| {
            s.wall_before_s = wall_before + started.elapsed().as_secs_f64();
        },
        &mut warnings,
        &mut observer,
    )?;
    let wall_s = wall_before + started.elapsed().as_secs_f64();
    let draft = draft_statistics(&k.times, &state.samples)?;
    let sim = state.sim;
    let before = match start {
        Some(p) => p,
        None => start_positions(bed, pass)?,
    };
    let (disturbance, dcfg) = measure_disturbance(bed, pass, &k, &sim, &before, working_depth_m)?;
    let m = &disturbance.mean;
    let cloud_steps = state.cloud_steps.max(1) as f64;
    let force_cloud: Vec<Vec3> = state.cloud.iter().map(|f| f / cloud_steps).collect();
    let mut cloud_mesh = mesh.clone();
    cloud_mesh.translate(&(k.start_shift + Vec3::new(k.speed * k.cloud_time(), 0.0, 0.0)));
    if let Some(path) = resume {
        std::fs::remove_file(path).ok();
    }
    let window = draft.window;
    let result = TillResult {
        design: design_name.into(),
        speed_kmh,
        draft_n: window.mean_n,
        draft_sd_n: window.sd_n,
        draft_se_n: Some(window.se_n),
        draft_se_df: Some(window.se_df),
        draft_se_conservative: Some(window.se_conservative),
        vertical_n: draft.vertical_n,
        vertical_se_n: Some(draft.vertical_se_n),
        side_n: draft.side_n,
        window_s: [window.t0_s, window.t1_s],
        d: m.d,
        q: m.q,
        w: m.w,
        at_mm2: m.at_m2 * 1e6,
        ad_mm2: m.ad_m2 * 1e6,
        ae_mm2: m.ae_m2 * 1e6,
        ap_mm2: m.ap_m2 * 1e6,
        apd_mm2: m.apd_m2 * 1e6,
        preset: bed.spec.name.clone(),
        seed: bed.seed,
        particles: sim.particles().len(),
        steps: sim.step_count(),
        sim_time_s: sim.time(),
        wall_s,
        inputs,
        parts: draft.parts,
        steadiness: Some(draft.steadiness),
        ended_by: Some(ended_by),
    };
    Ok(TillOutcome {
        result,
        samples: state.samples,
        window,
        disturbance,
        sim,
        before,
        force_cloud,
        cloud_mesh,
        disturbance_config: dcfg,
        warnings,
    })
}

impl Kinematics {
    /// The middle of the expected steady stretch, s: where the force cloud is averaged.
    fn cloud_time(&self) -> f64 {
        0.5 * (self.times.immersed_s + self.times.end_s)
    }
}

/// The soil a pass starts from: the bed, or on a symmetry plane its half
/// ([`symmetry::half_bed`]).
fn start_soil(bed: &Bed, pass: &PassSettings) -> Result<Simulation> {
    match pass.symmetry {
        Some(wall) => symmetry::half_bed(bed, wall, pass.slab_width, &mut |_: Event| {}),
        None => Ok(bed.sim.clone()),
    }
}

/// Where the pass's soil starts, for the disturbance of a resumed pass (on a symmetry plane
/// the half bed is made again: it comes out the same, bit for bit).
fn start_positions(bed: &Bed, pass: &PassSettings) -> Result<Vec<Vec3>> {
    Ok(if pass.symmetry.is_some() {
        start_soil(bed, pass)?.particles().position.clone()
    } else {
        bed.sim.particles().position.clone()
    })
}

/// The pass's checkpoint if it is this case's, else a fresh pass: the bed (or its half) with
/// the tool outside its entry wall and the pass's own step and rolling model;
/// and for a fresh pass where its soil starts.
#[allow(clippy::too_many_arguments)]
fn start_or_resume(
    bed: &Bed,
    pass: &PassSettings,
    design_name: &str,
    mesh: &TriMesh,
    k: &Kinematics,
    case: String,
    resume: Option<&Path>,
    warnings: &mut Vec<String>,
) -> Result<(PassState, Option<Vec<Vec3>>)> {
    match resume
        .filter(|p| p.exists())
        .map(checkpoint::load_state::<PassState>)
    {
        Some(Ok(s)) if s.case == case => return Ok((s, None)),
        Some(Err(e)) => warnings.push(format!("{e}; starting the pass again")),
        _ => {}
    }
    let mut sim = start_soil(bed, pass)?;
    let start = sim.particles().position.clone();
    // A prescribed tool can drive soil against soil harder than gravity ever does; the guard
    // is there to catch blow-ups, not jams.
    sim.set_max_overlap_fraction(TOOL_PASS_OVERLAP_LIMIT);
    let mut tool = mesh.clone();
    tool.translate(&k.start_shift);
    let (lo, hi) = tool.bounding_box();
    let tip = Vec3::new(hi.x, 0.0, lo.z);
    sim.add_mesh(MovingMesh::new(
        design_name,
        tool,
        bed.model.steel_index(),
        Motion::ConstantVelocity(Vec3::new(k.speed, 0.0, 0.0)),
        tip,
    ));
    if let Some(f) = pass.time_step_fraction {
        // The bed's own step scaled: both are fractions of the same Rayleigh step.
        let dt = bed.sim.config().time_step * f / bed.spec.preset.time_step_fraction;
        sim.set_time_step(dt)?;
    }
    if let Some(m) = pass.rolling_model {
        sim.set_rolling_model(m);
    }
    if let Some(gamma) = pass.soil_steel_surface_energy {
        let steel = bed.model.steel_index();
        sim.set_materials(with_steel_surface_energy(sim.materials(), steel, gamma)?)?;
    }
    let state = PassState {
        case,
        sim,
        samples: Vec::new(),
        cloud: vec![Vec3::zeros(); mesh.len()],
        cloud_steps: 0,
        wall_before_s: 0.0,
    };
    Ok((state, Some(start)))
}

/// `materials` with surface energy `gamma` (J/m²) on every soil–steel pair; soil is every
/// material below `steel`, and any material after it (a symmetry wall) keeps its own.
fn with_steel_surface_energy(
    materials: &MaterialSet,
    steel: usize,
    gamma: f64,
) -> Result<MaterialSet> {
    MaterialSet::new(materials.materials().to_vec(), "pass", |i, j| {
        let mut c = *materials.coefficients(i, j);
        if (i == steel && j < steel) || (j == steel && i < steel) {
            c.surface_energy = gamma;
        }
        Ok(c)
    })
}

/// Records force samples until the travel limit, or (with the preset's `until_steady`) until
/// a window ending at the tool passes the steady rule with a small enough standard error and
/// the soil passed is long enough to measure disturbance on. Checkpoints every checkpoint
/// interval (`stamp` sets the wall time into the state first). A resumed pass stops where
/// an uninterrupted one would: the decision reads only the records.
#[allow(clippy::too_many_arguments)]
fn advance(
    bed: &Bed,
    pass: &PassSettings,
    k: &Kinematics,
    parts: &[ToolPart],
    state: &mut PassState,
    resume: Option<&Path>,
    stamp: &mut dyn FnMut(&mut PassState),
    warnings: &mut Vec<String>,
    observer: &mut impl for<'s> Observer<PassEvent<'s>>,
) -> Result<PassEnd> {
    let p = &bed.spec.preset;
    let dt = state.sim.config().time_step;
    let steps_per_sample = (p.save_interval_s / dt).round().max(1.0) as u64;
    let steps_per_checkpoint = ((p.checkpoint_interval_s / p.save_interval_s)
        .round()
        .max(1.0)) as usize;
    let total_samples = (k.times.end_s / (steps_per_sample as f64 * dt)).ceil() as usize;
    let tool_index = state.sim.meshes().len() - 1;
    let rule = SteadyRule::default();
    // The rule is tested whenever the tip crosses a node of its travel grid: a schedule read
    // from the records alone, the same for a resumed pass.
    let node = |s: &ForceSample| (k.times.travel(s) / rule.grid_m).floor();
    while state.samples.len() < total_samples {
        let sample = match record(pass, k, parts, state, tool_index, steps_per_sample) {
            Ok(s) => s,
            // Grains jammed once the tool is in the soil (against the far wall, say): the
            // records so far are the pass's, and the summary says what ended it. Before
            // that there is nothing to keep.
            Err(e @ Error::Simulation { .. })
                if !state.samples.is_empty() && state.sim.time() > k.times.immersed_s =>
            {
                warnings.push(format!("the pass ended early: {e}"));
                return Ok(PassEnd::Guard);
            }
            Err(e) => return Err(e),
        };
        state.samples.push(sample);
        observer.observe(PassEvent::Sample {
            sim: &state.sim,
            sample: &sample,
            t_end: k.times.end_s,
        });
        let crossed = match state.samples.len() {
            1 => true,
            n => node(&state.samples[n - 1]) > node(&state.samples[n - 2]),
        };
        if let Some(u) = pass.until_steady
            && crossed
            && steady_enough(k, &rule, u.se_fraction, &state.samples)?
            && disturbance_range(bed, k, sample.tool_x_m).is_ok()
        {
            return Ok(PassEnd::Steady);
        }
        if let Some(path) = resume
            && state.samples.len().is_multiple_of(steps_per_checkpoint)
            && state.samples.len() < total_samples
        {
            stamp(state);
            checkpoint::save_state(&*state, path)?;
        }
    }
    Ok(PassEnd::TravelLimit)
}

/// Whether a window ending at the last record passes the steady rule with a standard error of
/// at most `se_fraction` of its mean, and the records so far pass the rule as the pass's
/// report will judge them (its windows end on the travel grid, not at the last record: a
/// window that passes only with the last record must not stop a pass reported not steady).
fn steady_enough(
    k: &Kinematics,
    rule: &SteadyRule,
    se_fraction: f64,
    samples: &[ForceSample],
) -> Result<bool> {
    let (travel, draft) = kinematic_records(&k.times, samples);
    if travel.len() < 4 || travel[travel.len() - 1] - travel[0] < rule.min_span_m {
        return Ok(false);
    }
    let small = |s: &Steadiness| s.steady && s.se_n <= se_fraction * s.mean_n.abs();
    Ok(small(&rule.assess_ending_at_last(&travel, &draft)?)
        && small(&rule.assess(&travel, &draft)?))
}

/// One force record: the mean over `steps` steps of the tool's force, torque and part forces.
fn record(
    pass: &PassSettings,
    k: &Kinematics,
    parts: &[ToolPart],
    state: &mut PassState,
    tool_index: usize,
    steps: u64,
) -> Result<ForceSample> {
    let dt = state.sim.config().time_step;
    let mut f = Vec3::zeros();
    let mut tq = Vec3::zeros();
    let mut part_f = [Vec3::zeros(); 3];
    let t0 = state.sim.time();
    let mid = k.cloud_time();
    let in_cloud = t0 <= mid && mid < t0 + steps as f64 * dt;
    for _ in 0..steps {
        state.sim.step()?;
        let m = &state.sim.meshes()[tool_index];
        f += m.force;
        tq += m.torque;
        for (t, part) in m.triangle_force.iter().zip(parts) {
            part_f[part.index()] += t;
        }
        if in_cloud {
            for (c, t) in state.cloud.iter_mut().zip(&m.triangle_force) {
                *c += t;
            }
            state.cloud_steps += 1;
        }
    }
    let n = steps as f64;
    let m = &state.sim.meshes()[tool_index];
    if pass.symmetry.is_some() {
        f = symmetry::whole_force(f);
        tq = symmetry::whole_torque(tq);
        part_f = part_f.map(symmetry::whole_force);
    }
    Ok(ForceSample {
        t_s: state.sim.time(),
        force_n: (f / n).into(),
        torque_nm: (tq / n).into(),
        tool_x_m: m.torque_reference.x,
        part_force_n: (!parts.is_empty()).then(|| part_f.map(|p| (p / n).into())),
    })
}

/// Disturbance on slabs the tool has fully passed, clear of the entry.
fn measure_disturbance(
    bed: &Bed,
    pass: &PassSettings,
    k: &Kinematics,
    sim: &Simulation,
    before: &[Vec3],
    working_depth_m: f64,
) -> Result<(DisturbanceReport, DisturbanceConfig)> {
    let tool_index = sim.meshes().len() - 1;
    let tip_x = sim.meshes()[tool_index].torque_reference.x;
    let d = 2.0 * bed.spec.radius();
    let (x_a, x_b) = disturbance_range(bed, k, tip_x)?;
    let n_slabs = (((x_b - x_a) / (2.0 * d)).floor() as usize).clamp(1, 5);
    let step = (x_b - x_a) / n_slabs as f64;
    let slabs: Vec<(f64, f64)> = (0..n_slabs)
        .map(|i| {
            let c = x_a + (i as f64 + 0.5) * step;
            (c - d, c + d)
        })
        .collect();
    let bands = bed.spec.layer_bands();
    let pan = bands.get(1).copied().unwrap_or((0.26, 0.35));
    let dcfg = DisturbanceConfig::new(
        0.0,
        working_depth_m,
        (-pan.0, -pan.1),
        (-k.half_width, k.half_width),
        slabs,
    );
    // Only particles that existed in the bed are compared (none are created or removed).
    let layers: Vec<u8> = sim
        .particles()
        .tag
        .iter()
        .map(|&t| layer_of(t).min(2))
        .collect();
    let p = sim.particles();
    let report = if pass.symmetry.is_some() {
        // The half and its mirror image: the whole bin's cross-section.
        let (b, _) = symmetry::mirrored(before, &layers);
        let (a, layers) = symmetry::mirrored(&p.position, &layers);
        let (_, radius) = symmetry::mirrored(&p.position, &p.radius);
        disturbance_metrics(&b, &a, &radius, &layers, &dcfg)?
    } else {
        disturbance_metrics(before, &p.position, &p.radius, &layers, &dcfg)?
    };
    Ok((report, dcfg))
}

/// Marker flags of the particles (plough-layer marker columns).
pub fn markers(sim: &Simulation) -> Vec<bool> {
    sim.particles()
        .tag
        .iter()
        .map(|&t| t & MARKER_BIT != 0)
        .collect()
}

#[cfg(test)]
pub(crate) mod tests;
