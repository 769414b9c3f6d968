//! Unit tests of `joint`.

use super::*;

#[test]
fn full_factorial_spans_the_coded_box() {
    let d = full_factorial(2, 3);
    assert_eq!(d.len(), 9);
    assert_eq!(d[0], vec![-1.0, -1.0]);
    assert_eq!(d[4], vec![0.0, 0.0]);
    assert_eq!(d[5], vec![0.0, 1.0]);
    assert_eq!(d[8], vec![1.0, 1.0]);
}

#[test]
fn inverse_of_a_2x2_and_a_singular_matrix() {
    let inv = invert(&[vec![4.0, 1.0], vec![1.0, 3.0]]).unwrap();
    // 1/11 · [[3, −1], [−1, 4]]
    assert!((inv[0][0] - 3.0 / 11.0).abs() < 1e-14);
    assert!((inv[0][1] + 1.0 / 11.0).abs() < 1e-14);
    assert!((inv[1][1] - 4.0 / 11.0).abs() < 1e-14);
    assert!(invert(&[vec![1.0, 2.0], vec![2.0, 4.0]]).is_none());
}

/// A toy "virtual test": linear in γ and rolling friction, seeded Gaussian noise.
struct Toy {
    response: Response,
    proportional: bool,
}

impl AngleOfRepose for Toy {
    fn angle_deg(
        &self,
        model: &SoilModel,
        layer: usize,
        seed: u64,
        _warn: &dyn Fn(String),
    ) -> Result<f64> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let g = model.parameter(layer, SoilParameter::SoilSoilSurfaceEnergy);
        let mr = model.parameter(layer, SoilParameter::SoilSoilRollingFriction);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed * 7 + self.response as u64);
        let noise: f64 = Normal::new(0.0, 1.0).unwrap().sample(&mut rng);
        Ok(match (self.response, self.proportional) {
            (Response::ShearCohesionKpa, false) => 0.5 + 0.2 * g + 0.5 * mr + 0.03 * noise,
            (Response::ShearCohesionKpa, true) => 0.5 + 0.02 * g + 1.2 * mr + 0.03 * noise,
            _ => 30.0 + 1.0 * g + 60.0 * mr + 0.5 * noise,
        })
    }
    fn key(&self) -> String {
        format!("toy {:?} {}", self.response, self.proportional)
    }
}

fn toy_spec(model: &SoilModel, proportional: bool) -> JointSpec {
    // Targets from the truth γ = 3.5 J/m², μr = 0.10 (plough layer: 2.79, 0.07 in Table 1).
    let mut truth = model.clone();
    truth.set_parameter(0, SoilParameter::SoilSoilSurfaceEnergy, 3.5);
    truth.set_parameter(0, SoilParameter::SoilSoilRollingFriction, 0.10);
    let mut targets = Vec::new();
    for response in [Response::FunnelAngle, Response::ShearCohesionKpa] {
        let toy = Toy {
            response,
            proportional,
        };
        let repeats: Vec<f64> = (500..505)
            .map(|s| toy.angle_deg(&truth, 0, s, &|_| ()).unwrap())
            .collect();
        targets.push(Target {
            response,
            repeats,
            mean: None,
            standard_error: None,
            seeds_per_point: 2,
            source: "toy".into(),
        });
    }
    JointSpec {
        description: String::new(),
        notes: vec![],
        soil_model: PathBuf::new(),
        particle_radius_mm: None,
        factors: vec![
            JointFactor {
                name: SoilParameter::SoilSoilSurfaceEnergy,
                range_factor: [0.5, 2.0],
            },
            JointFactor {
                name: SoilParameter::SoilSoilRollingFriction,
                range_factor: [0.5, 2.5],
            },
        ],
        levels: 3,
        verification_seeds: 2,
        seed: 1,
        layers: BTreeMap::from([("plough_layer".to_string(), JointLayer { targets })]),
    }
}

fn run_toy(proportional: bool) -> JointLayerResult {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/table1.json");
    let model = SoilModel::load(&path).unwrap();
    let spec = toy_spec(&model, proportional);
    spec.validate("toy", &model).unwrap();
    let scenario = move |response: Response| -> Result<Box<dyn AngleOfRepose + Sync>> {
        Ok(Box::new(Toy {
            response,
            proportional,
        }))
    };
    calibrate_layer(
        &spec,
        &model,
        "plough_layer",
        &scenario,
        &RunCache::disabled(),
        |_| {},
    )
    .unwrap()
}

#[test]
fn two_responses_recover_two_factors_within_their_intervals() {
    let r = run_toy(false);
    assert!(r.in_range, "{:?}", r.warnings);
    for (j, truth) in [3.5, 0.10].iter().enumerate() {
        let [lo, hi] = r.intervals_95[j].expect("interval");
        assert!(
            lo < *truth && *truth < hi,
            "factor {j}: {truth} not in [{lo}, {hi}]"
        );
        // Informative: narrower than half the range.
        let range = r.ranges[j][1] - r.ranges[j][0];
        assert!(
            hi - lo < 0.5 * range,
            "factor {j}: [{lo}, {hi}] of range {range}"
        );
    }
    assert_eq!(r.runs.len(), 2 * 9 * 2);
    assert!(r.fits.iter().all(|f| f.r_squared > 0.95));
}

#[test]
fn proportional_responses_are_reported_as_not_identified() {
    // c = 0.5 + 0.02 γ + 1.2 μr moves as the angle (30 + γ + 60 μr) does: one direction only.
    let r = run_toy(true);
    // Singular (no correlation to give) or nearly so.
    assert!(
        r.correlation.is_none_or(|c| c.abs() > 0.95),
        "{:?}",
        r.correlation
    );
    assert!(r.warnings.iter().any(|w| w.contains("not identified")));
}
