//! Conservation and statics: energy at e = 1, rolling deceleration, a sphere held or rolling
//! on a slope, a column's weight on the floor, the Rayleigh step of Table 1, and one contact
//! per smooth mesh surface, on a plate thinner than the grain too.

use super::CaseResult;
use super::impacts::{sphere_on_sphere, sphere_on_wall};
use crate::dem::contact::{hertz, rolling::RollingModel};
use crate::dem::material::{Material, MaterialSet, PairCoefficients, rayleigh_time_step};
use crate::dem::mesh::{TriMesh, Vec3};
use crate::dem::simulation::{SimConfig, Simulation};
use crate::dem::surface::{Motion, MovingMesh, PlaneWall};
use crate::error::Result;
use rand::{Rng, SeedableRng};

fn soil(name: &str, rho: f64, nu: f64, g: f64) -> Material {
    Material {
        name: name.into(),
        density: rho,
        shear_modulus: g,
        poisson_ratio: nu,
    }
}

fn pair(e: f64, mu: f64, mu_r: f64) -> PairCoefficients {
    PairCoefficients {
        restitution: e,
        static_friction: mu,
        rolling_friction: mu_r,
        surface_energy: 0.0,
    }
}

/// All cases of this group.
pub fn conservation_and_statics() -> Result<Vec<CaseResult>> {
    let mut out = Vec::new();
    out.extend(energy()?);
    out.push(rolling_deceleration(RollingModel::OwnSpin)?);
    out.push(rolling_deceleration(RollingModel::OwnSpinImplicit)?);
    out.extend(rolling_on_slopes()?);
    out.push(column_weight()?);
    // Table 1 at 4 mm: the smallest Rayleigh step of the three layers.
    let layers = [
        soil("plough_layer", 2580.0, 0.30, 1e8),
        soil("plough_pan", 2630.0, 0.33, 1.02e8),
        soil("subsoil", 2610.0, 0.31, 1.05e8),
    ];
    let t = layers
        .iter()
        .map(|m| rayleigh_time_step(0.004, m))
        .fold(f64::INFINITY, f64::min);
    out.push(CaseResult::new(
        "Rayleigh step, Table 1 at 4 mm (s)",
        6.82e-5,
        t,
        0.02,
    ));
    out.extend(mesh_edges()?);
    out.extend(thin_plate()?);
    Ok(out)
}

/// e = 1, no friction: kinetic energy before = after, to round-off of the integrator.
fn energy() -> Result<Vec<CaseResult>> {
    let m = soil("glass", 2800.0, 0.2, 20e9);
    let c = pair(1.0, 0.0, 0.0);
    let r = 0.01;
    let dt = 2e-8;
    let v0 = [Vec3::new(3.0, 1.0, 0.0), Vec3::new(-2.0, 0.0, 0.5)];
    let imp = sphere_on_sphere(m.clone(), m.clone(), r, r, v0, [Vec3::zeros(); 2], c, dt)?;
    // Momentum conservation gives sphere 1's velocity; only sphere 0's is returned.
    let v1 = v0[0] + v0[1] - imp.velocity;
    let before = v0[0].norm_squared() + v0[1].norm_squared();
    let after = imp.velocity.norm_squared() + v1.norm_squared();
    let wall = sphere_on_wall(m, r, Vec3::new(1.0, 0.5, -2.0), Vec3::zeros(), c, dt)?;
    Ok(vec![
        CaseResult::new(
            "energy, e = 1 sphere-sphere: KE after / before",
            1.0,
            after / before,
            1e-6,
        ),
        CaseResult::new(
            "energy, e = 1 sphere-wall: KE after / before",
            1.0,
            wall.velocity.norm_squared() / 5.25,
            1e-6,
        ),
    ])
}

/// A rolling sphere with rolling friction μ_r decelerates at (5/7) μ_r g, under either
/// integration of the rolling torque.
fn rolling_deceleration(model: RollingModel) -> Result<CaseResult> {
    let m = soil("plough_layer", 2580.0, 0.3, 1e8);
    let (r, mu_r, g) = (0.005, 0.1, 9.81);
    let mut sim = sphere_at_rest_on_floor(&m, r, mu_r, 0.1, model, Vec3::new(0.0, 0.0, -g))?;
    let v0 = 0.5;
    let arm = sim.particles().position[0].z;
    sim.set_velocity(0, Vec3::new(v0, 0.0, 0.0))?;
    sim.set_spin(0, Vec3::new(0.0, v0 / arm, 0.0))?;
    let (t1, t2) = (0.02, 0.2);
    let mut v1 = 0.0;
    while sim.time() < t2 {
        sim.step()?;
        if v1 == 0.0 && sim.time() >= t1 {
            v1 = sim.particles().velocity[0].x;
        }
    }
    let a = (v1 - sim.particles().velocity[0].x) / (sim.time() - t1);
    let name = match model {
        RollingModel::OwnSpinImplicit => "rolling friction deceleration, dry-friction kick (m/s^2)",
        _ => "rolling friction deceleration (m/s^2)",
    };
    Ok(CaseResult::new(name, 5.0 / 7.0 * mu_r * g, a, 0.01))
}

/// One sphere of radius `r` resting on a floor at z = 0 at its static overlap (so that no
/// bounce disturbs a measurement), rolling friction `mu_r`, step `fraction` of Rayleigh's.
fn sphere_at_rest_on_floor(
    m: &Material,
    r: f64,
    mu_r: f64,
    fraction: f64,
    model: RollingModel,
    gravity: Vec3,
) -> Result<Simulation> {
    let set = MaterialSet::new(vec![m.clone()], "verification", |_, _| {
        Ok(pair(0.5, 0.5, mu_r))
    })?;
    let dt = fraction * rayleigh_time_step(r, m);
    let mut config = SimConfig::new(dt, 1e-3, Vec3::repeat(-10.0), Vec3::repeat(10.0));
    config.gravity = gravity;
    config.rolling_model = model;
    let mut sim = Simulation::new(config, set)?;
    let weight = m.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * -gravity.z;
    let e_star = 1.0 / ((1.0 - m.poisson_ratio.powi(2)) / m.youngs_modulus() * 2.0);
    let delta = (3.0 * weight / (4.0 * e_star * r.sqrt())).powf(2.0 / 3.0);
    sim.add_particle(Vec3::new(0.0, 0.0, r - delta), r, 0, 0)?;
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), 0));
    Ok(sim)
}

/// A sphere on a slope with sliding friction 0.5 and rolling friction 0.1, at the 20 % step of
/// every preset. Below the rolling limit (tan θ = 0.05) the model holds it; the dry-friction
/// kick does so exactly (the explicit torque creeps at 22 µm/s here,
/// `results/sensitivity/rolling-creep.md`). Above it (tan θ = 0.15) it rolls down at
/// (5/7) g (sin θ − μ_r cos θ).
fn rolling_on_slopes() -> Result<Vec<CaseResult>> {
    let m = soil("plough_layer", 2580.0, 0.3, 1e8);
    let (r, mu_r, g) = (0.005, 0.1, 9.81);
    let on_slope = |tan: f64| -> Result<(f64, f64)> {
        let th = f64::atan(tan);
        let gravity = Vec3::new(g * th.sin(), 0.0, -g * th.cos());
        let model = RollingModel::OwnSpinImplicit;
        let mut sim = sphere_at_rest_on_floor(&m, r, mu_r, 0.2, model, gravity)?;
        // Settle the contact's first moments, then measure over 0.2 s.
        while sim.time() < 0.05 {
            sim.step()?;
        }
        let (x0, v0, t0) = (
            sim.particles().position[0].x,
            sim.particles().velocity[0].x,
            sim.time(),
        );
        while sim.time() < t0 + 0.2 {
            sim.step()?;
        }
        let t = sim.time() - t0;
        let p = sim.particles();
        Ok(((p.position[0].x - x0) / t, (p.velocity[0].x - v0) / t))
    };
    let (creep, _) = on_slope(0.05)?;
    let (_, a) = on_slope(0.15)?;
    let th = f64::atan(0.15);
    Ok(vec![
        CaseResult::new(
            "held on a slope below the rolling limit, dry-friction kick: creep (m/s)",
            0.0,
            creep,
            1e-9,
        ),
        CaseResult::new(
            "rolling down a slope above the rolling limit, dry-friction kick (m/s^2)",
            5.0 / 7.0 * g * (th.sin() - mu_r * th.cos()),
            a,
            0.01,
        ),
    ])
}

/// A settled, packed column carries its weight on the floor (frictionless side walls).
fn column_weight() -> Result<CaseResult> {
    let m = soil("plough_layer", 2580.0, 0.3, 1e8);
    let wall = soil("wall", 7850.0, 0.3, 7.9e10);
    let set = MaterialSet::new(vec![m.clone(), wall], "verification", |i, j| {
        Ok(if i == j {
            pair(0.3, 0.5, 0.05)
        } else {
            pair(0.3, 0.0, 0.0)
        })
    })?;
    let r = 0.004;
    let dt = 0.2 * rayleigh_time_step(0.95 * r, &m);
    let side = 0.04;
    let mut sim = Simulation::new(
        SimConfig::new(
            dt,
            0.4e-3,
            Vec3::new(-0.01, -0.01, -0.01),
            Vec3::new(0.05, 0.05, 0.5),
        ),
        set,
    )?;
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), 1));
    for (p, n) in [
        (Vec3::zeros(), Vec3::x()),
        (Vec3::zeros(), Vec3::y()),
        (Vec3::repeat(side), -Vec3::x()),
        (Vec3::repeat(side), -Vec3::y()),
    ] {
        sim.add_wall(PlaneWall::new(p, n, 1));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let pitch = 2.2 * r;
    let mut weight = 0.0;
    for k in 0..8 {
        for j in 0..4 {
            for i in 0..4 {
                let jitter = Vec3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                    0.0,
                ) * r;
                let pos = Vec3::new(
                    r * 1.05 + i as f64 * pitch,
                    r * 1.05 + j as f64 * pitch,
                    r * 1.1 + k as f64 * pitch,
                ) + jitter;
                let radius = r * rng.random_range(0.95..1.0);
                let id = sim.add_particle(pos, radius, 0, 0)?;
                weight += sim.particles().mass[id] * 9.81;
            }
        }
    }
    // The loose lattice buckles and collapses at about 0.4 s; by 1.1 s it is at rest.
    sim.run((1.2 / dt) as u64)?;
    let mut floor = 0.0;
    let n = 2000;
    for _ in 0..n {
        sim.step()?;
        floor += -sim.walls()[0].force.z;
    }
    Ok(CaseResult::new(
        "packed column: floor force / weight",
        1.0,
        floor / n as f64 / weight,
        0.01,
    ))
}

/// A sphere on one triangle, on the shared edge of two coplanar triangles, on the shared
/// vertex of a fan, and near an edge: the same normal force each time (no double push).
fn mesh_edges() -> Result<Vec<CaseResult>> {
    let m = soil("soil", 2580.0, 0.3, 1e8);
    let steel = soil("steel", 7850.0, 0.3, 7.9e10);
    // e = 1: no damping, so the one step taken adds no velocity-dependent force.
    let set = MaterialSet::new(vec![m.clone(), steel.clone()], "verification", |_, _| {
        Ok(pair(1.0, 0.5, 0.0))
    })?;
    let (r, delta) = (0.004, 2e-6);
    let e_star = 1.0 / ((1.0 - 0.09) / m.youngs_modulus() + (1.0 - 0.09) / steel.youngs_modulus());
    let expected = hertz::elastic_force(e_star, r, hertz::contact_radius(r, delta));
    let v = |x: f64, y: f64| Vec3::new(x, y, 0.0);
    let single = TriMesh::new(
        vec![v(-0.05, -0.05), v(0.05, -0.05), v(0.0, 0.05)],
        vec![[0, 1, 2]],
    );
    let square = TriMesh::new(
        vec![
            v(-0.05, -0.05),
            v(0.05, -0.05),
            v(0.05, 0.05),
            v(-0.05, 0.05),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    );
    let mut fan_v = vec![v(0.0, 0.0)];
    let mut fan_t = Vec::new();
    for k in 0..6 {
        let a = k as f64 * std::f64::consts::PI / 3.0;
        fan_v.push(v(0.05 * a.cos(), 0.05 * a.sin()));
        fan_t.push([0, 1 + k as u32, 1 + ((k + 1) % 6) as u32]);
    }
    let fan = TriMesh::new(fan_v, fan_t);
    // A box: near a convex edge (above the top face, close to the +x edge) and near a corner.
    let cube = TriMesh::cuboid(Vec3::new(-0.05, -0.05, -0.1), Vec3::new(0.05, 0.05, 0.0));
    let cases = [
        ("single triangle", single, v(0.0, 0.0)),
        ("shared edge", square.clone(), v(0.0, 0.0)),
        ("near shared edge", square, v(0.3 * r, -0.3 * r)),
        ("shared vertex of a fan", fan, v(0.0, 0.0)),
        (
            "box, near a convex edge",
            cube.clone(),
            v(0.05 - 0.2 * r, 0.01),
        ),
        (
            "box, near a corner",
            cube,
            v(0.05 - 0.2 * r, 0.05 - 0.3 * r),
        ),
    ];
    let mut out = Vec::new();
    for (name, mesh, at) in cases {
        let mut cfg = SimConfig::new(1e-9, 1e-3, Vec3::repeat(-1.0), Vec3::repeat(1.0));
        cfg.gravity = Vec3::zeros();
        let mut sim = Simulation::new(cfg, set.clone())?;
        sim.add_mesh(MovingMesh::new(name, mesh, 1, Motion::Fixed, Vec3::zeros()));
        sim.add_particle(at + Vec3::new(0.0, 0.0, r - delta), r, 0, 0)?;
        sim.step()?;
        out.push(CaseResult::new(
            format!("mesh contact, {name}: normal force (N)"),
            expected,
            -sim.meshes()[0].force.z,
            1e-6,
        ));
    }
    Ok(out)
}

/// A grain ten times thicker than a plate (20 mm against 2 mm: the tine's case, 8–20 mm grains
/// on an 8 mm tine, made harder) meets the plate's narrow face, each edge and each corner
/// once: the force along the normal from the nearest point is the one-contact Hertz force at
/// every angle around an edge (no jump from face to edge to face), with nothing sideways.
/// Near the narrow face the far faces' rims are in range too; they must not push.
fn thin_plate() -> Result<Vec<CaseResult>> {
    let m = soil("soil", 2580.0, 0.3, 1e8);
    let steel = soil("steel", 7850.0, 0.3, 7.9e10);
    let set = MaterialSet::new(vec![m.clone(), steel.clone()], "verification", |_, _| {
        Ok(pair(1.0, 0.5, 0.0))
    })?;
    let (r, delta, t) = (0.010, 3e-4, 0.002);
    let e_star = 1.0 / ((1.0 - 0.09) / m.youngs_modulus() + (1.0 - 0.09) / steel.youngs_modulus());
    let expected = hertz::elastic_force(e_star, r, hertz::contact_radius(r, delta));
    // Front (narrow) face at x = 0, top at z = 0, the broad faces at y = ±t/2.
    let plate = TriMesh::cuboid(
        Vec3::new(-0.1, -0.5 * t, -0.1),
        Vec3::new(0.0, 0.5 * t, 0.0),
    );
    let mid = -0.05;
    let edge = Vec3::new(0.0, 0.5 * t, mid);
    let around = |deg: f64| {
        let a = deg.to_radians();
        (edge, Vec3::new(a.cos(), a.sin(), 0.0))
    };
    let cases = [
        ("narrow face", (Vec3::new(0.0, 0.0, mid), Vec3::x())),
        ("edge, 0° (its face's side)", around(0.0)),
        ("edge, 30°", around(30.0)),
        ("edge, 60°", around(60.0)),
        ("edge, 90° (the broad face's side)", around(90.0)),
        (
            "edge to the top",
            (Vec3::zeros(), Vec3::new(1.0, 0.0, 1.0).normalize()),
        ),
        (
            "corner",
            (
                Vec3::new(0.0, 0.5 * t, 0.0),
                Vec3::new(1.0, 1.0, 1.0).normalize(),
            ),
        ),
    ];
    let mut out = Vec::new();
    for (name, (q, n)) in cases {
        let mut cfg = SimConfig::new(1e-9, 1e-3, Vec3::repeat(-1.0), Vec3::repeat(1.0));
        cfg.gravity = Vec3::zeros();
        let mut sim = Simulation::new(cfg, set.clone())?;
        sim.add_mesh(MovingMesh::new(
            "plate",
            plate.clone(),
            1,
            Motion::Fixed,
            Vec3::zeros(),
        ));
        sim.add_particle(q + n * (r - delta), r, 0, 0)?;
        sim.step()?;
        let on_grain = -sim.meshes()[0].force;
        let along = on_grain.dot(&n);
        out.push(CaseResult::new(
            format!("thin plate (2 mm, 20 mm grain), {name}: force along the normal (N)"),
            expected,
            along,
            1e-6,
        ));
        out.push(CaseResult::new(
            format!("thin plate, {name}: force across the normal / Hertz"),
            0.0,
            (on_grain - n * along).norm() / expected,
            1e-6,
        ));
    }
    Ok(out)
}
