//! The batched contact law: up to [`BATCH`] contacts as columns, evaluated branch-free so
//! that the compiler vectorises it; its twin for 256-bit vectors is `batch_avx.rs`, its
//! reference the scalar law (`law.rs`), operation for operation.

use super::law::{IMPLICIT, OWN_SPIN, RELATIVE, geometry, rolling_mode, torques};
use super::{BATCH, Batch, BatchIn, BatchMid, BatchOut, PairInput, PairKernel, Z, Z3, get3, set3};
use crate::dem::contact::{
    self, LawConstants, jkr, mindlin::TangentialModel, rolling::RollingModel,
};
use crate::dem::kernel::Motion;
use crate::dem::material::PairConstants;
use crate::dem::mesh::Vec3;

impl Batch {
    /// Empty again (the columns keep stale values: only the first `n` contacts are read).
    pub(super) fn clear(&mut self) {
        self.n = 0;
    }

    pub(super) fn new() -> Self {
        Batch {
            n: 0,
            pair: [0; BATCH],
            row: [0; BATCH],
            second: [0; BATCH],
            law: [0; BATCH],
            input: BatchIn {
                d: Z3,
                ri: Z,
                rj: Z,
                mi: Z,
                mj: Z,
                dv: Z3,
                wi: Z3,
                wj: Z3,
                si: Z,
                sj: Z,
                xi: Z3,
                e_star: Z,
                g_star: Z,
                damping: Z,
                static_friction: Z,
                rolling_friction: Z,
                surface_energy: Z,
                sqrt_4_pi_gamma_over_e: Z,
                sqrt_pi_gamma_e: Z,
                sqrt_st_over_sn: Z,
            },
            mid: BatchMid {
                normal: Z3,
                overlap: Z,
                relative_velocity: Z3,
                r_star: Z,
                m_star: Z,
                arm_i: Z,
                arm_j: Z,
                a: Z,
                x: Z,
                ok: [false; BATCH],
            },
            out: BatchOut {
                force: Z3,
                torque_i: Z3,
                torque_j: Z3,
                rolling_i: Z,
                rolling_j: Z,
                history: Z3,
                scalar: [false; BATCH],
            },
        }
    }

    /// Adds a contact whose law is `laws[law]`; its inputs are copied by [`Batch::fill`].
    #[inline(always)]
    #[cfg(test)]
    pub(super) fn push(&mut self, pair: usize, row: usize, second: usize, law: usize) {
        let k = self.n & (BATCH - 1);
        self.pair[k] = pair as u32;
        self.row[k] = row as u32;
        self.second[k] = second as u32;
        self.law[k] = law as u32;
        self.n += 1;
    }

    /// The law of each contact: `laws[material[i] * n_mat + material[j]]` for its particles
    /// (rows `i0 + row` and `i0 + second`).
    pub(super) fn locate(&mut self, kernel: &PairKernel<'_>, i0: usize) {
        let n = self.n.min(BATCH);
        let material = kernel.material;
        for k in 0..n {
            let (i, j) = (i0 + self.row[k] as usize, i0 + self.second[k] as usize);
            self.law[k] = (material[i] as usize * kernel.n_mat + material[j] as usize) as u32;
        }
    }

    /// Copies the rest of the inputs of the contacts (the range test gave their geometry)
    /// from the motion records of rows `i0 + row` and `i0 + second` and the springs of the
    /// task's pairs `pair`: a transpose from records to columns, four contacts at a time
    /// where the processor has 256-bit vectors (field by field, a contact costs two dozen
    /// scalar stores).
    pub(super) fn fill(&mut self, i0: usize, motion: &[Motion], history: &[Vec3], avx2: bool) {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: the kernel takes the AVX2 path only where the processor has AVX2.
            return unsafe { self.fill_avx2(i0, motion, history) };
        }
        let _ = avx2;
        self.fill_with::<false>(i0, motion, history)
    }

    /// [`Batch::fill`] compiled for AVX2.
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2")]
    unsafe fn fill_avx2(&mut self, i0: usize, motion: &[Motion], history: &[Vec3]) {
        self.fill_with::<true>(i0, motion, history)
    }

    /// [`Batch::fill`]; `AVX2`: four contacts at a time (only inside `fill_avx2`).
    #[inline(always)]
    fn fill_with<const AVX2: bool>(&mut self, i0: usize, motion: &[Motion], history: &[Vec3]) {
        let n = self.n.min(BATCH);
        let mut k = 0;
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // One bounds check for the batch instead of one per record.
            let last = self.row[..n]
                .iter()
                .chain(&self.second[..n])
                .fold(0, |a, &b| a.max(b));
            if n > 0 && i0 + (last as usize) < motion.len() {
                while k + 4 <= n {
                    let at = |r: &[u32; BATCH]| [0, 1, 2, 3].map(|l| i0 + r[k + l] as usize);
                    let (i, j) = (at(&self.row), at(&self.second));
                    let m = |p: [usize; 4]| p.map(|p| motion.as_ptr().wrapping_add(p).cast());
                    // SAFETY: pointers to whole records (64-byte aligned) within the slice
                    // (every index is at most `i0 + last`), `k + 4 <= BATCH`, and AVX2
                    // (`AVX2` is set only in `fill_avx2`).
                    unsafe { super::batch_avx::fill4(&mut self.input, k, m(i), m(j)) };
                    for l in k..k + 4 {
                        set3(&mut self.input.xi, l, &history[self.pair[l] as usize]);
                    }
                    k += 4;
                }
            }
        }
        let b = &mut self.input;
        for k in k..n {
            let (i, j) = (i0 + self.row[k] as usize, i0 + self.second[k] as usize);
            let (hi, hj) = (&motion[i], &motion[j]);
            (b.mi[k], b.mj[k]) = (hi.m, hj.m);
            set3(&mut b.dv, k, &(hi.v - hj.v));
            set3(&mut b.wi, k, &hi.w);
            set3(&mut b.wj, k, &hj.w);
            (b.si[k], b.sj[k]) = (hi.s, hj.s);
            set3(&mut b.xi, k, &history[self.pair[k] as usize]);
        }
    }

    /// Runs the law over the batch: `laws[one]` for every contact when given, otherwise
    /// each contact's own. A batch whose contacts share one law (the usual case: neighbours
    /// are mostly of one layer) reads it as a constant; otherwise the constants are first
    /// laid out per contact.
    /// `avx2`: the loops compiled for AVX2 (where the processor has it).
    pub(super) fn evaluate(
        &mut self,
        laws: &[LawConstants],
        dt: f64,
        one: Option<u32>,
        avx2: bool,
    ) {
        if let Some(one) = one {
            let law = &laws[one as usize];
            return self.run::<true>(law, law.jkr(), !law.jkr(), dt, avx2);
        }
        let n = self.n;
        let first = self.law[0];
        let law = &laws[first as usize];
        if self.law[..n].iter().all(|&l| l == first) {
            return self.run::<true>(law, law.jkr(), !law.jkr(), dt, avx2);
        }
        let b = &mut self.input;
        let (mut any_jkr, mut any_hertz) = (false, false);
        for (k, &l) in self.law[..n].iter().enumerate() {
            let jkr = laws[l as usize].jkr();
            (any_jkr, any_hertz) = (any_jkr | jkr, any_hertz | !jkr);
            let (l, f) = (&laws[l as usize].pair, &laws[l as usize].factors);
            b.e_star[k] = l.e_star;
            b.g_star[k] = l.g_star;
            b.damping[k] = l.damping;
            b.static_friction[k] = l.static_friction;
            b.rolling_friction[k] = l.rolling_friction;
            b.surface_energy[k] = l.surface_energy;
            b.sqrt_4_pi_gamma_over_e[k] = f.sqrt_4_pi_gamma_over_e;
            b.sqrt_pi_gamma_e[k] = f.sqrt_pi_gamma_e;
            b.sqrt_st_over_sn[k] = f.sqrt_st_over_sn;
        }
        self.run::<false>(law, any_jkr, any_hertz, dt, avx2);
    }

    /// [`evaluate`] for the normal laws present in the batch.
    fn run<const UNIFORM: bool>(
        &mut self,
        law: &LawConstants,
        jkr: bool,
        hertz: bool,
        dt: f64,
        avx2: bool,
    ) {
        // The rolling model is the run's, the same in every law.
        match rolling_mode(law.rolling) {
            OWN_SPIN => self.run_with::<UNIFORM, OWN_SPIN>(law, jkr, hertz, dt, avx2),
            RELATIVE => self.run_with::<UNIFORM, RELATIVE>(law, jkr, hertz, dt, avx2),
            _ => self.run_with::<UNIFORM, IMPLICIT>(law, jkr, hertz, dt, avx2),
        }
    }

    /// [`Batch::run`] for one rolling model.
    fn run_with<const UNIFORM: bool, const ROLLING: u8>(
        &mut self,
        law: &LawConstants,
        jkr: bool,
        hertz: bool,
        dt: f64,
        avx2: bool,
    ) {
        let (input, mid, out) = (&self.input, &mut self.mid, &mut self.out);
        match (jkr, hertz) {
            (true, false) => law_loops::<JKR, UNIFORM, ROLLING>(input, law, mid, out, dt, avx2),
            (false, _) => law_loops::<HERTZ, UNIFORM, ROLLING>(input, law, mid, out, dt, avx2),
            (true, true) => law_loops::<MIXED, UNIFORM, ROLLING>(input, law, mid, out, dt, avx2),
        }
        // The loops know EDEM's tangential rule only; under another (a cross-code check, the
        // same in every law of the run) every contact takes the scalar law, which knows all.
        if !law.tangential.is_default() {
            self.out.scalar = [true; BATCH];
        }
    }
}

impl BatchIn {
    /// Contact `k` with the law `law`.
    #[inline(always)]
    pub(super) fn get_with(&self, k: usize, law: LawConstants) -> PairInput {
        let d = get3(&self.d, k);
        PairInput {
            d,
            dist2: d.norm_squared(),
            ri: self.ri[k],
            rj: self.rj[k],
            mi: self.mi[k],
            mj: self.mj[k],
            dv: get3(&self.dv, k),
            wi: get3(&self.wi, k),
            wj: get3(&self.wj, k),
            si: self.si[k],
            sj: self.sj[k],
            xi: get3(&self.xi, k),
            law,
        }
    }

    /// The law constants of contact `k`, from the per-contact columns (the rolling model is
    /// the run's, a parameter of the batch's loop, not a column).
    #[inline(always)]
    pub(super) fn law(&self, k: usize) -> LawConstants {
        LawConstants {
            rolling: RollingModel::OwnSpin,
            tangential: TangentialModel::Edem,
            pair: PairConstants {
                e_star: self.e_star[k],
                g_star: self.g_star[k],
                damping: self.damping[k],
                static_friction: self.static_friction[k],
                rolling_friction: self.rolling_friction[k],
                surface_energy: self.surface_energy[k],
            },
            factors: contact::PairFactors {
                sqrt_4_pi_gamma_over_e: self.sqrt_4_pi_gamma_over_e[k],
                sqrt_pi_gamma_e: self.sqrt_pi_gamma_e[k],
                sqrt_st_over_sn: self.sqrt_st_over_sn[k],
            },
        }
    }
}

/// Which normal law a batch needs.
pub(super) const HERTZ: u8 = 0;
pub(super) const JKR: u8 = 1;
pub(super) const MIXED: u8 = 2;

/// The law over a whole batch, branch-free (sliding and the slow cube root are flagged).
/// `UNIFORM`: every contact's law is `law`; otherwise each reads its own from the columns.
/// Three loops, geometry, contact radius, forces: the law is a long chain of divisions and
/// square roots, and short loop bodies let the processor overlap more contacts (llvm-mca:
/// the contact radius alone is bound by the divider's throughput, no longer by the chain's
/// latency). The operations and their order per contact are the scalar law's. `avx2`: the
/// loops compiled for AVX2 (the same operations four wide).
#[inline(always)]
fn law_loops<const MODE: u8, const UNIFORM: bool, const ROLLING: u8>(
    input: &BatchIn,
    law: &LawConstants,
    mid: &mut BatchMid,
    out: &mut BatchOut,
    dt: f64,
    avx2: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the kernel takes the AVX2 path only where the processor has AVX2.
        return unsafe { evaluate_avx2::<MODE, UNIFORM, ROLLING>(input, law, mid, out, dt) };
    }
    let _ = avx2;
    evaluate::<MODE, UNIFORM, ROLLING>(input, law, mid, out, dt)
}

/// [`evaluate_with`] for the build's target.
#[inline(never)]
fn evaluate<const MODE: u8, const UNIFORM: bool, const ROLLING: u8>(
    input: &BatchIn,
    law: &LawConstants,
    mid: &mut BatchMid,
    out: &mut BatchOut,
    dt: f64,
) {
    evaluate_with::<MODE, UNIFORM, ROLLING>(input, law, mid, out, dt)
}

/// [`evaluate_with`] compiled for AVX2 (the compiler vectorises its loops four wide).
///
/// # Safety
/// The processor has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2")]
#[inline(never)]
unsafe fn evaluate_avx2<const MODE: u8, const UNIFORM: bool, const ROLLING: u8>(
    input: &BatchIn,
    law: &LawConstants,
    mid: &mut BatchMid,
    out: &mut BatchOut,
    dt: f64,
) {
    evaluate_with::<MODE, UNIFORM, ROLLING>(input, law, mid, out, dt)
}

/// The law loops themselves (see the comment above `law_loops`).
#[inline(always)]
fn evaluate_with<const MODE: u8, const UNIFORM: bool, const ROLLING: u8>(
    input: &BatchIn,
    law: &LawConstants,
    mid: &mut BatchMid,
    out: &mut BatchOut,
    dt: f64,
) {
    // The whole batch, always: the lanes past its contacts compute on stale inputs (no
    // trap, never read). A count known only at run time cost a remainder loop and its masks
    // per batch (as much as a dozen contacts), and batches are nearly always full.
    let n = BATCH;
    for k in 0..n {
        let q = input.get_with(k, if UNIFORM { *law } else { input.law(k) });
        let (g, arm_i, arm_j) = geometry(&q);
        set3(&mut mid.normal, k, &g.normal);
        mid.overlap[k] = g.overlap;
        set3(&mut mid.relative_velocity, k, &g.relative_velocity);
        mid.r_star[k] = g.r_star;
        mid.m_star[k] = g.m_star;
        mid.arm_i[k] = arm_i;
        mid.arm_j[k] = arm_j;
    }
    for k in 0..n {
        let law = if UNIFORM { *law } else { input.law(k) };
        let (r_star, overlap) = (mid.r_star[k], mid.overlap[k]);
        let hertz = || (contact::hertz::contact_radius(r_star, overlap), 0.0, true);
        let cohesive = || {
            let c = r_star * law.factors.sqrt_4_pi_gamma_over_e;
            let (x, ok) = jkr::largest_root_fast(c, r_star * overlap);
            (x * x, x, ok)
        };
        let (a, x, ok) = match MODE {
            HERTZ => hertz(),
            JKR => cohesive(),
            _ => {
                let (h, c) = (hertz(), cohesive());
                if law.jkr() { c } else { h }
            }
        };
        mid.a[k] = a;
        mid.x[k] = x;
        mid.ok[k] = ok;
    }
    for k in 0..n {
        let q = input.get_with(k, if UNIFORM { *law } else { input.law(k) });
        let (g, arm_i, arm_j) = mid.geometry(k);
        let s = contact::stick(&q.law, &g, mid.a[k], mid.x[k], q.xi, dt);
        let (ti, tj, li, lj) =
            torques::<ROLLING>(&q, &g.normal, &s.tangential, s.repulsive, arm_i, arm_j);
        set3(&mut out.force, k, &(s.normal + s.tangential));
        set3(&mut out.torque_i, k, &ti);
        set3(&mut out.torque_j, k, &tj);
        if ROLLING == IMPLICIT {
            out.rolling_i[k] = li;
            out.rolling_j[k] = lj;
        }
        set3(&mut out.history, k, &s.history);
        out.scalar[k] = s.slides | !mid.ok[k];
    }
}
