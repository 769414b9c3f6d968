//! The batched law against the scalar law, bit for bit.

use super::batch::{HERTZ, JKR, MIXED};
use super::law::geometry;
use super::*;
use crate::dem::contact::rolling::{RollingModel, rolling_torque_with_inverse_spin};
use crate::dem::contact::{PairFactors, pair_force_with};
use crate::dem::material::PairConstants;
use rand::{Rng, SeedableRng};

fn law(gamma: f64) -> LawConstants {
    let k = PairConstants {
        e_star: 1.43e8,
        g_star: 5.5e7,
        damping: 0.5,
        static_friction: 0.5,
        rolling_friction: 0.07,
        surface_energy: gamma,
    };
    LawConstants::new(&k, &PairFactors::new(&k))
}

/// Random pairs around touching: overlaps up to 2 % of a radius, some in the JKR gap,
/// springs from zero to past Coulomb's limit.
fn random_pairs(n: usize, seed: u64) -> Vec<PairInput> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut v = || Vec3::new(rng.random(), rng.random(), rng.random()) - Vec3::repeat(0.5);
    let dirs: Vec<(Vec3, Vec3, Vec3, Vec3, Vec3)> =
        (0..n).map(|_| (v(), v(), v(), v(), v())).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 1);
    dirs.into_iter()
        .enumerate()
        .map(|(k, (d, vi, vj, wi, xi))| {
            let (ri, rj) = (
                rng.random_range(3.8e-3..4.2e-3),
                rng.random_range(3.8e-3..4.2e-3),
            );
            let delta = rng.random_range(-2e-6..8e-5);
            let n = d.normalize();
            let q = PairInput {
                d: n * (ri + rj - delta),
                dist2: 0.0,
                ri,
                rj,
                mi: 2580.0 * 4.19 * ri.powi(3),
                mj: 2580.0 * 4.19 * rj.powi(3),
                dv: vi * 0.2 - vj * 0.2,
                wi: wi * 50.0,
                wj: -wi * 30.0,
                si: 1.0 / (wi * 50.0).norm(),
                sj: 1.0 / (wi * 30.0).norm(),
                xi: if k % 5 == 0 { Vec3::zeros() } else { xi * 1e-5 },
                law: law(if k % 3 == 0 { 0.0 } else { 2.79 }),
            };
            PairInput {
                dist2: q.d.norm_squared(),
                ..q
            }
        })
        .collect()
}

/// The vector paths this processor can take: portable, and AVX2 where it has it.
fn vector_paths() -> Vec<bool> {
    let avx2 = crate::dem::VectorUnits::Detect.avx2();
    [false].into_iter().chain(avx2.then_some(true)).collect()
}

impl Batch {
    /// Adds contact `k` with its inputs as given.
    fn push_input(&mut self, k: usize, law: usize, q: &PairInput) {
        self.push(k, 0, 1 << 20, law);
        let b = &mut self.input;
        set3(&mut b.d, k, &q.d);
        (b.ri[k], b.rj[k], b.mi[k], b.mj[k]) = (q.ri, q.rj, q.mi, q.mj);
        set3(&mut b.dv, k, &q.dv);
        set3(&mut b.wi, k, &q.wi);
        set3(&mut b.wj, k, &q.wj);
        (b.si[k], b.sj[k]) = (q.si, q.sj);
        set3(&mut b.xi, k, &q.xi);
    }
}

#[test]
fn batch_gives_the_scalar_law_bit_for_bit() {
    let dt = 1.4e-5;
    let (mut vector, mut fallback, mut sliding) = (0, 0, 0);
    let cases = [(1, MIXED), (2, JKR), (3, HERTZ)];
    let models = [
        RollingModel::OwnSpin,
        RollingModel::Relative,
        RollingModel::OwnSpinImplicit,
    ];
    let runs = models
        .into_iter()
        .flat_map(|r| cases.map(|c| (r, c)))
        .flat_map(|rc| vector_paths().into_iter().map(move |avx2| (rc, avx2)));
    for ((rolling, (seed, mode)), avx2) in runs {
        let pairs: Vec<PairInput> = random_pairs(300, seed)
            .into_iter()
            .map(|mut q| {
                q.law.rolling = rolling;
                q
            })
            .filter(|q| mode == MIXED || q.law.jkr() == (mode == JKR))
            .filter(|q| {
                let (g, _, _) = geometry(q);
                contact::contact_radius(&q.law, g.overlap, g.r_star).is_some()
            })
            .collect();
        // One law per batch (JKR, Hertz) reads it as a constant, mixed batches per contact.
        let laws = [law(0.0), law(2.79)].map(|l| LawConstants { rolling, ..l });
        for chunk in pairs.chunks(BATCH) {
            let mut b = Batch::new();
            for (k, q) in chunk.iter().enumerate() {
                b.push_input(k, q.law.jkr() as usize, q);
            }
            b.evaluate(&laws, dt, None, avx2);
            for (k, q) in chunk.iter().enumerate() {
                let r = pair_scalar(q, dt).expect("in range");
                let bits = |v: Vec3| v.map(f64::to_bits);
                if b.out.scalar[k] {
                    fallback += 1;
                    if b.mid.ok[k] {
                        // Sliding: the batch's geometry and radius finish in the scalar law.
                        let (g, arm_i, arm_j) = b.mid.geometry(k);
                        let (a, x) = (b.mid.a[k], b.mid.x[k]);
                        let s = pair_with_radius(q, &g, arm_i, arm_j, a, x, dt);
                        assert_eq!(bits(s.force), bits(r.force), "sliding force, pair {k}");
                        assert_eq!(bits(s.torque_i), bits(r.torque_i));
                        assert_eq!(bits(s.torque_j), bits(r.torque_j));
                        assert_eq!(bits(s.history), bits(r.history));
                        assert_eq!(s.rolling_i.to_bits(), r.rolling_i.to_bits());
                        sliding += 1;
                    }
                    continue;
                }
                vector += 1;
                assert_eq!(
                    bits(get3(&b.out.force, k)),
                    bits(r.force),
                    "force, pair {k}"
                );
                assert_eq!(bits(get3(&b.out.torque_i, k)), bits(r.torque_i));
                assert_eq!(bits(get3(&b.out.torque_j, k)), bits(r.torque_j));
                assert_eq!(bits(get3(&b.out.history, k)), bits(r.history));
                if rolling.is_implicit() {
                    assert_eq!(b.out.rolling_i[k].to_bits(), r.rolling_i.to_bits());
                    assert_eq!(b.out.rolling_j[k].to_bits(), r.rolling_j.to_bits());
                }
            }
        }
    }
    // Both paths were exercised: sticking contacts in the batch, sliding ones scalar.
    assert!(
        vector > 200 && fallback > 20 && sliding > 20,
        "{vector} batched, {fallback} scalar, {sliding} of them sliding"
    );
}

/// Random records, some pairs overlapping, some near touching, some far apart.
fn random_records(n: usize, seed: u64) -> (Vec<Sphere>, Vec<Motion>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut v = |s: f64| Vec3::new(rng.random(), rng.random(), rng.random()) * s;
    (0..n)
        .map(|k| {
            // Clustered, so that many pairs are within range.
            let x = v(0.012) + Vec3::repeat(0.02 * (k % 2) as f64);
            packed(x, 0.004 + v(0.0004).x, v(0.2), 1e-3 + v(1e-4).x, v(50.0))
        })
        .unzip()
}

/// A kernel over `sphere` and `motion` (one material, JKR), without pairs of its own.
fn kernel<'a>(
    sphere: &'a [Sphere],
    motion: &'a [Motion],
    material: &'a [u16],
    laws: &'a [LawConstants],
) -> PairKernel<'a> {
    PairKernel {
        sphere,
        motion,
        material,
        laws,
        n_mat: 1,
        row_start: &[],
        pair_i: &[],
        pair_j: &[],
        cross_slot: &[],
        block_slot_start: &[],
        one_law: None,
        gap: 2e-4,
        dt: 1e-5,
        gravity: Vec3::zeros(),
        watch: 0.3,
        avx2: crate::dem::VectorUnits::Detect.avx2(),
    }
}

#[test]
fn the_range_test_takes_exactly_the_pairs_in_force_with_their_geometry() {
    let (sphere, motion) = random_records(40, 11);
    let material = vec![0u16; 40];
    // A cohesive law whose cut-off lies inside the kernel's gap: some pairs in range
    // are beyond it.
    let laws = [law(2.79)];
    let kernel = kernel(&sphere, &motion, &material, &laws);
    let pairs: Vec<(u32, u32)> = (0..40u32)
        .flat_map(|i| (i + 1..40).map(move |j| (i, j)))
        .collect();
    let (pi, pj): (Vec<u32>, Vec<u32>) = pairs.iter().copied().unzip();
    let i0 = 0;
    let (mut taken, mut gap_only, mut first) = (0, 0, 0);
    // Groups the vector test decides alone, and groups with a pair near touching.
    let (mut fast, mut slow) = (0, 0);
    for g in (0..pairs.len() - 4).step_by(4) {
        let mut one = Batch::new();
        let singly = (0..4).fold(0u32, |m, l| {
            m | (kernel.take1(&mut one, pi[g + l], pj[g + l], g + l, i0) as u32) << l
        });
        #[cfg(target_arch = "x86_64")]
        if kernel.avx2 {
            let mut four = Batch::new();
            // SAFETY: four pairs of valid indices; an empty batch has room; AVX2 is there.
            let m =
                unsafe { super::batch_avx::take4(&kernel, &mut four, &pi[g..], &pj[g..], g, i0) };
            assert_eq!(m, singly, "group {g}");
            assert_eq!(four.n, one.n);
            for k in 0..one.n {
                let (a, b) = (
                    four.input.get_with(k, laws[0]),
                    one.input.get_with(k, laws[0]),
                );
                let bits = |v: Vec3| v.map(f64::to_bits);
                assert_eq!(bits(a.d), bits(b.d));
                assert_eq!((a.ri, a.rj), (b.ri, b.rj));
                assert_eq!(
                    (four.pair[k], four.row[k], four.second[k]),
                    (one.pair[k], one.row[k], one.second[k])
                );
            }
        }
        // The definition: in range, and in force by the scalar law.
        let mut k = 0;
        let (mut near_any, mut touching_any) = (false, false);
        for l in 0..4 {
            let (i, j) = (pi[g + l] as usize, pj[g + l] as usize);
            let (si, sj) = (&sphere[i], &sphere[j]);
            let reach = si.r + sj.r + kernel.gap;
            let near = (si.x - sj.x).norm_squared() < reach * reach;
            let delta = si.r + sj.r - (si.x - sj.x).norm();
            let force = contact::in_force(&laws[0], delta, si.r * sj.r / (si.r + sj.r));
            assert_eq!(singly >> l & 1 == 1, near && force, "pair {i} {j}");
            gap_only += (near && !force) as usize;
            let touch = si.r + sj.r;
            near_any |= near;
            touching_any |= near && (si.x - sj.x).norm_squared() >= touch * touch * (1.0 - 1e-9);
            if near && force {
                assert_eq!(one.input.d[0][k].to_bits(), (si.x - sj.x).x.to_bits());
                assert_eq!((one.row[k], one.second[k]), (i as u32, j as u32));
                assert_eq!(one.pair[k] as usize, g + l);
                first += (k == 0) as usize;
                k += 1;
            }
        }
        taken += one.n;
        fast += (near_any && !touching_any) as usize;
        slow += touching_any as usize;
    }
    assert!(
        taken > 100 && gap_only > 3 && first > 10 && fast > 10 && slow > 10,
        "{taken} taken, {gap_only} in range without force, groups {fast} fast, {slow} slow"
    );
}

#[test]
fn batch_fill_copies_the_records() {
    let (_, motion) = random_records(40, 12);
    let history: Vec<Vec3> = (0..100).map(|k| Vec3::repeat(k as f64 * 1e-6)).collect();
    // An odd count: groups of four and a remainder.
    let contacts: Vec<(usize, usize, usize)> = (0..23).map(|k| (3 * k + 1, k % 7, 7 + k)).collect();
    let i0 = 2;
    for avx2 in vector_paths() {
        let mut b = Batch::new();
        for &(pair, row, second) in &contacts {
            b.push(pair, row, second, 0);
        }
        b.fill(i0, &motion, &history, avx2);
        check_fill(&b, &contacts, i0, &motion, &history);
    }
}

/// The batch holds the records of `contacts` as `fill` must have copied them.
fn check_fill(
    b: &Batch,
    contacts: &[(usize, usize, usize)],
    i0: usize,
    motion: &[Motion],
    history: &[Vec3],
) {
    let bits = |v: Vec3| v.map(f64::to_bits);
    for (k, &(pair, row, second)) in contacts.iter().enumerate() {
        let (i, j) = (i0 + row, i0 + second);
        let q = b.input.get_with(k, law(0.0));
        assert_eq!(bits(q.dv), bits(motion[i].v - motion[j].v), "contact {k}");
        assert_eq!(bits(q.wi), bits(motion[i].w));
        assert_eq!(bits(q.wj), bits(motion[j].w));
        assert_eq!((q.mi, q.mj), (motion[i].m, motion[j].m));
        assert_eq!((q.si, q.sj), (motion[i].s, motion[j].s));
        assert_eq!(bits(q.xi), bits(history[pair]));
    }
}

#[test]
fn scalar_law_is_the_contact_law() {
    // The kernel's scalar path is pair_force_with plus the geometry and torques.
    for q in random_pairs(100, 7) {
        let (g, arm_i, _) = geometry(&q);
        let k = q.law.pair;
        let mut xi = q.xi;
        let reference = pair_force_with(&k, &q.law.factors, &g, &mut xi, 1e-5);
        match (reference, pair_scalar(&q, 1e-5)) {
            (None, None) => {}
            (Some(c), Some(r)) => {
                assert_eq!(c.force, r.force);
                assert_eq!(xi, r.history);
                let rolling = rolling_torque_with_inverse_spin(
                    k.rolling_friction,
                    c.repulsive_normal,
                    arm_i,
                    &q.wi,
                    q.si,
                );
                assert_eq!(r.torque_i, -g.normal.cross(&c.tangential) * arm_i + rolling);
            }
            _ => panic!("the two paths disagree on whether the pair is in range"),
        }
    }
}

#[test]
fn the_rolling_model_changes_the_torques_only() {
    let dt = 1.4e-5;
    let (mut same, mut differ) = (0, 0);
    // A clump spinning as one (ω_j = ω_i): the relative model resists nothing between them,
    // the own-spin model brakes both.
    for q in random_pairs(200, 9) {
        let q = PairInput {
            wj: q.wi,
            sj: q.si,
            ..q
        };
        let Some(own) = pair_scalar(&q, dt) else {
            continue;
        };
        // The pair under another rolling model: the same force and spring, bit for bit.
        let under = |rolling: RollingModel| {
            let law = LawConstants { rolling, ..q.law };
            let r = pair_scalar(&PairInput { law, ..q }, dt).expect("in range");
            assert_eq!(own.force.map(f64::to_bits), r.force.map(f64::to_bits));
            assert_eq!(own.history.map(f64::to_bits), r.history.map(f64::to_bits));
            r
        };
        let rel = under(RollingModel::Relative);
        // Implicit: the torque without its rolling part, whose magnitude μ_r F_n R becomes
        // each particle's limit.
        let imp = under(RollingModel::OwnSpinImplicit);
        let (rolling_i, rolling_j) = (own.torque_i - imp.torque_i, own.torque_j - imp.torque_j);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-30);
        assert!(
            close(rolling_i.norm(), imp.rolling_i),
            "{rolling_i:?} vs {}",
            imp.rolling_i
        );
        assert!(close(rolling_j.norm(), imp.rolling_j));
        assert!(
            rolling_i.dot(&q.wi) <= 0.0,
            "the explicit torque opposes the spin"
        );
        assert_eq!((own.rolling_i, own.rolling_j), (0.0, 0.0));
        if own.torque_i == rel.torque_i {
            same += 1;
        } else {
            differ += 1;
        }
    }
    assert!(
        differ > 50 && differ > 5 * same,
        "{differ} differ, {same} same"
    );
}
