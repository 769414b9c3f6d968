//! The virtual funnel test (SPEC §4) at coarse scale: a plausible angle, the angle's sensitivity to
//! rolling friction, static friction and surface energy, and clear errors for bad input.
//!
//! Coarse setup (built here, not a data file): 8 mm particles, 1400 of them, in a funnel scaled so the
//! orifice is 12.5 diameters wide (200 mm; the SPEC default of 30 mm is 3.75 diameters of 4 mm
//! particles and clogs, see the report), top 300 mm, half-angle 30°, orifice 160 mm above an 800 mm
//! plate. One run takes 10–40 s in release mode on one core.

use std::path::Path;
use subsoil::scenario::funnel::{FunnelResult, FunnelSpec, run_funnel};
use subsoil::soil::SoilModel;

const RADIUS: f64 = 0.008;
const SEED: u64 = 7;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn table1() -> SoilModel {
    SoilModel::load(&root().join("calibration/table1.json")).unwrap()
}

fn coarse_spec() -> FunnelSpec {
    let mut s = FunnelSpec::load(&root().join("calibration/funnel.json")).unwrap();
    s.top_diameter_mm = 300.0;
    s.orifice_diameter_mm = 200.0;
    s.orifice_height_mm = 160.0;
    s.plate_diameter_mm = 800.0;
    s.mesh_row_mm = 20.0;
    s.particles = Some(1400);
    s.time_limit_s = 3.0;
    // The rest threshold is an energy per particle: scale it with the mass (8× at twice the radius)
    // so it means the same speed (~6 mm/s) as the file's value for 4 mm particles.
    s.rest_kinetic_energy_per_particle_j *= 8.0;
    s.save_plot = false;
    s.save_vtk = false;
    s
}

/// The run of the first seed from [`SEED`] on whose funnel does not clog (of three). A
/// coarse funnel can arch over its orifice by chance, most often at high rolling friction,
/// and which seed does so changes with any round-off change of the law: a clog is not what
/// these tests are about.
fn run(model: &SoilModel) -> FunnelResult {
    for seed in SEED..SEED + 3 {
        let r = run_funnel(model, 0, &coarse_spec(), Some(RADIUS), seed, |_, _| {}).unwrap();
        if r.settled && !r.clogged {
            return checked(r);
        }
        eprintln!("seed {seed}: no heap ({:?}); the next seed", r.warnings);
    }
    panic!("three seeds clogged or did not settle");
}

fn run_seed(model: &SoilModel, seed: u64) -> FunnelResult {
    let r = run_funnel(model, 0, &coarse_spec(), Some(RADIUS), seed, |_, _| {}).unwrap();
    assert!(r.settled && !r.clogged, "{:?}", r.warnings);
    checked(r)
}

/// `r`, after checking that material left in the funnel sits on a heap grown up to the
/// orifice (the only way it is allowed to stay).
fn checked(r: FunnelResult) -> FunnelResult {
    assert!(r.particles_in_funnel == 0 || r.heap_reaches_orifice);
    r
}

/// Angle with the plough layer's `field` set to `low`, then to `high`.
fn angles(field: &str, low: f64, high: f64) -> (f64, f64) {
    let at = |v: f64| {
        let mut m = table1();
        m.set_parameter(0, field, v).unwrap();
        let r = run(&m);
        eprintln!(
            "{field} = {v}: angle {:.1}° ± {:.1}° ({} in the heap, {:.2} s simulated, {:.1} s wall)",
            r.angle_deg, r.spread_deg, r.particles_in_heap, r.sim_time_s, r.wall_s
        );
        r.angle_deg
    };
    (at(low), at(high))
}

#[test]
fn table1_plough_layer_heap_has_a_plausible_angle() {
    let r = run(&table1());
    eprintln!(
        "plough layer, 8 mm: {:.1}° ± {:.1}°, heap {:.0} mm high, {:.2} s simulated in {:.1} s",
        r.angle_deg,
        r.spread_deg,
        r.repose.as_ref().unwrap().heap_height_m * 1e3,
        r.sim_time_s,
        r.wall_s
    );
    assert!(r.angle_deg > 20.0 && r.angle_deg < 60.0, "{}", r.angle_deg);
    assert!(r.spread_deg < 15.0, "{}", r.spread_deg);
    let repose = r.repose.as_ref().unwrap();
    assert_eq!(repose.flanks.len(), 8);
    // Everything generated is accounted for: heap + funnel + fallen off.
    assert_eq!(
        r.particles_in_heap + r.particles_in_funnel + r.fell_off_plate,
        r.particles
    );
    assert!(r.sim_time_s > 0.2 && r.sim_time_s < 5.0, "{}", r.sim_time_s);
}

#[test]
fn angle_rises_with_rolling_friction() {
    let (low, high) = angles("soil_soil.rolling_friction", 0.01, 0.15);
    assert!(
        high > low + 2.0,
        "rolling friction 0.01 → {low:.1}°, 0.15 → {high:.1}°"
    );
}

#[test]
fn angle_rises_with_static_friction() {
    // The weakest of the three sensitivities (about 2° over 0.1 → 0.7 on one seed, close to
    // the seed-to-seed scatter): a wider contrast, averaged over two seeds.
    let mean_angle = |v: f64| {
        let mut m = table1();
        m.set_parameter(0, "soil_soil.static_friction", v).unwrap();
        let a: Vec<f64> = [SEED, SEED + 1]
            .iter()
            .map(|&s| run_seed(&m, s).angle_deg)
            .collect();
        eprintln!("static friction {v}: angles {a:?}");
        a.iter().sum::<f64>() / a.len() as f64
    };
    let (low, high) = (mean_angle(0.05), mean_angle(1.0));
    assert!(
        high > low + 1.0,
        "static friction 0.05 → {low:.1}°, 1.0 → {high:.1}° (mean of two seeds)"
    );
}

#[test]
fn angle_rises_with_surface_energy() {
    let (low, high) = angles("soil_soil.surface_energy_j_m2", 0.0, 3.5);
    assert!(
        high > low + 2.0,
        "surface energy 0 → {low:.1}°, 3.5 J/m² → {high:.1}°"
    );
}

#[test]
fn default_geometry_with_table1_particles_reports_a_clog_not_an_angle() {
    // SPEC defaults: a 30 mm orifice is 3.75 diameters of 4 mm particles. A short run (the arch forms
    // within 0.3 s) must say so rather than return an angle.
    let mut spec = FunnelSpec::load(&root().join("calibration/funnel.json")).unwrap();
    spec.top_diameter_mm = 100.0;
    spec.orifice_diameter_mm = 30.0;
    spec.orifice_height_mm = 80.0;
    spec.plate_diameter_mm = 400.0;
    spec.particles = Some(400);
    spec.time_limit_s = 1.0;
    let r = run_funnel(&table1(), 0, &spec, None, SEED, |_, _| {}).unwrap();
    assert!(r.settled, "{:?}", r.warnings);
    assert!(r.clogged, "{:?}", r.warnings);
    assert!(r.angle_deg.is_nan() && r.repose.is_none());
    assert!(r.particles_in_funnel > 300, "{}", r.particles_in_funnel);
    assert!(r.warnings.iter().any(|w| w.contains("CLOGGED")));
    let json = serde_json::to_value(&r).unwrap();
    assert!(json["angle_deg"].is_null() && json["clogged"] == true);
}

#[test]
fn unknown_layer_is_refused_with_the_known_names() {
    let e = table1().layer_index("topsoil").unwrap_err().to_string();
    assert!(e.contains("topsoil") && e.contains("plough_pan"), "{e}");
    let e = run_funnel(&table1(), 5, &coarse_spec(), None, SEED, |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("layer index 5"), "{e}");
}

#[test]
fn non_positive_sizes_are_refused_naming_the_field() {
    let model = table1();
    let check = |spec: FunnelSpec, field: &str| {
        let e = run_funnel(&model, 0, &spec, Some(RADIUS), SEED, |_, _| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{field}: {e}");
    };
    let mut s = coarse_spec();
    s.orifice_diameter_mm = 0.0;
    check(s, "orifice_diameter_mm");
    let mut s = coarse_spec();
    s.top_diameter_mm = -100.0;
    check(s, "top_diameter_mm");
    let mut s = coarse_spec();
    s.plate_diameter_mm = f64::NAN;
    check(s, "plate_diameter_mm");
    let mut s = coarse_spec();
    s.orifice_height_mm = 0.0;
    check(s, "orifice_height_mm");
    let mut s = coarse_spec();
    s.orifice_diameter_mm = 300.0;
    check(s, "orifice_diameter_mm");
    let mut s = coarse_spec();
    s.particles = Some(0);
    check(s, "particles");
    let mut s = coarse_spec();
    s.time_step_fraction = 0.6;
    check(s, "time_step_fraction");
    let e = run_funnel(&model, 0, &coarse_spec(), Some(-0.004), SEED, |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("radius_mm"), "{e}");
}

#[test]
fn funnel_json_parses_and_rejects_unknown_fields() {
    let spec = FunnelSpec::load(&root().join("calibration/funnel.json")).unwrap();
    assert_eq!(spec.orifice_diameter_mm, 120.0);
    assert_eq!(spec.top_diameter_mm, 240.0);
    // 4 mm Table 1 particles: a 30° cone 80 mm (10 d) high at 58 % solids needs about 3470 particles.
    let n = spec.particle_count(0.004, 0.05);
    assert!((3300..3650).contains(&n), "{n}");
    let mut v = serde_json::to_value(&spec).unwrap();
    v["orifice_diametre_mm"] = serde_json::json!(30.0);
    let dir = std::env::temp_dir().join(format!("subsoil_funnel_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.json");
    std::fs::write(&path, v.to_string()).unwrap();
    let e = FunnelSpec::load(&path).unwrap_err().to_string();
    assert!(e.contains("orifice_diametre_mm"), "{e}");
}
