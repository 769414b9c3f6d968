//! One-off migration: judges committed passes by the steady rule (`docs/convergence.md`) from
//! their `forces.csv`, and writes the verdict (and, for a steady pass, its steady window's
//! statistics) into their `summary.json`. Run once over `results/`; deleted after.
//!
//!     cargo run --release --example migrate_steadiness -- results/compare/quick/*/summary.json

use subsoil::design::{build_mesh, load_design};
use subsoil::scenario::soil_bin::outputs::read_forces_csv;
use subsoil::scenario::soil_bin::spec::{BinFile, BinPreset};
use subsoil::scenario::soil_bin::tool_pass::{PassEnd, PassTimes, TillResult, draft_statistics};

fn preset(name: &str) -> Option<BinPreset> {
    let base = name.split('+').next().unwrap_or(name);
    for file in [
        "calibration/soil_bin.json",
        "calibration/soil_bin_sensitivity.json",
        "calibration/soil_bin_convergence.json",
    ] {
        let text = std::fs::read_to_string(file).ok()?;
        let f: BinFile = serde_json::from_str(&text).ok()?;
        if let Some(e) = f.presets.get(base) {
            return Some(e.preset.clone());
        }
    }
    None
}

fn main() -> anyhow::Result<()> {
    for arg in std::env::args().skip(1) {
        let path = std::path::Path::new(&arg);
        let dir = path.parent().unwrap();
        let mut r: TillResult = serde_json::from_str(&std::fs::read_to_string(path)?)?;
        if r.steadiness.is_some() {
            println!("{arg}: judged already");
            continue;
        }
        let Some(p) = preset(&r.preset) else {
            println!("{arg}: preset {} not found, skipped", r.preset);
            continue;
        };
        let design = load_design(&std::path::PathBuf::from(format!(
            "designs/{}.json",
            r.design.to_lowercase()
        )))?;
        let (lo, hi) = build_mesh(&design)?.bounding_box();
        let times = PassTimes::of(&p, hi.x - lo.x, r.speed_kmh);
        let samples = read_forces_csv(&dir.join("forces.csv"))?;
        let s = draft_statistics(&times, &samples)?;
        let w = s.window;
        if !s.steadiness.steady {
            // The trimmed window again: it must be the summary's, else the times are wrong.
            let rel = (w.mean_n - r.draft_n).abs() / r.draft_n.abs();
            if rel > 1e-6 {
                println!(
                    "{arg}: window mean {} N against the summary's {} N; skipped",
                    w.mean_n, r.draft_n
                );
                continue;
            }
        } else {
            r.draft_n = w.mean_n;
            r.draft_sd_n = w.sd_n;
            r.draft_se_n = Some(w.se_n);
            r.draft_se_df = Some(w.se_df);
            r.draft_se_conservative = Some(w.se_conservative);
            r.vertical_n = s.vertical_n;
            r.vertical_se_n = Some(s.vertical_se_n);
            r.side_n = s.side_n;
            r.window_s = [w.t0_s, w.t1_s];
            if r.parts.is_some() {
                r.parts = s.parts;
            }
        }
        println!(
            "{arg}: {} (ratio {:.2}, {:.0}-{:.0} mm)",
            s.steadiness.label(),
            s.steadiness.ratio(),
            s.steadiness.from_travel_mm,
            s.steadiness.to_travel_mm
        );
        r.steadiness = Some(s.steadiness);
        r.ended_by = Some(PassEnd::TravelLimit);
        subsoil::experiment::write_json_atomic(path, &r)?;
    }
    Ok(())
}
