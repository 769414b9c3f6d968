//! JKR cohesion checks (`docs/physics.md#jkr`): the regression table, pull-off, and γ = 0 ≡ Hertz.

use super::CaseResult;
use crate::dem::contact::{self, ContactGeometry, hertz, jkr};
use crate::dem::material::PairConstants;
use crate::dem::mesh::Vec3;
use crate::error::Result;
use std::f64::consts::PI;

const E: f64 = 1e7;
const R: f64 = 2.5e-3;
const G: f64 = 0.1;

/// Constants with the table's E* and γ (G* and damping do not enter a static force).
fn constants(gamma: f64) -> PairConstants {
    PairConstants {
        e_star: E,
        g_star: 0.4 * E,
        damping: 0.5,
        static_friction: 0.5,
        rolling_friction: 0.0,
        surface_energy: gamma,
    }
}

/// Static normal force of the composed contact law at overlap `delta` (None = no contact).
fn static_force(gamma: f64, delta: f64) -> Option<f64> {
    let g = ContactGeometry {
        overlap: delta,
        normal: Vec3::z(),
        relative_velocity: Vec3::zeros(),
        r_star: R,
        m_star: 1e-3,
    };
    contact::pair_force(&constants(gamma), &g, &mut Vec3::zeros(), 0.0).map(|c| c.force.z)
}

/// All JKR cases.
pub fn jkr_cases() -> Result<Vec<CaseResult>> {
    let mut out = Vec::new();
    let table = jkr::REGRESSION_TABLE;
    for (delta, a_ref, f_ref) in table {
        let a = jkr::contact_radius(delta, E, R, G).unwrap_or(f64::NAN);
        out.push(CaseResult::new(
            format!("JKR table delta {delta:e}: a (m)"),
            a_ref,
            a,
            1e-4,
        ));
        let f = static_force(G, delta).unwrap_or(f64::NAN);
        out.push(CaseResult::new(
            format!("JKR table delta {delta:e}: F (N)"),
            f_ref,
            f,
            1e-4,
        ));
    }
    let dc = jkr::cutoff_overlap(E, R, G);
    out.push(CaseResult::new(
        "JKR cut-off delta_c (m)",
        -1.6032e-6,
        dc,
        1e-4,
    ));
    out.push(CaseResult::new(
        "JKR force at delta_c (N)",
        -1.4390e-3,
        static_force(G, dc * (1.0 - 1e-9)).unwrap_or(f64::NAN),
        1e-4,
    ));
    out.push(CaseResult::new(
        "JKR force below delta_c (N)",
        0.0,
        static_force(G, dc * 1.001).unwrap_or(0.0),
        0.0,
    ));

    // Quasi-static pull-off: separate in small steps from compression to the cut-off and
    // read the largest pull.
    let steps = 200_000;
    let (d0, d1) = (2e-6, dc);
    let pull = (0..=steps)
        .filter_map(|k| static_force(G, d0 + (d1 - d0) * k as f64 / steps as f64))
        .fold(0.0f64, |m, f| m.max(-f));
    out.push(CaseResult::new(
        "JKR quasi-static pull-off / (3 pi gamma R*)",
        1.0,
        pull / (3.0 * PI * G * R),
        1e-3,
    ));

    // γ = 0 is Hertz exactly; a vanishing γ tends to it.
    for delta in [1e-7, 1e-6, 1e-5] {
        let hertz_f = hertz::elastic_force(E, R, hertz::contact_radius(R, delta));
        out.push(CaseResult::new(
            format!("gamma 0 = Hertz at delta {delta:e} (N)"),
            hertz_f,
            static_force(0.0, delta).unwrap_or(f64::NAN),
            1e-12,
        ));
        out.push(CaseResult::new(
            format!("gamma 1e-12 -> Hertz at delta {delta:e} (N)"),
            hertz_f,
            static_force(1e-12, delta).unwrap_or(f64::NAN),
            1e-3,
        ));
    }
    out.push(CaseResult::new(
        "gamma 0: no force across a gap (N)",
        0.0,
        static_force(0.0, -1e-9).unwrap_or(0.0),
        0.0,
    ));
    out.push(sphere_on_adhesive_floor()?);
    Ok(out)
}

/// A 4 mm soil grain on an adhesive floor (γ = 3 J/m² on the grain–wall pair, a soil–steel
/// adhesion of the soil–soil size) settles, through the whole simulation's wall contact, at the
/// overlap where the JKR force carries its weight: R* = R against a plane. The adhesion pulls
/// it in well past the Hertz overlap of its weight (weight ≈ 7 mN against a pull-off of
/// 3/2 π γ R ≈ 57 mN).
fn sphere_on_adhesive_floor() -> Result<CaseResult> {
    use crate::dem::material::{Material, MaterialSet, PairCoefficients, rayleigh_time_step};
    use crate::dem::simulation::{SimConfig, Simulation};
    use crate::dem::surface::PlaneWall;
    let (r, gamma): (f64, f64) = (4e-3, 3.0);
    let m = Material {
        name: "soil".into(),
        density: 2600.0,
        shear_modulus: 1e8,
        poisson_ratio: 0.3,
    };
    let set = MaterialSet::new(vec![m.clone()], "verification", |_, _| {
        Ok(PairCoefficients {
            restitution: 0.3,
            static_friction: 0.5,
            rolling_friction: 0.0,
            surface_energy: gamma,
        })
    })?;
    let g = 9.81;
    let weight = m.density * 4.0 / 3.0 * PI * r.powi(3) * g;
    let e_star = m.youngs_modulus() / (2.0 * (1.0 - m.poisson_ratio.powi(2)));
    // The stable branch carrying the weight: F(a) rises through W once past its minimum; from
    // the cut-off radius (F < 0) bisect up to a radius where F ≫ W.
    let (mut lo, mut hi) = (jkr::cutoff_radius(e_star, r, gamma), r);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if jkr::force(mid, e_star, r, gamma) < weight {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let delta = jkr::overlap(0.5 * (lo + hi), e_star, r, gamma);
    let dt = 0.2 * rayleigh_time_step(r, &m);
    let mut config = SimConfig::new(dt, 1e-3, Vec3::repeat(-1.0), Vec3::repeat(1.0));
    config.gravity = Vec3::new(0.0, 0.0, -g);
    let mut sim = Simulation::new(config, set)?;
    // Placed touching: the adhesion pulls it in and the contact's damping settles it.
    sim.add_particle(Vec3::new(0.0, 0.0, r), r, 0, 0)?;
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), 0));
    while sim.time() < 0.05 {
        sim.step()?;
    }
    Ok(CaseResult::new(
        "JKR grain on an adhesive floor: settled overlap (m)",
        delta,
        r - sim.particles().position[0].z,
        1e-3,
    ))
}
