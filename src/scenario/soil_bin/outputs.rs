//! Files a tool pass leaves behind: CSV, summary JSON, plots, VTK for ParaView.

use super::bed::layer_of;
use super::cross_section::{cross_section_png, marker_top_view};
use super::tool_pass::{ForceSample, PassIdentity, TillOutcome, TillResult, markers};
use crate::dem::simulation::Simulation;
use crate::design::ToolPart;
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
            .record(&self.dir.join("series.pvd"), sim.time(), 0, name)?;
        for (k, m) in sim.meshes().iter().enumerate() {
            let name = format!("{}_{:05}.vtp", m.name.to_lowercase(), self.frame);
            let force = DataArray::from_vec3s("force_n", &m.triangle_force);
            write_mesh_vtp(&self.dir.join(&name), &m.mesh, &[force], &[])?;
            self.series
                .record(&self.dir.join("series.pvd"), sim.time(), 1 + k as u32, name)?;
        }
        self.frame += 1;
        Ok(())
    }
}

/// Particles as a `.vtp` with radius, velocity, layer and marker arrays.
pub fn write_particles(path: &Path, sim: &Simulation) -> Result<()> {
    let p = &sim.particles();
    let points: Vec<[f64; 3]> = p.position.iter().map(|v| (*v).into()).collect();
    let arrays = [
        DataArray::f64("radius_m", p.radius.clone()),
        DataArray::from_vec3s("velocity_m_s", &p.velocity),
        DataArray::i32("layer", p.tag.iter().map(|&t| layer_of(t) as i32).collect()),
        DataArray::u8("marker", markers(sim).iter().map(|&m| m as u8).collect()),
    ];
    write_points_vtp(path, &points, &arrays)
}

/// Columns of `forces.csv`, one row per force record.
const FORCE_COLUMNS: [&str; 9] = [
    "t_s",
    "fx_n",
    "fy_n",
    "fz_n",
    "draft_n",
    "torque_x_nm",
    "torque_y_nm",
    "torque_z_nm",
    "tool_x_m",
];

/// Columns of one tool part's force, written after [`FORCE_COLUMNS`] where the records have
/// a part split (`edge_fx_n`, `edge_fy_n`, `edge_fz_n`, `shank_…`, `tine_…`).
fn part_columns() -> Vec<String> {
    ToolPart::ALL
        .iter()
        .flat_map(|p| ["fx_n", "fy_n", "fz_n"].map(|c| format!("{}_{c}", p.name())))
        .collect()
}

/// Writes the force records as `forces.csv` ([`FORCE_COLUMNS`], then the parts' forces where
/// the records have them; 7 significant digits).
pub fn write_forces_csv(path: &Path, samples: &[ForceSample]) -> Result<()> {
    let csv_err = |e: csv::Error| Error::Input {
        file: path.display().to_string(),
        message: e.to_string(),
    };
    let split = !samples.is_empty() && samples.iter().all(|s| s.part_force_n.is_some());
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    let mut header: Vec<String> = FORCE_COLUMNS.iter().map(|c| c.to_string()).collect();
    if split {
        header.extend(part_columns());
    }
    w.write_record(&header).map_err(csv_err)?;
    for s in samples {
        let mut row = vec![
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
        if let (true, Some(p)) = (split, s.part_force_n) {
            row.extend(p.iter().flatten());
        }
        w.write_record(row.iter().map(|v| format!("{v:.6e}")))
            .map_err(csv_err)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// Reads the force records back from a `forces.csv` (columns found by name, others ignored;
/// the parts' forces are optional).
pub fn read_forces_csv(path: &Path) -> Result<Vec<ForceSample>> {
    let parse = |message: String| Error::Parse {
        file: path.display().to_string(),
        message,
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| match e.into_kind() {
        csv::ErrorKind::Io(e) => Error::io(path, e),
        other => parse(format!("{other:?}")),
    })?;
    let header = r.headers().map_err(|e| parse(e.to_string()))?.clone();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| parse(format!("no column `{name}`")))
    };
    let index: Vec<usize> = FORCE_COLUMNS
        .iter()
        .filter(|&&c| c != "draft_n")
        .map(|c| column(c))
        .collect::<Result<_>>()?;
    let part_index: Option<Vec<usize>> = part_columns()
        .iter()
        .map(|c| header.iter().position(|h| h == c))
        .collect();
    let mut samples = Vec::new();
    for (line, record) in r.records().enumerate() {
        let record = record.map_err(|e| parse(e.to_string()))?;
        let field = |k: usize| -> Result<f64> {
            let field = record.get(k).unwrap_or("");
            field
                .trim()
                .parse()
                .map_err(|_| parse(format!("row {}: `{field}` is not a number", line + 1)))
        };
        let value = |k: usize| field(index[k]);
        let part_force_n = match &part_index {
            Some(ix) => {
                let mut p = [[0.0; 3]; 3];
                for (j, &k) in ix.iter().enumerate() {
                    p[j / 3][j % 3] = field(k)?;
                }
                Some(p)
            }
            None => None,
        };
        samples.push(ForceSample {
            t_s: value(0)?,
            force_n: [value(1)?, value(2)?, value(3)?],
            torque_nm: [value(4)?, value(5)?, value(6)?],
            tool_x_m: value(7)?,
            part_force_n,
        });
    }
    Ok(samples)
}

/// A finished case folder's `summary.json` and `forces.csv`.
pub fn read_case(dir: &Path) -> Result<(TillResult, Vec<ForceSample>)> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let result: TillResult = serde_json::from_str(&text).map_err(|e| Error::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })?;
    let samples = read_forces_csv(&dir.join("forces.csv"))?;
    Ok((result, samples))
}

/// What a case folder holds for a pass of the given inputs (see [`finished_case`]).
#[derive(Debug, Clone)]
pub enum FinishedCase {
    /// A finished pass of these inputs: reuse it.
    Reusable {
        /// The pass's result.
        result: Box<TillResult>,
        /// What could not be done on the way (the summary relabelled), if anything.
        note: Option<String>,
    },
    /// A finished pass of other inputs (design, bed, preset or speed changed since): run again.
    Stale(Box<TillResult>),
    /// No finished pass (no `summary.json`, or one that does not read).
    None,
}

/// Whether the case folder `dir` holds a finished pass of `id` (what `till` and `compare`
/// ask before they run a case). A summary is reusable when its key is `id.key`. A reused
/// summary written under another preset name (another preset with the same values) is
/// rewritten with today's, so that the folder's files say what they are.
pub fn finished_case(dir: &Path, id: &PassIdentity) -> FinishedCase {
    let path = dir.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return FinishedCase::None;
    };
    let Ok(mut done) = serde_json::from_str::<TillResult>(&text) else {
        return FinishedCase::None;
    };
    if done.inputs != id.key {
        return FinishedCase::Stale(Box::new(done));
    }
    let mut notes = Vec::new();
    if done.preset != id.preset {
        let relabelled = TillResult {
            inputs: id.key.clone(),
            preset: id.preset.clone(),
            ..done.clone()
        };
        match crate::experiment::write_json_atomic(&path, &relabelled) {
            Ok(()) => done = relabelled,
            Err(e) => notes.push(format!("could not update {} ({e})", path.display())),
        }
    }
    FinishedCase::Reusable {
        result: Box::new(done),
        note: (!notes.is_empty()).then(|| notes.join("; ")),
    }
}

/// A pass taken from the result cache into its case folder `dir`: `forces.csv` and
/// `summary.json` (last, so that a folder with a summary is whole), which is what a comparison
/// reads; the pictures and VTK need the pass's final state and are drawn only when it runs.
pub fn write_stored_pass(dir: &Path, stored: &super::pass_case::StoredPass) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_forces_csv(&dir.join("forces.csv"), &stored.samples)?;
    crate::experiment::write_json_atomic(&dir.join("summary.json"), &stored.result)
}

/// All result files of a finished pass into `dir`.
pub fn write_till_outputs(dir: &Path, o: &TillOutcome) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_forces_csv(&dir.join("forces.csv"), &o.samples)?;
    let json = serde_json::to_string_pretty(&o.result).map_err(|e| Error::Input {
        file: "summary".into(),
        message: e.to_string(),
    })?;
    std::fs::write(dir.join("summary.json"), json + "\n").map_err(|e| Error::io(dir, e))?;

    let r = &o.result;
    let series = vec![
        Series::new(
            "draft (−Fx)",
            o.samples.iter().map(|s| (s.t_s, -s.force_n[0])).collect(),
        ),
        Series::new(
            "vertical (Fz)",
            o.samples.iter().map(|s| (s.t_s, s.force_n[2])).collect(),
        ),
    ];
    line_chart(
        &dir.join("force.png"),
        &format!(
            "{} at {} km/h: draft {:.0} N (sd {:.0} N, SE {})",
            r.design,
            r.speed_kmh,
            r.draft_n,
            r.draft_sd_n,
            r.draft_se_n.map_or("—".into(), |se| format!("{se:.0} N"))
        ),
        "time (s)",
        "force on the tool (N)",
        &series,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::soil_bin::tool_pass::tests::records;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("target")
            .join("soil-bin-output-tests")
            .join(name);
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn forces_csv_reads_back_to_seven_digits() {
        let dir = temp_dir("forces");
        let samples = records(1);
        write_forces_csv(&dir.join("forces.csv"), &samples).unwrap();
        let back = read_forces_csv(&dir.join("forces.csv")).unwrap();
        assert_eq!(back.len(), samples.len());
        for (a, b) in samples.iter().zip(&back) {
            assert!((a.t_s - b.t_s).abs() <= 1e-6 * a.t_s);
            for k in 0..3 {
                assert!((a.force_n[k] - b.force_n[k]).abs() <= 1e-6 * a.force_n[k].abs());
            }
        }
        // Records with the force split by tool part carry it through the file.
        let split: Vec<ForceSample> = samples
            .iter()
            .map(|s| ForceSample {
                part_force_n: Some([
                    [-1.5, 0.25, 3.0],
                    [-20.0, 1.0, 0.5],
                    [s.force_n[0], 0.0, -7.0],
                ]),
                ..*s
            })
            .collect();
        write_forces_csv(&dir.join("split.csv"), &split).unwrap();
        let back = read_forces_csv(&dir.join("split.csv")).unwrap();
        let header = std::fs::read_to_string(dir.join("split.csv")).unwrap();
        assert!(
            header
                .lines()
                .next()
                .unwrap()
                .ends_with(",tine_fx_n,tine_fy_n,tine_fz_n")
        );
        for (a, b) in split.iter().zip(&back) {
            let (pa, pb) = (a.part_force_n.unwrap(), b.part_force_n.unwrap());
            for (ra, rb) in pa.iter().zip(&pb) {
                for k in 0..3 {
                    assert!((ra[k] - rb[k]).abs() <= 1e-6 * ra[k].abs(), "{pa:?} {pb:?}");
                }
            }
        }
        assert!(back_without_split(&dir, &samples));
        // Columns are found by name; others (a file with an awake fraction) are ignored.
        std::fs::write(
            dir.join("old.csv"),
            "t_s,fx_n,fy_n,fz_n,draft_n,torque_x_nm,torque_y_nm,torque_z_nm,tool_x_m,awake_fraction\n\
             0.01,-5,0,1,5,0,0,0,0.02,1\n",
        )
        .unwrap();
        let old = read_forces_csv(&dir.join("old.csv")).unwrap();
        assert_eq!((old[0].force_n[0], old[0].tool_x_m), (-5.0, 0.02));
        std::fs::write(dir.join("bad.csv"), "t_s,fx_n\n0.1,2\n").unwrap();
        let err = read_forces_csv(&dir.join("bad.csv")).unwrap_err();
        assert!(err.to_string().contains("no column `fy_n`"), "{err}");
    }

    /// Records without a split read back without one (no part columns are written).
    fn back_without_split(dir: &Path, samples: &[ForceSample]) -> bool {
        let text = std::fs::read_to_string(dir.join("forces.csv")).unwrap();
        let back = read_forces_csv(&dir.join("forces.csv")).unwrap();
        !text.contains("tine_fx_n")
            && back.iter().all(|s| s.part_force_n.is_none())
            && back.len() == samples.len()
    }
}
