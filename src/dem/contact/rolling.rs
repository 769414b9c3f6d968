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
//! - [`RollingModel::OwnSpinImplicit`]: the own-spin torque applied as the dry friction it is.
//!   Each particle's contacts give a limit `L = Σ μ_r F_n R`; the step's kick first applies the
//!   other torques, then [`dry_spin`] takes at most `L·h/I` off the spin, stopping it rather
//!   than reversing it. A grain under a moment below its limit is held exactly, at any step;
//!   the explicit torque reverses a resting grain's spin every step and lets it creep at a
//!   rate proportional to the step (`docs/physics.md#rolling-friction`). The same model as
//!   the explicit one in the limit of a small step.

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
    /// Each particle's own spin, integrated as dry friction ([`dry_spin`]).
    OwnSpinImplicit,
}

impl RollingModel {
    /// True for the default, which settings files leave out.
    pub fn is_default(&self) -> bool {
        *self == RollingModel::OwnSpin
    }

    /// True when the contacts give a rolling limit per particle instead of a torque (the
    /// kick applies it, [`dry_spin`]).
    pub fn is_implicit(&self) -> bool {
        *self == RollingModel::OwnSpinImplicit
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

/// A contact's share of its particle's rolling limit, `μ_r F_n R` (N·m), under
/// [`RollingModel::OwnSpinImplicit`]: the most torque the contact can oppose the spin with.
#[inline(always)]
pub fn rolling_limit(mu_r: f64, normal_force: f64, arm: f64) -> f64 {
    mu_r * normal_force.max(0.0) * arm
}

/// The spin after a kick of `h` under dry rolling friction: `trial` is the spin with every
/// other torque applied, `stop = L·h/I` the most angular speed the rolling limit `L` can take
/// off in the kick. The spin loses `stop` along its own direction, or stops if it had less:
/// the backward-Euler step of `I ω̇ = T − L ω̂`, whose friction never reverses a spin.
#[inline(always)]
pub fn dry_spin(trial: Vec3, stop: f64) -> Vec3 {
    if stop <= 0.0 {
        return trial;
    }
    let w = trial.norm();
    if w <= stop {
        Vec3::zeros()
    } else {
        trial * (1.0 - stop / w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dry_spin_stops_a_spin_smaller_than_the_kick_and_slows_a_larger_one_along_itself() {
        // I = 1e-9 kg·m², L = 2e-4 N·m, h = 1e-4 s: the kick can take 20 rad/s off.
        let (inertia, limit, h): (f64, f64, f64) = (1e-9, 2e-4, 1e-4);
        let stop = limit * h / inertia;
        assert!((stop - 20.0).abs() < 1e-12);
        assert_eq!(dry_spin(Vec3::new(0.0, 12.0, -9.0), stop), Vec3::zeros());
        let w = dry_spin(Vec3::new(0.0, 30.0, -40.0), stop);
        // |ω| 50 → 30, direction kept.
        assert!((w - Vec3::new(0.0, 18.0, -24.0)).norm() < 1e-12, "{w:?}");
        // No limit (no rolling friction, or the explicit models): the trial spin, bit for bit.
        let t = Vec3::new(0.1, -0.2, 0.3);
        assert_eq!(dry_spin(t, 0.0), t);
    }

    #[test]
    fn a_moment_below_the_limit_holds_a_resting_grain_at_any_step() {
        // A moment of 0.05 N·m against a limit of 0.1 N·m: the explicit torque would chatter,
        // the dry one keeps ω = 0 exactly, kick after kick, whatever the step.
        let (inertia, moment, limit) = (1e-5, Vec3::new(0.05, 0.0, 0.0), 0.1);
        for h in [1e-3, 1e-5, 1e-7] {
            let mut w = Vec3::zeros();
            for _ in 0..1000 {
                w = dry_spin(w + moment * (h / inertia), limit * h / inertia);
            }
            assert_eq!(w, Vec3::zeros(), "h = {h}");
        }
        // Above the limit it spins up at (M − L)/I, as the explicit law does once rolling.
        let (moment, h) = (Vec3::new(0.3, 0.0, 0.0), 1e-5);
        let mut w = Vec3::zeros();
        for _ in 0..1000 {
            w = dry_spin(w + moment * (h / inertia), limit * h / inertia);
        }
        let expected = (0.3 - 0.1) / inertia * 1000.0 * h;
        assert!(
            (w.x - expected).abs() < 1e-9 * expected,
            "{w:?} vs {expected}"
        );
    }

    #[test]
    fn the_limit_is_mu_f_r_of_the_repulsive_force() {
        assert!((rolling_limit(0.1, 10.0, 0.004) - 0.004).abs() < 1e-18);
        assert_eq!(rolling_limit(0.1, -3.0, 0.004), 0.0);
    }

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
