//! `subsoil blade-check`: the 2-D blade's DEM force per metre against McKyes' plane-strain
//! wedge from the soil's shear-box strength (`docs/validation.md#2-d-blade`).

use std::path::PathBuf;
use subsoil::scenario::soil_bin::blade::{Blade, assess, markdown, write_report};
use subsoil::scenario::soil_bin::spec::BinSpec;
use subsoil::soil::strength::SoilStrength;

#[derive(clap::Args, Debug)]
pub struct BladeArgs {
    /// Soil-strength file (c, φ with standard errors, densities, depths, soil–steel friction).
    #[arg(long, default_value = "calibration/soil_strength_table1_4mm.json")]
    strength: PathBuf,
    /// Rake angles of the blades, degrees (face against the horizontal).
    #[arg(long, value_delimiter = ',', default_value = "90,60")]
    rakes_deg: Vec<f64>,
    /// Depths of the blades' tips, mm.
    #[arg(long, value_delimiter = ',', default_value = "100,200")]
    depths_mm: Vec<f64>,
    /// Height of the blades' tops above the soil surface, mm (the heap the model brackets).
    #[arg(long, default_value_t = 50.0)]
    top_above_mm: f64,
    /// Travel speed, km/h.
    #[arg(long, default_value_t = 5.0)]
    speed_kmh: f64,
    /// Folder of the DEM passes, one `<rake>-<depth>` case folder each (as
    /// scripts/validation/blade_2d.sh writes them); blade.md and blade.json are written there.
    #[arg(long, default_value = "results/validation/blade")]
    results: PathBuf,
    /// Bin file of the slab preset the passes ran on (its slab width sets the blade's).
    #[arg(long, default_value = "calibration/soil_bin_validation.json")]
    bin: PathBuf,
    /// The slab preset.
    #[arg(long, default_value = "blade-slab")]
    preset: String,
    /// Monte Carlo draws for the model's uncertainty.
    #[arg(long, default_value_t = 2000)]
    samples: usize,
    /// Seed of the Monte Carlo.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the report as JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

pub fn run(a: BladeArgs) -> anyhow::Result<()> {
    let strength = SoilStrength::load(&a.strength)?;
    let spec = BinSpec::load(&a.bin, &a.preset)?;
    let Some(slab) = spec.pass.slab_width else {
        anyhow::bail!(
            "preset {} of {} has no slab_width_mm: the blade check needs the slab preset its passes ran on",
            a.preset,
            a.bin.display()
        );
    };
    if !(a.speed_kmh.is_finite() && a.speed_kmh >= 0.0) {
        anyhow::bail!("--speed-kmh is {}; give a speed ≥ 0 km/h", a.speed_kmh);
    }
    let mut blades = Vec::new();
    for &rake_deg in &a.rakes_deg {
        for &depth_mm in &a.depths_mm {
            if !(rake_deg > 0.0 && rake_deg <= 90.0 && depth_mm > 0.0 && a.top_above_mm >= 0.0) {
                anyhow::bail!(
                    "blade {rake_deg}° at {depth_mm} mm, top {} mm above the surface: give rakes in (0, 90]°, depths > 0 mm and a top ≥ 0 mm",
                    a.top_above_mm
                );
            }
            blades.push(Blade {
                rake_deg,
                depth_mm,
                top_above_mm: a.top_above_mm,
            });
        }
    }
    let report = assess(
        &strength,
        &a.strength.display().to_string(),
        &blades,
        a.speed_kmh,
        &a.results,
        2.0 * slab,
        a.samples,
        a.seed,
    )?;
    write_report(&a.results, &report)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", markdown(&report));
    }
    eprintln!("blade.md, blade.json in {}", a.results.display());
    Ok(())
}
