//! Stage: velocity Verlet's half kicks and drift, and the drift's guards (domain, finiteness,
//! displacement since the neighbour build).

use super::Simulation;
use crate::dem::contact::rolling::dry_spin;
use crate::dem::kernel::{Motion, Sphere, fill_inverse_spins, packed_without_spin};
use crate::dem::mesh::Vec3;
use crate::error::{Error, Result};
use rayon::prelude::*;

/// The opening half kick and drift of the coming step, done by the gather of the last step
/// as soon as a particle's force was known (one pass over the particles fewer per step):
/// the drifted state sits in the packed records, the particles keep the state at the end
/// of the step. Dropped by an edit of the particles and by the set-up that follows any change of the
/// particle set or boundaries (`setup` packs the records afresh); used only with the
/// settings it was made with.
#[derive(Debug, Clone, Copy)]
pub(super) struct Predicted {
    /// Time step and domain it was made with.
    pub(super) dt: f64,
    pub(super) domain: (Vec3, Vec3),
    /// First particle that left the domain or is not finite (`usize::MAX`: none).
    pub(super) bad: usize,
    /// Largest squared displacement since the neighbour build (`None`: no valid build).
    pub(super) moved2: Option<f64>,
}

impl Simulation {
    /// The opening half kick and drift of a step in a pass of its own (after the particles
    /// were edited): packed records of the drifted state, particles unchanged.
    pub(super) fn kick_drift(&mut self, h: f64, dt: f64) -> Predicted {
        let domain = (self.config.domain_min, self.config.domain_max);
        let limits = Domain::new(domain);
        let p = &self.particles;
        let reference = self.neighbors.reference_positions(p.len());
        let (bad, moved2) = self
            .scratch
            .records_mut(p.len())
            .with_min_len(2048)
            .map(|(i, (s, m))| {
                (*s, *m) = drifted(
                    p.position[i],
                    p.velocity[i],
                    p.omega[i],
                    &p.force[i],
                    &p.torque[i],
                    p.rolling_limit[i],
                    p.mass[i],
                    p.radius[i],
                    h,
                    dt,
                );
                fill_inverse_spins(std::slice::from_mut(m));
                drift_check(i, &s.x, &limits, reference.map(|r| &r[i]))
            })
            .reduce(|| (usize::MAX, 0.0), merge_drift);
        Predicted {
            dt,
            domain,
            bad,
            moved2: reference.map(|_| moved2),
        }
    }

    /// The error of a drift that took a particle out of the domain or made it non-finite.
    pub(super) fn check_drift(&self, d: &Predicted) -> Result<()> {
        if d.bad == usize::MAX {
            return Ok(());
        }
        let (lo, hi) = d.domain;
        let x = self.scratch.sphere[d.bad].x;
        let v = self.scratch.motion[d.bad].v;
        let id = self.particles.id[d.bad];
        let message = if x.iter().all(|c| c.is_finite()) {
            format!(
                "particle {} left the domain at ({:.4}, {:.4}, {:.4}) m with speed {:.3} m/s (domain {:?}..{:?}); \
                 an ejection usually means overlaps too large for the stiffness: reduce the time-step fraction, \
                 or check the initial packing and the boundaries",
                id,
                x.x,
                x.y,
                x.z,
                v.norm(),
                lo.as_slice(),
                hi.as_slice()
            )
        } else {
            format!(
                "particle {} has a non-finite position or velocity: the time step is probably too large for the \
                 contact stiffness (reduce the time-step fraction of the Rayleigh step)",
                id
            )
        };
        Err(Error::Simulation {
            step: self.step_count,
            time_s: self.time,
            message,
        })
    }
}

/// Opening half kick and drift of one particle, as packed records: v + F/m · h,
/// ω + T/I · h less the rolling limit's share ([`spin_kick`]), x + v · dt (1/|ω| for the
/// rolling torques is left to [`fill_inverse_spins`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn drifted(
    x: Vec3,
    v: Vec3,
    w: Vec3,
    force: &Vec3,
    torque: &Vec3,
    rolling_limit: f64,
    mass: f64,
    radius: f64,
    h: f64,
    dt: f64,
) -> (Sphere, Motion) {
    let v = v + force * (h / mass);
    let w = spin_kick(w, torque, rolling_limit, mass, radius, h);
    let x = x + v * dt;
    packed_without_spin(x, radius, v, mass, w)
}

/// A half kick of the spin: ω + T/I · h, then dry rolling friction of limit `rolling_limit`
/// ([`dry_spin`]; zero under the explicit rolling models, whose torque is in `torque`: then
/// exactly ω + T/I · h).
#[inline(always)]
fn spin_kick(w: Vec3, torque: &Vec3, rolling_limit: f64, mass: f64, radius: f64, h: f64) -> Vec3 {
    let h_over_inertia = h / (0.4 * mass * radius * radius);
    dry_spin(w + torque * h_over_inertia, rolling_limit * h_over_inertia)
}

/// The gather's second loop over particles `i0..`: closing half kick of the step into the
/// state `q` (from its forces), then the next step's opening kick and drift into the
/// records, and the drift check of each (see [`drift_check`]), merged.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
pub(super) fn kick_and_drift(
    i0: usize,
    q: StateChunk<'_>,
    sphere: &mut [Sphere],
    motion: &mut [Motion],
    reference: Option<&[Vec3]>,
    limits: &Domain,
    h: f64,
    dt: f64,
) -> (usize, f64) {
    let n = sphere.len();
    let (motion, qx, qv, qw) = (
        &mut motion[..n],
        &mut q.x[..n],
        &mut q.v[..n],
        &mut q.w[..n],
    );
    let (qf, qt, ql) = (&q.f[..n], &q.t[..n], &q.l[..n]);
    let reference = reference.map(|r| &r[i0..i0 + n]);
    let (mut bad, mut moved2) = (usize::MAX, 0.0f64);
    for k in 0..n {
        let (s, m) = (&mut sphere[k], &mut motion[k]);
        let (force, torque, rolling) = (&qf[k], &qt[k], ql[k]);
        let (x, mass, r) = (s.x, m.m, s.r);
        let v = m.v + force * (h / mass);
        let w = spin_kick(m.w, torque, rolling, mass, r, h);
        (qx[k], qv[k], qw[k]) = (x, v, w);
        (*s, *m) = drifted(x, v, w, force, torque, rolling, mass, r, h, dt);
        let (b, d2) = drift_check(i0 + k, &s.x, limits, reference.map(|r| &r[k]));
        bad = bad.min(b);
        moved2 = moved2.max(d2);
    }
    (bad, moved2)
}

/// Whether particle `i`, drifted to `x`, is finite and inside the domain (`usize::MAX` if so,
/// else `i`), and its squared displacement since the neighbour build (from `reference`, its
/// position then).
#[inline(always)]
fn drift_check(i: usize, x: &Vec3, domain: &Domain, reference: Option<&Vec3>) -> (usize, f64) {
    let (lo, hi) = (&domain.lo, &domain.hi);
    // Inside finite bounds is finite (a NaN fails every comparison).
    let ok = (domain.finite || x.iter().all(|c| c.is_finite()))
        && x.x >= lo.x
        && x.y >= lo.y
        && x.z >= lo.z
        && x.x <= hi.x
        && x.y <= hi.y
        && x.z <= hi.z;
    let moved2 = reference.map_or(0.0, |r| (*x - r).norm_squared());
    (if ok { usize::MAX } else { i }, moved2)
}

/// The domain's bounds as [`drift_check`] reads them.
pub(super) struct Domain {
    lo: Vec3,
    hi: Vec3,
    /// Both bounds finite.
    finite: bool,
}

impl Domain {
    pub(super) fn new((lo, hi): (Vec3, Vec3)) -> Self {
        let finite = lo.iter().chain(hi.iter()).all(|c| c.is_finite());
        Domain { lo, hi, finite }
    }
}

/// Combines two [`drift_check`] results: the first bad particle, the largest displacement.
fn merge_drift(a: (usize, f64), b: (usize, f64)) -> (usize, f64) {
    (a.0.min(b.0), a.1.max(b.1))
}

/// The particle arrays a gather writes, moved out of [`Particles`] so that the rest can be
/// read alongside.
pub(super) struct State {
    pub(super) position: Vec<Vec3>,
    pub(super) velocity: Vec<Vec3>,
    pub(super) omega: Vec<Vec3>,
    pub(super) force: Vec<Vec3>,
    pub(super) torque: Vec<Vec3>,
    pub(super) rolling_limit: Vec<f64>,
}

/// Consecutive particles' entries of a [`State`].
pub(super) struct StateChunk<'a> {
    pub(super) x: &'a mut [Vec3],
    pub(super) v: &'a mut [Vec3],
    pub(super) w: &'a mut [Vec3],
    pub(super) f: &'a mut [Vec3],
    pub(super) t: &'a mut [Vec3],
    pub(super) l: &'a mut [f64],
}

impl State {
    pub(super) fn par_chunks_mut(
        &mut self,
        n: usize,
    ) -> impl IndexedParallelIterator<Item = StateChunk<'_>> {
        self.position
            .par_chunks_mut(n)
            .zip(self.velocity.par_chunks_mut(n))
            .zip(self.omega.par_chunks_mut(n))
            .zip(self.force.par_chunks_mut(n))
            .zip(self.torque.par_chunks_mut(n))
            .zip(self.rolling_limit.par_chunks_mut(n))
            .map(|(((((x, v), w), f), t), l)| StateChunk { x, v, w, f, t, l })
    }
}
