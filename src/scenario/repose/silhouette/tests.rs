//! Unit tests of `silhouette`.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Particles of diameter ≈ `d` on a jittered simple-cubic lattice filling a cone of base angle
/// `angle_deg` and height `height` (to the particle tops) centred at `centre`, above a plate at
/// `plate_z`. Radii vary ±5 %, positions ±0.1 d.
fn cone(
    angle_deg: f64,
    height: f64,
    d: f64,
    centre: [f64; 2],
    plate_z: f64,
    seed: u64,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tan = angle_deg.to_radians().tan();
    let base_radius = height / tan;
    let n_xy = (base_radius / d).ceil() as i64 + 1;
    let n_z = (height / d).ceil() as i64;
    let (mut positions, mut radii) = (Vec::new(), Vec::new());
    for ix in -n_xy..=n_xy {
        for iy in -n_xy..=n_xy {
            for iz in 0..n_z {
                let r = 0.5 * d * rng.random_range(0.95..1.05);
                let jitter = |rng: &mut ChaCha8Rng| 0.3 * d * rng.random_range(-1.0..1.0);
                let x = ix as f64 * d + jitter(&mut rng);
                let y = iy as f64 * d + jitter(&mut rng);
                let z = plate_z + 0.5 * d + (iz as f64 * d + jitter(&mut rng)).max(0.0);
                let rho = x.hypot(y);
                if z + r - plate_z <= height - rho * tan {
                    positions.push([x + centre[0], y + centre[1], z]);
                    radii.push(r);
                }
            }
        }
    }
    (positions, radii)
}

const D: f64 = 0.004;

fn measure(angle_deg: f64, height_diameters: f64, centre: [f64; 2], seed: u64) -> ReposeAngle {
    let plate_z = -0.01;
    let (positions, radii) = cone(angle_deg, height_diameters * D, D, centre, plate_z, seed);
    let heap = Heap {
        positions: &positions,
        radii: &radii,
        plate_z,
    };
    angle_of_repose(&heap, &ReposeConfig::default())
        .unwrap_or_else(|e| panic!("{angle_deg}° cone of {} particles: {e}", positions.len()))
}

/// Tolerance ±2° per heap, ±1° on the mean of three heaps. The synthetic surface is rough by about
/// ±0.3 d (the lattice jitter) and a flank has only 8–11 surface bins in its fit range, which moves
/// one flank's angle by ~1.5° (sd) and the mean over 8 flanks by ~0.7°; 2° is ~3 sd, and a
/// systematic error of a degree or more (e.g. the slab geometry flattening the profile) would fail
/// the mean. The surface-top offset r/cosθ is constant along the flank and does not tilt the line.
fn assert_cone_measures(angle_deg: f64, height_diameters: f64) {
    let results: Vec<ReposeAngle> = (1..=3)
        .map(|seed| measure(angle_deg, height_diameters, [0.0, 0.0], seed))
        .collect();
    for r in &results {
        assert!(
            (r.angle_deg - angle_deg).abs() < 2.0,
            "{angle_deg}°: {r:#?}"
        );
        assert_eq!(r.flanks.len(), 8);
        assert!(
            r.flanks
                .iter()
                .all(|f| f.r_squared > 0.8 && f.n_points >= 7),
            "{r:#?}"
        );
        assert!(r.min_angle_deg <= r.angle_deg && r.angle_deg <= r.max_angle_deg);
        assert!(
            r.spread_deg > 0.0 && r.spread_deg < 3.0,
            "spread {}",
            r.spread_deg
        );
    }
    let mean = results.iter().map(|r| r.angle_deg).sum::<f64>() / 3.0;
    assert!(
        (mean - angle_deg).abs() < 1.0,
        "{angle_deg}° cone: mean of 3 heaps {mean:.2}°"
    );
}

#[test]
fn cone_of_25_degrees_measures_25_within_2() {
    assert_cone_measures(25.0, 10.0);
}

#[test]
fn cone_of_35_degrees_measures_35_within_2() {
    assert_cone_measures(35.0, 12.0);
}

#[test]
fn cone_of_45_degrees_measures_45_within_2() {
    assert_cone_measures(45.0, 14.0);
}

#[test]
fn heap_height_radius_and_diameter_match_the_cone() {
    let r = measure(35.0, 12.0, [0.0, 0.0], 1);
    // Highest top ≈ 12 d less the jittered lattice's gap below the apex (up to ~1 d).
    let height = r.heap_height_m / D;
    assert!((10.5..=12.0).contains(&height), "height {height} d");
    // Surface ≈ (12 − ½) d − ρ·tan 35° reaches the 1.5 d edge height at ρ ≈ 14.3 d, and the
    // radius is that bin's outer edge (+½ bin).
    let radius = r.heap_radius_m / D;
    assert!((radius - 14.8).abs() < 1.5, "radius {radius} d");
    assert!((r.particle_diameter_m - D).abs() < 0.02 * D);
    assert!(
        (r.bin_width_m - D).abs() < 0.02 * D
            && (r.slab_half_thickness_m - 1.5 * D).abs() < 0.03 * D
    );
}

#[test]
fn off_centre_cone_axis_is_recovered_within_one_diameter() {
    let centre = [0.037, -0.021];
    let r = measure(35.0, 12.0, centre, 4);
    let miss = (r.axis_xy_m[0] - centre[0]).hypot(r.axis_xy_m[1] - centre[1]);
    assert!(
        miss < D,
        "axis {:?} vs {centre:?}: {} d off",
        r.axis_xy_m,
        miss / D
    );
    assert!((r.angle_deg - 35.0).abs() < 2.0, "{r:#?}");
}

fn error_message(positions: &[[f64; 3]], radii: &[f64]) -> String {
    let heap = Heap {
        positions,
        radii,
        plate_z: 0.0,
    };
    match angle_of_repose(&heap, &ReposeConfig::default()) {
        Ok(r) => panic!("{} particles gave {r:?}", positions.len()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn too_few_particles_is_an_error_that_says_how_many() {
    let (positions, radii) = cone(35.0, 10.0 * D, D, [0.0, 0.0], 0.0, 5);
    let message = error_message(&positions[..10], &radii[..10]);
    assert!(
        message.contains("only 10 particles") && message.contains("more particles"),
        "{message}"
    );
}

#[test]
fn heap_too_small_to_fit_is_an_error_that_says_how_many_points() {
    // 5 d high at 45°: ~130 particles, but the fit range (20–80 % of ~4 d) holds only 2–3 bins.
    let (positions, radii) = cone(45.0, 5.0 * D, D, [0.0, 0.0], 0.0, 5);
    assert!(positions.len() > ReposeConfig::default().min_particles);
    let message = error_message(&positions, &radii);
    assert!(
        message.contains("surface point(s)")
            && message.contains("need at least 4")
            && message.contains("small heap has no flank"),
        "{message}"
    );
}

fn flat_layer(layers: usize) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (mut positions, mut radii) = (Vec::new(), Vec::new());
    for ix in -20..=20 {
        for iy in -20..=20 {
            if ix * ix + iy * iy > 400 {
                continue;
            }
            for iz in 0..layers {
                let z = 0.5 * D + iz as f64 * D + 0.05 * D * rng.random_range(0.0..1.0);
                positions.push([ix as f64 * D, iy as f64 * D, z]);
                radii.push(0.5 * D);
            }
        }
    }
    (positions, radii)
}

/// Documented behaviour: a flat layer thicker than the edge height has no surface between 20 %
/// and 80 % of its height, so no flank to fit: an error, not a 0° angle.
#[test]
fn flat_layer_of_three_layers_has_no_flank() {
    let (positions, radii) = flat_layer(3);
    let message = error_message(&positions, &radii);
    assert!(message.contains("surface point(s)"), "{message}");
}

#[test]
fn single_flat_layer_is_no_heap_error() {
    let (positions, radii) = flat_layer(1);
    let heap = Heap {
        positions: &positions,
        radii: &radii,
        plate_z: 0.0,
    };
    let message = angle_of_repose(&heap, &ReposeConfig::default())
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(message.contains("no heap"), "{message}");
}

#[test]
fn particles_below_the_plate_are_ignored() {
    let (mut positions, mut radii) = cone(35.0, 10.0 * D, D, [0.0, 0.0], 0.0, 7);
    let clean = angle_of_repose(
        &Heap {
            positions: &positions,
            radii: &radii,
            plate_z: 0.0,
        },
        &ReposeConfig::default(),
    )
    .map_err(|e| e.to_string());
    // A pile of particles that fell off the plate, far below it and to one side.
    for i in 0..500 {
        positions.push([0.2 + (i % 10) as f64 * D, 0.0, -0.1 - (i / 10) as f64 * D]);
        radii.push(0.5 * D);
    }
    let with_fallen = angle_of_repose(
        &Heap {
            positions: &positions,
            radii: &radii,
            plate_z: 0.0,
        },
        &ReposeConfig::default(),
    )
    .map_err(|e| e.to_string());
    assert_eq!(clean, with_fallen);
}

#[test]
fn bad_input_and_config_are_errors() {
    let positions = [[0.0, 0.0, 0.0]; 3];
    let heap = Heap {
        positions: &positions,
        radii: &[0.001, 0.001],
        plate_z: 0.0,
    };
    assert!(matches!(
        angle_of_repose(&heap, &ReposeConfig::default()),
        Err(Error::Input { .. })
    ));
    let heap = Heap {
        positions: &positions,
        radii: &[0.001, f64::NAN, 0.001],
        plate_z: 0.0,
    };
    assert!(matches!(
        angle_of_repose(&heap, &ReposeConfig::default()),
        Err(Error::Input { .. })
    ));
    let config = ReposeConfig {
        n_azimuths: 7,
        ..ReposeConfig::default()
    };
    assert!(matches!(
        angle_of_repose(&heap, &config),
        Err(Error::InvalidField { .. })
    ));
    let config = ReposeConfig {
        fit_from_fraction: 0.9,
        ..ReposeConfig::default()
    };
    assert!(matches!(config.validate(), Err(Error::InvalidField { .. })));
}

#[test]
fn heap_edge_bridges_one_empty_bin_but_not_two() {
    let surface: FlankSurface = [(0, 5.0), (1, 4.0), (3, 3.0), (6, 3.0), (7, 1.0)]
        .into_iter()
        .collect();
    // Bin 2 is a hole (bridged); bins 4 and 5 are two in a row, so bin 6 is a separate clump.
    assert_eq!(flank_radius(&surface, 0.5, 2.0), Some(2.0));
    assert_eq!(flank_radius(&surface, 0.5, 6.0), None);
    let surface: FlankSurface = [(1, 5.0)].into_iter().collect();
    assert_eq!(flank_radius(&surface, 1.0, 2.0), Some(2.0));
}

#[test]
fn a_stray_particle_far_away_changes_nothing() {
    let (mut positions, mut radii) = cone(35.0, 12.0 * D, D, [0.0, 0.0], 0.0, 9);
    let config = ReposeConfig::default();
    let clean = angle_of_repose(
        &Heap {
            positions: &positions,
            radii: &radii,
            plate_z: 0.0,
        },
        &config,
    )
    .map_err(|e| e.to_string());
    positions.push([1.0e9, 0.0, 0.0]);
    radii.push(0.5 * D);
    let heap = Heap {
        positions: &positions,
        radii: &radii,
        plate_z: 0.0,
    };
    let with_stray = angle_of_repose(&heap, &config).map_err(|e| e.to_string());
    let (clean, with_stray) = (
        clean.unwrap_or_else(|e| panic!("{e}")),
        with_stray.unwrap_or_else(|e| panic!("{e}")),
    );
    // One more particle nudges the median radius and the top-20 % set, nothing more: the heap's
    // edge is not carried out to the stray, and the bins stay a sparse map (no 10¹¹-entry array).
    assert!(
        (clean.angle_deg - with_stray.angle_deg).abs() < 0.5,
        "{} vs {}",
        clean.angle_deg,
        with_stray.angle_deg
    );
    assert!(
        (clean.heap_radius_m - with_stray.heap_radius_m).abs() < D,
        "{} vs {}",
        clean.heap_radius_m,
        with_stray.heap_radius_m
    );
    assert_eq!(with_stray.n_particles, clean.n_particles + 1);
}

#[test]
fn line_fit_recovers_slope_and_r_squared() {
    let points: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, 3.0 - 0.7 * i as f64)).collect();
    let (a, b, r2) = fit_line(&points);
    assert!((a - 3.0).abs() < 1e-12 && (b + 0.7).abs() < 1e-12 && (r2 - 1.0).abs() < 1e-12);
    let flat = [(0.0, 1.0), (1.0, 1.0), (2.0, 1.0)];
    assert_eq!(fit_line(&flat), (1.0, 0.0, 0.0));
}

#[test]
fn profile_plot_is_written() {
    let (positions, radii) = cone(35.0, 10.0 * D, D, [0.01, 0.0], 0.0, 8);
    let heap = Heap {
        positions: &positions,
        radii: &radii,
        plate_z: 0.0,
    };
    let result = angle_of_repose(&heap, &ReposeConfig::default()).map_err(|e| e.to_string());
    let result = result.unwrap_or_else(|e| panic!("{e}"));
    let dir = std::env::temp_dir().join(format!("subsoil-repose-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("profile.png");
    plot_profile(&path, &heap, &result).unwrap_or_else(|e| panic!("{e}"));
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        bytes.len() > 5_000 && bytes.starts_with(b"\x89PNG"),
        "{} bytes",
        bytes.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
