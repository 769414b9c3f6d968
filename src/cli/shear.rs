//! `subsoil shear`: the virtual direct-shear box of one soil layer → c and φ.

use anyhow::Context;
use std::path::PathBuf;
use subsoil::scenario::shear_box::{
    ShearBoxSpec, ShearProgress, plot_mohr_coulomb, plot_shear_curves, shear_test, write_curves_csv,
};
use subsoil::soil::SoilModel;

#[derive(clap::Args, Debug)]
pub struct ShearArgs {
    /// Layer to test (a layer name of the soil model).
    #[arg(long, default_value = "plough_layer")]
    layer: String,
    /// Soil model file.
    #[arg(long, default_value = "calibration/table1.json")]
    material: PathBuf,
    /// Nominal particle radius, mm (default: the layer's).
    #[arg(long)]
    radius_mm: Option<f64>,
    /// Seed of the fill.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Shear-box settings.
    #[arg(long = "box", default_value = "calibration/shear_box.json")]
    box_file: PathBuf,
    /// Output folder (default: results/shear/<layer>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print a JSON summary on stdout instead of text.
    #[arg(long)]
    json: bool,
}

/// What `subsoil shear --json` prints: the summary of the test.
#[derive(serde::Serialize)]
struct ShearDoc<'a> {
    layer: &'a str,
    particle_radius_mm: f64,
    cohesion_kpa: f64,
    cohesion_se_kpa: f64,
    cohesion_ci95_kpa: (f64, f64),
    friction_angle_deg: f64,
    friction_angle_se_deg: f64,
    friction_angle_ci95_deg: (f64, f64),
    r_squared: f64,
    residual_cohesion_kpa: f64,
    residual_friction_angle_deg: f64,
    particles: usize,
    escaped: usize,
    wall_s: f64,
    warnings: &'a [String],
    out: String,
}

pub fn run(a: ShearArgs) -> anyhow::Result<()> {
    super::note_source(&a.material);
    let model = SoilModel::load(&a.material)?;
    let spec = ShearBoxSpec::load(&a.box_file)?;
    let layer = model.layer_index(&a.layer)?;
    if let Some(r) = a.radius_mm
        && !(r.is_finite() && r > 0.0)
    {
        anyhow::bail!("--radius-mm is {r}; it must be a positive number of millimetres");
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/shear").join(&a.layer));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;

    let pb = super::progress_bar(1000, "‰");
    pb.set_message(format!("shear box of {}", a.layer));
    let result = shear_test(
        &model,
        layer,
        &spec,
        a.radius_mm.map(|r| r * 1e-3),
        a.seed,
        |p: ShearProgress| {
            pb.set_position((p.fraction * 1000.0) as u64);
            pb.set_message(p.stage);
        },
    )
    .with_context(|| format!("shear-box test of layer {}", a.layer))?;
    pb.finish_and_clear();
    for w in &result.warnings {
        eprintln!("warning: {w}");
    }

    write_curves_csv(&out.join("shear_curves.csv"), &result)?;
    plot_shear_curves(&out.join("shear_stress.png"), &result)?;
    plot_mohr_coulomb(&out.join("mohr_coulomb.png"), &result)?;
    let json_path = out.join("result.json");
    // The curves are in shear_curves.csv; result.json keeps the summary of each stress.
    let mut doc = serde_json::to_value(&result)?;
    if let Some(tests) = doc.get_mut("tests").and_then(|t| t.as_array_mut()) {
        for t in tests {
            if let Some(o) = t.as_object_mut() {
                o.remove("curve");
            }
        }
    }
    std::fs::write(&json_path, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| format!("writing {}", json_path.display()))?;

    if a.json {
        let summary = ShearDoc {
            layer: &result.layer,
            particle_radius_mm: result.particle_radius_m * 1e3,
            cohesion_kpa: result.cohesion_kpa,
            cohesion_se_kpa: result.cohesion_se_kpa,
            cohesion_ci95_kpa: result.cohesion_ci95_kpa,
            friction_angle_deg: result.friction_angle_deg,
            friction_angle_se_deg: result.friction_angle_se_deg,
            friction_angle_ci95_deg: result.friction_angle_ci95_deg,
            r_squared: result.r_squared,
            residual_cohesion_kpa: result.residual_fit.cohesion_kpa,
            residual_friction_angle_deg: result.residual_fit.friction_angle_deg,
            particles: result.particles,
            escaped: result.escaped,
            wall_s: result.wall_s,
            warnings: &result.warnings,
            out: out.display().to_string(),
        };
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{} ({:.1} mm, {} particles): c = {:.2} ± {:.2} kPa, φ = {:.1} ± {:.1}° (peak, R² = {:.3}); \
             residual c = {:.2} kPa, φ = {:.1}°; {} escaped; {:.0} s",
            result.layer,
            result.particle_radius_m * 1e3,
            result.particles,
            result.cohesion_kpa,
            result.cohesion_se_kpa,
            result.friction_angle_deg,
            result.friction_angle_se_deg,
            result.r_squared,
            result.residual_fit.cohesion_kpa,
            result.residual_fit.friction_angle_deg,
            result.escaped,
            result.wall_s
        );
        for t in &result.tests {
            println!(
                "  σn {:>5.1} kPa: peak τ {:.2} kPa at σ {:.2} kPa ({:.1} mm), residual τ {:.2} kPa at σ {:.2} kPa, \
                 dilation {:+.2} mm, {:.0} kg/m³{}",
                t.target_normal_stress_kpa,
                t.peak_shear_stress_kpa,
                t.peak_normal_stress_kpa,
                t.peak_displacement_mm,
                t.residual_shear_stress_kpa,
                t.residual_normal_stress_kpa,
                t.final_lid_rise_mm,
                t.bulk_density_kg_m3,
                if t.consolidated {
                    ""
                } else {
                    " (NOT consolidated)"
                }
            );
        }
        println!("written to {}", out.display());
    }
    Ok(())
}
