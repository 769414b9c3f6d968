//! `subsoil table1`: print Table 1 (`docs/physics.md#soil-model`) from a material file, and
//! `--check`: run the funnel test on each layer and show that calibrating the surface energy from
//! those angles gives Table 1's value back.

use super::calibrate::{ScenarioArgs, watch};
use anyhow::Context;
use serde::Serialize;
use std::path::{Path, PathBuf};
use subsoil::calibration::study::{CalibrationEvent, CheckedLayer, table1_round_trip};
use subsoil::calibration::table1_check::{LEVELS, PARAMETER, RANGE, RoundTrip, TOLERANCE};
use subsoil::soil::SoilModel;

/// The check's funnel: calibration/funnel.json with a smaller heap (9 d), which stays clear of
/// the orifice at every design level (the file's notes say why).
const CHECK_FUNNEL: &str = "calibration/funnel_table1_check.json";

/// The round trip calibrates this parameter.
#[derive(clap::Args, Debug)]
pub struct Table1Args {
    /// Soil model file.
    #[arg(long, default_value = "calibration/table1.json")]
    material: PathBuf,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
    /// Run the round trip: funnel test at Table 1, then calibrate the surface energy back.
    #[arg(long)]
    check: bool,
    /// Nominal particle radius of the check's funnel tests, mm (default: the layers').
    #[arg(long)]
    radius_mm: Option<f64>,
    /// Funnel tests of the "measured" angle. The study took 5; with 5 the recovered value's
    /// noise is about the 10 % pass mark (`docs/calibration.md`), so the check takes 40.
    #[arg(long, default_value_t = 40)]
    seeds: usize,
    /// Funnel tests per design level.
    #[arg(long, default_value_t = 18)]
    design_seeds: usize,
    /// The same seeds at every design level (common random numbers) instead of fresh ones; the
    /// fit's interval assumes independent levels, so fresh seeds are the default.
    #[arg(long, conflicts_with = "independent_seeds")]
    common_seeds: bool,
    /// Fresh seeds at every design level: the default (kept so that earlier commands still run).
    #[arg(long, hide = true)]
    independent_seeds: bool,
    /// Output folder of the check's calibration reports.
    #[arg(long, default_value = "results/calibration/table1_check")]
    out: PathBuf,
    #[command(flatten)]
    scenario: ScenarioArgs,
}

/// Rows of Table 1: label and the value per layer.
fn rows(m: &SoilModel) -> Vec<(&'static str, Vec<String>)> {
    let per = |f: &dyn Fn(&subsoil::soil::SoilLayer) -> String| -> Vec<String> {
        m.layers.iter().map(f).collect()
    };
    let s = &m.steel;
    vec![
        (
            "particle radius (mm)",
            per(&|l| format!("{}", l.particle_radius_mm)),
        ),
        (
            "particle density (kg/m³)",
            per(&|l| format!("{}", l.particle_density_kg_m3)),
        ),
        (
            "Poisson's ratio of soil",
            per(&|l| format!("{:.2}", l.poisson_ratio)),
        ),
        (
            "shear modulus of soil (Pa)",
            per(&|l| format!("{:.3e}", l.shear_modulus_pa)),
        ),
        (
            "JKR surface energy, soil–soil (J/m²)",
            per(&|l| format!("{}", l.soil_soil.surface_energy_j_m2)),
        ),
        (
            "number of particles in the bin",
            per(&|l| l.particles_in_bin.map_or("–".into(), |n| n.to_string())),
        ),
        (
            "restitution, soil–soil",
            per(&|l| format!("{:.2}", l.soil_soil.restitution)),
        ),
        (
            "static friction, soil–soil",
            per(&|l| format!("{:.2}", l.soil_soil.static_friction)),
        ),
        (
            "rolling friction, soil–soil",
            per(&|l| format!("{:.2}", l.soil_soil.rolling_friction)),
        ),
        (
            "density of steel (kg/m³)",
            per(&|_| format!("{}", s.density_kg_m3)),
        ),
        (
            "Poisson's ratio of steel",
            per(&|_| format!("{:.2}", s.poisson_ratio)),
        ),
        (
            "shear modulus of steel (Pa)",
            per(&|_| format!("{:.2e}", s.shear_modulus_pa)),
        ),
        (
            "restitution, soil–steel",
            per(&|l| format!("{:.2}", l.soil_steel.restitution)),
        ),
        (
            "static friction, soil–steel",
            per(&|l| format!("{:.2}", l.soil_steel.static_friction)),
        ),
        (
            "rolling friction, soil–steel",
            per(&|l| format!("{:.2}", l.soil_steel.rolling_friction)),
        ),
        (
            "bulk density, measured (kg/m³)",
            per(&|l| format!("{}", l.bulk_density_kg_m3)),
        ),
        (
            "JKR surface energy, soil–steel (J/m²) [default]",
            per(&|l| format!("{}", l.soil_steel.surface_energy_j_m2)),
        ),
    ]
}

fn print_table(m: &SoilModel) {
    let width = rows(m)
        .iter()
        .map(|(l, _)| l.chars().count())
        .max()
        .unwrap_or(10);
    print!("{:<width$}", "parameter");
    for l in &m.layers {
        print!("  {:>14}", l.name);
    }
    println!();
    for (label, values) in rows(m) {
        let pad = width.saturating_sub(label.chars().count());
        print!("{label}{}", " ".repeat(pad));
        for v in values {
            print!("  {v:>14}");
        }
        println!();
    }
}

/// `table1 --json`: the file's layers.
#[derive(Serialize)]
struct TableDoc<'a> {
    source: &'a Path,
    description: &'a str,
    radius_spread_percent: f64,
    between_layers: &'a str,
    notes: &'a [String],
    layers: Vec<serde_json::Value>,
}

/// `table1 --check --json`.
#[derive(Serialize)]
struct CheckDoc<'a> {
    source: &'a Path,
    tolerance: f64,
    pass: bool,
    layers: Vec<serde_json::Value>,
    check: &'a [CheckedLayer],
}

/// Every layer with all its fields and the steel's.
fn layers_json(m: &SoilModel) -> anyhow::Result<Vec<serde_json::Value>> {
    m.layers
        .iter()
        .map(|l| {
            let mut v = serde_json::to_value(l)?;
            if let Some(o) = v.as_object_mut() {
                o.insert("steel".into(), serde_json::to_value(&m.steel)?);
            }
            Ok(v)
        })
        .collect()
}

pub fn run(a: Table1Args) -> anyhow::Result<()> {
    super::note_source(&a.material);
    let model = SoilModel::load(&a.material)?;
    if !a.check {
        if a.json {
            let doc = TableDoc {
                source: &a.material,
                description: &model.description,
                radius_spread_percent: model.radius_spread_percent,
                between_layers: &model.between_layers,
                notes: &model.notes,
                layers: layers_json(&model)?,
            };
            println!("{}", serde_json::to_string_pretty(&doc)?);
        } else {
            println!("Table 1 from {}", a.material.display());
            print_table(&model);
        }
        return Ok(());
    }

    let trip = RoundTrip {
        seeds: a.seeds,
        design_seeds: a.design_seeds,
        independent_seeds: !a.common_seeds,
        radius_mm: a.radius_mm,
        soil_model: a.material.clone(),
    };
    let (funnel, cache) = a.scenario.load(CHECK_FUNNEL)?;
    let pb = super::progress_bar(1, "funnel tests");
    let mut watch = watch(&pb);
    let results = table1_round_trip(
        &trip,
        &model,
        &funnel,
        &cache,
        &a.out,
        |e: CalibrationEvent<'_>| {
            if let CalibrationEvent::LayerStarted(layer) = e {
                pb.suspend(|| {
                    eprintln!(
                        "{layer}: {} funnel tests at Table 1, then the calibration",
                        a.seeds
                    )
                });
            }
            watch(e)
        },
    )
    .context("the Table 1 round trip")?;
    pb.finish_and_clear();
    let all_pass = results.iter().all(|c| c.check.pass);
    if a.json {
        let doc = CheckDoc {
            source: &a.material,
            tolerance: TOLERANCE,
            pass: all_pass,
            layers: layers_json(&model)?,
            check: &results,
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print_table(&model);
        println!(
            "\nround trip: {PARAMETER} from the simulated angles ({} seeds; {} levels over [{}, {}] × Table 1, {} {} seeds each)",
            a.seeds,
            LEVELS,
            RANGE.0,
            RANGE.1,
            a.design_seeds,
            if !a.common_seeds { "fresh" } else { "shared" }
        );
        println!(
            "{:<14} {:>10} {:>10} {:>10} {:>18} {:>9} {:>22}  result",
            "layer",
            "angle (°)",
            "Table 1",
            "recovered",
            "95 % interval",
            "error",
            "verification err (°)"
        );
        for r in results.iter().map(|c| &c.check) {
            println!(
                "{:<14} {:>10.2} {:>10.3} {:>10.3} {:>18} {:>8.1}% {:>22.2}  {}",
                r.layer,
                r.simulated_angle_deg,
                r.table1_surface_energy,
                r.recovered_surface_energy,
                match r.interval_95 {
                    Some([lo, hi]) => format!("[{lo:.3}, {hi:.3}]"),
                    None => "–".into(),
                },
                100.0 * r.signed_error,
                r.verification_error_deg,
                if r.pass { "pass" } else { "FAIL" }
            );
        }
    }
    if !all_pass {
        anyhow::bail!(
            "the round trip did not recover Table 1's surface energy within {:.0} % (with Table 1 inside \
             the 95 % interval) for every layer",
            100.0 * TOLERANCE
        );
    }
    Ok(())
}
