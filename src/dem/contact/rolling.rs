//! Rolling friction: a constant directional torque `μ_r F_n R`
//! (`docs/physics.md#rolling-friction`), against one of two directions (the model's slot in the
//! contact composition, chosen per run):
//!
//! - [`RollingModel::OwnSpin`], EDEM's "standard" model and our default: each particle's torque
//!   opposes its *own* angular velocity, at every contact.
//! - [`RollingModel::Relative`]: the torque opposes the pair's *relative* angular velocity
//!   `ω_i − ω_j` (equal and opposite on the two), so two grains spinning together as one clump
//!   resist nothing between them — the sense of LAMMPS's `rolling sds` and EDEM's
//!   relative-velocity option; against a wall (which does not spin) the two models agree. For
//!   cross-code checks (`docs/lammps.md`).

use crate::dem::mesh::Vec3;

/// Which angular velocity the rolling torque opposes (see the module notes).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollingModel {
    /// Each particle's own spin (EDEM standard; the default).
    #[default]
    OwnSpin,
    /// The pair's relative spin `ω_i − ω_j`.
    Relative,
}

impl RollingModel {
    /// True for the default, which settings files leave out.
    pub fn is_default(&self) -> bool {
        *self == RollingModel::OwnSpin
    }
}

/// Below this angular speed (rad/s) the direction of ω is undefined and no torque acts.
const OMEGA_EPS: f64 = 1e-12;

/// `τ = −μ_r F_n R ω̂`: `arm` is the distance from the particle's centre to the contact point,
/// `normal_force` the repulsive normal force, `omega` the particle's own angular velocity.
#[inline]
pub fn rolling_torque(mu_r: f64, normal_force: f64, arm: f64, omega: &Vec3) -> Vec3 {
    let w = omega.norm();
    if w <= OMEGA_EPS || mu_r == 0.0 {
        return Vec3::zeros();
    }
    omega * (-mu_r * normal_force.max(0.0) * arm / w)
}

/// `1/|ω|`, or 0 where the direction of ω is undefined (no rolling torque then).
#[inline]
pub fn inverse_spin(omega: &Vec3) -> f64 {
    let w = omega.norm();
    if w <= OMEGA_EPS { 0.0 } else { 1.0 / w }
}

/// [`rolling_torque`] with [`inverse_spin`] computed once per particle, not per contact.
#[inline]
pub fn rolling_torque_with_inverse_spin(
    mu_r: f64,
    normal_force: f64,
    arm: f64,
    omega: &Vec3,
    inverse_spin: f64,
) -> Vec3 {
    omega * (-mu_r * normal_force.max(0.0) * arm * inverse_spin)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_relative_torque_vanishes_for_grains_spinning_together() {
        let w = Vec3::new(0.0, 3.0, 0.0);
        let rel = w - w;
        let t = rolling_torque_with_inverse_spin(0.1, 10.0, 0.004, &rel, inverse_spin(&rel));
        assert_eq!(t, Vec3::zeros());
        // Spinning apart: the same magnitude as one grain's own-spin torque, opposing ω_i − ω_j.
        let rel = Vec3::new(0.0, 3.0, 0.0) - Vec3::new(0.0, -1.0, 0.0);
        let t = rolling_torque_with_inverse_spin(0.1, 10.0, 0.004, &rel, inverse_spin(&rel));
        assert!((t - Vec3::new(0.0, -0.004, 0.0)).norm() < 1e-15, "{t:?}");
    }

    #[test]
    fn opposes_spin_with_magnitude_mu_f_r() {
        let t = rolling_torque(0.1, 10.0, 0.004, &Vec3::new(0.0, 3.0, 0.0));
        assert!((t.y + 0.1 * 10.0 * 0.004).abs() < 1e-15 && t.x == 0.0);
        assert_eq!(
            rolling_torque(0.1, 10.0, 0.004, &Vec3::zeros()),
            Vec3::zeros()
        );
    }
}
