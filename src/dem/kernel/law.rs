//! The scalar contact law of one pair (`crate::dem::contact` composed with the lever arms
//! and rolling resistance): the reference every batched lane must equal, and the path of
//! contacts that the batch flags (sliding, the slow cube root).

use super::{PairInput, PairOutput};
use crate::dem::contact::{
    self, ContactGeometry,
    rolling::{RollingModel, inverse_spin, rolling_limit, rolling_torque_with_inverse_spin},
};
use crate::dem::mesh::Vec3;

/// Contact geometry of a pair in range, with the lever arms of i and j.
#[inline(always)]
pub(super) fn geometry(q: &PairInput) -> (ContactGeometry, f64, f64) {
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

/// How a kernel loop applies rolling friction: the run's [`RollingModel`] as a constant.
pub(super) const OWN_SPIN: u8 = 0;
pub(super) const RELATIVE: u8 = 1;
pub(super) const IMPLICIT: u8 = 2;

/// The kernel's constant for `model`.
#[inline(always)]
pub(super) fn rolling_mode(model: RollingModel) -> u8 {
    match model {
        RollingModel::OwnSpin => OWN_SPIN,
        RollingModel::Relative => RELATIVE,
        RollingModel::OwnSpinImplicit => IMPLICIT,
    }
}

/// Torques on i and j: the tangential force's moment plus rolling resistance, against each
/// particle's own spin or (`RELATIVE`) the pair's relative spin (see `RollingModel`); under
/// `IMPLICIT` no rolling torque but each particle's share of its rolling limit (the last two;
/// zero otherwise), which the kick applies.
#[inline(always)]
pub(super) fn torques<const ROLLING: u8>(
    q: &PairInput,
    n: &Vec3,
    tangential: &Vec3,
    repulsive: f64,
    arm_i: f64,
    arm_j: f64,
) -> (Vec3, Vec3, f64, f64) {
    let tq = n.cross(tangential);
    let mu_r = q.law.pair.rolling_friction;
    match ROLLING {
        RELATIVE => {
            let w = q.wi - q.wj;
            let s = inverse_spin(&w);
            (
                -tq * arm_i + rolling_torque_with_inverse_spin(mu_r, repulsive, arm_i, &w, s),
                -tq * arm_j + rolling_torque_with_inverse_spin(mu_r, repulsive, arm_j, &-w, s),
                0.0,
                0.0,
            )
        }
        IMPLICIT => (
            -tq * arm_i,
            -tq * arm_j,
            rolling_limit(mu_r, repulsive, arm_i),
            rolling_limit(mu_r, repulsive, arm_j),
        ),
        _ => (
            -tq * arm_i + rolling_torque_with_inverse_spin(mu_r, repulsive, arm_i, &q.wi, q.si),
            -tq * arm_j + rolling_torque_with_inverse_spin(mu_r, repulsive, arm_j, &q.wj, q.sj),
            0.0,
            0.0,
        ),
    }
}

/// The scalar law for one pair in range (the path of contacts whose cube root needs the
/// slow routine). `None`: no force.
pub(super) fn pair_scalar(q: &PairInput, dt: f64) -> Option<PairOutput> {
    let (g, arm_i, arm_j) = geometry(q);
    let (a, x) = contact::contact_radius(&q.law, g.overlap, g.r_star)?;
    Some(pair_with_radius(q, &g, arm_i, arm_j, a, x, dt))
}

/// The scalar law for one pair from its geometry and contact radius on (the path of sliding
/// contacts, whose geometry and radius the batch has found already).
pub(super) fn pair_with_radius(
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
    let torques = match rolling_mode(q.law.rolling) {
        OWN_SPIN => torques::<OWN_SPIN>,
        RELATIVE => torques::<RELATIVE>,
        _ => torques::<IMPLICIT>,
    };
    let (torque_i, torque_j, rolling_i, rolling_j) = torques(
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
        rolling_i,
        rolling_j,
        history,
    }
}
