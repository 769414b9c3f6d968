//! The range test and the batch's fill, four pairs at a time, with 256-bit vectors.
//! The twin of `batch.rs` for processors with AVX2: each lane computes the scalar operations
//! in their order. Called only from functions compiled for AVX2 (`#[target_feature]`), where
//! these inline, intrinsics included; the kernel chooses them at run time.

use super::{BATCH, Batch, BatchIn, Col, PairKernel};
use std::arch::x86_64::*;

/// Four rows of four doubles (`p[c]`, 16-byte aligned) as four columns.
///
/// # Safety
/// Each `p[c]` points at four readable, 16-byte aligned doubles; the processor has AVX.
#[inline(always)]
unsafe fn transpose(p: [*const f64; 4]) -> [__m256d; 4] {
    // SAFETY: see the function's contract.
    unsafe {
        let pair = |a: *const f64, b: *const f64| {
            _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(_mm_load_pd(a)), _mm_load_pd(b))
        };
        let (lo02, lo13) = (pair(p[0], p[2]), pair(p[1], p[3]));
        let (hi02, hi13) = (
            pair(p[0].add(2), p[2].add(2)),
            pair(p[1].add(2), p[3].add(2)),
        );
        [
            _mm256_unpacklo_pd(lo02, lo13),
            _mm256_unpackhi_pd(lo02, lo13),
            _mm256_unpacklo_pd(hi02, hi13),
            _mm256_unpackhi_pd(hi02, hi13),
        ]
    }
}

/// [`crate::dem::PACK4`] for four doubles, as indices of their 32-bit halves.
const PACK_PD: [[i32; 8]; 16] = {
    let mut t = [[0; 8]; 16];
    let mut m = 0;
    while m < 16 {
        let mut k = 0;
        while k < 4 {
            t[m][2 * k] = 2 * crate::dem::PACK4[m][k];
            t[m][2 * k + 1] = 2 * crate::dem::PACK4[m][k] + 1;
            k += 1;
        }
        m += 1;
    }
    t
};

/// [`PairKernel::take1`] for the four pairs `(pi[l], pj[l])`, `l < 4`, local pairs
/// `pair..pair + 4`: the scalar test's operations, in its order, lane by lane; the pairs
/// that go into the batch are packed to its end, in order. Returns their bits.
///
/// # Safety
/// `pi` and `pj` hold at least four indices, each below `kernel.sphere.len()`; the batch
/// has room for four contacts; the processor has AVX2.
#[inline(always)]
pub(super) unsafe fn take4(
    kernel: &PairKernel<'_>,
    b: &mut Batch,
    pi: &[u32],
    pj: &[u32],
    pair: usize,
    i0: usize,
) -> u32 {
    // SAFETY: see the function's contract; the rest is lane-wise arithmetic and stores
    // of four lanes at `b.n <= BATCH - 4`.
    unsafe {
        let rows = |p: &[u32]| {
            [0, 1, 2, 3].map(|c| {
                kernel
                    .sphere
                    .as_ptr()
                    .add(*p.get_unchecked(c) as usize)
                    .cast()
            })
        };
        let (a, c) = (transpose(rows(pi)), transpose(rows(pj)));
        let d = [0, 1, 2].map(|k| _mm256_sub_pd(a[k], c[k]));
        let sq = d.map(|d| _mm256_mul_pd(d, d));
        let dist2 = _mm256_add_pd(_mm256_add_pd(sq[0], sq[1]), sq[2]);
        let touch = _mm256_add_pd(a[3], c[3]);
        let reach = _mm256_add_pd(touch, _mm256_set1_pd(kernel.gap));
        let lt = _mm256_cmp_pd::<_CMP_LT_OQ>(dist2, _mm256_mul_pd(reach, reach));
        let touch2 = _mm256_mul_pd(_mm256_mul_pd(touch, touch), _mm256_set1_pd(1.0 - 1e-9));
        let ge = _mm256_cmp_pd::<_CMP_GE_OQ>(dist2, touch2);
        let (near, touching) = (_mm256_movemask_pd(lt) as u32, _mm256_movemask_pd(ge) as u32);
        if near & touching != 0 {
            // Near or beyond touching (rare): whether the pair exerts a force at all is
            // decided pair by pair, out of line (a call here would spill the vectors).
            return kernel.take4_slowly(b, pi, pj, pair, i0);
        }
        let take = near;
        let n = b.n;
        debug_assert!(n + 4 <= BATCH);
        let pd = _mm256_loadu_si256(PACK_PD[take as usize].as_ptr().cast());
        let put = |col: &mut Col, v: __m256d| {
            let v = _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(v), pd));
            _mm256_storeu_pd(col.as_mut_ptr().add(n), v);
        };
        let input = &mut b.input;
        put(&mut input.d[0], d[0]);
        put(&mut input.d[1], d[1]);
        put(&mut input.d[2], d[2]);
        put(&mut input.ri, a[3]);
        put(&mut input.rj, c[3]);
        let ps = _mm_loadu_si128(crate::dem::PACK4[take as usize].as_ptr().cast());
        let put = |col: &mut [u32; BATCH], v: __m128i| {
            let v = _mm_permutevar_ps(_mm_castsi128_ps(v), ps);
            _mm_storeu_ps(col.as_mut_ptr().add(n).cast(), v);
        };
        let base = _mm_set1_epi32(i0 as i32);
        let (i, j) = (
            _mm_loadu_si128(pi.as_ptr().cast()),
            _mm_loadu_si128(pj.as_ptr().cast()),
        );
        put(&mut b.row, _mm_sub_epi32(i, base));
        put(&mut b.second, _mm_sub_epi32(j, base));
        put(
            &mut b.pair,
            _mm_add_epi32(_mm_set1_epi32(pair as i32), _mm_setr_epi32(0, 1, 2, 3)),
        );
        b.n = n + take.count_ones() as usize;
        take
    }
}

/// # Safety
/// The processor has AVX.
#[inline(always)]
unsafe fn store(c: &mut Col, k: usize, v: __m256d) {
    let c = &mut c[k..k + 4];
    // SAFETY: `c` holds four doubles; AVX by the function's contract.
    unsafe { _mm256_storeu_pd(c.as_mut_ptr(), v) }
}

/// Contacts `k..k + 4` of a batch from the motion records `(v, m, w, 1/|ω|)` of their
/// first (`mi`) and second (`mj`) particles. The differences are the scalar fill's,
/// lane by lane.
///
/// # Safety
/// `mi`, `mj` point at [`super::Motion`]s; the processor has AVX2.
#[inline(always)]
pub(super) unsafe fn fill4(b: &mut BatchIn, k: usize, mi: [*const f64; 4], mj: [*const f64; 4]) {
    let spin = |p: [*const f64; 4]| p.map(|p| p.wrapping_add(4));
    // SAFETY: see the function's contract (a motion is eight doubles: v, m, w, 1/|ω|).
    let (vi, vj, wi, wj) = unsafe {
        (
            transpose(mi),
            transpose(mj),
            transpose(spin(mi)),
            transpose(spin(mj)),
        )
    };
    // SAFETY: lane-wise arithmetic and stores; AVX2 by the function's contract.
    unsafe {
        for c in 0..3 {
            let dv = _mm256_sub_pd(vi[c], vj[c]);
            store(&mut b.dv[c], k, dv);
            store(&mut b.wi[c], k, wi[c]);
            store(&mut b.wj[c], k, wj[c]);
        }
        store(&mut b.mi, k, vi[3]);
        store(&mut b.mj, k, vj[3]);
        store(&mut b.si, k, wi[3]);
        store(&mut b.sj, k, wj[3]);
    }
}
