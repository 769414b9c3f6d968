//! `subsoil draft-model`: the analytic draft of a design from the soil's own strength
//! (`docs/draft_model.md`), by speed and component, with the c, φ errors propagated.

use anyhow::Context;
use std::path::{Path, PathBuf};
use subsoil::design::{Design, layout, load_design};
use subsoil::soil::strength::{SoilStrength, Spread};
use subsoil::soil::tool_force::{
    ElementForce, Failure, LayeredSoil, Subsoiler, SubsoilerForce, element_force, subsoiler_force,
};

#[derive(clap::Args, Debug)]
pub struct DraftModelArgs {
    /// Design file (a parametric design: shank + sweep tine).
    #[arg(long, default_value = "designs/css.json")]
    design: PathBuf,
    /// Soil-strength file (c, φ with standard errors, densities, depths, soil–steel friction).
    #[arg(long, default_value = "calibration/soil_strength_table1_4mm.json")]
    strength: PathBuf,
    /// Travel speeds, km/h.
    #[arg(long, value_delimiter = ',', default_value = "3,5,7")]
    speeds_kmh: Vec<f64>,
    /// Monte Carlo draws for the uncertainty.
    #[arg(long, default_value_t = 2000)]
    samples: usize,
    /// Seed of the Monte Carlo.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also predict the foot as a two-dimensional wedge across a bin this wide (mm), no wall
    /// friction: what a soil bin's side walls allow when they cut the side crescents off.
    #[arg(long)]
    bin_width_mm: Option<f64>,
    /// Print one JSON document on stdout instead of tables.
    #[arg(long)]
    json: bool,
}

/// The four outputs the Monte Carlo follows, in this order.
fn totals(f: &SubsoilerForce) -> Vec<f64> {
    vec![
        f.foot_only_draft_n,
        f.superposed_draft_n,
        f.foot_only_vertical_n,
        f.superposed_vertical_n,
    ]
}

/// What `subsoil draft-model --json` prints.
#[derive(serde::Serialize)]
struct DraftModelDoc<'a> {
    design: &'a Path,
    name: &'a str,
    strength_file: &'a Path,
    strength: &'a SoilStrength,
    tool: &'a Subsoiler,
    monte_carlo: MonteCarloDoc,
    bin_width_mm: Option<f64>,
    speeds: Vec<SpeedRow<'a>>,
}

/// The Monte Carlo settings in `subsoil draft-model --json`.
#[derive(serde::Serialize)]
struct MonteCarloDoc {
    samples: usize,
    seed: u64,
    /// The outputs followed, in the order of [`totals`].
    outputs: [&'static str; 4],
}

/// One speed of `subsoil draft-model --json`.
#[derive(serde::Serialize)]
struct SpeedRow<'a> {
    speed_kmh: f64,
    forces: &'a SubsoilerForce,
    foot_only_draft_n: Spread,
    superposed_draft_n: Spread,
    foot_only_vertical_n: Spread,
    superposed_vertical_n: Spread,
    superposed_draft_at_c_minus_plus_se_n: [f64; 2],
    superposed_draft_at_phi_minus_plus_se_n: [f64; 2],
    confined_foot: Option<&'a ElementForce>,
}

pub fn run(a: DraftModelArgs) -> anyhow::Result<()> {
    let strength = SoilStrength::load(&a.strength)?;
    for &v in &a.speeds_kmh {
        if !(v.is_finite() && v >= 0.0) {
            anyhow::bail!("--speeds-kmh holds {v}; speeds must be ≥ 0 km/h");
        }
    }
    if a.speeds_kmh.is_empty() {
        anyhow::bail!("--speeds-kmh is empty");
    }
    if let Some(b) = a.bin_width_mm
        && !(b.is_finite() && b > 0.0)
    {
        anyhow::bail!("--bin-width-mm is {b}; it must be a positive number of millimetres");
    }
    let design = load_design(&a.design)?;
    let Design::Parametric(p) = &design else {
        anyhow::bail!(
            "{}: draft-model needs a parametric design (shank + sweep tine), not an STL",
            a.design.display()
        );
    };
    let lay = layout(&design)?;
    let edge: Vec<[f64; 2]> = lay.profile.lead.iter().map(|q| [q.x, q.y]).collect();
    let tool = Subsoiler::from_outline(
        &edge,
        p.shank.thickness_mm * 1e-3,
        p.tine.width_mm * 1e-3,
        p.tine.length_mm * 1e-3,
        p.tine.lift_angle_deg.to_radians(),
        p.working_depth_mm * 1e-3,
        strength.critical_depth_width_ratio,
    )
    .with_context(|| format!("reading the tool outline of {}", a.design.display()))?;

    let soil = strength.nominal();
    let predict = |s: &LayeredSoil, kmh: f64| subsoiler_force(s, &tool, kmh / 3.6);
    let mut rows = Vec::new();
    for &kmh in &a.speeds_kmh {
        let f = predict(&soil, kmh).context("the model at the nominal strength")?;
        let mc = strength
            .monte_carlo(a.samples, a.seed, |s| predict(s, kmh).map(|f| totals(&f)))
            .context("propagating the c, φ errors")?;
        // One at a time: every layer's c, then φ, one standard error up and down.
        let shift = |kc: f64, kphi: f64| -> anyhow::Result<f64> {
            Ok(predict(&strength.shifted(kc, kphi), kmh)?.superposed_draft_n)
        };
        let sens = [
            shift(-1.0, 0.0)?,
            shift(1.0, 0.0)?,
            shift(0.0, -1.0)?,
            shift(0.0, 1.0)?,
        ];
        let confined = match a.bin_width_mm {
            Some(b) => Some(element_force(
                &soil,
                &subsoil::soil::tool_force::Element {
                    width_m: b * 1e-3,
                    ..tool.foot
                },
                kmh / 3.6,
                Failure::TwoD,
            )?),
            None => None,
        };
        rows.push((kmh, f, mc, sens, confined));
    }

    if a.json {
        let doc = DraftModelDoc {
            design: &a.design,
            name: design.name(),
            strength_file: &a.strength,
            strength: &strength,
            tool: &tool,
            monte_carlo: MonteCarloDoc {
                samples: a.samples,
                seed: a.seed,
                outputs: [
                    "foot_only_draft_n",
                    "superposed_draft_n",
                    "foot_only_vertical_n",
                    "superposed_vertical_n",
                ],
            },
            bin_width_mm: a.bin_width_mm,
            speeds: rows
                .iter()
                .map(|(kmh, f, mc, sens, confined)| SpeedRow {
                    speed_kmh: *kmh,
                    forces: f,
                    foot_only_draft_n: mc[0],
                    superposed_draft_n: mc[1],
                    foot_only_vertical_n: mc[2],
                    superposed_vertical_n: mc[3],
                    superposed_draft_at_c_minus_plus_se_n: [sens[0], sens[1]],
                    superposed_draft_at_phi_minus_plus_se_n: [sens[2], sens[3]],
                    confined_foot: confined.as_ref(),
                })
                .collect(),
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }

    println!(
        "draft-model: {} ({}) in {}",
        design.name(),
        a.design.display(),
        a.strength.display()
    );
    println!("soil (layers top down; c and φ ± one standard error):");
    println!(
        "  {:<14} {:>9} {:>14} {:>12} {:>8} {:>9} {:>12}",
        "layer", "bottom mm", "c kPa", "φ °", "corr", "ρ kg/m³", "μ soil–steel"
    );
    for l in &strength.layers {
        println!(
            "  {:<14} {:>9.0} {:>7.2} ± {:<4.2} {:>5.1} ± {:<4.1} {:>8.3} {:>9.0} {:>12.2}",
            l.name,
            l.layer_bottom_mm,
            l.cohesion_kpa,
            l.cohesion_se_kpa,
            l.friction_angle_deg,
            l.friction_angle_se_deg,
            l.cohesion_tan_friction_correlation,
            l.bulk_density_kg_m3,
            l.soil_steel_friction
        );
    }
    println!(
        "  soil–steel adhesion {} kPa, surcharge {} kPa, critical depth {} × element width",
        strength.soil_steel_adhesion_kpa,
        strength.surcharge_kpa,
        strength.critical_depth_width_ratio
    );
    let el = |name: &str, e: &subsoil::soil::tool_force::Element, how: &str| {
        println!(
            "  {name:<6} width {:.0} mm, rake {:.1}° ({how}), depth {:.0} mm, steel face {:.0}–{:.0} mm deep, \
             critical depth {:.0} mm",
            e.width_m * 1e3,
            e.rake_rad.to_degrees(),
            e.depth_m * 1e3,
            e.face_m[0] * 1e3,
            e.face_m[1] * 1e3,
            e.critical_depth_m * 1e3
        )
    };
    println!("tool:");
    el(
        "shank",
        &tool.shank,
        "chord of the leading edge, foot to surface",
    );
    el(
        "foot",
        &tool.foot,
        "tine lift angle; face taken to the surface",
    );
    if let Some((_, f, ..)) = rows.first() {
        println!("mechanisms (first speed):");
        let mech = |name: &str, e: &ElementForce| {
            println!(
                "  {name:<6} wedge to {:.0} mm: β {:.1}°, m {:.2}, failed soil {:.0} mm ahead of the tip and ±{:.0} mm \
                 wide at the surface; soil seen: c {:.2} kPa, φ {:.1}°, γ/g {:.0} kg/m³, δ {:.1}°",
                e.crescent_depth_m * 1e3,
                e.failure_angle_deg,
                e.rupture_ratio,
                e.rupture_ahead_of_tip_m * 1e3,
                e.half_width_at_surface_m * 1e3,
                e.soil.cohesion_pa * 1e-3,
                e.soil.friction_angle_rad.to_degrees(),
                e.soil.unit_weight_n_m3 / subsoil::soil::tool_force::G,
                e.soil.interface_friction_rad.to_degrees()
            )
        };
        mech("shank", &f.shank);
        mech("foot", &f.foot);
    }
    println!("draft by component, N (vertical force in brackets, positive up):");
    println!(
        "  {:>6} | {:>15} {:>8} {:>13} | {:>15} {:>13} | {:>15} | {:>15}",
        "km/h",
        "shank crescent",
        "lateral",
        "inertia",
        "foot crescent",
        "inertia",
        "foot only",
        "foot + shank"
    );
    let hv = |h: f64, v: f64| format!("{h:.0} ({v:+.0})");
    for (kmh, f, ..) in &rows {
        println!(
            "  {:>6.1} | {:>15} {:>8.0} {:>13} | {:>15} {:>13} | {:>15} | {:>15}",
            kmh,
            hv(f.shank.crescent_draft_n, f.shank.crescent_vertical_n),
            f.shank.lateral_draft_n,
            hv(f.shank.inertia_draft_n, f.shank.inertia_vertical_n),
            hv(f.foot.crescent_draft_n, f.foot.crescent_vertical_n),
            hv(f.foot.inertia_draft_n, f.foot.inertia_vertical_n),
            hv(f.foot_only_draft_n, f.foot_only_vertical_n),
            hv(f.superposed_draft_n, f.superposed_vertical_n),
        );
    }
    println!(
        "uncertainty from c and φ (Monte Carlo, {} draws, seed {}; each layer's c and tan φ with their correlation):",
        a.samples, a.seed
    );
    let sp = |s: &Spread| format!("{:.0} ± {:.0} [{:.0}, {:.0}]", s.mean, s.sd, s.lo95, s.hi95);
    for (kmh, _, mc, sens, _) in &rows {
        println!(
            "  {:>6.1} km/h: foot only {} N; foot + shank {} N (mean ± sd [95 %]); foot + shank at c ∓ se {:.0} / {:.0} N, \
             φ ∓ se {:.0} / {:.0} N",
            kmh,
            sp(&mc[0]),
            sp(&mc[1]),
            sens[0],
            sens[1],
            sens[2],
            sens[3]
        );
    }
    if let Some(b) = a.bin_width_mm {
        println!(
            "foot as a 2-D wedge across a {b:.0} mm bin (no side crescents, no wall friction):"
        );
        for (kmh, _, _, _, confined) in &rows {
            if let Some(c) = confined {
                println!(
                    "  {:>6.1} km/h: {} N, failed soil {:.0} mm ahead of the tip",
                    kmh,
                    hv(c.draft_n(), c.vertical_n()),
                    c.rupture_ahead_of_tip_m * 1e3
                );
            }
        }
    }
    println!(
        "foot only: the shank adds nothing (it works inside the soil the foot fails) — the lower estimate;\n\
         foot + shank: both as independent tools (their failed soil overlaps) — the upper estimate."
    );
    Ok(())
}
