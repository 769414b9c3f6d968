//! Files a tool pass leaves behind: CSV, summary JSON, plots, VTK for ParaView.

use super::bed::layer_of;
use super::cross_section::{cross_section_png, marker_top_view};
use super::tool_pass::{TillOutcome, markers};
use crate::dem::simulation::Simulation;
use crate::error::{Error, Result};
use crate::io::plot::{Series, heatmap, line_chart};
use crate::io::vtk::{DataArray, PvdSeries, write_mesh_vtp, write_points_vtp};
use std::path::{Path, PathBuf};

/// Writes a particle snapshot (layer, marker, radius, velocity) and the tool mesh with its
/// per-triangle force, and adds both to the `.pvd` series.
pub struct VtkSeriesWriter {
    dir: PathBuf,
    series: PvdSeries,
    frame: usize,
}

impl VtkSeriesWriter {
    /// A writer into `dir` (created).
    pub fn new(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        Ok(VtkSeriesWriter {
            dir: dir.to_path_buf(),
            series: PvdSeries::new(),
            frame: 0,
        })
    }

    /// Writes frame `self.frame` for the current state.
    pub fn write(&mut self, sim: &Simulation) -> Result<()> {
        let name = format!("particles_{:05}.vtp", self.frame);
        write_particles(&self.dir.join(&name), sim)?;
        self.series
            .record(&self.dir.join("series.pvd"), sim.time, 0, name)?;
        for (k, m) in sim.meshes.iter().enumerate() {
            let name = format!("{}_{:05}.vtp", m.name.to_lowercase(), self.frame);
            let force = DataArray::from_vec3s("force_n", &m.triangle_force);
            write_mesh_vtp(&self.dir.join(&name), &m.mesh, &[force], &[])?;
            self.series
                .record(&self.dir.join("series.pvd"), sim.time, 1 + k as u32, name)?;
        }
        self.frame += 1;
        Ok(())
    }
}

/// Particles as a `.vtp` with radius, velocity, layer and marker arrays.
pub fn write_particles(path: &Path, sim: &Simulation) -> Result<()> {
    let p = &sim.particles();
    let points: Vec<[f64; 3]> = p.position.iter().map(|v| (*v).into()).collect();
    write_points_vtp(
        path,
        &points,
        &[
            DataArray::f64("radius_m", p.radius.clone()),
            DataArray::from_vec3s("velocity_m_s", &p.velocity),
            DataArray::i32("layer", p.tag.iter().map(|&t| layer_of(t) as i32).collect()),
            DataArray::u8("marker", markers(sim).iter().map(|&m| m as u8).collect()),
        ],
    )
}

/// All result files of a finished pass into `dir`.
pub fn write_till_outputs(dir: &Path, o: &TillOutcome) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let csv_path = dir.join("forces.csv");
    let mut w = csv::Writer::from_path(&csv_path).map_err(|e| Error::Input {
        file: csv_path.display().to_string(),
        message: e.to_string(),
    })?;
    let csv_err = |e: csv::Error| Error::Input {
        file: csv_path.display().to_string(),
        message: e.to_string(),
    };
    w.write_record([
        "t_s",
        "fx_n",
        "fy_n",
        "fz_n",
        "draft_n",
        "torque_x_nm",
        "torque_y_nm",
        "torque_z_nm",
        "tool_x_m",
    ])
    .map_err(csv_err)?;
    for s in &o.samples {
        let row = [
            s.t_s,
            s.force_n[0],
            s.force_n[1],
            s.force_n[2],
            -s.force_n[0],
            s.torque_nm[0],
            s.torque_nm[1],
            s.torque_nm[2],
            s.tool_x_m,
        ];
        w.write_record(row.iter().map(|v| format!("{v:.6e}")))
            .map_err(csv_err)?;
    }
    w.flush().map_err(|e| Error::io(&csv_path, e))?;
    let json = serde_json::to_string_pretty(&o.result).map_err(|e| Error::Input {
        file: "summary".into(),
        message: e.to_string(),
    })?;
    std::fs::write(dir.join("summary.json"), json + "\n").map_err(|e| Error::io(dir, e))?;

    let r = &o.result;
    line_chart(
        &dir.join("force.png"),
        &format!(
            "{} at {} km/h: draft {:.0} ± {:.0} N",
            r.design, r.speed_kmh, r.draft_n, r.draft_sd_n
        ),
        "time (s)",
        "force on the tool (N)",
        &[
            Series::new(
                "draft (−Fx)",
                o.samples.iter().map(|s| (s.t_s, -s.force_n[0])).collect(),
            ),
            Series::new(
                "vertical (Fz)",
                o.samples.iter().map(|s| (s.t_s, s.force_n[2])).collect(),
            ),
        ],
        Some((o.window.t0_s, o.window.t1_s)),
    )?;
    let p = &o.sim.particles();
    let layers: Vec<u8> = p.tag.iter().map(|&t| layer_of(t).min(2)).collect();
    let mk = markers(&o.sim);
    cross_section_png(
        &dir.join("cross_section.png"),
        &p.position,
        &p.radius,
        &layers,
        Some(&mk),
        &o.disturbance.section,
        &o.disturbance_config,
    )?;
    if mk.iter().any(|&m| m) {
        marker_top_view(
            &dir.join("markers_top.png"),
            &p.position,
            &mk,
            &p.radius,
            Some(o.disturbance_config.tool_path_y_m),
        )?;
    }
    // Force cloud: the tool mesh with its mean per-triangle force around mid-pass.
    let mags: Vec<f64> = o.force_cloud.iter().map(|f| f.norm()).collect();
    let area: Vec<f64> = (0..o.cloud_mesh.len())
        .map(|t| o.cloud_mesh.triangle_area(t))
        .collect();
    let pressure: Vec<f64> = mags
        .iter()
        .zip(&area)
        .map(|(f, a)| if *a > 0.0 { f / a } else { 0.0 })
        .collect();
    write_mesh_vtp(
        &dir.join("force_cloud.vtp"),
        &o.cloud_mesh,
        &[
            DataArray::from_vec3s("force_n", &o.force_cloud),
            DataArray::f64("force_magnitude_n", mags.clone()),
            DataArray::f64("pressure_pa", pressure.clone()),
        ],
        &[],
    )?;
    force_cloud_png(&dir.join("force_cloud.png"), o, &pressure)?;
    Ok(())
}

/// Side view (x–z) of the contact pressure on the tool, binned on a grid.
fn force_cloud_png(path: &Path, o: &TillOutcome, pressure: &[f64]) -> Result<()> {
    let (lo, hi) = o.cloud_mesh.bounding_box();
    let (nx, nz) = (40usize, 80usize);
    let (sx, sz) = ((hi.x - lo.x).max(1e-6), (hi.z - lo.z).max(1e-6));
    let mut sum = vec![0.0; nx * nz];
    let mut area = vec![0.0; nx * nz];
    // Spread each triangle over the cells it covers in the side view (sample points on a
    // barycentric grid), so large triangles fill their area instead of one cell.
    let cell_area = (sx / nx as f64) * (sz / nz as f64);
    for (t, &p) in pressure.iter().enumerate() {
        let [a, b, c] = o.cloud_mesh.corners(t);
        let projected = 0.5 * ((b.x - a.x) * (c.z - a.z) - (c.x - a.x) * (b.z - a.z)).abs();
        let k = ((4.0 * projected / cell_area).sqrt().ceil() as usize).clamp(1, 60);
        let w = o.cloud_mesh.triangle_area(t) / ((k * (k + 1) / 2) as f64);
        for i in 0..k {
            for j in 0..k - i {
                let (u, v) = (
                    (i as f64 + 1.0 / 3.0) / k as f64,
                    (j as f64 + 1.0 / 3.0) / k as f64,
                );
                let q = a + (b - a) * u + (c - a) * v;
                let ix = (((q.x - lo.x) / sx * nx as f64) as usize).min(nx - 1);
                let iz = (((q.z - lo.z) / sz * nz as f64) as usize).min(nz - 1);
                sum[iz * nx + ix] += p * w;
                area[iz * nx + ix] += w;
            }
        }
    }
    let values: Vec<f64> = sum
        .iter()
        .zip(&area)
        .map(|(s, a)| if *a > 0.0 { s / a / 1e3 } else { f64::NAN })
        .collect();
    heatmap(
        path,
        &format!(
            "{} at {} km/h: contact pressure (kPa), side view",
            o.result.design, o.result.speed_kmh
        ),
        "x (m, travel →)",
        "z (m)",
        (lo.x, hi.x),
        (lo.z, hi.z),
        nx,
        nz,
        &values,
        &[],
    )
}
