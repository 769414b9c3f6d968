//! Unit tests of `disturbance`.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const D: f64 = 0.01; // particle diameter, m
const R: f64 = 0.5 * D;

/// Simple-cubic lattice of touching spheres filling x ∈ [0, 0.1], y ∈ [−0.2, 0.2],
/// z ∈ [−0.5, 0]: the top of the bed is exactly at z = 0.
fn lattice() -> Vec<Vec3> {
    let mut p = Vec::new();
    for ix in 0..10 {
        for iy in 0..40 {
            for iz in 0..50 {
                p.push(Vec3::new(
                    (ix as f64 + 0.5) * D,
                    -0.2 + (iy as f64 + 0.5) * D,
                    -(iz as f64 + 0.5) * D,
                ));
            }
        }
    }
    p
}

/// Study geometry: surface 0, depth 350 mm, pan 260–350 mm, path ±50 mm, three slabs.
fn config() -> DisturbanceConfig {
    DisturbanceConfig::new(
        0.0,
        0.35,
        (-0.26, -0.35),
        (-0.05, 0.05),
        vec![(0.02, 0.04), (0.04, 0.06), (0.06, 0.08)],
    )
}

fn in_rect(p: &Vec3, y: (f64, f64), z: (f64, f64)) -> bool {
    p.y >= y.0 && p.y < y.1 && p.z >= z.0 && p.z < z.1
}

/// Moves every particle whose centre lies in the (y, z) rectangle by two diameters forward.
fn move_rectangle(before: &[Vec3], y: (f64, f64), z: (f64, f64)) -> Vec<Vec3> {
    before
        .iter()
        .map(|p| {
            if in_rect(p, y, z) {
                p + Vec3::new(2.0 * D, 0.0, 0.0)
            } else {
                *p
            }
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn undisturbed_bed_has_zero_areas_and_uses_path_width() {
    let p = lattice();
    let n = p.len();
    let rep = disturbance_metrics(&p, &p, &vec![R; n], &vec![0; n], &config()).unwrap();
    let m = rep.mean;
    assert_eq!((m.ad_m2, m.ae_m2, m.apd_m2), (0.0, 0.0, 0.0));
    assert_eq!((m.d, m.q, m.w), (0.0, 0.0, 0.0));
    assert!(rel(m.at_m2, 0.35 * 0.1) < 1e-12);
    assert!(rel(m.ap_m2, 0.09 * 0.1) < 1e-12);
    assert!(
        rep.slabs
            .iter()
            .all(|s| s.width_from_tool_path && s.disturbed_particles == 0)
    );
    assert!((rep.threshold_m - D).abs() < 1e-12 && (rep.cell_m - D).abs() < 1e-12);
}

#[test]
fn moved_rectangle_on_lattice_gives_its_area_and_pan_share() {
    // 100 mm wide, surface to 300 mm deep: Ad = 0.03 m², W = 0.1 m, Apd = 0.1 × 0.04.
    let before = lattice();
    let after = move_rectangle(&before, (-0.05, 0.05), (-0.3, 0.0));
    let n = before.len();
    let rep = disturbance_metrics(&before, &after, &vec![R; n], &vec![0; n], &config()).unwrap();
    let m = rep.mean;
    assert!(rel(m.ad_m2, 0.03) < 0.05, "Ad = {}", m.ad_m2);
    assert!(rel(m.at_m2, 0.035) < 1e-9, "At = {}", m.at_m2);
    assert!(rel(m.d, 0.03 / 0.035) < 0.05, "d = {}", m.d);
    assert!(rel(m.apd_m2, 0.004) < 0.05, "Apd = {}", m.apd_m2);
    assert!(rel(m.w, 0.04 / 0.09) < 0.05, "w = {}", m.w);
    assert_eq!(m.ae_m2, 0.0, "a sideways-free forward shift raises nothing");
    assert!(
        rep.slabs
            .iter()
            .all(|s| !s.width_from_tool_path && rel(s.width_m, 0.1) < 1e-9)
    );
    let s = &rep.section;
    assert_eq!(s.region.iter().filter(|&&r| r).count(), 10 * 30);
}

#[test]
fn moved_rectangle_in_random_cloud_is_recovered_within_five_percent() {
    // Uniform random centres (~20 per cell of a 20 mm slab), rectangle edges off the grid.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let before: Vec<Vec3> = (0..200_000)
        .map(|_| {
            Vec3::new(
                rng.random_range(0.0..0.1),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.5..0.0),
            )
        })
        .collect();
    let (y, z) = ((-0.062, 0.048), (-0.302, 0.0));
    let after = move_rectangle(&before, y, z);
    let n = before.len();
    let rep = disturbance_metrics(&before, &after, &vec![R; n], &vec![0; n], &config()).unwrap();
    let m = rep.mean;
    let (width, depth) = (y.1 - y.0, -z.0);
    assert!(rel(m.ad_m2, width * depth) < 0.05, "Ad = {}", m.ad_m2);
    assert!(rel(m.d, depth / 0.35) < 0.05, "d = {}", m.d);
    // The pan overlap (42 mm) ends inside a cell row: allow half a row of resolution.
    assert!(
        (m.apd_m2 - width * 0.042).abs() < 0.5 * D * width,
        "Apd = {}",
        m.apd_m2
    );
    assert!((m.w - 0.042 / 0.09).abs() < 0.5 * D / 0.09, "w = {}", m.w);
    assert!(rel(m.at_m2, 0.35 * width) < 1e-9, "At = {}", m.at_m2);
    assert!(m.q < 0.01, "surface noise alone gave q = {}", m.q);
}

#[test]
fn added_triangular_heap_gives_its_area_as_ae() {
    // Triangle 200 mm wide, 100 mm high over the path: Ae = 0.5 × 0.2 × 0.1 = 0.01 m². Its
    // particles come from far outside the slabs, so they count as disturbed.
    let mut before = lattice();
    let mut after = before.clone();
    let height = |y: f64| (0.1 * (1.0 - y.abs() / 0.1)).max(0.0);
    for ix in 0..10 {
        for iy in 0..40 {
            let (x, y) = ((ix as f64 + 0.5) * D, -0.2 + (iy as f64 + 0.5) * D);
            let h = height(y);
            if h < D {
                continue; // a column thinner than one particle cannot be built on the bed
            }
            let mut z = R;
            while z + R < h {
                after.push(Vec3::new(x, y, z));
                z += D;
            }
            after.push(Vec3::new(x, y, h - R)); // the top particle meets the profile
        }
    }
    for p in &after[before.len()..] {
        before.push(p + Vec3::new(5.0, 0.0, 0.0));
    }
    let n = before.len();
    let rep = disturbance_metrics(&before, &after, &vec![R; n], &vec![0; n], &config()).unwrap();
    let m = rep.mean;
    assert!(rel(m.ae_m2, 0.01) < 0.03, "Ae = {}", m.ae_m2);
    assert!(m.ad_m2.abs() < 1e-12, "Ad = {}", m.ad_m2);
    assert!(rel(m.q, 0.01 / (0.35 * 0.1)) < 0.03, "q = {}", m.q);
    assert!(rep.slabs.iter().all(|s| s.width_from_tool_path));
}

#[test]
fn disturbance_away_from_the_path_is_ignored() {
    // The path rectangle (Ad 0.1 × 0.1) plus a detached patch at y ∈ [0.12, 0.18].
    let before = lattice();
    let after = move_rectangle(&before, (-0.05, 0.05), (-0.1, 0.0));
    let after = move_rectangle(&after, (0.12, 0.18), (-0.2, -0.1));
    let n = before.len();
    let rep = disturbance_metrics(&before, &after, &vec![R; n], &vec![0; n], &config()).unwrap();
    assert!(rel(rep.mean.ad_m2, 0.01) < 1e-9, "Ad = {}", rep.mean.ad_m2);
    assert_eq!(rep.mean.apd_m2, 0.0);
}

#[test]
fn four_connectivity_does_not_cross_corners() {
    // Path block and a block touching it only at a corner.
    let before = lattice();
    let after = move_rectangle(&before, (-0.05, 0.05), (-0.1, 0.0));
    let after = move_rectangle(&after, (0.05, 0.1), (-0.2, -0.1));
    let n = before.len();
    let mut cfg = config();
    let eight = disturbance_metrics(&before, &after, &vec![R; n], &vec![0; n], &cfg).unwrap();
    cfg.connectivity = Connectivity::Four;
    let four = disturbance_metrics(&before, &after, &vec![R; n], &vec![0; n], &cfg).unwrap();
    assert!(
        rel(eight.mean.ad_m2, 0.015) < 1e-9,
        "8-connected Ad = {}",
        eight.mean.ad_m2
    );
    assert!(
        rel(four.mean.ad_m2, 0.01) < 1e-9,
        "4-connected Ad = {}",
        four.mean.ad_m2
    );
}

#[test]
fn gaps_in_a_sparse_slab_are_filled_from_neighbours() {
    // Remove every other particle of the rectangle from the after state's slab by lifting
    // them out of x range: the holes must be filled, so Ad stays the rectangle's area.
    let before = lattice();
    let mut after = move_rectangle(&before, (-0.05, 0.05), (-0.3, 0.0));
    for (i, p) in after.iter_mut().enumerate() {
        if i % 3 == 0 && p.x > 0.02 + 2.0 * D - 1e-9 {
            p.x += 1.0;
        }
    }
    let n = before.len();
    let cfg = DisturbanceConfig {
        slabs_x_m: vec![(0.04, 0.05)],
        ..config()
    };
    let rep = disturbance_metrics(&before, &after, &vec![R; n], &vec![0; n], &cfg).unwrap();
    assert!(rel(rep.mean.ad_m2, 0.03) < 0.05, "Ad = {}", rep.mean.ad_m2);
}

#[test]
fn empty_slab_and_bad_input_are_refused() {
    let p = lattice();
    let n = p.len();
    let cfg = DisturbanceConfig {
        slabs_x_m: vec![(1.0, 1.1)],
        ..config()
    };
    let err = disturbance_metrics(&p, &p, &vec![R; n], &vec![0; n], &cfg).unwrap_err();
    assert!(err.to_string().contains("no particles"), "{err}");
    let cfg = DisturbanceConfig {
        working_depth_m: 0.0,
        ..config()
    };
    assert!(disturbance_metrics(&p, &p, &vec![R; n], &vec![0; n], &cfg).is_err());
    let mut bad = p.clone();
    bad[3].z = f64::NAN;
    assert!(disturbance_metrics(&p, &bad, &vec![R; n], &vec![0; n], &config()).is_err());
    assert!(disturbance_metrics(&p, &p[1..], &vec![R; n], &vec![0; n], &config()).is_err());
}
