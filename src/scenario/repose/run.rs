//! A heap test run (`docs/repose.md`): build the boundaries, pour by metered feed, (cylinder:
//! settle and lift the tube), run to rest, measure the silhouette angle and classify the outcome.
//!
//! Phases, in simulated time:
//! 1. **Feed**: particles of one layer are generated in a feed zone (funnel: a disc above the
//!    cone's rim; cylinder: inside the tube above its fill height) at `feed.rate_per_s` with a
//!    downward `inlet_speed_m_s` until the particle count has been fed. With `fill: "at_once"`
//!    (funnel only) there is no feed: every particle is placed in the funnel and its feed tube at
//!    `t = 0` (`at_once.rs`) and the run starts at phase 3.
//! 2. **Cylinder only**: run to rest, then lift the tube at `lift_speed_mm_s` until its bottom is
//!    `lift_clearance_diameters` above the top of the material.
//! 3. **Rest**: at least `min_rest_time_s` after the last phase, until the kinetic energy per
//!    particle is below `rest_kinetic_energy_ratio · m g d` and the count of particles inside the
//!    funnel (tube) did not change over one check interval; otherwise the run stops at
//!    `time_limit_s` with `settled = false`.
//!
//! Every check interval particles whose centre is beyond the plate's radius are removed (they would
//! fall off a real plate; removal resets all contact springs, so it is done only when it happens).
//! The heap is every particle on the plate outside the funnel (tube) and below the orifice.

use super::at_once::at_once_fill;
use super::geometry::{FunnelGeometry, TubeGeometry, plate_disc};
use super::outcome::{FinalState, Outcome, read_heap};
use super::silhouette::{HeapShape, ReposeAngle};
use super::spec::{FillMode, HeapTestSpec, TestKind};
use crate::dem::mesh::{TriMesh, Vec3};
use crate::dem::simulation::{SimConfig, Simulation, time_step_from_fraction};
use crate::dem::surface::{Motion, MovingMesh};
use crate::error::{Error, Result};
use crate::observe::Observer;
use crate::scenario::feed::{FeedReport, FeedSpec, MeteredFeed};
use crate::soil::SoilModel;
use serde::Serialize;
use std::time::Instant;

/// Neighbour-list skin as a fraction of the smallest radius (as the bench bed).
const SKIN_FRACTION: f64 = 0.25;
/// Standard gravity, m/s² (the core's gravity; used for the rest criterion's scale).
const G: f64 = 9.81;

/// The overlap guard of a heap test: twice the peak overlap Hertz predicts for two particles
/// meeting at the speed of a fall from `fall_height_m` (at least the engine's 5 %). A grain that
/// lands from a funnel's height genuinely overlaps several per cent of a radius (about 4 % at
/// 4 mm and 6 % at 10 mm for Table 1 soil from the funnel's feed zone); the guard is there to
/// catch a blow-up, not that.
fn impact_overlap_limit(
    soil: &crate::soil::SoilLayer,
    radius_m: f64,
    fall_height_m: f64,
    inlet_speed_m_s: f64,
) -> f64 {
    let nu = soil.poisson_ratio;
    let e = 2.0 * soil.shear_modulus_pa * (1.0 + nu);
    let e_star = e / (2.0 * (1.0 - nu * nu));
    let m = soil.particle_density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * radius_m.powi(3);
    let v = (inlet_speed_m_s.powi(2) + 2.0 * G * fall_height_m.max(0.0)).sqrt();
    let delta = crate::dem::contact::hertz::max_overlap(0.5 * m, e_star, 0.5 * radius_m, v);
    (2.0 * delta / radius_m).max(0.05)
}

/// Where a run is, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Particles are being generated.
    Feed,
    /// Cylinder: the column settles before the lift.
    Settle,
    /// Cylinder: the tube rises.
    Lift,
    /// Waiting for the heap to come to rest.
    Rest,
}

/// One progress report (every check interval): the heap test's event, to an [`Observer`].
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Phase.
    pub phase: Phase,
    /// Simulated time, s.
    pub time_s: f64,
    /// The time limit, s.
    pub time_limit_s: f64,
    /// Particles generated so far.
    pub fed: usize,
    /// Particles to generate.
    pub total: usize,
    /// Kinetic energy per particle over `m g d`.
    pub kinetic_energy_ratio: f64,
}

/// One heap test: a layer of a soil model, settings, radius and seed.
#[derive(Debug, Clone)]
pub struct HeapTest {
    /// The soil model (materials of all layers and steel).
    pub model: SoilModel,
    /// Index of the layer whose particles are tested.
    pub layer: usize,
    /// The test's settings.
    pub spec: HeapTestSpec,
    /// Nominal particle radius, m; `None`: the layer's.
    pub radius_m: Option<f64>,
    /// Seed of the feed.
    pub seed: u64,
}

/// What a heap test gives.
#[derive(Debug, Clone, Serialize)]
pub struct HeapTestResult {
    /// Which test.
    pub test: TestKind,
    /// Layer tested.
    pub layer: String,
    /// Nominal particle radius, m.
    pub particle_radius_m: f64,
    /// Seed.
    pub seed: u64,
    /// Outcome class.
    pub outcome: Outcome,
    /// Silhouette angle, degrees (NaN, written as `null`, when no flank could be fitted).
    pub angle_deg: f64,
    /// Spread of the flank angles, degrees.
    pub spread_deg: f64,
    /// Cross-check `atan(H / R_foot)`, degrees.
    pub atan_height_over_foot_deg: f64,
    /// Heap height, particle diameters.
    pub heap_height_diameters: f64,
    /// Foot radius, particle diameters.
    pub foot_radius_diameters: f64,
    /// Half-width of the heap's top band, particle diameters.
    pub top_half_width_diameters: f64,
    /// Particles generated.
    pub particles: usize,
    /// Particles in the heap at the end.
    pub particles_in_heap: usize,
    /// Particles still inside the funnel or tube at the end.
    pub particles_in_funnel: usize,
    /// Particles that left the plate over its edge (removed).
    pub fell_off_plate: usize,
    /// The heap's foot reached the plate's edge (particles fell off it).
    pub foot_reached_plate_edge: bool,
    /// The rest criterion was met before the time limit.
    pub settled: bool,
    /// Funnel: the heap grew up to the orifice (the flow choked on the heap, not on an arch).
    pub heap_reaches_orifice: bool,
    /// The metered feed.
    pub feed: FeedReport,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall-clock time of the simulation, s.
    pub wall_s: f64,
    /// Time steps taken.
    pub steps: u64,
    /// Time step, s.
    pub time_step_s: f64,
    /// Kinetic energy per particle over `m g d` at the end.
    pub kinetic_energy_ratio: f64,
    /// The silhouettes (height, foot, top), when enough particles reached the plate.
    pub shape: Option<HeapShape>,
    /// The flank fits, when they could be made.
    pub repose: Option<ReposeAngle>,
    /// Anything the user should know about this run.
    pub warnings: Vec<String>,
    /// At-once fill: every particle's centre and radius at `t = 0`, m (`initial.csv`; empty for a
    /// metered pour).
    #[serde(skip)]
    pub initial: Vec<[f64; 4]>,
    /// Final centres of all particles, m (in the `.vtp`, not in `result.json`).
    #[serde(skip)]
    pub positions: Vec<[f64; 3]>,
    /// Final radii, m.
    #[serde(skip)]
    pub radii: Vec<f64>,
    /// Final velocities, m/s.
    #[serde(skip)]
    pub velocities: Vec<[f64; 3]>,
    /// Whether each particle belongs to the measured heap.
    #[serde(skip)]
    pub in_heap: Vec<bool>,
    /// The funnel or tube at the end, m.
    #[serde(skip)]
    pub shell: TriMesh,
    /// The plate as a disc (pictures only), m.
    #[serde(skip)]
    pub plate: TriMesh,
}

impl HeapTestResult {
    /// Centres and radii of the heap's particles (what the angle was measured on).
    pub fn heap_particles(&self) -> (Vec<[f64; 3]>, Vec<f64>) {
        let idx = (0..self.positions.len()).filter(|&i| self.in_heap[i]);
        (
            idx.clone().map(|i| self.positions[i]).collect(),
            idx.map(|i| self.radii[i]).collect(),
        )
    }
}

/// The boundary a test pours into.
enum Boundary {
    Funnel(FunnelGeometry),
    Tube(TubeGeometry),
}

impl Boundary {
    fn plate_radius(&self) -> f64 {
        match self {
            Boundary::Funnel(g) => g.plate_radius,
            Boundary::Tube(t) => t.plate_radius,
        }
    }
}

impl HeapTest {
    /// Runs the test; `observer` receives a [`Progress`] every check interval.
    pub fn run(&self, mut observer: impl Observer<Progress>) -> Result<HeapTestResult> {
        let spec = &self.spec;
        spec.validate("heap test")?;
        let model = &self.model;
        let soil = model.layers.get(self.layer).ok_or_else(|| Error::Input {
            file: "soil model".into(),
            message: format!(
                "layer index {} but the model has {} layers",
                self.layer,
                model.layers.len()
            ),
        })?;
        let radius = self.radius_m.unwrap_or(soil.particle_radius_mm * 1e-3);
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::field(
                "command line",
                "radius_mm",
                format!("is {} mm; must be > 0", radius * 1e3),
            ));
        }
        let spread = model.radius_spread_percent / 100.0;
        let (r_min, r_max) = (radius * (1.0 - spread), radius * (1.0 + spread));
        let d = 2.0 * radius;
        let total = spec.particle_count(radius, spread);
        let mut warnings = Vec::new();

        let materials = model.material_set()?;
        let steel = model.steel_index();
        let dt =
            time_step_from_fraction(&materials, &[(self.layer, r_min)], spec.time_step_fraction)?;
        let unit_weight =
            soil.particle_density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3) * G * d;

        // Boundaries and feed zone (the at-once fill's particles, too).
        let mut initial: Vec<(Vec3, f64)> = Vec::new();
        let zone_height = spec.feed.zone_height_diameters * d;
        let (boundary, shell, zone_centre, zone_radius, top_z, lift) = match spec.test {
            TestKind::Funnel => {
                let f = spec.funnel_shape("heap test")?;
                let mut g = spec.funnel_geometry(f, d);
                if spec.fill == FillMode::AtOnce {
                    let fill = at_once_fill(g, total, radius, spread, self.seed)?;
                    g = fill.geometry;
                    initial = fill.particles;
                }
                let shell = g.shell_mesh(spec.mesh_segments, spec.mesh_row_diameters * d);
                let centre = Vec3::new(0.0, 0.0, g.rim_z() + r_max);
                let zone_radius = (0.8 * g.top_radius - r_max).max(r_max);
                let top = g.top_z() + zone_height + 2.0 * d;
                (Boundary::Funnel(g), shell, centre, zone_radius, top, 0.0)
            }
            TestKind::Cylinder => {
                let c = spec.cylinder_shape("heap test")?;
                let mut t = spec.tube_geometry(c, d);
                // Rain in from above the fill height; the tube reaches above the feed zone.
                let zone_bottom = 1.3 * c.fill_height_diameters * d + 2.0 * d;
                t.height = t.height.max(zone_bottom + zone_height + 2.0 * d);
                let shell = t.shell_mesh(spec.mesh_segments, spec.mesh_row_diameters * d);
                let centre = Vec3::new(0.0, 0.0, zone_bottom);
                let zone_radius = (t.radius - 1.05 * r_max).max(r_max);
                let top = t.height + 2.0 * d;
                let lift = t.height;
                (Boundary::Tube(t), shell, centre, zone_radius, top, lift)
            }
        };
        let plate_radius = boundary.plate_radius();
        let reach = plate_radius + 4.0 * d;
        let config = SimConfig::new(
            dt,
            SKIN_FRACTION * r_min,
            Vec3::new(-reach, -reach, -4.0 * d),
            Vec3::new(reach, reach, top_z + lift + 4.0 * d),
        );
        let mut config = config;
        config.max_overlap_fraction =
            impact_overlap_limit(soil, radius, top_z, spec.feed.inlet_speed_m_s);
        config.rolling_model = spec.rolling_model;
        let mut sim = Simulation::new(config, materials)?;
        sim.add_wall(crate::dem::surface::PlaneWall::new(
            Vec3::zeros(),
            Vec3::z(),
            steel,
        ));
        let shell_name = match spec.test {
            TestKind::Funnel => "funnel",
            TestKind::Cylinder => "tube",
        };
        sim.add_mesh(MovingMesh::new(
            shell_name,
            shell,
            steel,
            Motion::Fixed,
            Vec3::zeros(),
        ));
        for (p, r) in &initial {
            sim.add_particle(*p, *r, self.layer, 0)?;
        }
        // At once: nothing is fed, the fill is released at t = 0.
        let at_once = !initial.is_empty();
        let mut feed = MeteredFeed::new(
            FeedSpec {
                centre: zone_centre,
                zone_radius,
                zone_height,
                radius,
                spread,
                material: self.layer,
                tag: 0,
                rate_per_s: spec.feed.rate_per_s,
                total,
                velocity: Vec3::new(0.0, 0.0, -spec.feed.inlet_speed_m_s),
            },
            self.seed,
            0.0,
        )?;

        let inside = |sim: &Simulation, tube_bottom: f64| -> usize {
            sim.particles()
                .position
                .iter()
                .filter(|p| match &boundary {
                    Boundary::Funnel(g) => g.is_inside(p),
                    Boundary::Tube(t) => t.is_inside(p, tube_bottom),
                })
                .count()
        };

        let start = Instant::now();
        let chunk = ((spec.check_interval_s / dt).round() as u64).max(1);
        let mut phase = if at_once { Phase::Rest } else { Phase::Feed };
        let mut phase_end = 0.0;
        let mut fell_off = 0usize;
        let mut inside_before = usize::MAX;
        let mut settled = false;
        let mut ke_ratio = 0.0;
        let mut tube_bottom = 0.0;
        let mut lift_to = 0.0;
        while sim.time() < spec.time_limit_s {
            if phase == Phase::Feed {
                feed.feed(&mut sim)?;
            }
            sim.run(chunk)?;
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
            ke_ratio = sim.particles().kinetic_energy() / n as f64 / unit_weight;
            observer.observe(Progress {
                phase,
                time_s: sim.time(),
                time_limit_s: spec.time_limit_s,
                fed: if at_once { total } else { feed.report().fed },
                total,
                kinetic_energy_ratio: ke_ratio,
            });
            tube_bottom = sim.meshes()[0].displacement.z;
            let now_inside = inside(&sim, tube_bottom);
            let at_rest = ke_ratio < spec.rest_kinetic_energy_ratio && now_inside == inside_before;
            inside_before = now_inside;
            match phase {
                Phase::Feed if feed.done() => {
                    phase = if spec.test == TestKind::Cylinder {
                        Phase::Settle
                    } else {
                        Phase::Rest
                    };
                    phase_end = sim.time();
                }
                Phase::Settle if sim.time() >= phase_end + spec.min_rest_time_s && at_rest => {
                    let c = spec.cylinder_shape("heap test")?;
                    let top = sim
                        .particles()
                        .position
                        .iter()
                        .zip(&sim.particles().radius)
                        .map(|(p, r)| p.z + r)
                        .fold(0.0, f64::max);
                    lift_to = top + c.lift_clearance_diameters * d;
                    sim.set_mesh_motion(
                        0,
                        Motion::ConstantVelocity(Vec3::new(0.0, 0.0, 1e-3 * c.lift_speed_mm_s)),
                    )?;
                    phase = Phase::Lift;
                }
                Phase::Lift if sim.meshes()[0].displacement.z >= lift_to => {
                    sim.set_mesh_motion(0, Motion::Fixed)?;
                    phase = Phase::Rest;
                    phase_end = sim.time();
                }
                Phase::Rest if sim.time() >= phase_end + spec.min_rest_time_s && at_rest => {
                    settled = true;
                    break;
                }
                _ => {}
            }
        }
        let wall_s = start.elapsed().as_secs_f64();
        let report = if at_once {
            FeedReport {
                fed: total,
                total,
                rate_per_s: 0.0,
                start_s: 0.0,
                end_s: 0.0,
                max_backlog: 0,
            }
        } else {
            feed.report()
        };
        // At once, nothing was fed (and the report's backlog is 0): no feed warnings.
        if !at_once && !feed.done() {
            warnings.push(format!(
                "FEED UNFINISHED: only {} of {} particles were generated by the time limit {} s \
                 (the feed zone stayed full: the funnel passes less than the {} particles/s asked \
                 for); lower feed.rate_per_s or widen the orifice",
                report.fed, total, spec.time_limit_s, spec.feed.rate_per_s
            ));
        } else if report.max_backlog > (spec.feed.rate_per_s * 0.1).ceil() as usize {
            warnings.push(format!(
                "the feed fell behind by up to {} particles (the zone was full): the funnel passes \
                 less than the {} particles/s asked for; achieved {:.0}/s",
                report.max_backlog,
                spec.feed.rate_per_s,
                report.achieved_rate_per_s(sim.time())
            ));
        }
        if !settled {
            warnings.push(format!(
                "NOT SETTLED: the time limit {} s was reached in phase {:?} with kinetic energy {:.2e} \
                 m g d per particle; the heap is still moving",
                spec.time_limit_s, phase, ke_ratio
            ));
        }

        // The heap: on the plate, outside the boundary, below the orifice.
        let p = sim.particles();
        let (heap_ceiling, orifice_height) = match &boundary {
            Boundary::Funnel(g) => (g.orifice_height, g.orifice_height),
            Boundary::Tube(_) => (f64::INFINITY, f64::INFINITY),
        };
        let inside_mask: Vec<bool> = p
            .position
            .iter()
            .map(|x| match &boundary {
                Boundary::Funnel(g) => g.is_inside(x),
                Boundary::Tube(t) => t.is_inside(x, tube_bottom),
            })
            .collect();
        let positions: Vec<[f64; 3]> = p.position.iter().map(|x| [x.x, x.y, x.z]).collect();
        let reading = read_heap(
            &FinalState {
                positions: &positions,
                radii: &p.radius,
                inside: &inside_mask,
                heap_ceiling_m: heap_ceiling,
                orifice_height_m: orifice_height,
                radius_m: radius,
                settled,
            },
            &spec.repose,
        );
        let foot_reached_plate_edge = fell_off > 0;
        warnings.extend(reading.warnings);
        if foot_reached_plate_edge {
            warnings.push(format!(
                "{fell_off} particles fell off the plate's edge: the heap's foot reached it (make \
                 plate_diameters larger)"
            ));
        }
        let (shape, repose, outcome, in_heap) = (
            reading.shape,
            reading.repose,
            reading.outcome,
            reading.in_heap,
        );
        let (particles_in_funnel, heap_reaches_orifice) =
            (reading.particles_in_funnel, reading.heap_reaches_orifice);
        let heap_pos = reading.heap_positions;
        let diameters = |m: f64| m / d;
        Ok(HeapTestResult {
            test: spec.test,
            layer: soil.name.clone(),
            particle_radius_m: radius,
            seed: self.seed,
            outcome,
            angle_deg: repose.as_ref().map_or(f64::NAN, |r| r.angle_deg),
            spread_deg: repose.as_ref().map_or(f64::NAN, |r| r.spread_deg),
            atan_height_over_foot_deg: shape
                .as_ref()
                .filter(|s| s.foot_radius_m > 0.0)
                .map_or(f64::NAN, |s| {
                    (s.heap_height_m / s.foot_radius_m).atan().to_degrees()
                }),
            heap_height_diameters: shape.as_ref().map_or(0.0, |s| diameters(s.heap_height_m)),
            foot_radius_diameters: shape.as_ref().map_or(0.0, |s| diameters(s.foot_radius_m)),
            top_half_width_diameters: shape
                .as_ref()
                .map_or(0.0, |s| diameters(s.top_half_width_m)),
            particles: total,
            particles_in_heap: heap_pos.len(),
            particles_in_funnel,
            fell_off_plate: fell_off,
            foot_reached_plate_edge,
            settled,
            heap_reaches_orifice,
            feed: report,
            sim_time_s: sim.time(),
            wall_s,
            steps: sim.step_count(),
            time_step_s: dt,
            kinetic_energy_ratio: ke_ratio,
            shape,
            repose,
            warnings,
            initial: initial.iter().map(|(p, r)| [p.x, p.y, p.z, *r]).collect(),
            radii: p.radius.clone(),
            velocities: p.velocity.iter().map(|v| [v.x, v.y, v.z]).collect(),
            positions,
            in_heap,
            shell: sim.meshes()[0].mesh.clone(),
            plate: plate_disc(plate_radius, spec.mesh_segments),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_guard_is_twice_the_hertz_impact_overlap_of_the_fall() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/table1.json");
        let model = SoilModel::load(&path).expect("Table 1");
        let soil = &model.layers[0];
        // Worked by hand (Chung & Ooi peak overlap, m* = m/2, R* = R/2, E* = E/(2(1−ν²))):
        // 10 mm plough layer falling 0.7 m at 0.3 m/s inlet → v = 3.718 m/s, 2δ/R = 0.1090.
        let limit = impact_overlap_limit(soil, 0.01, 0.7, 0.3);
        assert!((limit - 0.1090).abs() < 5e-4, "{limit}");
        // 4 mm, 0.3 m: 0.0779.
        let limit = impact_overlap_limit(soil, 0.004, 0.3, 0.3);
        assert!((limit - 0.0779).abs() < 5e-4, "{limit}");
        // A gentle pour keeps the engine's 5 %.
        assert_eq!(impact_overlap_limit(soil, 0.004, 0.0, 0.0), 0.05);
    }
}
