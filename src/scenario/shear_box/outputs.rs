//! Files of a shear-box test: the curves as CSV, τ against displacement, and the Mohr–Coulomb plot.

use super::run::ShearResult;
use crate::error::{Error, Result};
use crate::io::plot::{Series, line_chart, scatter_xy};
use std::path::Path;

/// Every stress's curve in one CSV (one row per curve point).
pub fn write_curves_csv(path: &Path, r: &ShearResult) -> Result<()> {
    let csv_err = |e: csv::Error| Error::Input {
        file: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    w.write_record([
        "target_normal_stress_kpa",
        "displacement_mm",
        "shear_force_n",
        "normal_force_n",
        "area_m2",
        "shear_stress_kpa",
        "normal_stress_kpa",
        "lid_rise_mm",
    ])
    .map_err(csv_err)?;
    for t in &r.tests {
        for c in &t.curve {
            w.write_record(
                [
                    t.target_normal_stress_kpa,
                    c.displacement_mm,
                    c.shear_force_n,
                    c.normal_force_n,
                    c.area_m2,
                    c.shear_stress_kpa,
                    c.normal_stress_kpa,
                    c.lid_rise_mm,
                ]
                .map(|v| format!("{v}")),
            )
            .map_err(csv_err)?;
        }
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// τ against shear displacement, one line per normal stress.
pub fn plot_shear_curves(path: &Path, r: &ShearResult) -> Result<()> {
    let series: Vec<Series> = r
        .tests
        .iter()
        .map(|t| {
            Series::new(
                format!("σn = {} kPa", t.target_normal_stress_kpa),
                t.curve
                    .iter()
                    .map(|c| (c.displacement_mm, c.shear_stress_kpa))
                    .collect(),
            )
        })
        .collect();
    line_chart(
        path,
        &format!(
            "Direct shear, {} ({:.1} mm particles)",
            r.layer,
            r.particle_radius_m * 1e3
        ),
        "shear displacement (mm)",
        "shear stress τ (kPa)",
        &series,
        None,
    )
}

/// Peak and residual points with their fitted lines; c and φ in the title.
pub fn plot_mohr_coulomb(path: &Path, r: &ShearResult) -> Result<()> {
    let peak: Vec<(f64, f64)> = r
        .tests
        .iter()
        .map(|t| (t.peak_normal_stress_kpa, t.peak_shear_stress_kpa))
        .collect();
    let residual: Vec<(f64, f64)> = r
        .tests
        .iter()
        .map(|t| (t.residual_normal_stress_kpa, t.residual_shear_stress_kpa))
        .collect();
    let s_max = peak
        .iter()
        .chain(&residual)
        .map(|p| p.0)
        .fold(0.0, f64::max)
        * 1.1;
    let line = |name: &str, c: f64, slope: f64| {
        Series::new(name, vec![(0.0, c), (s_max, c + slope * s_max)])
    };
    let (pf, rf) = (&r.peak_fit, &r.residual_fit);
    scatter_xy(
        path,
        &format!(
            "{}: c = {:.2} ± {:.2} kPa, φ = {:.1} ± {:.1}° (peak, R² = {:.3})",
            r.layer,
            pf.cohesion_kpa,
            pf.cohesion_se_kpa,
            pf.friction_angle_deg,
            pf.friction_angle_se_deg,
            pf.r_squared
        ),
        "normal stress σn (kPa)",
        "shear stress τ (kPa)",
        &[("peak".into(), peak), ("residual".into(), residual)],
        &[
            line("peak fit", pf.cohesion_kpa, pf.slope),
            line(
                &format!(
                    "residual fit: c = {:.2} kPa, φ = {:.1}°",
                    rf.cohesion_kpa, rf.friction_angle_deg
                ),
                rf.cohesion_kpa,
                rf.slope,
            ),
        ],
    )
}
