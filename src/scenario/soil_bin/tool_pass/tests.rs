//! Unit tests of the pass's records and statistics.

use super::*;

/// A result with the given draft and standard error, plausible elsewhere (for tests that
/// need results without running a pass).
pub(crate) fn example(design: &str, speed_kmh: f64, draft_n: f64, se_n: f64) -> TillResult {
    TillResult {
        design: design.into(),
        speed_kmh,
        draft_n,
        draft_sd_n: 10.0 * se_n,
        draft_se_n: Some(se_n),
        draft_se_df: Some(9.0),
        draft_se_conservative: Some(false),
        vertical_n: -0.2 * draft_n,
        vertical_se_n: Some(0.5 * se_n),
        side_n: 0.0,
        window_s: [0.3, 0.9],
        d: 0.55,
        q: 0.1,
        w: 0.35,
        at_mm2: 160_000.0,
        ad_mm2: 90_000.0,
        ae_mm2: 16_000.0,
        ap_mm2: 50_000.0,
        apd_mm2: 17_000.0,
        preset: "quick".into(),
        seed: 1,
        particles: 23_146,
        steps: 20_000,
        sim_time_s: 1.0,
        wall_s: 30.0,
        inputs: PassKey("0123456789abcdef".into()),
        parts: None,
        // Steady over 600 mm of the window (reports mark only the passes that are not).
        steadiness: Some(Steadiness {
            steady: true,
            from_travel_mm: 200.0,
            to_travel_mm: 800.0,
            mean_n: draft_n,
            se_n,
            slope_n_per_100mm: 0.0,
            slope_half_width_n_per_100mm: 0.01 * draft_n,
            limit_n_per_100mm: 0.02 * draft_n,
            records: 60,
            first_record: 0,
            end_record: 60,
        }),
        ended_by: Some(PassEnd::TravelLimit),
    }
}

/// Records every 0.01 s over 1 s: draft `1000 + AR(1) noise`, vertical −200 N ± noise.
pub(crate) fn records(seed: u64) -> Vec<ForceSample> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let e = Normal::new(0.0, 40.0).unwrap();
    let mut v = 0.0;
    (1..=100)
        .map(|i| {
            v = 0.7 * v + e.sample(&mut rng);
            ForceSample {
                t_s: i as f64 * 0.01,
                force_n: [-(1000.0 + v), 3.0, -200.0 + 0.3 * v],
                torque_nm: [0.0, 50.0, 0.0],
                tool_x_m: i as f64 * 0.01,
                part_force_n: None,
            }
        })
        .collect()
}

/// A pass at 1 m/s immersed from 0.1 s to 0.9 s: draft records every 10 mm of travel.
fn pass_records(draft: impl Fn(f64) -> f64) -> (Kinematics, Vec<ForceSample>) {
    let k = Kinematics {
        speed: 1.0,
        start_shift: Vec3::zeros(),
        length_x: 0.05,
        half_width: 0.05,
        times: PassTimes {
            immersed_s: 0.1,
            end_s: 0.9,
            start_tip_x_m: -0.05,
        },
    };
    let samples = records(9)
        .into_iter()
        .take(90)
        .map(|mut r| {
            let travel = k.times.travel(&r);
            r.force_n[0] = -(draft(travel) + 0.1 * (r.force_n[0] + 1000.0));
            r
        })
        .collect();
    (k, samples)
}

#[test]
fn a_pass_run_until_steady_stops_only_when_steady_with_a_small_enough_error() {
    let rule = SteadyRule::default();
    let (k, flat) = pass_records(|_| 2000.0);
    // Flat at 2000 N with noise of a few newtons: steady, its SE well under 2 %.
    assert!(steady_enough(&k, &rule, 0.02, &flat).unwrap());
    // The same records asked for an SE of 0.001 % of the mean: go on.
    assert!(!steady_enough(&k, &rule, 1e-5, &flat).unwrap());
    // Under 300 mm of immersed travel: never steady yet.
    assert!(!steady_enough(&k, &rule, 0.02, &flat[..30]).unwrap());
    // Rising 5 % per 100 mm: go on.
    let (k, rising) = pass_records(|x| 2000.0 + 1000.0 * x);
    assert!(!steady_enough(&k, &rule, 0.02, &rising).unwrap());
    // The draft's window of a steady pass is the rule's steady window.
    let stats = draft_statistics(&k.times, &flat).unwrap();
    assert!(stats.steadiness.steady);
    let first = flat.partition_point(|s| s.t_s < k.times.immersed_s);
    assert_eq!(
        stats.window.first_index,
        first + stats.steadiness.first_record
    );
    assert!((stats.window.mean_n - stats.steadiness.mean_n).abs() < 1e-9);
}

#[test]
fn records_of_a_pass_checkpoint_written_before_format_7_read_back() {
    // Formats 5 and 6 stored each record with the awake fraction of sleeping particles.
    #[derive(Serialize)]
    struct Old {
        t_s: f64,
        force_n: [f64; 3],
        torque_nm: [f64; 3],
        tool_x_m: f64,
        awake_fraction: f64,
        part_force_n: Option<[[f64; 3]; 3]>,
    }
    let new = records(3);
    let old: Vec<Old> = new
        .iter()
        .map(|r| Old {
            t_s: r.t_s,
            force_n: r.force_n,
            torque_nm: r.torque_nm,
            tool_x_m: r.tool_x_m,
            awake_fraction: 1.0,
            part_force_n: Some([[1.0, 2.0, 3.0]; 3]),
        })
        .collect();
    let dir = std::env::temp_dir().join(format!("subsoil-records-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (v6, v7) = (dir.join("v6.state"), dir.join("v7.state"));
    checkpoint::save_state_as(&old, &v6, 6).unwrap();
    checkpoint::save_state(&new, &v7).unwrap();
    let back6: Vec<ForceSample> = checkpoint::load_state(&v6).unwrap();
    let back7: Vec<ForceSample> = checkpoint::load_state(&v7).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    for ((a, b), c) in new.iter().zip(&back6).zip(&back7) {
        assert_eq!(
            (a.t_s, a.force_n, a.tool_x_m),
            (b.t_s, b.force_n, b.tool_x_m)
        );
        assert_eq!(b.part_force_n, Some([[1.0, 2.0, 3.0]; 3]));
        assert_eq!(
            (a.t_s, a.force_n, a.part_force_n),
            (c.t_s, c.force_n, c.part_force_n)
        );
    }
    // JSON by name, a field of the older records ignored.
    let json = r#"{"t_s": 0.1, "force_n": [1, 2, 3], "torque_nm": [0, 0, 0], "tool_x_m": 0.2, "awake_fraction": 1.0}"#;
    let r: ForceSample = serde_json::from_str(json).unwrap();
    assert_eq!((r.t_s, r.tool_x_m, r.part_force_n), (0.1, 0.2, None));
}

#[test]
fn a_pass_stops_until_steady_only_where_its_report_will_call_it_steady() {
    // The 1200 x 1200 mm half bin's CSS pass at 5 km/h (its records kept in tests/data): a window
    // ending at its last record passed the rule at 0.469 s and stopped it, while the report's
    // windows, which end on the travel grid, did not (ratio 1.03). The stop now asks both.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let spec = crate::scenario::soil_bin::spec::BinSpec::load(
        &root.join("calibration/soil_bin_convergence.json"),
        "standard-L1200-W1200-symmetry",
    )
    .unwrap();
    let design = crate::design::load_design(&root.join("designs/css.json")).unwrap();
    let (lo, hi) = crate::design::build_mesh(&design).unwrap().bounding_box();
    let samples = crate::scenario::soil_bin::outputs::read_forces_csv(
        &root.join("tests/data/w1200-symmetry-stopped-early.forces.csv"),
    )
    .unwrap();
    let times = PassTimes {
        start_tip_x_m: samples[0].tool_x_m - 5.0 / 3.6 * samples[0].t_s,
        ..PassTimes::of(&spec.bed.preset, hi.x - lo.x, 5.0)
    };
    let k = Kinematics {
        speed: 5.0 / 3.6,
        start_shift: Vec3::zeros(),
        length_x: hi.x - lo.x,
        half_width: 0.5 * (hi.y - lo.y),
        times,
    };
    let rule = SteadyRule::default();
    let (mut ending_only, mut stops) = (0, 0);
    for n in 4..=samples.len() {
        let records = &samples[..n];
        let (travel, draft) = kinematic_records(&k.times, records);
        if travel.len() < 4 || travel[travel.len() - 1] - travel[0] < rule.min_span_m {
            continue;
        }
        let s = rule.assess_ending_at_last(&travel, &draft).unwrap();
        ending_only += usize::from(s.steady && s.se_n <= 0.02 * s.mean_n.abs());
        if steady_enough(&k, &rule, 0.02, records).unwrap() {
            stops += 1;
            let report = draft_statistics(&k.times, records).unwrap();
            assert!(
                report.steadiness.steady,
                "stopped at record {n}, reported not steady"
            );
        }
    }
    // The old stop fired on these records; the report never calls them steady, nor may the stop.
    assert!(ending_only > 0);
    assert!(
        !draft_statistics(&k.times, &samples)
            .unwrap()
            .steadiness
            .steady
    );
    assert_eq!(stops, 0);
}

#[test]
fn a_pass_surface_energy_reaches_every_soil_steel_pair_and_nothing_else() {
    use crate::soil::SoilModel;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let model = SoilModel::load(&root.join("calibration/table1.json")).unwrap();
    let bed = model.material_set().unwrap();
    let steel = model.steel_index();
    let set = with_steel_surface_energy(&bed, steel, 2.5).unwrap();
    for i in 0..set.len() {
        for j in 0..set.len() {
            let (got, was) = (set.coefficients(i, j), bed.coefficients(i, j));
            if (i == steel) != (j == steel) {
                assert_eq!(got.surface_energy, 2.5, "{i}-{j}");
                assert_eq!(got.static_friction, was.static_friction);
                assert_eq!(got.restitution, was.restitution);
            } else {
                assert_eq!(got, was, "{i}-{j}");
            }
        }
        // The Rayleigh step's materials are untouched.
        assert_eq!(set.material(i), bed.material(i));
    }
    assert_eq!(bed.coefficients(0, steel).surface_energy, 0.0);
}
