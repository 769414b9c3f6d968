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

use crate::dem::contact::{self, ContactGeometry, LawConstants, rolling::inverse_spin};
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
    /// The second particle's share of its rolling limit, N·m (implicit rolling only).
    pub rolling_j: f64,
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
    /// Take the AVX2 paths (only where the processor has AVX2: see
    /// [`crate::dem::VectorUnits`]).
    pub avx2: bool,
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
    /// Shares of i's and j's rolling limits (implicit rolling; zero otherwise).
    rolling_i: f64,
    rolling_j: f64,
    history: Vec3,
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
    /// Written only under implicit rolling.
    rolling_i: Col,
    rolling_j: Col,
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

impl PairKernel<'_> {
    /// Rows `i0..i1` (whole blocks); `out` holds exactly those rows' pairs, share slots and
    /// particles. Returns the worst overlap ratio and its pair (first pair on ties; 0 when no
    /// overlap came near the limit, see [`PairKernel::watch`]).
    pub fn rows(&self, i0: usize, i1: usize, out: RowOutputs<'_>) -> (f64, usize) {
        if i1 - i0 > ROW_BLOCK {
            // Split on a block boundary: a task is a whole number of blocks.
            let mid = i0 + (i1 - i0).div_ceil(ROW_BLOCK) / 2 * ROW_BLOCK;
            let pairs = (self.row_start[mid] - self.row_start[i0]) as usize;
            let slots =
                self.block_slot_start[mid / ROW_BLOCK] - self.block_slot_start[i0 / ROW_BLOCK];
            let (o0, o1) = out.split(pairs, slots as usize, mid - i0);
            let (a, b) = rayon::join(|| self.rows(i0, mid, o0), || self.rows(mid, i1, o1));
            return if b.0 > a.0 { b } else { a };
        }
        let RowOutputs {
            history,
            shares,
            force,
            torque,
            rolling,
        } = out;
        let mut out = Slices {
            row_base: i0,
            base: self.row_start[i0] as usize,
            slot_base: self.block_slot_start[i0 / ROW_BLOCK] as usize,
            history,
            shares,
            force,
            torque,
            rolling,
            worst: Worst::NONE,
        };
        TASK_BATCH.with_borrow_mut(|batch| {
            batch.clear();
            self.block(i0, i1, &mut out, batch)
        });
        (out.worst.overlap / out.worst.radius, out.worst.pair)
    }

    /// The pairs of rows `i0..i1` (one task's whole blocks) into `out`, on the AVX2 path
    /// where the kernel may take it.
    fn block(&self, i0: usize, i1: usize, out: &mut Slices<'_>, batch: &mut Batch) {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the processor has AVX2.
            return unsafe { self.block_avx2(i0, i1, out, batch) };
        }
        self.block_with::<false>(i0, i1, out, batch)
    }

    /// [`PairKernel::block`] compiled for AVX2, whatever the build's target.
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2")]
    unsafe fn block_avx2(&self, i0: usize, i1: usize, out: &mut Slices<'_>, batch: &mut Batch) {
        self.block_with::<true>(i0, i1, out, batch)
    }

    /// [`PairKernel::block`]; `AVX2`: range-test four pairs at a time with 256-bit vectors
    /// (only inside [`PairKernel::block_avx2`]).
    #[inline(always)]
    fn block_with<const AVX2: bool>(
        &self,
        i0: usize,
        i1: usize,
        out: &mut Slices<'_>,
        batch: &mut Batch,
    ) {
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
        out.rolling.fill(0.0);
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
            #[cfg(target_arch = "x86_64")]
            if AVX2 {
                // One bounds check for the chunk instead of one per record.
                let last = pi.iter().chain(pj).fold(0, |a, &b| a.max(b));
                if n > 0 && (last as usize) < sphere.len() {
                    while l + 4 <= n {
                        if batch.n > BATCH - 4 {
                            self.flush(batch, out);
                        }
                        let pair = c0 + l - out.base;
                        // SAFETY: four pairs from `l` whose indices are at most `last`, room
                        // for four contacts in the batch, and AVX2 (`AVX2` is set only in
                        // `block_avx2`).
                        let m =
                            unsafe { batch_avx::take4(self, batch, &pi[l..], &pj[l..], pair, i0) };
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

    /// [`PairKernel::take1`] for four pairs (see `batch_avx::take4`).
    #[inline(never)]
    #[cold]
    #[cfg(target_arch = "x86_64")]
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
        b.fill(out.row_base, self.motion, out.history, self.avx2);
        b.evaluate(self.laws, self.dt, self.one_law, self.avx2);
        // Torques cut to the forces' length: one bounds check serves both.
        let rows = out.force.len();
        let (out_force, out_torque) = (&mut *out.force, &mut out.torque[..rows]);
        // Rolling limits only under implicit rolling (the slice is empty otherwise).
        let implicit = !out.rolling.is_empty();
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
                let rolling_j = if implicit { b.out.rolling_j[k] } else { 0.0 };
                if implicit {
                    out.rolling[row] += b.out.rolling_i[k];
                }
                let j = b.second[k] as usize;
                if j < rows {
                    // Same block: the second particle's share is added here.
                    out_force[j] -= force;
                    out_torque[j] += torque_j;
                    if implicit {
                        out.rolling[j] += rolling_j;
                    }
                } else {
                    out.shares[self.cross_slot[out.base + kl] as usize - out.slot_base] = PairToJ {
                        force,
                        torque_j,
                        rolling_j,
                    };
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
        b.out.rolling_i[k] = r.rolling_i;
        b.out.rolling_j[k] = r.rolling_j;
        set3(&mut b.out.history, k, &r.history);
        true
    }
}

/// What the kernel writes for a range of rows: the springs of their pairs, the shares of
/// their block-crossing pairs, and per row its force, torque and (implicit rolling only; empty
/// otherwise) rolling limit.
pub(crate) struct RowOutputs<'a> {
    pub history: &'a mut [Vec3],
    pub shares: &'a mut [PairToJ],
    pub force: &'a mut [Vec3],
    pub torque: &'a mut [Vec3],
    pub rolling: &'a mut [f64],
}

impl<'a> RowOutputs<'a> {
    /// The outputs of the first `rows` rows (with their `pairs` pairs and `slots` share
    /// slots), and of the rest.
    fn split(self, pairs: usize, slots: usize, rows: usize) -> (Self, Self) {
        let (h0, h1) = self.history.split_at_mut(pairs);
        let (o0, o1) = self.shares.split_at_mut(slots);
        let (f0, f1) = self.force.split_at_mut(rows);
        let (t0, t1) = self.torque.split_at_mut(rows);
        let (l0, l1) = self.rolling.split_at_mut(rows.min(self.rolling.len()));
        (
            RowOutputs {
                history: h0,
                shares: o0,
                force: f0,
                torque: t0,
                rolling: l0,
            },
            RowOutputs {
                history: h1,
                shares: o1,
                force: f1,
                torque: t1,
                rolling: l1,
            },
        )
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
    /// Rolling limits per row (implicit rolling; empty otherwise).
    rolling: &'a mut [f64],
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

mod batch;
#[cfg(target_arch = "x86_64")]
mod batch_avx;
mod law;
#[cfg(test)]
mod tests;

use law::{pair_scalar, pair_with_radius};
