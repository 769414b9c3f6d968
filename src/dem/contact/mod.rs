//! Contact laws as small pure functions, composed per pair the way LIGGGHTS composes its
//! granular models: normal (Hertz), cohesion (JKR), tangential (Mindlin + Coulomb), damping,
//! rolling resistance (constant directional torque).

pub mod hertz;
pub mod jkr;
pub mod mindlin;
pub mod rolling;

use crate::dem::material::PairConstants;
use crate::dem::mesh::Vec3;

/// Geometry and kinematics of one contact, seen from particle i.
#[derive(Debug, Clone, Copy)]
pub struct ContactGeometry {
    /// Overlap δ (negative = gap), m.
    pub overlap: f64,
    /// Unit normal from j (or the wall) towards i.
    pub normal: Vec3,
    /// Velocity of i's contact point relative to j's, m/s.
    pub relative_velocity: Vec3,
    /// Effective radius R*, m (the particle's radius against a wall).
    pub r_star: f64,
    /// Effective mass m*, kg (the particle's mass against a wall).
    pub m_star: f64,
}

/// Force of a contact on particle i (j receives the opposite).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForce {
    /// Total force on i: normal (elastic, cohesive, damping) plus tangential, N.
    pub force: Vec3,
    /// Tangential part of `force`, N (it makes the torque about each centre).
    pub tangential: Vec3,
    /// Repulsive normal force (Hertz part), N: the base of Coulomb and rolling friction.
    pub repulsive_normal: f64,
}

/// Radius-independent square roots of a material pair's constants, computed once per step
/// so the force loop does not repeat them per contact.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairFactors {
    /// `√(4πγ/E*)`: the JKR root's `c = R* × this`.
    pub sqrt_4_pi_gamma_over_e: f64,
    /// `√(πγE*)`: the JKR attraction is `−4 × this × a^{3/2}`.
    pub sqrt_pi_gamma_e: f64,
    /// `√(S_t/S_n) = √(4G*/E*)`: tangential over normal damping coefficient.
    pub sqrt_st_over_sn: f64,
}

impl PairFactors {
    /// Factors of the pair constants `k`.
    pub fn new(k: &PairConstants) -> Self {
        PairFactors {
            sqrt_4_pi_gamma_over_e: (4.0 * std::f64::consts::PI * k.surface_energy / k.e_star)
                .sqrt(),
            sqrt_pi_gamma_e: (std::f64::consts::PI * k.surface_energy * k.e_star).sqrt(),
            sqrt_st_over_sn: (4.0 * k.g_star / k.e_star).sqrt(),
        }
    }
}

/// Everything a contact law needs of a material pair: its constants and their
/// radius-independent square roots (the form the force loop uses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawConstants {
    /// The pair's constants.
    pub pair: PairConstants,
    /// See [`PairFactors`].
    pub factors: PairFactors,
    /// The rolling model of the run (see [`rolling::RollingModel`]).
    pub rolling: rolling::RollingModel,
    /// The tangential model of the run (see [`mindlin::TangentialModel`]).
    pub tangential: mindlin::TangentialModel,
}

impl LawConstants {
    /// The constants of `k` with their factors `f`.
    #[inline]
    pub fn new(k: &PairConstants, f: &PairFactors) -> Self {
        LawConstants {
            pair: *k,
            factors: *f,
            rolling: rolling::RollingModel::OwnSpin,
            tangential: mindlin::TangentialModel::Edem,
        }
    }

    /// True when the pair is cohesive (JKR).
    #[inline(always)]
    pub fn jkr(&self) -> bool {
        self.pair.surface_energy > 0.0
    }
}

/// A contact evaluated up to Coulomb's limit: the force it exerts if it sticks.
#[derive(Debug, Clone, Copy)]
pub struct Stick {
    /// Normal force `n f_n` (elastic, cohesive, damping), N.
    pub normal: Vec3,
    /// Tangential force if the contact sticks (spring + damping), N.
    pub tangential: Vec3,
    /// Tangential spring force, N.
    pub spring: Vec3,
    /// Tangential relative velocity, m/s.
    pub v_t: Vec3,
    /// Tangential displacement after this step if the contact sticks, m.
    pub history: Vec3,
    /// Tangential stiffness S_t, N/m.
    pub s_t: f64,
    /// Coulomb limit (≥ 0), N: μ_s F_repulsive (or μ_s |F_n| under LIGGGHTS's model).
    pub limit: f64,
    /// Repulsive normal force (Hertz part), N.
    pub repulsive: f64,
    /// The stick force exceeds Coulomb's limit: [`slide`] must replace `tangential`.
    pub slides: bool,
}

/// Whether a pair at overlap `delta` exerts a force at all: not below the JKR cut-off, or
/// touching without cohesion (the condition of [`contact_radius`], without its root).
#[inline]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn in_force(lc: &LawConstants, delta: f64, r_star: f64) -> bool {
    // Negated on purpose: a NaN overlap goes on to the law (and its guards), as it always did.
    if lc.jkr() {
        !(delta < 0.0
            && delta < jkr::cutoff_overlap(lc.pair.e_star, r_star, lc.pair.surface_energy))
    } else {
        !(delta <= 0.0)
    }
}

/// Contact radius `a` and `x = √a` of an overlap `delta` (JKR or Hertz), or `None` when the
/// pair exerts no force (below the JKR cut-off, or not touching without cohesion).
#[inline]
pub fn contact_radius(lc: &LawConstants, delta: f64, r_star: f64) -> Option<(f64, f64)> {
    if !in_force(lc, delta, r_star) {
        return None;
    }
    if lc.jkr() {
        let c = r_star * lc.factors.sqrt_4_pi_gamma_over_e;
        let x = jkr::largest_root(c, r_star * delta);
        Some((x * x, x))
    } else {
        // x is not used without cohesion.
        Some((hertz::contact_radius(r_star, delta), 0.0))
    }
}

/// The contact law up to Coulomb's limit, for contact radius `a` (and `x = √a`, used with
/// JKR). `xi` is the tangential history before the step. Branch-free, so that the batched
/// force loop can evaluate many contacts at once.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn stick(lc: &LawConstants, g: &ContactGeometry, a: f64, x: f64, xi: Vec3, dt: f64) -> Stick {
    let repulsive = hertz::elastic_force(lc.pair.e_star, g.r_star, a);
    let elastic = if lc.jkr() {
        -4.0 * lc.factors.sqrt_pi_gamma_e * a * x + repulsive
    } else {
        repulsive
    };
    let n = g.normal;
    let v = g.relative_velocity;
    let v_n = v.dot(&n);
    let v_t = v - n * v_n;
    let s_n = hertz::normal_stiffness(lc.pair.e_star, a);
    let s_t = hertz::tangential_stiffness(lc.pair.g_star, a);
    // No clipping of the damped normal force at zero: Chung & Ooi test 3 needs the small
    // negative tail at the end of contact to return e_out = e_in.
    let c_n = hertz::damping_coefficient(lc.pair.damping, s_n, g.m_star);
    let f_n = elastic - c_n * v_n;
    // S_t/S_n = 4G*/E* for every contact of the pair: one square root instead of two.
    let c_t = c_n * lc.factors.sqrt_st_over_sn;
    // The tangential slot: which spring update, which force is bounded, by what.
    let liggghts = lc.tangential == mindlin::TangentialModel::LiggghtsHistory;
    let (history, spring, tangential) = if liggghts {
        mindlin::stick_projected(xi, &n, &v_t, dt, s_t, c_t)
    } else {
        mindlin::stick(xi, &n, &v_t, dt, s_t, c_t)
    };
    let base = if liggghts { f_n.abs() } else { repulsive };
    let limit = (lc.pair.static_friction * base).max(0.0);
    let bounded = if liggghts { spring } else { tangential };
    Stick {
        normal: n * f_n,
        tangential,
        spring,
        v_t,
        history,
        s_t,
        limit,
        repulsive,
        // Negated on purpose: a NaN slides, as it did behind the scalar law's `t² <= limit²`.
        slides: !(bounded.norm_squared() <= limit * limit),
    }
}

/// Completes a [`Stick`] into the contact's force, applying Coulomb's limit when it slides;
/// `xi` receives the new tangential history.
#[inline]
pub fn finish(s: &Stick, xi: &mut Vec3) -> ContactForce {
    let f_t = if s.slides {
        mindlin::slide(&s.spring, &s.v_t, s.s_t, s.limit, xi)
    } else {
        *xi = s.history;
        s.tangential
    };
    ContactForce {
        force: s.normal + f_t,
        tangential: f_t,
        repulsive_normal: s.repulsive,
    }
}

/// Hertz–Mindlin (+ JKR when γ > 0) force of one pair; `None` when out of range, in which
/// case the caller forgets the pair's tangential history. `xi` is that history.
#[inline]
pub fn pair_force(
    k: &PairConstants,
    g: &ContactGeometry,
    xi: &mut Vec3,
    dt: f64,
) -> Option<ContactForce> {
    pair_force_with(k, &PairFactors::new(k), g, xi, dt)
}

/// [`pair_force`] with the pair's [`PairFactors`] precomputed.
#[inline]
pub fn pair_force_with(
    k: &PairConstants,
    f: &PairFactors,
    g: &ContactGeometry,
    xi: &mut Vec3,
    dt: f64,
) -> Option<ContactForce> {
    law_force(&LawConstants::new(k, f), g, xi, dt)
}

/// [`pair_force`] under the models of `lc`.
#[inline]
pub fn law_force(
    lc: &LawConstants,
    g: &ContactGeometry,
    xi: &mut Vec3,
    dt: f64,
) -> Option<ContactForce> {
    let (a, x) = contact_radius(lc, g.overlap, g.r_star)?;
    Some(finish(&stick(lc, g, a, x, *xi, dt), xi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::contact::mindlin::TangentialModel;

    /// A Hertz contact (R* 2 mm, δ 2 µm) closing at 0.02 m/s, sliding sideways at 0.01 m/s,
    /// e = 0.5, μ_s 0.5, with a tangential spring of `spring_fraction × μ_s |F_n|` already
    /// stretched along the sliding: (force, F_H, |F_n|) under `model`.
    fn closing_contact(model: TangentialModel, spring_fraction: f64) -> (ContactForce, f64, f64) {
        let beta = crate::dem::material::damping_ratio(0.5);
        let pair = PairConstants {
            e_star: 5e7,
            g_star: 2e7,
            damping: 2.0 * (5.0f64 / 6.0).sqrt() * beta.abs(),
            static_friction: 0.5,
            rolling_friction: 0.0,
            surface_energy: 0.0,
        };
        let (r_star, m_star, delta) = (2e-3, 3e-5, 2e-6);
        let lc = LawConstants {
            tangential: model,
            ..LawConstants::new(&pair, &PairFactors::new(&pair))
        };
        let g = ContactGeometry {
            overlap: delta,
            normal: Vec3::z(),
            relative_velocity: Vec3::new(0.01, 0.0, -0.02),
            r_star,
            m_star,
        };
        // The closed forms, written out independently of the law's helpers.
        let a = (r_star * delta).sqrt();
        let f_h = 4.0 / 3.0 * pair.e_star * r_star.sqrt() * delta.powf(1.5);
        let c_n = pair.damping * (2.0 * pair.e_star * a * m_star).sqrt();
        let f_n = f_h + c_n * 0.02;
        let s_t = 8.0 * pair.g_star * a;
        let dt = 1e-7;
        // Stretched so that after this step's increment the spring is the asked fraction.
        let target = spring_fraction * pair.static_friction * f_n / s_t;
        let mut xi = Vec3::new(target - 0.01 * dt, 0.0, 0.0);
        let c = law_force(&lc, &g, &mut xi, dt).expect("in contact");
        (c, f_h, f_n)
    }

    #[test]
    fn edem_bounds_the_whole_tangential_force_by_the_repulsive_part() {
        let (c, f_h, _) = closing_contact(TangentialModel::Edem, 0.9);
        // Spring 0.9 μ|F_n| plus damping exceeds μ F_H: it slides, on the bound.
        assert!((c.tangential.norm() - 0.5 * f_h).abs() < 1e-9 * f_h);
    }

    #[test]
    fn liggghts_bounds_the_spring_by_the_whole_normal_force_and_adds_damping() {
        // Spring below μ|F_n|: it sticks, and with damping on top the force passes the bound.
        let (c, f_h, f_n) = closing_contact(TangentialModel::LiggghtsHistory, 0.9);
        assert!(c.tangential.norm() > 0.5 * f_n && f_n > f_h);
        // Spring and damping both oppose the +x sliding.
        let spring = 0.9 * 0.5 * f_n;
        assert!(c.tangential.x < -spring);
        // Spring beyond μ|F_n|: it slides, on μ|F_n| — above EDEM's μ F_H.
        let (c, _, f_n) = closing_contact(TangentialModel::LiggghtsHistory, 1.2);
        assert!((c.tangential.norm() - 0.5 * f_n).abs() < 1e-9 * f_n);
        assert!((c.tangential.x + 0.5 * f_n).abs() < 1e-9 * f_n);
    }
}
