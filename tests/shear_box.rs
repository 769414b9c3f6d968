//! The virtual direct-shear box (`docs/shear_box.md`) at coarse scale: no cohesion without surface
//! energy, cohesion that rises with it, a friction angle that rises with static friction, clear
//! errors for bad settings, and the c–φ fit itself.
//!
//! Coarse setup (the shipped file with a smaller box): 10 mm particles in a 12 × 12 × 5 diameter
//! box (about 690 particles), sheared 1.2 diameters at 100 mm/s under 1, 5.5 and 10 kPa. One
//! c–φ test takes about 15 s in release mode on one core.

use std::path::Path;
use std::sync::OnceLock;
use subsoil::scenario::shear_box::{ShearBoxSpec, ShearResult, mohr_coulomb_fit, shear_test};
use subsoil::soil::SoilModel;

const RADIUS: f64 = 0.010;
const SEED: u64 = 3;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn table1() -> SoilModel {
    SoilModel::load(&root().join("calibration/table1.json")).unwrap()
}

fn file_spec() -> ShearBoxSpec {
    ShearBoxSpec::load(&root().join("calibration/shear_box.json")).unwrap()
}

fn coarse_spec() -> ShearBoxSpec {
    let mut s = file_spec();
    // 12 d, not less: in an 8 d box the frame's edges dominate and φ came out 42° for both
    // μ = 0.2 and 0.7 (12 d: 29° and 40°).
    s.plan_diameters = 12.0;
    s.height_diameters = 5.0;
    s.max_shear_displacement_diameters = 1.2;
    s.shear_speed_mm_s = 100.0;
    s.record_interval_diameters = 0.04;
    s.normal_stresses_kpa = vec![1.0, 5.5, 10.0];
    s
}

fn with_all_layers(mut m: SoilModel, name: &str, v: f64) -> SoilModel {
    for k in 0..m.layers.len() {
        m.set_parameter(k, name.parse().unwrap(), v);
    }
    m
}

fn run(model: &SoilModel) -> ShearResult {
    let r = shear_test(model, 0, &coarse_spec(), Some(RADIUS), SEED, |_| {}).unwrap();
    eprintln!(
        "c = {:.2} ± {:.2} kPa {:?}, φ = {:.1} ± {:.1}°, R² = {:.3}; peaks {:?}; {:?}",
        r.cohesion_kpa,
        r.cohesion_se_kpa,
        r.cohesion_ci95_kpa,
        r.friction_angle_deg,
        r.friction_angle_se_deg,
        r.r_squared,
        r.tests
            .iter()
            .map(|t| (t.peak_normal_stress_kpa, t.peak_shear_stress_kpa))
            .collect::<Vec<_>>(),
        r.warnings
    );
    assert!(r.cohesion_kpa.is_finite() && r.friction_angle_deg.is_finite());
    assert_eq!(r.tests.len(), 3);
    r
}

/// The γ = 0 run, shared by two tests.
fn cohesionless() -> &'static ShearResult {
    static R: OnceLock<ShearResult> = OnceLock::new();
    R.get_or_init(|| {
        run(&with_all_layers(
            table1(),
            "soil_soil.surface_energy_j_m2",
            0.0,
        ))
    })
}

#[test]
fn without_surface_energy_there_is_no_cohesion() {
    let r = cohesionless();
    // Tolerance: |c| ≤ 10 % of the largest peak shear stress, not the 95 % interval. A
    // cohesionless packing has an apparent cohesion from dilatancy at low stress (its envelope
    // curves, and a straight line through 2–11 kPa meets the axis a little above 0: measured
    // 0.18 kPa with an SE of 0.01, which the interval calls significant). A biased stress (the
    // upper half's weight, ~0.7 kPa here, or the lid load miscounted) moves c by about 1 kPa,
    // and a cohesive run of this box gives 1.6 kPa (γ = 20 J/m²): both fail this bound.
    let tau_max = r
        .tests
        .iter()
        .map(|t| t.peak_shear_stress_kpa)
        .fold(0.0, f64::max);
    assert!(
        r.cohesion_kpa.abs() <= 0.1 * tau_max,
        "c = {} kPa (95 % interval {:?}) against τ_max = {tau_max} kPa",
        r.cohesion_kpa,
        r.cohesion_ci95_kpa
    );
    // A plausible granular friction angle and a line that fits.
    assert!(
        (20.0..60.0).contains(&r.friction_angle_deg) && r.r_squared > 0.9,
        "φ = {}°, R² = {}",
        r.friction_angle_deg,
        r.r_squared
    );
    assert_eq!(r.escaped, 0);
}

#[test]
fn cohesion_rises_with_surface_energy() {
    let low = cohesionless();
    let high = run(&with_all_layers(
        table1(),
        "soil_soil.surface_energy_j_m2",
        20.0,
    ));
    let se = (low.cohesion_se_kpa.powi(2) + high.cohesion_se_kpa.powi(2)).sqrt();
    assert!(
        high.cohesion_kpa - low.cohesion_kpa > se,
        "c(γ=20) = {} kPa, c(γ=0) = {} kPa, combined SE {se}",
        high.cohesion_kpa,
        low.cohesion_kpa
    );
}

#[test]
fn friction_angle_rises_with_static_friction() {
    let low = run(&with_all_layers(table1(), "soil_soil.static_friction", 0.2));
    let high = run(&with_all_layers(table1(), "soil_soil.static_friction", 0.7));
    let se = (low.friction_angle_se_deg.powi(2) + high.friction_angle_se_deg.powi(2)).sqrt();
    assert!(
        high.friction_angle_deg - low.friction_angle_deg > se,
        "φ(μ=0.7) = {}°, φ(μ=0.2) = {}°, combined SE {se}",
        high.friction_angle_deg,
        low.friction_angle_deg
    );
}

#[test]
fn bad_normal_stresses_are_refused_naming_the_field() {
    let cases: [(&[f64], &str); 4] = [
        (&[1.0, -4.0, 7.0], "positive"),
        (&[], "empty"),
        (&[5.0], "at least two"),
        (&[5.0, 5.0, 5.0], "at least two"),
    ];
    for (stresses, what) in cases {
        let mut s = file_spec();
        s.normal_stresses_kpa = stresses.to_vec();
        let e = s.validate("box.json").unwrap_err().to_string();
        assert!(
            e.contains("box.json") && e.contains("normal_stresses_kpa") && e.contains(what),
            "{stresses:?}: {e}"
        );
        // The library entry point refuses it too, before any simulation.
        let e = shear_test(&table1(), 0, &s, Some(RADIUS), SEED, |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("normal_stresses_kpa"), "{e}");
    }
    // Unknown fields are refused when the file is read.
    let dir = std::env::temp_dir().join(format!("subsoil-shear-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("box.json");
    let mut v: serde_json::Value = serde_json::to_value(file_spec()).unwrap();
    v["normal_stress_kpa"] = serde_json::json!([1.0, 2.0]);
    std::fs::write(&path, v.to_string()).unwrap();
    let e = ShearBoxSpec::load(&path).unwrap_err().to_string();
    assert!(e.contains("normal_stress_kpa"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_fit_recovers_an_exact_line() {
    let (c, phi) = (2.5, 30.0f64);
    let sigma = [1.0, 4.0, 7.0, 10.0];
    let tau: Vec<f64> = sigma
        .iter()
        .map(|s| c + s * phi.to_radians().tan())
        .collect();
    let f = mohr_coulomb_fit(&sigma, &tau).unwrap();
    assert!((f.cohesion_kpa - c).abs() < 1e-12, "{f:?}");
    assert!((f.friction_angle_deg - phi).abs() < 1e-10, "{f:?}");
    assert!(f.cohesion_se_kpa < 1e-12 && f.friction_angle_se_deg < 1e-10);
    assert!((f.r_squared - 1.0).abs() < 1e-12);
    let (lo, hi) = f.cohesion_ci95_kpa;
    assert!((lo - c).abs() < 1e-10 && (hi - c).abs() < 1e-10);
    // Two points: the line is exact, the errors undefined.
    let two = mohr_coulomb_fit(&sigma[..2], &tau[..2]).unwrap();
    assert!((two.cohesion_kpa - c).abs() < 1e-12 && two.cohesion_se_kpa.is_nan());
    // One normal stress cannot give a line.
    assert!(mohr_coulomb_fit(&[3.0, 3.0], &[1.0, 2.0]).is_err());
}

#[test]
fn the_rolling_model_is_a_setting_left_out_of_files_and_keys_at_its_default() {
    use subsoil::dem::contact::rolling::RollingModel;
    let plain = file_spec();
    assert_eq!(plain.rolling_model, RollingModel::OwnSpin);
    let text = serde_json::to_string(&plain).unwrap();
    assert!(!text.contains("rolling_model"), "{text}");
    let dry: ShearBoxSpec =
        serde_json::from_str(&text.replacen('{', r#"{"rolling_model": "own_spin_implicit", "#, 1))
            .unwrap();
    assert_eq!(dry.rolling_model, RollingModel::OwnSpinImplicit);
    assert!(
        serde_json::to_string(&dry)
            .unwrap()
            .contains("own_spin_implicit")
    );
}
