//! Soil disturbance metrics from particles before and after the tool pass
//! (`docs/physics.md#soil-bin`).
//!
//! Per slab `x0 ≤ x < x1` normal to travel:
//! 1. A particle is *disturbed* when its full 3D displacement exceeds the threshold (*default* one
//!    mean diameter). 3D rather than (y, z) only, because a tine pushes soil forward as much as up
//!    and sideways: a particle shoved a diameter ahead has been loosened even if its section
//!    position barely changed.
//! 2. The (y, z) section is rasterised on square cells (*default* one mean diameter) whose edges
//!    lie on `z = surface_z_m + k·cell` and `y = path centre + k·cell`. Each particle whose
//!    *final* centre lies in the slab votes in the cell holding its centre; a cell is disturbed
//!    when disturbed particles are a strict majority of its votes.
//! 3. Each column's surface is the highest particle top (`z + r`): before the pass from the
//!    particles whose initial centre lies in the slab, after it from those whose final centre does.
//!    A cell without votes is soil when its bottom lies below the final surface (a gap between
//!    sparse particles, common in a slab one or two diameters thick) and takes the majority state
//!    of its labelled neighbours (ties: undisturbed); otherwise it is air.
//! 4. The disturbed region is the set of disturbed cells connected (8- or 4-neighbour) to a
//!    disturbed cell on the tool path: centre inside the path's y-range and above the theoretical
//!    subsoiling bottom `surface_z_m − working_depth_m`.
//! 5. Areas (m²): `Ad` = region soil below the original surface profile; `Apd` = region soil inside
//!    the plough-pan band; width `W` = y-extent of the region in the row of cells just below
//!    `surface_z_m` (the tool path width when the region does not reach it, flagged);
//!    `At = working_depth × W`, `Ap = pan thickness × W`; `Ae = Σ max(0, final − original) × cell`
//!    over the columns the region spans (restricted to those columns so that surface noise of the
//!    untouched bed, which only adds, does not count as heave). `d = Ad/At`, `q = Ae/At`,
//!    `w = Apd/Ap`.
//!
//! Over slabs the areas are averaged and the ratios are taken of the averaged areas, so the mean
//! `d` is exactly `ad_m2 / at_m2`.

use crate::dem::mesh::Vec3;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Where errors from this module say the input came from.
const SOURCE: &str = "disturbance metrics";

/// Upper bound on the cells of one section raster, so a wrong unit cannot exhaust memory.
const MAX_CELLS: usize = 20_000_000;

/// Which neighbours make cells connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Connectivity {
    /// Edge neighbours only.
    Four,
    /// Edge and corner neighbours.
    #[default]
    Eight,
}

/// What to measure and where (SI units; z up, x along travel, y across).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DisturbanceConfig {
    /// z of the original (flat) soil surface, m.
    pub surface_z_m: f64,
    /// Working depth below the surface (> 0), m; the theoretical subsoiling bottom is
    /// `surface_z_m − working_depth_m`.
    pub working_depth_m: f64,
    /// z of the plough pan's top, m.
    pub plough_pan_top_z_m: f64,
    /// z of the plough pan's bottom (below its top), m.
    pub plough_pan_bottom_z_m: f64,
    /// y-range swept by the tool, `(y_min, y_max)`, m.
    pub tool_path_y_m: (f64, f64),
    /// Slabs `(x0, x1)` in the steady region, m.
    pub slabs_x_m: Vec<(f64, f64)>,
    /// Displacement above which a particle is disturbed, m (*default*: one mean diameter).
    pub threshold_m: Option<f64>,
    /// Raster cell edge, m (*default*: one mean diameter).
    pub cell_m: Option<f64>,
    /// Cell connectivity of the disturbed region.
    pub connectivity: Connectivity,
    /// Index into `slabs_x_m` of the slab whose raster is returned (*default*: the middle one).
    pub representative_slab: Option<usize>,
}

impl DisturbanceConfig {
    /// A configuration with the default threshold, cell and connectivity.
    pub fn new(
        surface_z_m: f64,
        working_depth_m: f64,
        plough_pan_z_m: (f64, f64),
        tool_path_y_m: (f64, f64),
        slabs_x_m: Vec<(f64, f64)>,
    ) -> Self {
        Self {
            surface_z_m,
            working_depth_m,
            plough_pan_top_z_m: plough_pan_z_m.0,
            plough_pan_bottom_z_m: plough_pan_z_m.1,
            tool_path_y_m,
            slabs_x_m,
            threshold_m: None,
            cell_m: None,
            connectivity: Connectivity::default(),
            representative_slab: None,
        }
    }

    /// z of the theoretical subsoiling bottom, m.
    pub fn working_bottom_z_m(&self) -> f64 {
        self.surface_z_m - self.working_depth_m
    }

    fn validate(&self) -> Result<()> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Error::field(
                    SOURCE,
                    name,
                    format!("must be finite, got {v}"),
                ))
            }
        };
        finite("surface_z_m", self.surface_z_m)?;
        finite("plough_pan_top_z_m", self.plough_pan_top_z_m)?;
        finite("plough_pan_bottom_z_m", self.plough_pan_bottom_z_m)?;
        finite("tool_path_y_m.0", self.tool_path_y_m.0)?;
        finite("tool_path_y_m.1", self.tool_path_y_m.1)?;
        if !(self.working_depth_m.is_finite() && self.working_depth_m > 0.0) {
            return Err(Error::field(
                SOURCE,
                "working_depth_m",
                format!(
                    "must be a positive depth in metres, got {}",
                    self.working_depth_m
                ),
            ));
        }
        if self.plough_pan_top_z_m <= self.plough_pan_bottom_z_m {
            return Err(Error::field(
                SOURCE,
                "plough_pan_top_z_m",
                format!(
                    "must lie above plough_pan_bottom_z_m ({} ≤ {})",
                    self.plough_pan_top_z_m, self.plough_pan_bottom_z_m
                ),
            ));
        }
        if self.tool_path_y_m.1 <= self.tool_path_y_m.0 {
            return Err(Error::field(
                SOURCE,
                "tool_path_y_m",
                format!("needs y_min < y_max, got {:?}", self.tool_path_y_m),
            ));
        }
        if self.slabs_x_m.is_empty() {
            return Err(Error::field(
                SOURCE,
                "slabs_x_m",
                "needs at least one slab (x0, x1)",
            ));
        }
        for (i, &(x0, x1)) in self.slabs_x_m.iter().enumerate() {
            if !(x0.is_finite() && x1.is_finite() && x1 > x0) {
                return Err(Error::field(
                    SOURCE,
                    format!("slabs_x_m[{i}]"),
                    format!("needs finite x0 < x1, got ({x0}, {x1})"),
                ));
            }
        }
        for (name, v) in [("threshold_m", self.threshold_m), ("cell_m", self.cell_m)] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(Error::field(
                    SOURCE,
                    name,
                    format!("must be positive, got {v}"),
                ));
            }
        }
        if let Some(i) = self.representative_slab
            && i >= self.slabs_x_m.len()
        {
            return Err(Error::field(
                SOURCE,
                "representative_slab",
                format!("is {i} but there are {} slabs", self.slabs_x_m.len()),
            ));
        }
        Ok(())
    }
}

/// The study's disturbance metrics (areas in m², ratios dimensionless).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DisturbanceMetrics {
    /// Theoretical disturbed area: working depth × disturbed width at the surface.
    pub at_m2: f64,
    /// Disturbed area below the original surface.
    pub ad_m2: f64,
    /// Elevated area: soil risen above the original surface.
    pub ae_m2: f64,
    /// Plough-pan area: pan thickness × the same width as `at_m2`.
    pub ap_m2: f64,
    /// Disturbed area inside the plough pan's depth band.
    pub apd_m2: f64,
    /// Soil disturbance coefficient `Ad / At`.
    pub d: f64,
    /// Soil bulkiness `Ae / At`.
    pub q: f64,
    /// Plough-pan disturbance rate `Apd / Ap`.
    pub w: f64,
}

impl DisturbanceMetrics {
    fn from_areas(at_m2: f64, ad_m2: f64, ae_m2: f64, ap_m2: f64, apd_m2: f64) -> Self {
        // At and Ap are positive by construction (positive depth, pan thickness and width).
        Self {
            at_m2,
            ad_m2,
            ae_m2,
            ap_m2,
            apd_m2,
            d: ad_m2 / at_m2,
            q: ae_m2 / at_m2,
            w: apd_m2 / ap_m2,
        }
    }
}

/// State of one raster cell after voting and gap filling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CellState {
    /// Above the final surface.
    Air,
    /// Soil that stayed put.
    Undisturbed,
    /// Soil dominated by disturbed particles.
    Disturbed,
}

/// One slab's (y, z) raster, for plotting and inspection. Cell `(iy, iz)` spans
/// `y_min_m + iy·cell_m .. +cell_m` and `z_min_m + iz·cell_m .. +cell_m`; vectors are row-major,
/// index `iz·ny + iy`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectionRaster {
    /// The slab, m.
    pub slab_x_m: (f64, f64),
    /// y of the first column's left edge, m.
    pub y_min_m: f64,
    /// z of the bottom row's lower edge, m.
    pub z_min_m: f64,
    /// Cell edge, m.
    pub cell_m: f64,
    /// Columns.
    pub ny: usize,
    /// Rows.
    pub nz: usize,
    /// Cell states.
    pub state: Vec<CellState>,
    /// Cells of the disturbed region (connected to the tool path).
    pub region: Vec<bool>,
    /// Original surface per column (highest particle top before the pass; `surface_z_m` where a
    /// column held no particle), m.
    pub original_surface_z_m: Vec<f64>,
    /// Final surface per column (highest particle top after the pass; `z_min_m` where a column
    /// holds no particle), m.
    pub final_surface_z_m: Vec<f64>,
}

impl SectionRaster {
    /// Row-major index of cell `(iy, iz)`.
    pub fn index(&self, iy: usize, iz: usize) -> usize {
        iz * self.ny + iy
    }

    /// y of column `iy`'s centre, m.
    pub fn column_y_m(&self, iy: usize) -> f64 {
        self.y_min_m + (iy as f64 + 0.5) * self.cell_m
    }

    /// z of row `iz`'s centre, m.
    pub fn row_z_m(&self, iz: usize) -> f64 {
        self.z_min_m + (iz as f64 + 0.5) * self.cell_m
    }
}

/// Metrics of one slab.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlabDisturbance {
    /// The slab, m.
    pub slab_x_m: (f64, f64),
    /// Its metrics.
    pub metrics: DisturbanceMetrics,
    /// Particles whose final centre lies in the slab.
    pub particles: usize,
    /// Of those, the disturbed ones.
    pub disturbed_particles: usize,
    /// Width used for `At` and `Ap`, m.
    pub width_m: f64,
    /// True when the region did not reach the surface row and the tool path width was used.
    pub width_from_tool_path: bool,
}

/// Metrics averaged over slabs, per slab, and one slab's raster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DisturbanceReport {
    /// Areas averaged over slabs; ratios of the averaged areas.
    pub mean: DisturbanceMetrics,
    /// Per-slab results, in the order of `slabs_x_m`.
    pub slabs: Vec<SlabDisturbance>,
    /// Raster of the representative slab.
    pub section: SectionRaster,
    /// Displacement threshold used, m.
    pub threshold_m: f64,
    /// Cell edge used, m.
    pub cell_m: f64,
}

/// Disturbance metrics from particle positions before and after the pass (see the module doc).
///
/// `layer` is 0 plough layer, 1 plough pan, 2 subsoil; it is checked here and used by the plots.
pub fn disturbance_metrics(
    positions_before: &[Vec3],
    positions_after: &[Vec3],
    radii: &[f64],
    layer: &[u8],
    config: &DisturbanceConfig,
) -> Result<DisturbanceReport> {
    config.validate()?;
    let n = positions_before.len();
    if positions_after.len() != n || radii.len() != n || layer.len() != n {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "particle arrays differ in length: {} before, {} after, {} radii, {} layers",
                n,
                positions_after.len(),
                radii.len(),
                layer.len()
            ),
        });
    }
    if n == 0 {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: "no particles".into(),
        });
    }
    for i in 0..n {
        let ok = positions_before[i].iter().all(|v| v.is_finite())
            && positions_after[i].iter().all(|v| v.is_finite())
            && radii[i].is_finite()
            && radii[i] > 0.0;
        if !ok {
            return Err(Error::Input {
                file: SOURCE.into(),
                message: format!("particle {i} has a non-finite position or a non-positive radius"),
            });
        }
        if layer[i] > 2 {
            return Err(Error::Input {
                file: SOURCE.into(),
                message: format!("particle {i} has layer {} (allowed 0, 1, 2)", layer[i]),
            });
        }
    }
    let mean_diameter = 2.0 * radii.iter().sum::<f64>() / n as f64;
    let threshold_m = config.threshold_m.unwrap_or(mean_diameter);
    let cell_m = config.cell_m.unwrap_or(mean_diameter);
    let disturbed: Vec<bool> = (0..n)
        .map(|i| (positions_after[i] - positions_before[i]).norm() > threshold_m)
        .collect();

    let input = Input {
        before: positions_before,
        after: positions_after,
        radii,
        disturbed: &disturbed,
    };
    let mut slabs = Vec::with_capacity(config.slabs_x_m.len());
    let mut rasters = Vec::with_capacity(config.slabs_x_m.len());
    for &slab in &config.slabs_x_m {
        let (result, raster) = measure_slab(&input, config, slab, cell_m)?;
        slabs.push(result);
        rasters.push(raster);
    }
    let count = slabs.len() as f64;
    let avg = |f: fn(&DisturbanceMetrics) -> f64| {
        slabs.iter().map(|s| f(&s.metrics)).sum::<f64>() / count
    };
    let mean = DisturbanceMetrics::from_areas(
        avg(|m| m.at_m2),
        avg(|m| m.ad_m2),
        avg(|m| m.ae_m2),
        avg(|m| m.ap_m2),
        avg(|m| m.apd_m2),
    );
    let pick = config.representative_slab.unwrap_or(rasters.len() / 2);
    let section = rasters.swap_remove(pick);
    Ok(DisturbanceReport {
        mean,
        slabs,
        section,
        threshold_m,
        cell_m,
    })
}

/// The per-particle arrays, validated.
struct Input<'a> {
    before: &'a [Vec3],
    after: &'a [Vec3],
    radii: &'a [f64],
    disturbed: &'a [bool],
}

fn in_slab(x: f64, slab: (f64, f64)) -> bool {
    x >= slab.0 && x < slab.1
}

fn measure_slab(
    input: &Input,
    config: &DisturbanceConfig,
    slab: (f64, f64),
    cell: f64,
) -> Result<(SlabDisturbance, SectionRaster)> {
    let after_ids: Vec<usize> = (0..input.after.len())
        .filter(|&i| in_slab(input.after[i].x, slab))
        .collect();
    if after_ids.is_empty() {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "slab x ∈ [{:.4}, {:.4}) m holds no particles after the pass; choose slabs inside the bed",
                slab.0, slab.1
            ),
        });
    }
    let before_ids: Vec<usize> = (0..input.before.len())
        .filter(|&i| in_slab(input.before[i].x, slab))
        .collect();

    // Extent: columns for every centre (so edge columns are not empty), rows for every particle's
    // full height, and the tool path so seeds can exist.
    let (mut y_lo, mut y_hi) = config.tool_path_y_m;
    let (mut z_lo, mut z_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let extend =
        |p: &Vec3, r: f64, y_lo: &mut f64, y_hi: &mut f64, z_lo: &mut f64, z_hi: &mut f64| {
            *y_lo = y_lo.min(p.y);
            *y_hi = y_hi.max(p.y);
            *z_lo = z_lo.min(p.z - r);
            *z_hi = z_hi.max(p.z + r);
        };
    for &i in &after_ids {
        extend(
            &input.after[i],
            input.radii[i],
            &mut y_lo,
            &mut y_hi,
            &mut z_lo,
            &mut z_hi,
        );
    }
    for &i in &before_ids {
        extend(
            &input.before[i],
            input.radii[i],
            &mut y_lo,
            &mut y_hi,
            &mut z_lo,
            &mut z_hi,
        );
    }
    let y_ref = 0.5 * (config.tool_path_y_m.0 + config.tool_path_y_m.1);
    let z_ref = config.surface_z_m;
    let iy_lo = ((y_lo - y_ref) / cell).floor();
    let iy_hi = ((y_hi - y_ref) / cell).ceil();
    let iz_lo = ((z_lo - z_ref) / cell).floor().min(-1.0);
    let iz_hi = ((z_hi - z_ref) / cell).ceil().max(0.0);
    let ny_f = (iy_hi - iy_lo).max(1.0);
    let nz_f = (iz_hi - iz_lo).max(1.0);
    if ny_f * nz_f > MAX_CELLS as f64 {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "section raster of {ny_f} × {nz_f} cells is too large; is cell_m ({cell} m) in metres?"
            ),
        });
    }
    let (ny, nz) = (ny_f as usize, nz_f as usize);
    let y_min = y_ref + iy_lo * cell;
    let z_min = z_ref + iz_lo * cell;
    // Clamped so a point on the far edge (or rounding) stays in the grid.
    let col = |y: f64| (((y - y_min) / cell).floor().max(0.0) as usize).min(ny - 1);
    let row = |z: f64| (((z - z_min) / cell).floor().max(0.0) as usize).min(nz - 1);

    let mut original = vec![f64::NEG_INFINITY; ny];
    for &i in &before_ids {
        let p = input.before[i];
        let c = col(p.y);
        original[c] = original[c].max(p.z + input.radii[i]);
    }
    let mut final_top = vec![f64::NEG_INFINITY; ny];
    let mut votes_disturbed = vec![0u32; ny * nz];
    let mut votes = vec![0u32; ny * nz];
    for &i in &after_ids {
        let p = input.after[i];
        let c = col(p.y);
        final_top[c] = final_top[c].max(p.z + input.radii[i]);
        let k = row(p.z) * ny + c;
        votes[k] += 1;
        votes_disturbed[k] += u32::from(input.disturbed[i]);
    }
    for v in &mut original {
        if !v.is_finite() {
            *v = config.surface_z_m;
        }
    }
    for v in &mut final_top {
        if !v.is_finite() {
            *v = z_min;
        }
    }

    let state = classify_cells(ny, nz, z_min, cell, &votes, &votes_disturbed, &final_top);
    let region = connected_region(ny, nz, y_min, z_min, cell, &state, config);

    // Areas.
    let bottom_edge = |iz: usize| z_min + iz as f64 * cell;
    let (pan_lo, pan_hi) = (config.plough_pan_bottom_z_m, config.plough_pan_top_z_m);
    let mut ad = 0.0;
    let mut apd = 0.0;
    let (mut col_lo, mut col_hi) = (usize::MAX, 0usize);
    for iz in 0..nz {
        for iy in 0..ny {
            if !region[iz * ny + iy] {
                continue;
            }
            col_lo = col_lo.min(iy);
            col_hi = col_hi.max(iy);
            let z0 = bottom_edge(iz);
            let soil_top = (z0 + cell).min(final_top[iy]);
            ad += (soil_top.min(original[iy]) - z0).max(0.0) * cell;
            apd += (soil_top.min(pan_hi) - z0.max(pan_lo)).max(0.0) * cell;
        }
    }
    let mut ae = 0.0;
    if col_lo <= col_hi {
        for iy in col_lo..=col_hi {
            ae += (final_top[iy] - original[iy]).max(0.0) * cell;
        }
    }
    // The row just below the original surface: its top edge is surface_z_m (grid aligned).
    let surface_row = (-iz_lo) as usize - 1;
    let in_row: Vec<usize> = (0..ny)
        .filter(|&iy| region[surface_row * ny + iy])
        .collect();
    let (width_m, width_from_tool_path) = match (in_row.first(), in_row.last()) {
        (Some(&a), Some(&b)) => ((b - a + 1) as f64 * cell, false),
        _ => (config.tool_path_y_m.1 - config.tool_path_y_m.0, true),
    };
    let at = config.working_depth_m * width_m;
    let ap = (pan_hi - pan_lo) * width_m;
    let metrics = DisturbanceMetrics::from_areas(at, ad, ae, ap, apd);
    let result = SlabDisturbance {
        slab_x_m: slab,
        metrics,
        particles: after_ids.len(),
        disturbed_particles: after_ids.iter().filter(|&&i| input.disturbed[i]).count(),
        width_m,
        width_from_tool_path,
    };
    let raster = SectionRaster {
        slab_x_m: slab,
        y_min_m: y_min,
        z_min_m: z_min,
        cell_m: cell,
        ny,
        nz,
        state,
        region,
        original_surface_z_m: original,
        final_surface_z_m: final_top,
    };
    Ok((result, raster))
}

/// Neighbour offsets for a connectivity.
fn neighbours(connectivity: Connectivity) -> &'static [(isize, isize)] {
    match connectivity {
        Connectivity::Four => &[(-1, 0), (1, 0), (0, -1), (0, 1)],
        Connectivity::Eight => &[
            (-1, 0),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (-1, 1),
            (1, -1),
            (1, 1),
        ],
    }
}

fn step(ny: usize, nz: usize, iy: usize, iz: usize, d: (isize, isize)) -> Option<usize> {
    let y = iy.checked_add_signed(d.0).filter(|&y| y < ny)?;
    let z = iz.checked_add_signed(d.1).filter(|&z| z < nz)?;
    Some(z * ny + y)
}

/// Majority vote per cell; vote-less cells below the final surface take their neighbours' state.
fn classify_cells(
    ny: usize,
    nz: usize,
    z_min: f64,
    cell: f64,
    votes: &[u32],
    votes_disturbed: &[u32],
    final_top: &[f64],
) -> Vec<CellState> {
    let mut state: Vec<Option<CellState>> = (0..ny * nz)
        .map(|k| {
            let (iy, iz) = (k % ny, k / ny);
            if votes[k] > 0 {
                Some(if 2 * votes_disturbed[k] > votes[k] {
                    CellState::Disturbed
                } else {
                    CellState::Undisturbed
                })
            } else if z_min + (iz as f64 + 1e-6) * cell < final_top[iy] {
                // A soil gap, filled below; the margin keeps a surface lying on a cell edge
                // from turning the cell above into a sliver of soil.
                None
            } else {
                Some(CellState::Air)
            }
        })
        .collect();
    // Synchronous passes so the result does not depend on scan order; each pass labels at least
    // one gap next to a labelled cell, and stops when none changes.
    loop {
        let mut updates = Vec::new();
        for k in 0..ny * nz {
            if state[k].is_some() {
                continue;
            }
            let (iy, iz) = (k % ny, k / ny);
            let (mut dist, mut und) = (0, 0);
            for &d in neighbours(Connectivity::Eight) {
                match step(ny, nz, iy, iz, d).and_then(|j| state[j]) {
                    Some(CellState::Disturbed) => dist += 1,
                    Some(CellState::Undisturbed) => und += 1,
                    _ => {}
                }
            }
            if dist + und > 0 {
                updates.push((
                    k,
                    if dist > und {
                        CellState::Disturbed
                    } else {
                        CellState::Undisturbed
                    },
                ));
            }
        }
        if updates.is_empty() {
            break;
        }
        for (k, s) in updates {
            state[k] = Some(s);
        }
    }
    state
        .into_iter()
        .map(|s| s.unwrap_or(CellState::Undisturbed))
        .collect()
}

/// Disturbed cells connected to a disturbed seed on the tool path.
fn connected_region(
    ny: usize,
    nz: usize,
    y_min: f64,
    z_min: f64,
    cell: f64,
    state: &[CellState],
    config: &DisturbanceConfig,
) -> Vec<bool> {
    let bottom = config.working_bottom_z_m();
    let (py0, py1) = config.tool_path_y_m;
    let mut region = vec![false; ny * nz];
    let mut queue = VecDeque::new();
    for iz in 0..nz {
        let zc = z_min + (iz as f64 + 0.5) * cell;
        if zc < bottom {
            continue;
        }
        for iy in 0..ny {
            let yc = y_min + (iy as f64 + 0.5) * cell;
            let k = iz * ny + iy;
            if yc >= py0 && yc <= py1 && state[k] == CellState::Disturbed {
                region[k] = true;
                queue.push_back(k);
            }
        }
    }
    while let Some(k) = queue.pop_front() {
        let (iy, iz) = (k % ny, k / ny);
        for &d in neighbours(config.connectivity) {
            if let Some(j) = step(ny, nz, iy, iz, d)
                && !region[j]
                && state[j] == CellState::Disturbed
            {
                region[j] = true;
                queue.push_back(j);
            }
        }
    }
    region
}

#[cfg(test)]
mod tests;
