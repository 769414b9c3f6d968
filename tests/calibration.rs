//! The calibration pipeline (`docs/calibration.md`) on analytic fake scenarios (no DEM): it
//! recovers known parameters, the run cache makes a repeat free and re-runs corrupt entries, bad
//! input is refused naming the file and field, and `subsoil table1` prints every Table 1 field.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use subsoil::calibration::cache::RunCache;
use subsoil::calibration::pipeline::{AngleOfRepose, CalibrationReport, calibrate};
use subsoil::calibration::report::write_report;
use subsoil::calibration::spec::{CalibrationSetup, CalibrationSpec};
use subsoil::response_surface::regression::Term;
use subsoil::soil::SoilModel;
use subsoil::{Error, Result};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn table1() -> SoilModel {
    SoilModel::load(&root().join("calibration/table1.json")).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("subsoil-calib-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A known quadratic in coded factors (on the ranges of [`BB_SPEC`]) plus seeded Gaussian noise.
struct Quadratic {
    evaluations: AtomicUsize,
    noise_deg: f64,
    fail_seed: Option<u64>,
}

/// Ranges of the three factors of [`BB_SPEC`], and the true model's coefficients in coded units.
const RANGES: [(&str, f64, f64); 3] = [
    ("soil_soil.static_friction", 0.3, 0.7),
    ("soil_soil.rolling_friction", 0.03, 0.15),
    ("soil_soil.surface_energy_j_m2", 1.5, 4.5),
];
const B0: f64 = 34.0;
const B: [f64; 3] = [4.0, 2.5, 1.5];
const B12: f64 = 0.8;
const B11: f64 = -1.0;
const B33: f64 = 0.6;

fn coded(model: &SoilModel, layer: usize) -> [f64; 3] {
    let mut u = [0.0; 3];
    for (i, (name, lo, hi)) in RANGES.iter().enumerate() {
        let v = model.parameter(layer, name.parse().unwrap());
        u[i] = (v - 0.5 * (lo + hi)) / (0.5 * (hi - lo));
    }
    u
}

fn true_angle(u: &[f64; 3]) -> f64 {
    B0 + B[0] * u[0]
        + B[1] * u[1]
        + B[2] * u[2]
        + B12 * u[0] * u[1]
        + B11 * u[0] * u[0]
        + B33 * u[2] * u[2]
}

impl Quadratic {
    fn new(noise_deg: f64) -> Self {
        Quadratic {
            evaluations: AtomicUsize::new(0),
            noise_deg,
            fail_seed: None,
        }
    }
}

impl AngleOfRepose for Quadratic {
    fn angle_deg(
        &self,
        model: &SoilModel,
        layer: usize,
        seed: u64,
        warn: &dyn Fn(String),
    ) -> Result<f64> {
        self.evaluations.fetch_add(1, Ordering::SeqCst);
        if Some(seed) == self.fail_seed.map(|s| s + 1) {
            // The run after the failing one warns, and still gives its angle.
            warn("2 particles fell off the plate".into());
        }
        if Some(seed) == self.fail_seed {
            return Err(Error::Input {
                file: "fake".into(),
                message: "the funnel clogged".into(),
            });
        }
        let u = coded(model, layer);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, self.noise_deg).unwrap().sample(&mut rng);
        Ok(true_angle(&u) + noise)
    }
    fn key(&self) -> String {
        format!("fake quadratic noise {}", self.noise_deg)
    }
}

const BB_SPEC: &str = r#"{
    "soil_model": "table1.json", "layer": "plough_layer",
    "measured": { "repeats_deg": [MEASURED, MEASURED] },
    "accept_unidentifiable": true,
    "factors": [
        { "name": "soil_soil.static_friction", "low": 0.3, "high": 0.7 },
        { "name": "soil_soil.rolling_friction", "low": 0.03, "high": 0.15 },
        { "name": "soil_soil.surface_energy_j_m2", "low": 1.5, "high": 4.5 }
    ],
    "design": { "type": "box_behnken", "center_points": 5 },
    "seeds_per_run": 2, "verification_seeds": 4, "seed": 11 PRIOR
}"#;

/// The true point the tests calibrate towards (coded), and its angle.
const TRUTH: [f64; 3] = [0.3, -0.4, 0.2];

fn bb_setup(prior: bool) -> CalibrationSetup {
    let measured = true_angle(&TRUTH);
    let prior_text = if prior {
        // The prior is the truth moved off the level set, so the solve must find its way back.
        let real: Vec<f64> = RANGES
            .iter()
            .zip([0.35, -0.45, 0.25])
            .map(|((_, lo, hi), u)| 0.5 * (lo + hi) + u * 0.5 * (hi - lo))
            .collect();
        format!(
            r#", "prior": {{ "soil_soil.static_friction": {}, "soil_soil.rolling_friction": {}, "soil_soil.surface_energy_j_m2": {} }}"#,
            real[0], real[1], real[2]
        )
    } else {
        String::new()
    };
    let text = BB_SPEC
        .replace("MEASURED", &format!("{measured}"))
        .replace("PRIOR", &prior_text);
    let spec = CalibrationSpec::from_json(&text, "bb.json").unwrap();
    CalibrationSetup::new(spec, table1(), "bb.json").unwrap()
}

fn run(setup: &CalibrationSetup, s: &Quadratic, cache: &RunCache) -> CalibrationReport {
    calibrate(setup, s, cache, |_| {}).unwrap()
}

#[test]
fn box_behnken_fit_recovers_the_true_quadratic_and_the_prior_point() {
    let scenario = Quadratic::new(0.1);
    let r = run(&bb_setup(true), &scenario, &RunCache::disabled());
    assert_eq!(r.observations.len(), 34); // 17 runs × 2 seeds
    let fit = &r.fit;
    let c = |t: Term| fit.coefficient(t).unwrap();
    assert!(
        (c(Term::Intercept) - B0).abs() < 0.15,
        "{}",
        c(Term::Intercept)
    );
    for (i, b) in B.iter().enumerate() {
        assert!(
            (c(Term::Linear(i)) - b).abs() < 0.1,
            "b{i} {}",
            c(Term::Linear(i))
        );
    }
    assert!((c(Term::Interaction(0, 1)) - B12).abs() < 0.15);
    assert!((c(Term::Square(0)) - B11).abs() < 0.2);
    assert!(
        r.anova.summary.r_squared > 0.99,
        "{}",
        r.anova.summary.r_squared
    );
    // Centre points with distinct seeds give pure error, so lack of fit is tested.
    let lof = r.anova.lack_of_fit.as_ref().expect("lack of fit");
    assert!(lof.p.unwrap() > 0.001, "lack of fit p {:?}", lof.p);
    // The solve lands on the measured angle, near the prior (= near the truth).
    let s = &r.solution;
    assert!(s.in_range && s.reference == "prior");
    assert!((s.predicted_deg - r.measured_angle_deg).abs() < 1e-6);
    let d: f64 = s
        .coded
        .iter()
        .zip(TRUTH)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d < 0.1, "solution {:?} vs truth {TRUTH:?}", s.coded);
    // Verification: 4 fresh seeds at the solution; the error is of the noise's size.
    assert_eq!(r.verification.angles_deg.len(), 4);
    assert!(
        r.verification.error_deg.abs() < 0.25,
        "{}",
        r.verification.error_deg
    );
    // The calibrated model carries the solution and says where it came from.
    let l = &r.calibrated.layers[0];
    assert!((l.soil_soil.static_friction - s.values["soil_soil.static_friction"]).abs() < 1e-12);
    assert!(l.provenance.as_deref().unwrap().contains("box_behnken"));
}

#[test]
fn one_factor_levels_design_recovers_table1_surface_energy() {
    // Angle = 24 + 3γ − 0.2γ² (+ noise): the levels design and the closed-form root must give
    // back the γ whose angle was "measured".
    struct Gamma;
    impl AngleOfRepose for Gamma {
        fn angle_deg(
            &self,
            m: &SoilModel,
            layer: usize,
            seed: u64,
            _warn: &dyn Fn(String),
        ) -> Result<f64> {
            let g = m.layers[layer].soil_soil.surface_energy_j_m2;
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            Ok(24.0 + 3.0 * g - 0.2 * g * g + Normal::new(0.0, 0.1).unwrap().sample(&mut rng))
        }
        fn key(&self) -> String {
            "gamma".into()
        }
    }
    let g0 = 4.52;
    let measured = 24.0 + 3.0 * g0 - 0.2 * g0 * g0;
    let text = format!(
        r#"{{ "soil_model": "table1.json", "layer": "plough_pan",
             "measured": {{ "repeats_deg": [{measured}, {measured}] }},
             "factors": [ {{ "name": "soil_soil.surface_energy_j_m2", "low": {}, "high": {} }} ],
             "design": {{ "type": "levels", "levels": 5 }}, "seeds_per_run": 3,
             "verification_seeds": 3, "particle_radius_mm": 8.0 }}"#,
        0.3 * g0,
        2.0 * g0
    );
    let setup = CalibrationSetup::new(
        CalibrationSpec::from_json(&text, "g.json").unwrap(),
        table1(),
        "g.json",
    )
    .unwrap();
    let r = calibrate(&setup, &Gamma, &RunCache::disabled(), |_| {}).unwrap();
    let got = r.solution.values["soil_soil.surface_energy_j_m2"];
    assert!((got - g0).abs() / g0 < 0.02, "recovered {got}, true {g0}");
    // One factor: the recovered value comes with a 95 % interval around it.
    let [lo, hi] = r.solution.interval_95.expect("a one-factor interval");
    assert!(
        lo < got && got < hi && hi - lo < 0.2 * g0,
        "[{lo}, {hi}] vs {got}"
    );
    // Its coverage over 60 independent replications of the design (other seeds) is near 95 %:
    // between 85 % and 100 % (a binomial(60, 0.95) falls below 51 with probability < 0.5 %).
    let covered = (0..60u64)
        .filter(|k| {
            let t = text.replace(
                "\"verification_seeds\": 3",
                &format!("\"verification_seeds\": 3, \"seed\": {}", 100 + 50 * k),
            );
            let setup = CalibrationSetup::new(
                CalibrationSpec::from_json(&t, "g.json").unwrap(),
                table1(),
                "g.json",
            )
            .unwrap();
            let r = calibrate(&setup, &Gamma, &RunCache::disabled(), |_| {}).unwrap();
            let [lo, hi] = r.solution.interval_95.unwrap();
            lo <= g0 && g0 <= hi
        })
        .count();
    assert!(
        covered >= 51,
        "the interval covered the truth in {covered} of 60 replications"
    );
    assert_eq!(r.observations.len(), 15);
    assert_eq!(r.particle_radius_mm, 8.0);
    assert_eq!(r.calibrated.layers[1].particle_radius_mm, 8.0);
    assert!(
        r.verification.error_deg.abs() < 0.3,
        "{}",
        r.verification.error_deg
    );
}

#[test]
fn cache_makes_a_repeat_free_and_reruns_a_corrupt_entry() {
    let dir = tmp("cache");
    let cache = RunCache::new(&dir);
    let setup = bb_setup(false);
    let first = Quadratic::new(0.1);
    let r1 = run(&setup, &first, &cache);
    let n = 34 + 4;
    assert_eq!(first.evaluations.load(Ordering::SeqCst), n);
    assert_eq!((r1.runs_evaluated, r1.runs_cached), (n, 0));

    let second = Quadratic::new(0.1);
    let r2 = run(&setup, &second, &cache);
    assert_eq!(second.evaluations.load(Ordering::SeqCst), 0);
    assert_eq!((r2.runs_evaluated, r2.runs_cached), (0, n));
    assert_eq!(r1.solution.coded, r2.solution.coded);

    // Corrupt one entry: exactly that run is repeated, with a warning, and the result is unchanged.
    let files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), n);
    std::fs::write(&files[0], "{\"version\": 1, \"angle_deg\": 1e999").unwrap();
    let third = Quadratic::new(0.1);
    let r3 = run(&setup, &third, &cache);
    assert_eq!(third.evaluations.load(Ordering::SeqCst), 1);
    assert!(
        r3.warnings.iter().any(|w| w.contains("corrupt")),
        "{:?}",
        r3.warnings
    );
    assert_eq!(r1.solution.coded, r3.solution.coded);
    // A different scenario key is a different run.
    let other = Quadratic::new(0.2);
    run(&setup, &other, &cache);
    assert_eq!(other.evaluations.load(Ordering::SeqCst), n);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_run_is_left_out_with_a_warning() {
    let mut s = Quadratic::new(0.1);
    s.fail_seed = Some(11 + 3); // run 1 (0-based) repeat 1
    let r = run(&bb_setup(false), &s, &RunCache::disabled());
    let failed: Vec<_> = r
        .observations
        .iter()
        .filter(|o| o.angle_deg.is_none())
        .collect();
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0].seed, 14);
    assert_eq!(r.fit.y.len(), 33);
    assert!(r.warnings.iter().any(|w| w.contains("clogged")));
    // A run's own warning reaches the report, with its seed and design point, and the run
    // still counts.
    let setup = bb_setup(false);
    let o15 = r.observations.iter().find(|o| o.seed == 15).unwrap();
    let point = format!("{} = {:.4}", setup.spec.factors[0].name, o15.real[0]);
    assert!(
        r.warnings
            .iter()
            .any(|w| w.starts_with("seed 15 at ") && w.contains(&point) && w.contains("fell off")),
        "{point}: {:?}",
        r.warnings
    );
}

#[test]
fn screening_and_steepest_ascent_bracket_a_target_outside_the_ranges() {
    let text = BB_SPEC
        .replace("MEASURED", "44.0") // above anything inside the ranges (max ≈ 42)
        .replace(
            r#"{ "type": "box_behnken", "center_points": 5 }"#,
            r#"{ "type": "steepest_ascent", "max_steps": 8, "coded_step": 0.5 }"#,
        )
        .replace("PRIOR", "");
    let spec = CalibrationSpec::from_json(&text, "sa.json").unwrap();
    let setup = CalibrationSetup::new(spec, table1(), "sa.json").unwrap();
    let r = run(&setup, &Quadratic::new(0.05), &RunCache::disabled());
    assert_eq!(r.model_kind, "linear");
    assert_eq!(r.observations.len(), 24); // 12 PB runs × 2 seeds
    let sa = r.steepest_ascent.as_ref().unwrap();
    assert_eq!(sa.direction, "ascent");
    assert!(sa.bracketed, "{:?}", sa.steps);
    let last = sa.steps.last().unwrap();
    let before = &sa.steps[sa.steps.len() - 2];
    assert!(last.mean_deg >= 44.0 && before.mean_deg < 44.0);
    // Static friction has the largest effect, so it moves by the full coded step.
    assert!(
        (sa.steps[1].coded[0] - 0.5).abs() < 1e-9,
        "{:?}",
        sa.steps[1].coded
    );
    let best = &sa.steps[sa.best_step];
    assert!((best.mean_deg - 44.0).abs() <= (last.mean_deg - before.mean_deg).abs());
    assert_eq!(r.solution.real, best.real);
}

#[test]
fn report_files_are_written_and_the_material_file_loads() {
    let r = run(
        &bb_setup(false),
        &Quadratic::new(0.1),
        &RunCache::disabled(),
    );
    let dir = tmp("report");
    let files = write_report(&r, &dir).unwrap();
    for name in [
        "design.csv",
        "anova.csv",
        "coefficients.csv",
        "anova.md",
        "surface.png",
        "predicted_vs_observed.png",
        "material.json",
        "report.json",
        "report.md",
    ] {
        let p = dir.join(name);
        assert!(files.contains(&p), "{name} not listed");
        assert!(std::fs::metadata(&p).unwrap().len() > 100, "{name} empty");
    }
    let design = std::fs::read_to_string(dir.join("design.csv")).unwrap();
    assert_eq!(design.lines().count(), 1 + 34);
    assert!(
        design
            .lines()
            .next()
            .unwrap()
            .contains("coded soil_soil.static_friction")
    );
    let m = SoilModel::load(&dir.join("material.json")).unwrap();
    assert!(m.layers[0].provenance.is_some());
    assert_eq!(m.layers.len(), 3);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("Verification") && md.contains("R²"));
    let _ = std::fs::remove_dir_all(&dir);
}

fn spec_error(text: &str) -> String {
    match CalibrationSpec::from_json(text, "bad.json") {
        Err(e) => e.to_string(),
        Ok(spec) => CalibrationSetup::new(spec, table1(), "bad.json")
            .unwrap_err()
            .to_string(),
    }
}

#[test]
fn bad_calibration_files_are_refused_naming_file_and_field() {
    let good = BB_SPEC.replace("MEASURED", "35.0").replace("PRIOR", "");
    let e = spec_error(&good.replace("plough_layer", "topsoil"));
    assert!(
        e.contains("bad.json") && e.contains("`layer`") && e.contains("plough_pan"),
        "{e}"
    );
    let e = spec_error(&good.replace("\"low\": 0.3, \"high\": 0.7", "\"low\": 0.7, \"high\": 0.7"));
    assert!(
        e.contains("bad.json") && e.contains("factors[0]") && e.contains("low"),
        "{e}"
    );
    for bad in ["0.0", "90.0", "95.5", "-3"] {
        let e = spec_error(&good.replace("[35.0, 35.0]", &format!("[{bad}, 35.0]")));
        assert!(
            e.contains("bad.json") && e.contains("measured.repeats_deg[0]"),
            "{bad}: {e}"
        );
    }
    let e = spec_error(&good.replace("\"repeats_deg\": [35.0, 35.0]", "\"angle_deg\": 90.0"));
    assert!(e.contains("measured.angle_deg"), "{e}");
    // A measurement without its repeats has no noise to carry into the interval.
    let e = spec_error(&good.replace("[35.0, 35.0]", "[35.0]"));
    assert!(
        e.contains("measured.repeats_deg") && e.contains("repeats"),
        "{e}"
    );
    // Three factors from one angle: refused, naming them, unless asked for.
    let e = spec_error(&good.replace("\"accept_unidentifiable\": true,", ""));
    assert!(
        e.contains("factors")
            && e.contains("soil_soil.static_friction")
            && e.contains("funnel_angle")
            && e.contains("accept_unidentifiable"),
        "{e}"
    );
    // A cohesion is not an angle: 120 kPa is a valid measurement, −1 kPa is not.
    let shear = good.replace(
        "\"layer\": \"plough_layer\",",
        "\"layer\": \"plough_layer\", \"response\": \"shear_cohesion_kpa\",",
    );
    assert!(
        CalibrationSpec::from_json(&shear.replace("[35.0, 35.0]", "[120.0, 110.0]"), "s.json")
            .is_ok()
    );
    let e = spec_error(&shear.replace("[35.0, 35.0]", "[-1.0, 2.0]"));
    assert!(
        e.contains("measured.repeats_deg[0]") && e.contains("kPa"),
        "{e}"
    );
    let e = spec_error(&good.replace("soil_soil.rolling_friction", "soil_soil.rolling"));
    assert!(
        e.contains("factors[1].name") && e.contains("soil_soil.rolling_friction"),
        "{e}"
    );
    let e = spec_error(&good.replace(
        "\"seed\": 11",
        "\"seed\": 11, \"fixed\": { \"poisson\": 0.3 }",
    ));
    assert!(
        e.contains("fixed") && e.contains("`poisson`") && e.contains("soil_steel.restitution"),
        "{e}"
    );
    let e = spec_error(&good.replace("\"seed\": 11", "\"seed\": 11, \"colour\": 3"));
    assert!(e.contains("bad.json") && e.contains("colour"), "{e}");
    let e = spec_error(&good.replace(
        r#"{ "type": "box_behnken", "center_points": 5 }"#,
        r#"{ "type": "levels" }"#,
    ));
    assert!(e.contains("design.type") && e.contains("exactly 1"), "{e}");
}

#[test]
fn measured_profile_example_loads_and_bad_profiles_are_refused() {
    use subsoil::calibration::layers::MeasuredProfile;
    let (p, model) = MeasuredProfile::load(&root().join("calibration/example_measured.json"))
        .unwrap()
        .expect("a profile file");
    assert_eq!(p.layers.len(), 3);
    for name in p.layers.keys() {
        let spec = p.layer_spec(&model, name, 1).unwrap();
        assert_eq!(spec.factors.len(), 1);
        assert_eq!(spec.measured.repeats_deg.len(), 5);
        let l = model.layer_index(name).unwrap();
        let g = model.parameter(l, p.factor);
        assert!((spec.factors[0].low - 0.5 * g).abs() < 1e-12);
        assert!((spec.factors[0].high - 1.6 * g).abs() < 1e-12);
    }
    // A single-layer calibration file is not a profile.
    assert!(
        MeasuredProfile::load(&root().join("calibration/plough_layer.json"))
            .unwrap()
            .is_none()
    );
    let text = std::fs::read_to_string(root().join("calibration/example_measured.json")).unwrap();
    let bad = |from: &str, to: &str| {
        let dir = tmp("profile");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("profile.json");
        std::fs::write(&path, text.replace(from, to)).unwrap();
        std::fs::copy(
            root().join("calibration/table1.json"),
            path.with_file_name("table1.json"),
        )
        .unwrap();
        MeasuredProfile::load(&path).unwrap_err().to_string()
    };
    let e = bad("[58.0, 61.5, 63.0, 60.0, 59.5]", "[58.0]");
    assert!(e.contains("repeats"), "{e}");
    let e = bad("[58.0, 61.5, 63.0, 60.0, 59.5]", "[58.0, 91.0]");
    assert!(e.contains("measured.repeats_deg[1]"), "{e}");
    let e = bad("\"plough_pan\": {", "\"topsoil\": {");
    assert!(e.contains("layers.topsoil"), "{e}");
    let e = bad("\"table1.json\"", "\"no_such_soil.json\"");
    assert!(e.contains("no_such_soil.json"), "{e}");
}

#[test]
fn shipped_calibration_files_load() {
    for layer in ["plough_layer", "plough_pan", "subsoil"] {
        let s = CalibrationSetup::load(&root().join(format!("calibration/{layer}.json"))).unwrap();
        assert_eq!(s.model.layers[s.layer].name, layer);
        assert!(
            s.spec.measured.placeholder,
            "{layer}: placeholder must be marked"
        );
        // Every factor's range brackets the Table 1 value.
        for f in &s.spec.factors {
            let v = s.model.parameter(s.layer, f.name);
            assert!(f.low < v && v < f.high, "{layer} {}: {v} outside", f.name);
        }
    }
}

#[test]
fn table1_printout_has_every_field() {
    let exe = env!("CARGO_BIN_EXE_subsoil");
    let out = Command::new(exe)
        .args(["table1", "--material"])
        .arg(root().join("calibration/table1.json"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for label in [
        "particle radius (mm)",
        "particle density",
        "Poisson's ratio of soil",
        "shear modulus of soil",
        "JKR surface energy, soil–soil",
        "number of particles in the bin",
        "restitution, soil–soil",
        "static friction, soil–soil",
        "rolling friction, soil–soil",
        "density of steel",
        "Poisson's ratio of steel",
        "shear modulus of steel",
        "restitution, soil–steel",
        "static friction, soil–steel",
        "rolling friction, soil–steel",
    ] {
        assert!(text.contains(label), "missing {label}");
    }
    for value in [
        "2.79", "4.52", "3.25", "405723", "138335", "418013", "2630", "0.33", "7850",
    ] {
        assert!(text.contains(value), "missing {value}");
    }
    let out = Command::new(exe)
        .args(["table1", "--json", "--material"])
        .arg(root().join("calibration/table1.json"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let layers = doc["layers"].as_array().unwrap();
    assert_eq!(layers.len(), 3);
    assert_eq!(layers[2]["soil_soil"]["rolling_friction"], 0.12);
    assert_eq!(layers[1]["soil_steel"]["static_friction"], 0.49);
    assert_eq!(layers[0]["steel"]["shear_modulus_pa"], 7.9e10);
    for l in layers {
        for f in [
            "particle_radius_mm",
            "particle_density_kg_m3",
            "poisson_ratio",
            "shear_modulus_pa",
            "particles_in_bin",
            "bulk_density_kg_m3",
        ] {
            assert!(l[f].is_number(), "{f} missing in {l}");
        }
        for f in [
            "restitution",
            "static_friction",
            "rolling_friction",
            "surface_energy_j_m2",
        ] {
            assert!(l["soil_soil"][f].is_number() && l["soil_steel"][f].is_number());
        }
        for f in ["density_kg_m3", "poisson_ratio", "shear_modulus_pa"] {
            assert!(l["steel"][f].is_number());
        }
    }
}

/// A measured profile whose virtual test cannot be read: every layer fails, each row says
/// why, and the material file is still written with every layer marked "NOT calibrated".
#[test]
fn a_profile_whose_layers_fail_still_writes_a_marked_material_file() {
    use subsoil::calibration::layers::MeasuredProfile;
    use subsoil::calibration::study::{
        CalibrationEvent, ProfileRow, VirtualTests, calibrate_profile,
    };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("subsoil-profile-fail-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut profile: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("calibration/example_measured.json")).unwrap(),
    )
    .unwrap();
    profile["soil_model"] = root
        .join("calibration/table1.json")
        .display()
        .to_string()
        .into();
    profile["response"] = "cylinder_angle".into();
    let path = dir.join("profile.json");
    std::fs::write(&path, profile.to_string()).unwrap();
    let (profile, model) = MeasuredProfile::load(&path).unwrap().unwrap();
    let tests = VirtualTests {
        funnel: root.join("calibration/funnel.json"),
        cylinder: dir.join("no-such-cylinder.json"),
        shear_box: root.join("calibration/shear_box.json"),
        require_settled: true,
    };
    let mut failed = Vec::new();
    let outcome = calibrate_profile(
        &path,
        &profile,
        &model,
        &tests,
        &RunCache::disabled(),
        &dir.join("out"),
        |e: CalibrationEvent<'_>| {
            if let CalibrationEvent::LayerFailed(layer, _) = e {
                failed.push(layer.to_string());
            }
        },
    )
    .unwrap();
    assert_eq!(failed, ["plough_layer", "plough_pan", "subsoil"]);
    for row in &outcome.layers {
        match row {
            ProfileRow::Failed { error, .. } => {
                assert!(error.contains("no-such-cylinder.json"), "{error}")
            }
            ProfileRow::Calibrated { .. } => panic!("{row:?}"),
        }
    }
    let written = subsoil::soil::SoilModel::load(&outcome.soil).unwrap();
    for l in &written.layers {
        let p = l.provenance.as_deref().unwrap_or("");
        assert!(p.starts_with("NOT calibrated"), "{}: {p}", l.name);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
