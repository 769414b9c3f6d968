//! `subsoil inspect`: how much of a saved bed or pass is moving.

use anyhow::Context;
use std::path::PathBuf;
use subsoil::dem::checkpoint;
use subsoil::scenario::soil_bin::bed::Bed;
use subsoil::scenario::soil_bin::motion::{MotionProfile, THRESHOLDS_M_S};
use subsoil::scenario::soil_bin::tool_pass::PassState;

#[derive(clap::Args, Debug)]
pub struct InspectArgs {
    /// A bed (`results/beds/<preset>-<seed>.bed`) or a pass checkpoint
    /// (`results/compare/<preset>/<case>/resume.state`).
    file: PathBuf,
    /// Slab length along travel, mm.
    #[arg(long, default_value_t = 50.0)]
    slab_mm: f64,
    /// Print the profile as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: InspectArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.slab_mm.is_finite() && a.slab_mm > 0.0,
        "--slab-mm must be > 0, got {}",
        a.slab_mm
    );
    let ext = a.file.extension().and_then(|e| e.to_str()).unwrap_or("");
    anyhow::ensure!(
        ext == "bed" || ext == "state",
        "{}: expected a bed (.bed) or a pass checkpoint (.state)",
        a.file.display()
    );
    let sim = if ext == "bed" {
        Bed::load(&a.file)?.sim
    } else {
        checkpoint::load_state::<PassState>(&a.file)
            .with_context(|| {
                format!(
                    "{} is neither a bed (.bed) nor a pass checkpoint",
                    a.file.display()
                )
            })?
            .sim
    };
    let m = MotionProfile::of(&sim, a.slab_mm);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&m)?);
        return Ok(());
    }
    let heads = THRESHOLDS_M_S.map(|t| format!(">{:>4} mm/s", t * 1e3));
    println!(
        "{}: t = {:.3} s, {} particles; moving (speed or spin × radius) {}",
        a.file.display(),
        m.time_s,
        m.particles,
        heads
            .iter()
            .zip(m.moving)
            .map(|(h, s)| format!("{} {:.1} %", h.trim(), 100.0 * s))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let origin = match m.tool_front_m {
        Some(x) => format!("from the tool's front (x = {:.0} mm)", x * 1e3),
        None => "from x = 0 (no tool)".into(),
    };
    println!(
        "slab {origin}, mm   particles  {}   mean v (x, y, z) mm/s",
        heads.join("  ")
    );
    for s in &m.slabs {
        println!(
            "{:>6.0} .. {:<6.0} {:>10}  {}   ({:.1}, {:.1}, {:.1})",
            s.from_mm,
            s.to_mm,
            s.particles,
            s.moving
                .iter()
                .map(|v| format!("{:>10.1} %", 100.0 * v))
                .collect::<Vec<_>>()
                .join(" "),
            s.mean_velocity_mm_s[0],
            s.mean_velocity_mm_s[1],
            s.mean_velocity_mm_s[2]
        );
    }
    Ok(())
}
