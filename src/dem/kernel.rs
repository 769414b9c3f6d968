//! The pair kernel: the force of every neighbour-list pair, in batches that vectorise.
//!
//! Rows (the pairs (i, j > i) of particle i) are taken in blocks of [`ROW_BLOCK`] rows, split
//! recursively into disjoint slices, so tasks share nothing and need no atomics. A pair whose
//! two particles lie in the same block adds its force to both at once; a pair that crosses
//! blocks leaves the second particle's share for the gather. A block's pairs run as one stream
//! in list order (rows are short: a few pairs each). The pairs in range are copied
//! into a [`Batch`] of up to [`BATCH`] contacts laid out as a structure of arrays; the contact
//! law runs over the batch without branches, which the compiler turns into SIMD. Contacts
//! that slide, or whose cube root needs the slow routine, are evaluated again one at a time by
//! the scalar law. Every operation is the scalar law's, in the same order: batching changes
//! no bit of a contact's force. Each particle's force is summed in a fixed order (gravity,
//! then its block's pairs in list order, then the block-crossing shares), which depends on the
//! particle count only, never on the thread count.

use crate::dem::contact::{
    self, ContactGeometry, LawConstants, jkr,
    rolling::{inverse_spin, rolling_torque_with_inverse_spin},
};
use crate::dem::material::PairConstants;
use crate::dem::mesh::Vec3;
use crate::dem::neighbor::ROW_BLOCK;

/// What the pair kernel leaves for the second particle of a pair (the first one sums its
/// row directly).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PairToJ {
    /// Force on the first particle (the second receives minus this), N.
    pub force: Vec3,
    /// Torque on the second particle, N·m.
    pub torque_j: Vec3,
}

/// What the range test reads of a particle: position and radius, two to a cache line.
/// The kernel reads particles from packed records written by the drift pass, so that a
/// neighbour costs a cache miss or two, not one per field; most neighbours out of range
/// cost only this half line.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(32))]
pub(crate) struct Sphere {
    pub x: Vec3,
    pub r: f64,
}

/// What a contact reads of a particle beyond [`Sphere`]: one cache line.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
pub(crate) struct Motion {
    pub v: Vec3,
    pub m: f64,
    pub w: Vec3,
    /// 1/|ω| (0 when not spinning).
    pub s: f64,
}

/// The packed records of one particle.
#[inline(always)]
pub(crate) fn packed(x: Vec3, r: f64, v: Vec3, m: f64, w: Vec3) -> (Sphere, Motion) {
    let (sphere, mut motion) = packed_without_spin(x, r, v, m, w);
    motion.s = inverse_spin(&w);
    (sphere, motion)
}

/// [`packed`] with 1/|ω| left for [`fill_inverse_spins`]: a square root and a division per
/// particle overlap far better in a short loop of their own than inside a long one.
#[inline(always)]
pub(crate) fn packed_without_spin(x: Vec3, r: f64, v: Vec3, m: f64, w: Vec3) -> (Sphere, Motion) {
    (Sphere { x, r }, Motion { v, m, w, s: 0.0 })
}

/// Sets 1/|ω| of records made by [`packed_without_spin`].
#[inline(always)]
pub(crate) fn fill_inverse_spins(motion: &mut [Motion]) {
    for m in motion {
        m.s = inverse_spin(&m.w);
    }
}

/// Contacts evaluated together (the batch's arrays stay in L1).
pub(crate) const BATCH: usize = 64;

/// How many pairs ahead the neighbour records are prefetched (the out-of-order window alone
/// covers about one chunk; 24–128 measured alike, all better than none).
const PREFETCH_PAIRS: usize = 32;

/// Pairs of a block range-tested together (a power of two).
const ROW_CHUNK: usize = 32;

/// Inputs of the pair kernel, shared by every task.
pub(crate) struct PairKernel<'a> {
    /// The particles, packed (see [`Sphere`]).
    pub sphere: &'a [Sphere],
    pub motion: &'a [Motion],
    pub material: &'a [u16],
    /// Law constants per material pair, `laws[a * n_mat + b]`.
    pub laws: &'a [LawConstants],
    pub n_mat: usize,
    pub row_start: &'a [u32],
    /// First and second particle of each pair.
    pub pair_i: &'a [u32],
    pub pair_j: &'a [u32],
    /// Share slot of each pair that crosses blocks, and the first slot of each block
    /// (see `NeighborList::ensure_cross`).
    pub cross_slot: &'a [u32],
    pub block_slot_start: &'a [u32],
    /// Largest JKR cut-off gap, m.
    pub gap: f64,
    /// Increment of the tangential springs (0 when only evaluating forces).
    pub dt: f64,
    pub gravity: Vec3,
}

/// One pair as the law reads it.
#[derive(Clone, Copy)]
struct PairInput {
    /// x_i − x_j.
    d: Vec3,
    dist2: f64,
    ri: f64,
    rj: f64,
    mi: f64,
    mj: f64,
    vi: Vec3,
    vj: Vec3,
    wi: Vec3,
    wj: Vec3,
    /// 1/|ω_i|, 1/|ω_j|.
    si: f64,
    sj: f64,
    /// Tangential history before the step.
    xi: Vec3,
    law: LawConstants,
}

/// What a pair gives.
#[derive(Clone, Copy, Default)]
struct PairOutput {
    force: Vec3,
    torque_i: Vec3,
    torque_j: Vec3,
    history: Vec3,
}

/// Contact geometry of a pair in range, with the lever arms of i and j.
#[inline(always)]
fn geometry(q: &PairInput) -> (ContactGeometry, f64, f64) {
    let dist = q.dist2.sqrt();
    let n = q.d * (1.0 / dist);
    let delta = q.ri + q.rj - dist;
    let arm_i = q.ri - 0.5 * delta;
    let arm_j = q.rj - 0.5 * delta;
    let v_rel = q.vi - q.vj - (q.wi * arm_i + q.wj * arm_j).cross(&n);
    let g = ContactGeometry {
        overlap: delta,
        normal: n,
        relative_velocity: v_rel,
        r_star: q.ri * q.rj / (q.ri + q.rj),
        m_star: q.mi * q.mj / (q.mi + q.mj),
    };
    (g, arm_i, arm_j)
}

/// Torques on i and j: the tangential force's moment plus rolling resistance.
#[inline(always)]
fn torques(
    q: &PairInput,
    n: &Vec3,
    tangential: &Vec3,
    repulsive: f64,
    arm_i: f64,
    arm_j: f64,
) -> (Vec3, Vec3) {
    let tq = n.cross(tangential);
    let mu_r = q.law.pair.rolling_friction;
    (
        -tq * arm_i + rolling_torque_with_inverse_spin(mu_r, repulsive, arm_i, &q.wi, q.si),
        -tq * arm_j + rolling_torque_with_inverse_spin(mu_r, repulsive, arm_j, &q.wj, q.sj),
    )
}

/// The scalar law for one pair in range (the path of contacts whose cube root needs the
/// slow routine). `None`: no force.
fn pair_scalar(q: &PairInput, dt: f64) -> Option<PairOutput> {
    let (g, arm_i, arm_j) = geometry(q);
    let (a, x) = contact::contact_radius(&q.law, g.overlap, g.r_star)?;
    Some(pair_with_radius(q, &g, arm_i, arm_j, a, x, dt))
}

/// The scalar law for one pair from its geometry and contact radius on (the path of sliding
/// contacts, whose geometry and radius the batch has found already).
fn pair_with_radius(
    q: &PairInput,
    g: &ContactGeometry,
    arm_i: f64,
    arm_j: f64,
    a: f64,
    x: f64,
    dt: f64,
) -> PairOutput {
    let mut history = q.xi;
    let c = contact::finish(&contact::stick(&q.law, g, a, x, q.xi, dt), &mut history);
    let (torque_i, torque_j) = torques(
        q,
        &g.normal,
        &c.tangential,
        c.repulsive_normal,
        arm_i,
        arm_j,
    );
    PairOutput {
        force: c.force,
        torque_i,
        torque_j,
        history,
    }
}

/// Structure-of-arrays columns of a batch.
type Col = [f64; BATCH];
type Col3 = [[f64; BATCH]; 3];

#[inline(always)]
fn get3(c: &Col3, k: usize) -> Vec3 {
    Vec3::new(c[0][k], c[1][k], c[2][k])
}

#[inline(always)]
fn set3(c: &mut Col3, k: usize, v: &Vec3) {
    c[0][k] = v.x;
    c[1][k] = v.y;
    c[2][k] = v.z;
}

/// The inputs of up to [`BATCH`] contacts.
struct BatchIn {
    d: Col3,
    dist2: Col,
    ri: Col,
    rj: Col,
    mi: Col,
    mj: Col,
    vi: Col3,
    vj: Col3,
    wi: Col3,
    wj: Col3,
    si: Col,
    sj: Col,
    xi: Col3,
    e_star: Col,
    g_star: Col,
    damping: Col,
    static_friction: Col,
    rolling_friction: Col,
    surface_energy: Col,
    sqrt_4_pi_gamma_over_e: Col,
    sqrt_pi_gamma_e: Col,
    sqrt_st_over_sn: Col,
}

/// What the first stage of the batched law leaves for the second: geometry and contact
/// radius of each contact.
struct BatchMid {
    normal: Col3,
    overlap: Col,
    relative_velocity: Col3,
    r_star: Col,
    m_star: Col,
    arm_i: Col,
    arm_j: Col,
    a: Col,
    x: Col,
    ok: [bool; BATCH],
}

impl BatchMid {
    /// Geometry of contact `k` and the lever arms of i and j.
    #[inline(always)]
    fn geometry(&self, k: usize) -> (ContactGeometry, f64, f64) {
        let g = ContactGeometry {
            overlap: self.overlap[k],
            normal: get3(&self.normal, k),
            relative_velocity: get3(&self.relative_velocity, k),
            r_star: self.r_star[k],
            m_star: self.m_star[k],
        };
        (g, self.arm_i[k], self.arm_j[k])
    }
}

/// The outputs of a batch; `scalar[k]`: evaluate contact k again with the scalar law.
struct BatchOut {
    force: Col3,
    torque_i: Col3,
    torque_j: Col3,
    history: Col3,
    scalar: [bool; BATCH],
}

/// Contacts gathered for evaluation.
pub(crate) struct Batch {
    n: usize,
    /// Pair index, local to the task's slices.
    pair: [u32; BATCH],
    /// Row (first particle), local to the task's slices.
    row: [u32; BATCH],
    /// Second particle, local to the task's slices (beyond them when ≥ their length).
    second: [u32; BATCH],
    /// Index of the contact's law constants in the kernel's table.
    law: [u32; BATCH],
    any_jkr: bool,
    any_hertz: bool,
    input: BatchIn,
    mid: BatchMid,
    out: BatchOut,
}

const Z: Col = [0.0; BATCH];
const Z3: Col3 = [Z; 3];

impl Batch {
    /// Empty again (the columns keep stale values: only the first `n` contacts are read).
    fn clear(&mut self) {
        self.n = 0;
        self.any_jkr = false;
        self.any_hertz = false;
    }

    fn new() -> Self {
        Batch {
            n: 0,
            pair: [0; BATCH],
            row: [0; BATCH],
            second: [0; BATCH],
            law: [0; BATCH],
            any_jkr: false,
            any_hertz: false,
            input: BatchIn {
                d: Z3,
                dist2: Z,
                ri: Z,
                rj: Z,
                mi: Z,
                mj: Z,
                vi: Z3,
                vj: Z3,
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
                history: Z3,
                scalar: [false; BATCH],
            },
        }
    }

    /// Adds a contact whose law is `laws[law]` (`q.law` is not copied: see [`Batch::evaluate`]).
    fn push(&mut self, pair: usize, row: usize, second: usize, law: usize, q: &PairInput) {
        let k = self.n;
        self.pair[k] = pair as u32;
        self.row[k] = row as u32;
        self.second[k] = second as u32;
        self.law[k] = law as u32;
        self.any_jkr |= q.law.jkr();
        self.any_hertz |= !q.law.jkr();
        let b = &mut self.input;
        set3(&mut b.d, k, &q.d);
        b.dist2[k] = q.dist2;
        b.ri[k] = q.ri;
        b.rj[k] = q.rj;
        b.mi[k] = q.mi;
        b.mj[k] = q.mj;
        set3(&mut b.vi, k, &q.vi);
        set3(&mut b.vj, k, &q.vj);
        set3(&mut b.wi, k, &q.wi);
        set3(&mut b.wj, k, &q.wj);
        b.si[k] = q.si;
        b.sj[k] = q.sj;
        set3(&mut b.xi, k, &q.xi);
        self.n += 1;
    }

    /// Runs the law over the batch. A batch whose contacts share one law (the usual case:
    /// neighbours are mostly of one layer) reads it as a constant; otherwise the constants
    /// are first laid out per contact.
    fn evaluate(&mut self, laws: &[LawConstants], dt: f64) {
        let n = self.n;
        let first = self.law[0];
        let law = &laws[first as usize];
        if self.law[..n].iter().all(|&l| l == first) {
            return self.run::<true>(law, dt);
        }
        let b = &mut self.input;
        for (k, &l) in self.law[..n].iter().enumerate() {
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
        self.run::<false>(law, dt);
    }

    /// [`evaluate`] for the normal laws present in the batch.
    fn run<const UNIFORM: bool>(&mut self, law: &LawConstants, dt: f64) {
        let (n, input, mid, out) = (self.n, &self.input, &mut self.mid, &mut self.out);
        match (self.any_jkr, self.any_hertz) {
            (true, false) => evaluate::<JKR, UNIFORM>(input, law, mid, out, n, dt),
            (false, _) => evaluate::<HERTZ, UNIFORM>(input, law, mid, out, n, dt),
            (true, true) => evaluate::<MIXED, UNIFORM>(input, law, mid, out, n, dt),
        }
    }
}

impl BatchIn {
    /// Contact `k` with the law `law`.
    #[inline(always)]
    fn get_with(&self, k: usize, law: LawConstants) -> PairInput {
        PairInput {
            d: get3(&self.d, k),
            dist2: self.dist2[k],
            ri: self.ri[k],
            rj: self.rj[k],
            mi: self.mi[k],
            mj: self.mj[k],
            vi: get3(&self.vi, k),
            vj: get3(&self.vj, k),
            wi: get3(&self.wi, k),
            wj: get3(&self.wj, k),
            si: self.si[k],
            sj: self.sj[k],
            xi: get3(&self.xi, k),
            law,
        }
    }

    /// The law constants of contact `k`, from the per-contact columns.
    #[inline(always)]
    fn law(&self, k: usize) -> LawConstants {
        LawConstants {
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
const HERTZ: u8 = 0;
const JKR: u8 = 1;
const MIXED: u8 = 2;

/// The law over a whole batch, branch-free (sliding and the slow cube root are flagged).
/// `UNIFORM`: every contact's law is `law`; otherwise each reads its own from the columns.
/// Three loops, geometry, contact radius, forces: the law is a long chain of divisions and
/// square roots, and short loop bodies let the processor overlap more contacts (llvm-mca:
/// the contact radius alone is bound by the divider's throughput, no longer by the chain's
/// latency). The operations and their order per contact are the scalar law's.
#[inline(never)]
fn evaluate<const MODE: u8, const UNIFORM: bool>(
    input: &BatchIn,
    law: &LawConstants,
    mid: &mut BatchMid,
    out: &mut BatchOut,
    n: usize,
    dt: f64,
) {
    let n = n.min(BATCH);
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
        let (ti, tj) = torques(&q, &g.normal, &s.tangential, s.repulsive, arm_i, arm_j);
        set3(&mut out.force, k, &(s.normal + s.tangential));
        set3(&mut out.torque_i, k, &ti);
        set3(&mut out.torque_j, k, &tj);
        set3(&mut out.history, k, &s.history);
        out.scalar[k] = s.slides | !mid.ok[k];
    }
}

impl PairKernel<'_> {
    /// Rows `i0..i1` (whole blocks); the slices hold exactly those rows' pairs, share
    /// slots and particles. Returns the worst overlap ratio and its pair (first pair on
    /// ties, 0 when none overlaps).
    pub fn rows(
        &self,
        i0: usize,
        i1: usize,
        history: &mut [Vec3],
        shares: &mut [PairToJ],
        force: &mut [Vec3],
        torque: &mut [Vec3],
    ) -> (f64, usize) {
        if i1 - i0 > ROW_BLOCK {
            // Split on a block boundary: a task is a whole number of blocks.
            let mid = i0 + (i1 - i0).div_ceil(ROW_BLOCK) / 2 * ROW_BLOCK;
            let split = (self.row_start[mid] - self.row_start[i0]) as usize;
            let (h0, h1) = history.split_at_mut(split);
            let slots =
                self.block_slot_start[mid / ROW_BLOCK] - self.block_slot_start[i0 / ROW_BLOCK];
            let (o0, o1) = shares.split_at_mut(slots as usize);
            let (f0, f1) = force.split_at_mut(mid - i0);
            let (t0, t1) = torque.split_at_mut(mid - i0);
            let (a, b) = rayon::join(
                || self.rows(i0, mid, h0, o0, f0, t0),
                || self.rows(mid, i1, h1, o1, f1, t1),
            );
            return if b.0 > a.0 { b } else { a };
        }
        let mut out = Slices {
            base: self.row_start[i0] as usize,
            slot_base: self.block_slot_start[i0 / ROW_BLOCK] as usize,
            history,
            shares,
            force,
            torque,
            worst: Worst::NONE,
        };
        self.block(i0, i1, &mut out, &mut Batch::new());
        (out.worst.overlap / out.worst.radius, out.worst.pair)
    }

    /// The pairs of rows `i0..i1` (one task's whole blocks) into `out`.
    fn block(&self, i0: usize, i1: usize, out: &mut Slices<'_>, batch: &mut Batch) {
        let (sphere, motion) = (self.sphere, self.motion);
        for ((f, t), h) in out
            .force
            .iter_mut()
            .zip(out.torque.iter_mut())
            .zip(&motion[i0..i1])
        {
            *f = self.gravity * h.m;
            *t = Vec3::zeros();
        }
        // The block's pairs as one stream, in list order (rows are short, a few pairs each:
        // a loop per row would end in a mispredicted branch for nearly every particle).
        let (p0, p1) = (self.row_start[i0] as usize, self.row_start[i1] as usize);
        for c0 in (p0..p1).step_by(ROW_CHUNK) {
            let c1 = (c0 + ROW_CHUNK).min(p1);
            // First the range test alone, without branches: whether a pair is in range
            // is a coin toss for the branch predictor, and a loop without branches keeps
            // many neighbour loads in flight. Then the pairs out of range forget their
            // springs (stores only: their history is not read).
            let mut near = [0u32; ROW_CHUNK];
            let mut far = [0u32; ROW_CHUNK];
            let (mut n_near, mut n_far) = (0, 0);
            for k in c0..c1 {
                if let Some(&a) = self.pair_j.get(k + PREFETCH_PAIRS) {
                    // Addresses only (a prefetch reads nothing): no bounds check needed.
                    let a = a as usize;
                    crate::dem::prefetch(sphere.as_ptr().wrapping_add(a).cast());
                    crate::dem::prefetch(motion.as_ptr().wrapping_add(a).cast());
                }
                let (i, j) = (self.pair_i[k] as usize, self.pair_j[k] as usize);
                let (si, sj) = (&sphere[i], &sphere[j]);
                let reach = si.r + sj.r + self.gap;
                let in_range = (si.x - sj.x).norm_squared() < reach * reach;
                // The counts stay below ROW_CHUNK; the mask only spares a bounds check.
                near[n_near & (ROW_CHUNK - 1)] = k as u32;
                n_near += in_range as usize;
                far[n_far & (ROW_CHUNK - 1)] = (k - out.base) as u32;
                n_far += !in_range as usize;
                if j >= i1 {
                    // A block-crossing share is written again if the pair has a force.
                    out.shares[self.cross_slot[k] as usize - out.slot_base] = PairToJ::default();
                }
            }
            for &k in &far[..n_far] {
                out.history[k as usize] = Vec3::zeros();
            }
            for &k in &near[..n_near] {
                let k = k as usize;
                let (i, j) = (self.pair_i[k] as usize, self.pair_j[k] as usize);
                let (si, hi) = (&sphere[i], &motion[i]);
                let (sj, hj) = (&sphere[j], &motion[j]);
                let (ri, rj) = (si.r, sj.r);
                let kl = k - out.base;
                let d = si.x - sj.x;
                let dist2 = d.norm_squared();
                let law_index = self.material[i] as usize * self.n_mat + self.material[j] as usize;
                let law = self.laws[law_index];
                let touch = ri + rj;
                // Near or beyond touching (rare): decide exactly as the scalar law would
                // whether the pair exerts a force at all.
                if dist2 >= touch * touch * (1.0 - 1e-9) {
                    let delta = ri + rj - dist2.sqrt();
                    if !contact::in_force(&law, delta, ri * rj / (ri + rj)) {
                        out.history[kl] = Vec3::zeros();
                        continue;
                    }
                }
                let q = PairInput {
                    d,
                    dist2,
                    ri,
                    rj,
                    mi: hi.m,
                    mj: hj.m,
                    vi: hi.v,
                    vj: hj.v,
                    wi: hi.w,
                    wj: hj.w,
                    si: hi.s,
                    sj: hj.s,
                    xi: out.history[kl],
                    law,
                };
                batch.push(kl, i - i0, j - i0, law_index, &q);
                if batch.n == BATCH {
                    self.flush(batch, out);
                }
            }
        }
        self.flush(batch, out);
    }

    /// Evaluates the batch and adds its contacts to their rows, in order.
    fn flush(&self, b: &mut Batch, out: &mut Slices<'_>) {
        let n = b.n;
        if n == 0 {
            return;
        }
        b.evaluate(self.laws, self.dt);
        for k in 0..n {
            let kl = b.pair[k] as usize;
            let row = b.row[k] as usize;
            if b.out.scalar[k] && !self.redo(b, k) {
                // No force; the share of a block-crossing pair is zero already.
                out.history[kl] = Vec3::zeros();
            } else {
                let force = get3(&b.out.force, k);
                let torque_j = get3(&b.out.torque_j, k);
                out.force[row] += force;
                out.torque[row] += get3(&b.out.torque_i, k);
                out.history[kl] = get3(&b.out.history, k);
                let j = b.second[k] as usize;
                if j < out.force.len() {
                    // Same block: the second particle's share is added here.
                    out.force[j] -= force;
                    out.torque[j] += torque_j;
                } else {
                    out.shares[self.cross_slot[out.base + kl] as usize - out.slot_base] =
                        PairToJ { force, torque_j };
                }
            }
            // Overlap over the smaller radius, compared without dividing.
            let (overlap, radius) = (b.mid.overlap[k], b.input.ri[k].min(b.input.rj[k]));
            let w = &mut out.worst;
            if overlap * w.radius > w.overlap * radius {
                *w = Worst {
                    overlap,
                    radius,
                    pair: out.base + kl,
                };
            }
        }
        b.clear();
    }

    /// Contact `k`, flagged by the batch, by the scalar law; its result goes to the batch's
    /// output columns (false: the pair exerts no force). Out of line: the common path of
    /// [`PairKernel::flush`] then reads the columns only, never a result on the stack.
    #[inline(never)]
    fn redo(&self, b: &mut Batch, k: usize) -> bool {
        let q = b.input.get_with(k, self.laws[b.law[k] as usize]);
        let r = if b.mid.ok[k] {
            // Sliding: the batch's geometry and contact radius are the scalar law's.
            let (g, arm_i, arm_j) = b.mid.geometry(k);
            let (a, x) = (b.mid.a[k], b.mid.x[k]);
            Some(pair_with_radius(&q, &g, arm_i, arm_j, a, x, self.dt))
        } else {
            pair_scalar(&q, self.dt)
        };
        let Some(r) = r else { return false };
        set3(&mut b.out.force, k, &r.force);
        set3(&mut b.out.torque_i, k, &r.torque_i);
        set3(&mut b.out.torque_j, k, &r.torque_j);
        set3(&mut b.out.history, k, &r.history);
        true
    }
}

/// A task's share of the outputs (local indices) and its worst overlap so far.
struct Slices<'a> {
    /// Global index of the first pair of the slices.
    base: usize,
    /// Global index of the first share slot of the slices.
    slot_base: usize,
    history: &'a mut [Vec3],
    shares: &'a mut [PairToJ],
    force: &'a mut [Vec3],
    torque: &'a mut [Vec3],
    worst: Worst,
}

/// The largest overlap relative to the smaller radius so far, and its pair.
struct Worst {
    overlap: f64,
    radius: f64,
    pair: usize,
}

impl Worst {
    /// None yet: any positive overlap is worse.
    const NONE: Self = Worst {
        overlap: 0.0,
        radius: 1.0,
        pair: usize::MAX,
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::contact::{PairFactors, pair_force_with};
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
                    vi: vi * 0.2,
                    vj: vj * 0.2,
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

    #[test]
    fn batch_gives_the_scalar_law_bit_for_bit() {
        let dt = 1.4e-5;
        let (mut vector, mut fallback, mut sliding) = (0, 0, 0);
        for (seed, mode) in [(1, MIXED), (2, JKR), (3, HERTZ)] {
            let pairs: Vec<PairInput> = random_pairs(300, seed)
                .into_iter()
                .filter(|q| mode == MIXED || q.law.jkr() == (mode == JKR))
                .filter(|q| {
                    let (g, _, _) = geometry(q);
                    contact::contact_radius(&q.law, g.overlap, g.r_star).is_some()
                })
                .collect();
            // One law per batch (JKR, Hertz) reads it as a constant, mixed batches per contact.
            let laws = [law(0.0), law(2.79)];
            for chunk in pairs.chunks(BATCH) {
                let mut b = Batch::new();
                for (k, q) in chunk.iter().enumerate() {
                    b.push(k, 0, 1 << 20, q.law.jkr() as usize, q);
                }
                b.evaluate(&laws, dt);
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
                }
            }
        }
        // Both paths were exercised: sticking contacts in the batch, sliding ones scalar.
        assert!(
            vector > 200 && fallback > 20 && sliding > 20,
            "{vector} batched, {fallback} scalar, {sliding} of them sliding"
        );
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
}
