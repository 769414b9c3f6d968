//! Does a prepared bed stay asleep when nothing disturbs it? The control of issue 21's
//! measurements: the same bed, sleeping particles on (default thresholds), no tool. Prints,
//! every 0.01 s, the awake fraction, the particles' median speed and the largest
//! displacement since the start (in diameters).
//!
//! `cargo run --release --example bed_at_rest -- <bed file> [own_spin|own_spin_implicit] [seconds]`

use subsoil::dem::SleepSettings;
use subsoil::dem::contact::rolling::RollingModel;
use subsoil::scenario::soil_bin::bed::Bed;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        return Err("usage: bed_at_rest <bed file> [own_spin|own_spin_implicit] [seconds]".into());
    };
    let model = match args.get(2).map(String::as_str) {
        None | Some("own_spin") => RollingModel::OwnSpin,
        Some("own_spin_implicit") => RollingModel::OwnSpinImplicit,
        Some(other) => return Err(format!("unknown rolling model {other}").into()),
    };
    let seconds: f64 = args.get(3).map_or(Ok(0.3), |s| s.parse())?;
    let mut sim = Bed::load(std::path::Path::new(path))?.sim;
    sim.set_rolling_model(model);
    sim.set_sleep(Some(SleepSettings::default()))?;
    let start = sim.particles().position.clone();
    let diameter = 2.0 * sim.particles().radius_range().1;
    let chunk = (0.01 / sim.config().time_step).round() as u64;
    println!("t_s,awake_fraction,median_speed_mm_s,max_displacement_diameters");
    while sim.time() < seconds - 1e-9 {
        sim.run(chunk)?;
        let p = sim.particles();
        let mut speed: Vec<f64> = p.velocity.iter().map(|v| v.norm()).collect();
        speed.sort_by(f64::total_cmp);
        let moved = p
            .position
            .iter()
            .zip(&start)
            .map(|(x, x0)| (x - x0).norm())
            .fold(0.0, f64::max);
        println!(
            "{:.3},{:.4},{:.3},{:.4}",
            sim.time(),
            1.0 - sim.asleep_count() as f64 / p.len() as f64,
            1e3 * speed[speed.len() / 2],
            moved / diameter
        );
    }
    Ok(())
}
