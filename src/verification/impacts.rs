//! Chung & Ooi (2011), Granular Matter 13:643–656: eight single-impact benchmark tests.

use super::CaseResult;
use crate::dem::contact::hertz;
use crate::dem::material::{Material, MaterialSet, PairCoefficients};
use crate::dem::mesh::Vec3;
use crate::dem::simulation::{SimConfig, Simulation};
use crate::dem::surface::PlaneWall;
use crate::error::Result;

/// Tolerance on δ_max, F_max, t_c and e_out (the issue's ≤ 1 %).
const TOL_ELASTIC: f64 = 0.01;
/// Tolerance on the sliding-regime checks of tests 4–8.
const TOL_SLIDING: f64 = 0.03;

fn material(name: &str, e: f64, nu: f64, rho: f64) -> Material {
    Material {
        name: name.into(),
        density: rho,
        shear_modulus: e / (2.0 * (1.0 + nu)),
        poisson_ratio: nu,
    }
}

/// A wall that does not deform: E → ∞ so 1/E* = (1 − ν²)/E of the sphere alone.
fn rigid() -> Material {
    Material {
        name: "rigid".into(),
        density: 1.0,
        shear_modulus: 1e300,
        poisson_ratio: 0.3,
    }
}

fn coeffs(e: f64, mu: f64) -> PairCoefficients {
    PairCoefficients {
        restitution: e,
        static_friction: mu,
        rolling_friction: 0.0,
        surface_energy: 0.0,
    }
}

/// What one impact produced.
pub(crate) struct Impact {
    pub max_overlap: f64,
    pub max_force: f64,
    pub duration: f64,
    pub velocity: Vec3,
    pub omega: Vec3,
}

fn system(mats: Vec<Material>, c: PairCoefficients, dt: f64, extent: f64) -> Result<Simulation> {
    let set = MaterialSet::new(mats, "verification", |_, _| Ok(c))?;
    let mut cfg = SimConfig::new(
        dt,
        1e-3 * extent,
        Vec3::repeat(-extent),
        Vec3::repeat(extent),
    );
    cfg.gravity = Vec3::zeros();
    cfg.max_overlap_fraction = 0.2;
    Simulation::new(cfg, set)
}

/// Runs until the contact has begun and ended; `overlap` reads the current overlap.
fn run_impact(sim: &mut Simulation, overlap: impl Fn(&Simulation) -> f64) -> Result<Impact> {
    let dt = sim.config().time_step;
    let (mut max_overlap, mut max_force, mut steps_in) = (0.0f64, 0.0f64, 0u64);
    let mut started = false;
    for _ in 0..2_000_000 {
        sim.step()?;
        let d = overlap(sim);
        if d > 0.0 {
            started = true;
            steps_in += 1;
            max_overlap = max_overlap.max(d);
            max_force = max_force.max(sim.particles().force[0].norm());
        } else if started {
            break;
        }
    }
    Ok(Impact {
        max_overlap,
        max_force,
        duration: steps_in as f64 * dt,
        velocity: sim.particles().velocity[0],
        omega: sim.particles().omega[0],
    })
}

/// Sphere 0 (radius `r`) hits a rigid plane z = 0 with velocity `v` and spin `w`.
pub(crate) fn sphere_on_wall(
    m: Material,
    r: f64,
    v: Vec3,
    w: Vec3,
    c: PairCoefficients,
    dt: f64,
) -> Result<Impact> {
    let mut sim = system(vec![m, rigid()], c, dt, 10.0 * r + 1.0)?;
    sim.add_particle(Vec3::new(0.0, 0.0, r * 1.0001), r, 0, 0)?;
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), 1));
    sim.set_velocity(0, v)?;
    sim.set_spin(0, w)?;
    run_impact(&mut sim, |s| {
        s.particles().radius[0] - s.particles().position[0].z
    })
}

/// Sphere 0 hits sphere 1 head-on along x (sphere 1 has its own material, radius, state).
#[allow(clippy::too_many_arguments)]
pub(crate) fn sphere_on_sphere(
    m0: Material,
    m1: Material,
    r0: f64,
    r1: f64,
    v: [Vec3; 2],
    w: [Vec3; 2],
    c: PairCoefficients,
    dt: f64,
) -> Result<Impact> {
    let mut sim = system(vec![m0, m1], c, dt, 3.0 * (r0 + r1) + 1.0)?;
    let gap = 1e-4 * r0.min(r1);
    sim.add_particle(Vec3::new(-r0 - gap / 2.0, 0.0, 0.0), r0, 0, 0)?;
    sim.add_particle(Vec3::new(r1 + gap / 2.0, 0.0, 0.0), r1, 1, 0)?;
    for k in 0..2 {
        sim.set_velocity(k, v[k])?;
        sim.set_spin(k, w[k])?;
    }
    run_impact(&mut sim, |s| {
        s.particles().radius[0] + s.particles().radius[1]
            - (s.particles().position[0] - s.particles().position[1]).norm()
    })
}

fn effective(m0: &Material, m1: &Material) -> f64 {
    let e = |m: &Material| (1.0 - m.poisson_ratio.powi(2)) / m.youngs_modulus();
    1.0 / (e(m0) + e(m1))
}

fn mass(m: &Material, r: f64) -> f64 {
    m.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
}

/// Expected and measured δ_max, F_max, t_c of an elastic impact.
fn elastic_checks(
    label: &str,
    imp: &Impact,
    m_star: f64,
    e_star: f64,
    r_star: f64,
    v: f64,
) -> Vec<CaseResult> {
    let d = hertz::max_overlap(m_star, e_star, r_star, v);
    let f = 4.0 / 3.0 * e_star * r_star.sqrt() * d.powf(1.5);
    let t = hertz::contact_duration(m_star, e_star, r_star, v);
    vec![
        CaseResult::new(
            format!("{label}: delta_max (m)"),
            d,
            imp.max_overlap,
            TOL_ELASTIC,
        ),
        CaseResult::new(format!("{label}: F_max (N)"), f, imp.max_force, TOL_ELASTIC),
        CaseResult::new(format!("{label}: t_c (s)"), t, imp.duration, TOL_ELASTIC),
    ]
}

/// Measured δ_max, F_max, t_c against the values Chung & Ooi publish.
fn published_checks(label: &str, imp: &Impact, published: [f64; 3]) -> Vec<CaseResult> {
    let got = [imp.max_overlap, imp.max_force, imp.duration];
    ["delta_max (m)", "F_max (N)", "t_c (s)"]
        .iter()
        .zip(published.iter().zip(got))
        .map(|(q, (&p, g))| CaseResult::new(format!("{label}: published {q}"), p, g, TOL_ELASTIC))
        .collect()
}

/// A step resolving the impact well: 1/2000 of the analytic contact time.
fn fine_step(m_star: f64, e_star: f64, r_star: f64, v: f64) -> f64 {
    hertz::contact_duration(m_star, e_star, r_star, v) / 2000.0
}

/// Runs all eight tests.
pub fn chung_ooi() -> Result<Vec<CaseResult>> {
    let mut out = Vec::new();

    // Test 1: two identical spheres, head-on, elastic. Published values are checked too.
    for (name, e, nu, rho, pub_d, pub_f, pub_t) in [
        ("glass", 48e9, 0.20, 2800.0, 274.1e-6, 10.70e3, 40.36e-6),
        ("limestone", 20e9, 0.25, 2500.0, 368.3e-6, 7.108e3, 54.23e-6),
    ] {
        let m = material(name, e, nu, rho);
        let r = 0.01;
        let (ms, es, rs, v) = (mass(&m, r) / 2.0, effective(&m, &m), r / 2.0, 20.0);
        let dt = fine_step(ms, es, rs, v);
        let imp = sphere_on_sphere(
            m.clone(),
            m.clone(),
            r,
            r,
            [Vec3::new(10.0, 0.0, 0.0), Vec3::new(-10.0, 0.0, 0.0)],
            [Vec3::zeros(); 2],
            coeffs(1.0, 0.0),
            dt,
        )?;
        let label = format!("C&O 1 {name}");
        out.extend(elastic_checks(&label, &imp, ms, es, rs, v));
        out.extend(published_checks(&label, &imp, [pub_d, pub_f, pub_t]));
    }

    // Test 2: sphere on a rigid plane, elastic.
    for (name, e, nu, rho, pub_d, pub_f, pub_t) in [
        ("Al alloy", 70e9, 0.30, 2699.0, 49.72e-6, 11.37e3, 732.1e-6),
        ("Mg alloy", 40e9, 0.35, 1800.0, 52.12e-6, 7.233e3, 767.5e-6),
    ] {
        let m = material(name, e, nu, rho);
        let r = 0.1;
        let (ms, es, v) = (mass(&m, r), effective(&m, &rigid()), 0.2);
        let dt = fine_step(ms, es, r, v);
        let imp = sphere_on_wall(
            m,
            r,
            Vec3::new(0.0, 0.0, -v),
            Vec3::zeros(),
            coeffs(1.0, 0.0),
            dt,
        )?;
        let label = format!("C&O 2 {name}");
        out.extend(elastic_checks(&label, &imp, ms, es, r, v));
        out.extend(published_checks(&label, &imp, [pub_d, pub_f, pub_t]));
    }

    // Test 3: restitution returned, for e_in 0.2 … 1.0.
    for (name, e, nu, rho) in [
        ("Al oxide", 380e9, 0.23, 4000.0),
        ("cast iron", 100e9, 0.25, 7000.0),
    ] {
        let m = material(name, e, nu, rho);
        let (r, v) = (2.5e-3, 3.9);
        let dt = fine_step(mass(&m, r), effective(&m, &rigid()), r, v);
        for e_in in [0.2, 0.4, 0.6, 0.8, 1.0] {
            let imp = sphere_on_wall(
                m.clone(),
                r,
                Vec3::new(0.0, 0.0, -v),
                Vec3::zeros(),
                coeffs(e_in, 0.0),
                dt,
            )?;
            out.push(CaseResult::new(
                format!("C&O 3 {name} e_in {e_in}: e_out"),
                e_in,
                imp.velocity.z / v,
                TOL_ELASTIC,
            ));
        }
    }

    // Test 4: oblique impacts in gross sliding (above 32.5°).
    {
        let m = material("Al oxide", 380e9, 0.23, 4000.0);
        let (r, speed, mu, e) = (2.5e-3, 3.9, 0.092, 0.98);
        let dt = fine_step(mass(&m, r), effective(&m, &rigid()), r, speed);
        for theta_deg in [40.0f64, 50.0, 60.0, 70.0, 80.0] {
            let th = theta_deg.to_radians();
            let (vt, vn) = (speed * th.sin(), speed * th.cos());
            let imp = sphere_on_wall(
                m.clone(),
                r,
                Vec3::new(vt, 0.0, -vn),
                Vec3::zeros(),
                coeffs(e, mu),
                dt,
            )?;
            let et = 1.0 - mu * (1.0 + e) / th.tan();
            out.push(CaseResult::new(
                format!("C&O 4 {theta_deg}°: e_t"),
                et,
                imp.velocity.x / vt,
                TOL_SLIDING,
            ));
            let w = 2.5 * mu * (1.0 + e) * vn / r;
            out.push(CaseResult::new(
                format!("C&O 4 {theta_deg}°: omega' (rad/s)"),
                w,
                imp.omega.y,
                TOL_SLIDING,
            ));
        }
    }

    // Test 5: constant v_n, large v_t, e = 1: contact-point recoil ψ2 = ψ1 − 7, Rω'/(μ v_n0) = −5.
    for (name, e, nu, rho) in [
        ("steel", 208e9, 0.3, 7850.0),
        ("polyethylene", 1e9, 0.4, 1400.0),
    ] {
        let m = material(name, e, nu, rho);
        let (r, vn, mu) = (1e-5, 5.0, 0.3);
        let dt = fine_step(mass(&m, r), effective(&m, &rigid()), r, vn);
        for psi1 in [15.0, 25.0, 40.0] {
            let vt = psi1 * mu * vn;
            let imp = sphere_on_wall(
                m.clone(),
                r,
                Vec3::new(vt, 0.0, -vn),
                Vec3::zeros(),
                coeffs(1.0, mu),
                dt,
            )?;
            // Contact-point tangential velocity after impact: v_x − R ω_y (arm −R ẑ).
            let psi2 = (imp.velocity.x - r * imp.omega.y) / (mu * vn);
            out.push(CaseResult::new(
                format!("C&O 5 {name} psi1 {psi1}: psi2"),
                psi1 - 7.0,
                psi2,
                TOL_SLIDING,
            ));
            out.push(CaseResult::new(
                format!("C&O 5 {name} psi1 {psi1}: R omega'/(mu v_n0)"),
                -5.0,
                -r * imp.omega.y / (mu * vn),
                TOL_SLIDING,
            ));
        }
    }

    // Test 6: spinning sphere onto a plane; sliding throughout when x < 1: β = x − 1.
    for (name, e, nu, rho) in [
        ("Al alloy", 70e9, 0.33, 2700.0),
        ("nylon", 2.5e9, 0.4, 1000.0),
    ] {
        let m = material(name, e, nu, rho);
        let (r, vn, mu, e_r) = (0.1, 0.2, 0.4, 0.5);
        let dt = fine_step(mass(&m, r), effective(&m, &rigid()), r, vn);
        for x in [0.3, 0.6, 0.9] {
            // Initial contact-point speed v_c0 = R ω0 with ω about +y giving −x slip.
            let vc0 = 3.5 * mu * (1.0 + e_r) * vn / x;
            let w0 = Vec3::new(0.0, vc0 / r, 0.0);
            let imp = sphere_on_wall(
                m.clone(),
                r,
                Vec3::new(0.0, 0.0, -vn),
                w0,
                coeffs(e_r, mu),
                dt,
            )?;
            let vc_after = imp.velocity.x - r * imp.omega.y;
            let vc_before = -vc0;
            let beta = -vc_after / vc_before;
            out.push(CaseResult::new(
                format!("C&O 6 {name} x {x}: beta"),
                x - 1.0,
                beta,
                TOL_SLIDING,
            ));
        }
    }

    // Test 7: two spheres, ±0.2 m/s, opposite spins ω0 ≥ 4.2 rad/s: sliding throughout.
    {
        let m = material("Al alloy", 70e9, 0.33, 2700.0);
        let (r, v, mu, e_r) = (0.1, 0.2, 0.4, 0.5);
        let dt = fine_step(mass(&m, r) / 2.0, effective(&m, &m), r / 2.0, 2.0 * v);
        for w0 in [6.0, 10.0] {
            let imp = sphere_on_sphere(
                m.clone(),
                m.clone(),
                r,
                r,
                [Vec3::new(v, 0.0, 0.0), Vec3::new(-v, 0.0, 0.0)],
                [Vec3::new(0.0, 0.0, w0), Vec3::new(0.0, 0.0, w0)],
                coeffs(e_r, mu),
                dt,
            )?;
            out.push(CaseResult::new(
                format!("C&O 7 omega0 {w0}: |v_t'| (m/s)"),
                0.12,
                imp.velocity.y.abs(),
                TOL_SLIDING,
            ));
            out.push(CaseResult::new(
                format!("C&O 7 omega0 {w0}: omega' (rad/s)"),
                w0 - 3.0,
                imp.omega.z,
                TOL_SLIDING,
            ));
        }
    }

    // Test 8: a sphere onto a much larger, much heavier sphere: as test 6 when sliding.
    {
        let m = material("Al alloy", 70e9, 0.33, 2700.0);
        let mut big = m.clone();
        big.name = "Al alloy (heavy)".into();
        big.density *= 1e9;
        let (r, rb, vn, mu, e_r) = (0.1, 100.0, 0.2, 0.4, 0.5);
        let r_star = r * rb / (r + rb);
        let dt = fine_step(mass(&m, r), effective(&m, &m), r_star, vn);
        for x in [0.4, 0.8] {
            let vc0 = 3.5 * mu * (1.0 + e_r) * vn / x;
            // Impact along +x onto the big sphere; spin about z gives a ∓y contact-point slip.
            let imp = sphere_on_sphere(
                m.clone(),
                big.clone(),
                r,
                rb,
                [Vec3::new(vn, 0.0, 0.0), Vec3::zeros()],
                [Vec3::new(0.0, 0.0, vc0 / r), Vec3::zeros()],
                coeffs(e_r, mu),
                dt,
            )?;
            // Contact point of sphere 0 at +R x̂: v_c = v + ω × (R x̂) → y component v_y + R ω_z.
            let vc_after = imp.velocity.y + r * imp.omega.z;
            let beta = -vc_after / vc0;
            out.push(CaseResult::new(
                format!("C&O 8 x {x}: beta"),
                x - 1.0,
                beta,
                TOL_SLIDING,
            ));
        }
    }
    Ok(out)
}
