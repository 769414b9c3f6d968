//! The pair kernel: the force of every neighbour-list pair, in batches that vectorise.
//!
//! Rows (the pairs (i, j > i) of particle i) are taken in blocks of [`ROW_BLOCK`] rows, split
//! recursively into disjoint slices, so tasks share nothing and need no atomics. A pair whose
//! two particles lie in the same block adds its force to both at once; a pair that crosses
//! blocks leaves the second particle's share for the gather. A block's pairs run as one stream
//! in list order (rows are short: a few pairs each), range-tested four at a time; the pairs in
//! force are packed, with the geometry the test found, into a [`Batch`] of up to [`BATCH`]
//! contacts, whose other inputs are transposed from the particles' records into a structure
//! of arrays; the contact law runs over the batch without branches, which the compiler turns
//! into SIMD. Contacts that slide, or whose cube root needs the slow routine, are evaluated
//! again one at a time by the scalar law. Every operation is the scalar law's, in the same
//! order: batching changes no bit of a contact's force. Each particle's force is summed in a
//! fixed order (gravity, then its block's pairs in list order, then the block-crossing
//! shares), which depends on the particle count only, never on the thread count.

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

/// Pairs of a block range-tested together (the bits of a `u32` mask).
const ROW_CHUNK: usize = 32;

/// The set bits of `m`, lowest first.
#[inline(always)]
fn bits(mut m: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (m != 0).then(|| {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            l
        })
    })
}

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
    /// The law of every pair when all particles are of one material (then no contact
    /// looks its law up).
    pub one_law: Option<u32>,
    /// Largest JKR cut-off gap, m.
    pub gap: f64,
    /// Increment of the tangential springs (0 when only evaluating forces).
    pub dt: f64,
    pub gravity: Vec3,
    /// Overlaps beyond this fraction of the smaller radius are tracked pair by pair for the
    /// worst one (a little below the caller's limit, so that every overlap the caller's
    /// ratio test would reject is tracked).
    pub watch: f64,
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
    /// v_i − v_j.
    dv: Vec3,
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
    let v_rel = q.dv - (q.wi * arm_i + q.wj * arm_j).cross(&n);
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

/// The inputs of up to [`BATCH`] contacts (see [`PairInput`]).
struct BatchIn {
    d: Col3,
    ri: Col,
    rj: Col,
    mi: Col,
    mj: Col,
    dv: Col3,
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
    input: BatchIn,
    mid: BatchMid,
    out: BatchOut,
}

thread_local! {
    /// One batch per thread, reused by every block it runs: zeroing a new one (~28 KB) for
    /// each block of rows cost about 1 % of a step.
    static TASK_BATCH: std::cell::RefCell<Box<Batch>> = std::cell::RefCell::new(Box::new(Batch::new()));
}

const Z: Col = [0.0; BATCH];
const Z3: Col3 = [Z; 3];

impl Batch {
    /// Empty again (the columns keep stale values: only the first `n` contacts are read).
    fn clear(&mut self) {
        self.n = 0;
    }

    fn new() -> Self {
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
                history: Z3,
                scalar: [false; BATCH],
            },
        }
    }

    /// Adds a contact whose law is `laws[law]`; its inputs are copied by [`Batch::fill`].
    #[inline(always)]
    #[cfg(test)]
    fn push(&mut self, pair: usize, row: usize, second: usize, law: usize) {
        let k = self.n & (BATCH - 1);
        self.pair[k] = pair as u32;
        self.row[k] = row as u32;
        self.second[k] = second as u32;
        self.law[k] = law as u32;
        self.n += 1;
    }

    /// The law of each contact: `laws[material[i] * n_mat + material[j]]` for its particles
    /// (rows `i0 + row` and `i0 + second`).
    fn locate(&mut self, kernel: &PairKernel<'_>, i0: usize) {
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
    fn fill(&mut self, i0: usize, motion: &[Motion], history: &[Vec3]) {
        let n = self.n.min(BATCH);
        let mut k = 0;
        #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
        {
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
                    // (every index is at most `i0 + last`), and `k + 4 <= BATCH`.
                    unsafe { avx::fill4(&mut self.input, k, m(i), m(j)) };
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
    fn evaluate(&mut self, laws: &[LawConstants], dt: f64, one: Option<u32>) {
        if let Some(one) = one {
            let law = &laws[one as usize];
            return self.run::<true>(law, law.jkr(), !law.jkr(), dt);
        }
        let n = self.n;
        let first = self.law[0];
        let law = &laws[first as usize];
        if self.law[..n].iter().all(|&l| l == first) {
            return self.run::<true>(law, law.jkr(), !law.jkr(), dt);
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
        self.run::<false>(law, any_jkr, any_hertz, dt);
    }

    /// [`evaluate`] for the normal laws present in the batch.
    fn run<const UNIFORM: bool>(&mut self, law: &LawConstants, jkr: bool, hertz: bool, dt: f64) {
        let (input, mid, out) = (&self.input, &mut self.mid, &mut self.out);
        match (jkr, hertz) {
            (true, false) => evaluate::<JKR, UNIFORM>(input, law, mid, out, dt),
            (false, _) => evaluate::<HERTZ, UNIFORM>(input, law, mid, out, dt),
            (true, true) => evaluate::<MIXED, UNIFORM>(input, law, mid, out, dt),
        }
    }
}

impl BatchIn {
    /// Contact `k` with the law `law`.
    #[inline(always)]
    fn get_with(&self, k: usize, law: LawConstants) -> PairInput {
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
    /// ties; 0 when no overlap came near the limit, see [`PairKernel::watch`]).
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
            row_base: i0,
            base: self.row_start[i0] as usize,
            slot_base: self.block_slot_start[i0 / ROW_BLOCK] as usize,
            history,
            shares,
            force,
            torque,
            worst: Worst::NONE,
        };
        TASK_BATCH.with_borrow_mut(|batch| {
            batch.clear();
            self.block(i0, i1, &mut out, batch)
        });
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
            // The shares of block-crossing pairs are cleared first (written again if the
            // pair has a force).
            let (pi, pj) = (&self.pair_i[c0..c1], &self.pair_j[c0..c1]);
            let len = self.pair_j.len();
            for &a in &self.pair_j[(c0 + PREFETCH_PAIRS).min(len)..(c1 + PREFETCH_PAIRS).min(len)] {
                // Addresses only (a prefetch reads nothing): no bounds check needed.
                let a = a as usize;
                crate::dem::prefetch(sphere.as_ptr().wrapping_add(a).cast());
                crate::dem::prefetch(motion.as_ptr().wrapping_add(a).cast());
            }
            let n = c1 - c0;
            let crossing = pj
                .iter()
                .enumerate()
                .fold(0u32, |m, (l, &j)| m | ((j as usize >= i1) as u32) << l);
            for l in bits(crossing) {
                out.shares[self.cross_slot[c0 + l] as usize - out.slot_base] = PairToJ::default();
            }
            // The range test, pairs in range and in force going straight into the batch with
            // their geometry; the rest forget their springs (stores only: their history is
            // not read), after the chunk.
            let mut pushed = 0u32;
            let mut l = 0;
            #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
            {
                // One bounds check for the chunk instead of one per record.
                let last = pi.iter().chain(pj).fold(0, |a, &b| a.max(b));
                if n > 0 && (last as usize) < sphere.len() {
                    while l + 4 <= n {
                        if batch.n > BATCH - 4 {
                            self.flush(batch, out);
                        }
                        let pair = c0 + l - out.base;
                        // SAFETY: four pairs from `l` whose indices are at most `last`, and
                        // room for four contacts in the batch.
                        let m = unsafe { avx::take4(self, batch, &pi[l..], &pj[l..], pair, i0) };
                        pushed |= m << l;
                        l += 4;
                    }
                }
            }
            for l in l..n {
                if batch.n == BATCH {
                    self.flush(batch, out);
                }
                let taken = self.take1(batch, pi[l], pj[l], c0 + l - out.base, i0);
                pushed |= (taken as u32) << l;
            }
            let all = u32::MAX >> (ROW_CHUNK - n);
            for l in bits(all & !pushed) {
                out.history[c0 + l - out.base] = Vec3::zeros();
            }
        }
        self.flush(batch, out);
    }

    /// Whether pair (i, j), in range and near or beyond touching, exerts a force, decided
    /// exactly as the scalar law would (rare: out of line).
    #[inline(never)]
    fn in_force_exact(&self, i: usize, j: usize) -> bool {
        let law = self.material[i] as usize * self.n_mat + self.material[j] as usize;
        let (si, sj) = (&self.sphere[i], &self.sphere[j]);
        let delta = si.r + sj.r - (si.x - sj.x).norm_squared().sqrt();
        contact::in_force(&self.laws[law], delta, si.r * sj.r / (si.r + sj.r))
    }

    /// The range test of pair `pair` (local to the task's slices) of particles `i`, `j`:
    /// in range (closer than their radii plus the cut-off gap) and, near or beyond
    /// touching, in force, it goes into the batch (which has room) with its geometry, rows
    /// local from `i0`. Returns whether it did.
    #[inline(always)]
    fn take1(&self, b: &mut Batch, i: u32, j: u32, pair: usize, i0: usize) -> bool {
        let (i, j) = (i as usize, j as usize);
        let (si, sj) = (&self.sphere[i], &self.sphere[j]);
        let (touch, dist2) = (si.r + sj.r, (si.x - sj.x).norm_squared());
        let reach = touch + self.gap;
        if dist2 >= reach * reach
            || (dist2 >= touch * touch * (1.0 - 1e-9) && !self.in_force_exact(i, j))
        {
            return false;
        }
        let k = b.n.min(BATCH - 1);
        set3(&mut b.input.d, k, &(si.x - sj.x));
        (b.input.ri[k], b.input.rj[k]) = (si.r, sj.r);
        (b.pair[k], b.row[k], b.second[k]) = (pair as u32, (i - i0) as u32, (j - i0) as u32);
        b.n += 1;
        true
    }

    /// [`PairKernel::take1`] for four pairs (see `avx::take4`).
    #[inline(never)]
    #[cold]
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    fn take4_slowly(&self, b: &mut Batch, pi: &[u32], pj: &[u32], pair: usize, i0: usize) -> u32 {
        (0..4).fold(0, |m, l| {
            m | (self.take1(b, pi[l], pj[l], pair + l, i0) as u32) << l
        })
    }

    /// Evaluates the batch and adds its contacts to their rows, in order.
    fn flush(&self, b: &mut Batch, out: &mut Slices<'_>) {
        let n = b.n;
        if n == 0 {
            return;
        }
        if self.one_law.is_none() {
            b.locate(self, out.row_base);
        }
        b.fill(out.row_base, self.motion, out.history);
        b.evaluate(self.laws, self.dt, self.one_law);
        // Torques cut to the forces' length: one bounds check serves both.
        let rows = out.force.len();
        let (out_force, out_torque) = (&mut *out.force, &mut out.torque[..rows]);
        for k in 0..n {
            let kl = b.pair[k] as usize;
            let row = b.row[k] as usize;
            if b.out.scalar[k] && !self.redo(b, k) {
                // No force; the share of a block-crossing pair is zero already.
                out.history[kl] = Vec3::zeros();
            } else {
                let force = get3(&b.out.force, k);
                let torque_j = get3(&b.out.torque_j, k);
                out_force[row] += force;
                out_torque[row] += get3(&b.out.torque_i, k);
                out.history[kl] = get3(&b.out.history, k);
                let j = b.second[k] as usize;
                if j < rows {
                    // Same block: the second particle's share is added here.
                    out_force[j] -= force;
                    out_torque[j] += torque_j;
                } else {
                    out.shares[self.cross_slot[out.base + kl] as usize - out.slot_base] =
                        PairToJ { force, torque_j };
                }
            }
        }
        // The worst overlap, pair by pair, only in a batch with one beyond the watch: a
        // tie or a worse overlap than the caller's limit is always found, the rest of the
        // time the ratio is of no interest.
        let radius = |k: usize| b.input.ri[k].min(b.input.rj[k]);
        let watched = (0..n.min(BATCH)).fold(false, |a, k| {
            a | (b.mid.overlap[k] > self.watch * radius(k))
        });
        if watched {
            for k in 0..n.min(BATCH) {
                // Overlap over the smaller radius, compared without dividing.
                let (overlap, radius) = (b.mid.overlap[k], radius(k));
                let w = &mut out.worst;
                if overlap * w.radius > w.overlap * radius {
                    *w = Worst {
                        overlap,
                        radius,
                        pair: out.base + b.pair[k] as usize,
                    };
                }
            }
        }
        b.clear();
    }

    /// Contact `k`, flagged by the batch, by the scalar law; its result goes to the batch's
    /// output columns (false: the pair exerts no force). Out of line: the common path of
    /// [`PairKernel::flush`] then reads the columns only, never a result on the stack.
    #[inline(never)]
    fn redo(&self, b: &mut Batch, k: usize) -> bool {
        let law = self.one_law.unwrap_or(b.law[k]);
        let q = b.input.get_with(k, self.laws[law as usize]);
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
    /// Index of the first row of the slices.
    row_base: usize,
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

/// The range test and the batch's fill, four pairs at a time, with 256-bit vectors.
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
mod avx {
    use super::{BATCH, Batch, BatchIn, Col, PairKernel};
    use std::arch::x86_64::*;

    /// Four rows of four doubles (`p[c]`, 16-byte aligned) as four columns.
    ///
    /// # Safety
    /// Each `p[c]` points at four readable, 16-byte aligned doubles.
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
    #[cfg(target_feature = "avx2")]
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
    /// has room for four contacts.
    #[cfg(target_feature = "avx2")]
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

    #[inline(always)]
    fn store(c: &mut Col, k: usize, v: __m256d) {
        let c = &mut c[k..k + 4];
        // SAFETY: `c` holds four doubles.
        unsafe { _mm256_storeu_pd(c.as_mut_ptr(), v) }
    }

    /// Contacts `k..k + 4` of a batch from the motion records `(v, m, w, 1/|ω|)` of their
    /// first (`mi`) and second (`mj`) particles. The differences are the scalar fill's,
    /// lane by lane.
    ///
    /// # Safety
    /// `mi`, `mj` point at [`super::Motion`]s.
    #[inline(always)]
    pub(super) unsafe fn fill4(
        b: &mut BatchIn,
        k: usize,
        mi: [*const f64; 4],
        mj: [*const f64; 4],
    ) {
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
        for c in 0..3 {
            // SAFETY: lane-wise arithmetic.
            let dv = unsafe { _mm256_sub_pd(vi[c], vj[c]) };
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
                    b.push_input(k, q.law.jkr() as usize, q);
                }
                b.evaluate(&laws, dt, None);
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
            #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
            {
                let mut four = Batch::new();
                // SAFETY: four pairs of valid indices; an empty batch has room.
                let m = unsafe { avx::take4(&kernel, &mut four, &pi[g..], &pj[g..], g, i0) };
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
                touching_any |=
                    near && (si.x - sj.x).norm_squared() >= touch * touch * (1.0 - 1e-9);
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
        let mut b = Batch::new();
        // An odd count: groups of four and a remainder.
        let contacts: Vec<(usize, usize, usize)> =
            (0..23).map(|k| (3 * k + 1, k % 7, 7 + k)).collect();
        for &(pair, row, second) in &contacts {
            b.push(pair, row, second, 0);
        }
        let i0 = 2;
        b.fill(i0, &motion, &history);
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
}
