//! The neighbour list held to brute force, the vector scan to the scalar one.

use super::scan::{CellOrder, Kept, Probe};
use super::*;
use rand::{Rng, SeedableRng};

/// Pairs (i, j > i) within touching distance plus skin, by testing every pair.
fn brute_force(spheres: &[Sphere], skin: f64) -> Vec<(u32, u32)> {
    let mut pairs = Vec::new();
    for (i, a) in spheres.iter().enumerate() {
        for (j, b) in spheres.iter().enumerate().skip(i + 1) {
            let cut = a.r + b.r + skin;
            if (a.x - b.x).norm_squared() < cut * cut {
                pairs.push((i as u32, j as u32));
            }
        }
    }
    pairs
}

/// `n` spheres of radius 4–6 mm at random in a cube of side `side`.
fn cloud(rng: &mut impl Rng, n: usize, side: f64) -> Vec<Sphere> {
    (0..n)
        .map(|_| Sphere {
            x: Vec3::new(rng.random(), rng.random(), rng.random()) * side,
            r: rng.random_range(0.004..0.006),
        })
        .collect()
}

#[test]
#[cfg(target_arch = "x86_64")]
fn the_vector_scan_finds_what_the_scalar_scan_finds() {
    if !crate::dem::VectorUnits::Detect.avx2() {
        eprintln!("no AVX2 on this processor: only the portable scan runs here");
        return;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let spheres = cloud(&mut rng, 400, 0.05);
    // Cell order: any permutation will do for the scan.
    let mut order: Vec<u32> = (0..400).collect();
    order.sort_by_key(|&j| ((spheres[j as usize].x.z * 1e4) as i64, j));
    let cells = CellOrder::new(&spheres, &order);
    let (mut found, mut tested) = (0, 0);
    for i in (0..400).step_by(7) {
        let s = &spheres[i];
        let probe = Probe {
            i: i as u32,
            x: s.x,
            r: s.r,
            skin: 0.002,
        };
        // Strips of every length from 0 to 13, at every alignment.
        for start in (0..380).step_by(11) {
            for len in 0..14 {
                let strip = start..(start + len).min(400);
                let (mut a, mut b) = (Kept::new(), Kept::new());
                let (mut ja, mut jb) = (Vec::new(), Vec::new());
                // SAFETY: AVX2, checked above.
                unsafe { cells.scan_avx2(strip.clone(), &probe, &mut a, &mut ja) };
                cells.scan_scalar(strip, &probe, &mut b, &mut jb);
                a.drain_into(&mut ja);
                b.drain_into(&mut jb);
                assert_eq!(ja, jb, "probe {i}, strip from {start}, length {len}");
                found += ja.len();
                tested += len;
            }
        }
    }
    // Both outcomes occur often: the test can tell a wrong mask from a right one.
    assert!(found > 1000 && found < tested / 4, "{found} of {tested}");
}

#[test]
fn the_list_holds_exactly_the_pairs_in_reach_in_row_order() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    // A dense polydisperse cloud, and one large sphere among small ones: its row holds
    // far more pairs than the build's candidate buffer (64).
    let dense = cloud(&mut rng, 3000, 0.15);
    let mut big = vec![Sphere {
        x: Vec3::repeat(0.05),
        r: 0.03,
    }];
    big.extend((0..600).map(|_| Sphere {
        x: Vec3::new(rng.random(), rng.random(), rng.random()) * 0.1,
        r: 0.002,
    }));
    // `wide`: the case whose widest row must exceed the buffer.
    for (spheres, skin, wide) in [(dense, 0.001, false), (big, 0.0005, true)] {
        let mut nl = NeighborList::new(skin);
        nl.build(&spheres, &[], crate::dem::VectorUnits::Detect.avx2());
        let listed: Vec<(u32, u32)> = nl.pair_i.iter().copied().zip(nl.pair_j.clone()).collect();
        let expected = brute_force(&spheres, skin);
        assert!(expected.len() > 100, "{} pairs", expected.len());
        assert_eq!(listed, expected);
        let widest = (0..spheres.len())
            .map(|i| nl.row_start[i + 1] - nl.row_start[i])
            .max();
        assert!(!wide || widest > Some(64), "widest row {widest:?}");
    }
}
