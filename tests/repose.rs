//! The virtual heap tests (`docs/repose.md`) at coarse scale: a metered pour gives a cone whose
//! angle rises with surface energy, static friction and rolling friction; the lifted cylinder gives
//! a heap; bad input is a clear error.
//!
//! Small setup: Table 1's 4 mm particles, 900 of them, the funnel of `calibration/funnel.json` with
//! its orifice 15 d above the plate (a small heap needs a short fall to build), silhouette bins of
//! half a diameter (more points on a small steep flank), a feed of 1000 particles/s. One run takes
//! about 8 s in release mode on 2 cores. (Coarser particles are less cohesive relative to their
//! weight: at 8 mm, 500 Table 1 particles spread instead of building a cone.)
//!
//! The sensitivity tests compare two levels, one seed each (the effects are 6–20°, one seed's noise
//! 3–5°; measured with seeds 3 and 4 while writing them), on both angles a run reports: the
//! silhouette angle (where both levels form flanks) and atan(H / R_foot). Static friction moves a
//! small cohesive heap's flank by less than the flank fit's noise, so its test lowers the surface
//! energy (friction then matters more) and compares atan(H / R_foot), which averages over the whole
//! heap.

use std::path::Path;
use std::sync::OnceLock;
use subsoil::scenario::repose::{FillMode, HeapTest, HeapTestResult, HeapTestSpec, Outcome};
use subsoil::soil::SoilModel;

const RADIUS: f64 = 0.004;
const SEED: u64 = 3;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn table1() -> SoilModel {
    SoilModel::load(&root().join("calibration/table1.json")).unwrap()
}

fn small(file: &str) -> HeapTestSpec {
    let mut s = HeapTestSpec::load(&root().join("calibration").join(file)).unwrap();
    s.particles = Some(900);
    s.time_limit_s = 4.0;
    if let Some(f) = s.funnel.as_mut() {
        f.orifice_height_diameters = 15.0;
    }
    s.repose.bin_width_diameters = 0.5;
    s.save_plot = false;
    s.save_vtk = false;
    s
}

fn run_with(model: &SoilModel, spec: &HeapTestSpec, seed: u64) -> HeapTestResult {
    let test = HeapTest {
        model: model.clone(),
        layer: 0,
        spec: spec.clone(),
        radius_m: Some(RADIUS),
        seed,
    };
    // One thread per heap: 900 particles keep two threads half idle, and the harness runs two
    // tests at once. Results do not depend on the thread count.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let r = one.install(|| test.run(|_| {})).unwrap();
    eprintln!(
        "{} seed {seed}: {} {:.1}° (atan H/R {:.1}°), H {:.1} d, {} in heap, {:.2} s sim, {:.1} s wall",
        r.test.as_str(),
        r.outcome,
        r.angle_deg,
        r.atan_height_over_foot_deg,
        r.heap_height_diameters,
        r.particles_in_heap,
        r.sim_time_s,
        r.wall_s
    );
    r
}

/// (Silhouette angle, atan(H / R_foot)) of one seed with the plough layer's parameters
/// `changes` set; `cone` asks every run to be a cone.
fn angles_at(changes: &[(&str, f64)], cone: bool) -> (f64, f64) {
    let mut m = table1();
    for (field, value) in changes {
        m.set_parameter(0, field.parse().unwrap(), *value);
    }
    let spec = small("funnel.json");
    let runs: Vec<(f64, f64)> = (SEED..SEED + 1)
        .map(|seed| {
            let r = run_with(&m, &spec, seed);
            assert!(r.settled, "{changes:?}: {:?}", r.warnings);
            if cone {
                assert_eq!(r.outcome, Outcome::Cone, "{changes:?}: {:?}", r.warnings);
            }
            (r.angle_deg, r.atan_height_over_foot_deg)
        })
        .collect();
    eprintln!("{changes:?}: {runs:?}");
    let mean = |f: fn(&(f64, f64)) -> f64| runs.iter().map(f).sum::<f64>() / runs.len() as f64;
    (mean(|r| r.0), mean(|r| r.1))
}

/// The plough layer at Table 1 values, run once and shared: it is the metered-pour test's heap
/// and the high level of the surface-energy test (γ 2.79 J/m²).
fn table1_heap() -> &'static HeapTestResult {
    static HEAP: OnceLock<HeapTestResult> = OnceLock::new();
    HEAP.get_or_init(|| run_with(&table1(), &small("funnel.json"), SEED))
}

#[test]
fn metered_pour_of_table1_soil_builds_a_cone_and_accounts_for_every_particle() {
    let r = table1_heap();
    assert!(r.settled, "{:?}", r.warnings);
    assert_eq!(r.outcome, Outcome::Cone, "{:?}", r.warnings);
    assert_eq!(r.feed.fed, 900);
    assert_eq!(r.particles_in_funnel, 0);
    assert!(r.fell_off_plate <= 5, "{}", r.fell_off_plate);
    assert_eq!(
        r.particles_in_heap + r.particles_in_funnel + r.fell_off_plate,
        900
    );
    let rep = r.repose.as_ref().unwrap();
    assert!(rep.flanks.len() >= 4 && rep.flanks.len() + rep.skipped_flanks.len() == 8);
    assert!(r.angle_deg > 20.0 && r.angle_deg < 80.0, "{}", r.angle_deg);
    // The fit band is 20–80 % of the height: every fitted flank's points lie inside the heap.
    assert!(rep.flanks.iter().all(|f| f.fit_to_m <= f.radius_m + 1e-12));
    // Feeding 900 at 1000/s ends near 0.9 s.
    assert!((r.feed.end_s - 0.9).abs() < 0.02, "{}", r.feed.end_s);
    let json = serde_json::to_value(r).unwrap();
    assert_eq!(json["outcome"], "cone");
}

#[test]
fn table1_soil_filled_at_once_arches_over_the_orifice() {
    // The funnel test before the metered pour: the same 900 particles placed in the funnel at
    // t = 0 and released. Table 1's cohesive soil arches over the 6 d orifice after a few dozen
    // grains (as in LAMMPS from the same start: docs/lammps.md), where the metered pour above
    // passes all 900.
    let mut s = small("funnel.json");
    s.fill = FillMode::AtOnce;
    let r = run_with(&table1(), &s, SEED);
    assert_eq!(r.outcome, Outcome::Clogged, "{:?}", r.warnings);
    assert!(r.settled, "{:?}", r.warnings);
    assert_eq!(r.feed.fed, 900);
    assert_eq!(r.initial.len(), 900);
    assert!(r.particles_in_funnel > 700, "{}", r.particles_in_funnel);
    assert_eq!(
        r.particles_in_heap + r.particles_in_funnel + r.fell_off_plate,
        900
    );
    // Nothing is fed: no feed warning.
    assert!(
        !r.warnings
            .iter()
            .any(|w| w.contains("FEED") || w.contains("fell behind"))
    );
    // The default fill stays out of files (and so out of the run cache's keys).
    let json = serde_json::to_value(small("funnel.json")).unwrap();
    assert!(json.get("fill").is_none());
    assert_eq!(serde_json::to_value(&s).unwrap()["fill"], "at_once");
}

#[test]
fn angle_rises_with_surface_energy() {
    let g = "soil_soil.surface_energy_j_m2";
    let (lo, lo_atan) = angles_at(&[(g, 0.5)], true);
    let heap = table1_heap();
    assert_eq!(heap.outcome, Outcome::Cone, "{:?}", heap.warnings);
    let (hi, hi_atan) = (heap.angle_deg, heap.atan_height_over_foot_deg);
    assert!(hi > lo + 3.0, "γ 0.5 → {lo:.1}°, γ 2.79 → {hi:.1}°");
    assert!(
        hi_atan > lo_atan + 5.0,
        "atan H/R: {lo_atan:.1}° → {hi_atan:.1}°"
    );
}

#[test]
fn angle_rises_with_rolling_friction() {
    let mr = "soil_soil.rolling_friction";
    let (lo, lo_atan) = angles_at(&[(mr, 0.02)], true);
    let (hi, hi_atan) = angles_at(&[(mr, 0.12)], true);
    assert!(hi > lo + 3.0, "μr 0.02 → {lo:.1}°, μr 0.12 → {hi:.1}°");
    assert!(
        hi_atan > lo_atan + 5.0,
        "atan H/R: {lo_atan:.1}° → {hi_atan:.1}°"
    );
}

#[test]
fn angle_rises_with_static_friction() {
    let (g, mu) = ("soil_soil.surface_energy_j_m2", "soil_soil.static_friction");
    let (_, lo) = angles_at(&[(g, 0.5), (mu, 0.1)], false);
    let (_, hi) = angles_at(&[(g, 0.5), (mu, 0.9)], false);
    assert!(
        hi > lo + 3.0,
        "atan H/R: μ 0.1 → {lo:.1}°, μ 0.9 → {hi:.1}°"
    );
}

#[test]
fn lifted_cylinder_leaves_a_heap_on_the_plate() {
    let mut spec = small("cylinder.json");
    spec.particles = None;
    if let Some(c) = spec.cylinder.as_mut() {
        c.inner_diameters = 8.0;
        c.fill_height_diameters = 8.0;
    }
    let r = run_with(&table1(), &spec, SEED);
    assert!(r.settled, "{:?}", r.warnings);
    assert_eq!(r.particles_in_funnel, 0, "the tube was lifted clear");
    assert!(
        matches!(r.outcome, Outcome::Cone | Outcome::Mesa),
        "{:?}",
        r.outcome
    );
    // The column slumps: the heap is wider than the tube.
    assert!(r.foot_radius_diameters > 4.0, "{}", r.foot_radius_diameters);
}

#[test]
fn unknown_layer_is_refused_with_the_known_names() {
    let e = table1().layer_index("topsoil").unwrap_err().to_string();
    assert!(e.contains("topsoil") && e.contains("plough_pan"), "{e}");
    let e = HeapTest {
        model: table1(),
        layer: 5,
        spec: small("funnel.json"),
        radius_m: None,
        seed: SEED,
    }
    .run(|_| {})
    .unwrap_err()
    .to_string();
    assert!(e.contains("layer index 5"), "{e}");
}

#[test]
fn bad_settings_are_refused_naming_the_field() {
    let check = |spec: HeapTestSpec, field: &str| {
        let e = spec.validate("test").unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    };
    let mut s = small("funnel.json");
    s.funnel.as_mut().unwrap().orifice_diameters = 2.5;
    check(s, "orifice_diameters");
    let mut s = small("funnel.json");
    s.feed.rate_per_s = 0.0;
    check(s, "feed.rate_per_s");
    let mut s = small("funnel.json");
    s.funnel = None;
    check(s, "funnel");
    let mut s = small("cylinder.json");
    s.cylinder.as_mut().unwrap().lift_speed_mm_s = -1.0;
    check(s, "lift_speed_mm_s");
    let mut s = small("funnel.json");
    s.plate_diameters = 10.0;
    check(s, "plate_diameters");
    let mut s = small("cylinder.json");
    s.fill = FillMode::AtOnce;
    check(s, "fill");
    let e = HeapTest {
        model: table1(),
        layer: 0,
        spec: small("funnel.json"),
        radius_m: Some(-0.004),
        seed: SEED,
    }
    .run(|_| {})
    .unwrap_err()
    .to_string();
    assert!(e.contains("radius_mm"), "{e}");
}

#[test]
fn a_feed_the_orifice_cannot_pass_is_reported_and_still_classified() {
    let mut s = small("funnel.json");
    s.funnel.as_mut().unwrap().orifice_diameters = 3.0;
    s.feed.rate_per_s = 20_000.0;
    s.time_limit_s = 1.5;
    let r = run_with(&table1(), &s, SEED);
    assert!(
        r.warnings.iter().any(|w| w.contains("FEED UNFINISHED")
            || w.contains("fell behind")
            || w.contains("CLOGGED")
            || w.contains("NOT SETTLED")),
        "{:?}",
        r.warnings
    );
    assert!(r.particles_in_funnel > 0);
}

#[test]
fn settings_files_parse_and_reject_unknown_fields() {
    for f in ["funnel.json", "cylinder.json"] {
        HeapTestSpec::load(&root().join("calibration").join(f)).unwrap();
    }
    let dir = std::env::temp_dir().join(format!("subsoil_repose_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("calibration/funnel.json"))
        .unwrap()
        .replace("\"plate_diameters\"", "\"plate_diametres\"");
    let path = dir.join("bad.json");
    std::fs::write(&path, text).unwrap();
    let e = HeapTestSpec::load(&path).unwrap_err().to_string();
    assert!(e.contains("plate_diametres"), "{e}");
    let e = HeapTestSpec::load(&dir.join("missing.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.json"), "{e}");
}
