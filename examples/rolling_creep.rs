//! A sphere on a slope held by rolling friction (tan θ below μ_r, sliding friction above it)
//! should stay where it is; with the constant-directional torque integrated explicitly it
//! creeps downhill at a speed that falls with the time step; applied as dry friction
//! (`own_spin_implicit`) it is held at every step. Prints the creep for both integrations, four
//! step fractions and three slopes (`results/sensitivity/rolling-creep.md`, issue 20).
//!
//! `cargo run --release --example rolling_creep`

use subsoil::dem::contact::rolling::RollingModel;
use subsoil::dem::material::{Material, MaterialSet, PairCoefficients, rayleigh_time_step};
use subsoil::dem::mesh::Vec3;
use subsoil::dem::simulation::{SimConfig, Simulation};
use subsoil::dem::surface::PlaneWall;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let m = Material {
        name: "plough_layer".into(),
        density: 2580.0,
        shear_modulus: 1e8,
        poisson_ratio: 0.3,
    };
    let (r, mu_r) = (0.005, 0.1);
    println!("rolling_model,fraction_of_rayleigh,tan_slope,creep_m_s,final_omega_y_rad_s");
    let models = [RollingModel::OwnSpin, RollingModel::OwnSpinImplicit];
    let fractions = [0.2, 0.1, 0.05, 0.025];
    let runs = models
        .into_iter()
        .flat_map(|m| fractions.map(|f| (m, f)))
        .flat_map(|(m, f)| [0.0f64, 0.05, 0.09, 0.15].map(|t| (m, f, t)));
    for (model, fraction, tan) in runs {
        {
            let set = MaterialSet::new(vec![m.clone()], "creep", |_, _| {
                Ok(PairCoefficients {
                    restitution: 0.5,
                    static_friction: 0.5,
                    rolling_friction: mu_r,
                    surface_energy: 0.0,
                })
            })?;
            let th = tan.atan();
            let mut config = SimConfig::new(
                fraction * rayleigh_time_step(r, &m),
                1e-3,
                Vec3::repeat(-10.0),
                Vec3::repeat(10.0),
            );
            config.gravity = Vec3::new(9.81 * th.sin(), 0.0, -9.81 * th.cos());
            config.rolling_model = model;
            let mut sim = Simulation::new(config, set)?;
            sim.add_particle(Vec3::new(0.0, 0.0, 0.999 * r), r, 0, 0)?;
            sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), 0));
            // Let the first contact settle, then measure over 0.5 s.
            while sim.time() < 0.1 {
                sim.step()?;
            }
            let x0 = sim.particles().position()[0].x;
            let t0 = sim.time();
            while sim.time() < t0 + 0.5 {
                sim.step()?;
            }
            let creep = (sim.particles().position()[0].x - x0) / (sim.time() - t0);
            let name = serde_json::to_value(model)?;
            println!(
                "{},{fraction},{tan},{creep:.4e},{:.4e}",
                name.as_str().unwrap_or("?"),
                sim.particles().omega()[0].y
            );
        }
    }
    Ok(())
}
