//! Angle of repose of a heap at rest, measured from particle positions the way the photo method does
//! it (`docs/repose.md`).
//!
//! Steps, all in SI units:
//! 1. Particles whose centre lies below the plate (`z < plate_z`, they fell off its edge) are ignored.
//!    The particle diameter `d` is twice the median radius.
//! 2. Heap axis: the (x, y) centroid of the upper particles, the top [`ReposeConfig::top_fraction`]
//!    (default 20 %) by centre height. The apex region is nearly symmetric, so its centroid is a
//!    stable estimate of the axis even for a heap built off the plate's centre.
//! 3. For each of [`ReposeConfig::n_azimuths`] flanks (default 8: 4 vertical planes through the axis,
//!    each giving 2 flanks) take the particles within a vertical slab of half-thickness
//!    `slab_half_thickness_diameters · d` around the plane, on the flank's side of the axis. They are
//!    binned by their distance ρ from the axis in bins of `bin_width_diameters · d`; the surface
//!    height of a bin is the top of its highest particle (`z + r − plate_z`), placed at the bin
//!    centre. Binning by ρ rather than by the in-plane coordinate keeps off-plane particles (which sit
//!    lower on the cone) from flattening the inner profile; for an axisymmetric heap it is the
//!    profile a side photo's silhouette shows.
//! 4. Flank radius: walking outward from the axis, the outer edge of the last bin whose surface is more
//!    than `edge_height_diameters · d` above the plate, allowing one low or empty bin in between (a
//!    hole in a thin slab is not the heap's edge; a stray clump further out is not the heap either).
//!    The default 1.5 d means "more than one layer": a single layer of particles on the plate never
//!    reaches it.
//! 5. A least-squares line `h = a + b·ρ` through the flank's points inside its radius with
//!    `fit_from_fraction · H ≤ h ≤ fit_to_fraction · H` (default 20 %–80 % of the heap's *height*
//!    H, not of its radius: on a steep cohesive heap a radius window lands on the flat top); the
//!    flank angle is `atan(−b)`.
//! 6. The result is the mean over flanks, with the sample standard deviation, min and max, and as
//!    a cross-check `atan(H / R_foot)` with `R_foot` the mean flank radius.
//! 7. The top's half-width: per flank, the outermost surface point at least
//!    `(1 − mesa_top_fraction) · H` high; mean over flanks. A cone's top 20 % spans 20 % of its
//!    foot radius; a flat-topped mesa's spans most of it (see `outcome.rs`).
//!
//! The surface-top convention puts every point about `r / cos θ` above the cone through the particle
//! centres; a constant offset does not change the slope, so it does not bias the angle.
//!
//! A flat layer (no heap) has no surface between 20 % and 80 % of its height (or, if thinner than
//! the edge height, no heap edge at all): the measurement is refused with an error, and the outcome
//! classification calls it `spread`.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Where errors from this module say the input came from.
const SOURCE: &str = "angle of repose";

/// Particles of a heap at rest on a horizontal plate: plain arrays, metres.
#[derive(Debug, Clone, Copy)]
pub struct Heap<'a> {
    /// Particle centres `[x, y, z]`, m.
    pub positions: &'a [[f64; 3]],
    /// Particle radii, m, one per position.
    pub radii: &'a [f64],
    /// Height of the plate's top surface, m.
    pub plate_z: f64,
}

/// Settings of the angle extraction. Lengths are in particle diameters so one file suits any size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReposeConfig {
    /// Fraction of particles (highest centres first) whose (x, y) centroid is the heap axis.
    pub top_fraction: f64,
    /// Number of flanks; even, since each vertical plane through the axis gives two.
    pub n_azimuths: usize,
    /// Half-thickness of the vertical slab around each plane, in particle diameters.
    pub slab_half_thickness_diameters: f64,
    /// Width of a surface-height bin along the slab, in particle diameters.
    pub bin_width_diameters: f64,
    /// A bin belongs to the heap while its surface is more than this above the plate, in diameters.
    pub edge_height_diameters: f64,
    /// Lower end of the fit range, as a fraction of the heap's height.
    pub fit_from_fraction: f64,
    /// Upper end of the fit range, as a fraction of the heap's height.
    pub fit_to_fraction: f64,
    /// The top band whose width tells a mesa from a cone, as a fraction of the heap's height.
    pub mesa_top_fraction: f64,
    /// A heap whose top band spans more than this fraction of its foot radius is a mesa.
    pub mesa_width_fraction: f64,
    /// A heap lower than this many diameters is spread, not a heap.
    pub spread_height_diameters: f64,
    /// Fewest particles (on the plate) accepted for a measurement.
    pub min_particles: usize,
    /// Fewest surface points accepted for one flank's line fit.
    pub min_points_per_fit: usize,
    /// Fewest flanks, as a fraction of `n_azimuths`, that must be fitted; a flank with too few
    /// points in its band (an irregular side of the heap) is left out and reported.
    pub min_fitted_flank_fraction: f64,
}

impl Default for ReposeConfig {
    fn default() -> Self {
        Self {
            top_fraction: 0.2,
            n_azimuths: 8,
            slab_half_thickness_diameters: 1.5,
            bin_width_diameters: 1.0,
            edge_height_diameters: 1.5,
            fit_from_fraction: 0.2,
            fit_to_fraction: 0.8,
            mesa_top_fraction: 0.2,
            mesa_width_fraction: 0.5,
            spread_height_diameters: 4.0,
            min_particles: 50,
            min_points_per_fit: 4,
            min_fitted_flank_fraction: 0.5,
        }
    }
}

impl ReposeConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, message: String| Err(Error::field(SOURCE, field, message));
        if !(self.top_fraction > 0.0 && self.top_fraction <= 1.0) {
            return bad(
                "top_fraction",
                format!("is {}; must be in (0, 1]", self.top_fraction),
            );
        }
        if self.n_azimuths < 2 || !self.n_azimuths.is_multiple_of(2) {
            return bad(
                "n_azimuths",
                format!(
                    "is {}; must be even and at least 2 (each plane gives 2 flanks)",
                    self.n_azimuths
                ),
            );
        }
        for (field, value) in [
            (
                "slab_half_thickness_diameters",
                self.slab_half_thickness_diameters,
            ),
            ("bin_width_diameters", self.bin_width_diameters),
            ("edge_height_diameters", self.edge_height_diameters),
            ("spread_height_diameters", self.spread_height_diameters),
            ("mesa_width_fraction", self.mesa_width_fraction),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return bad(
                    field,
                    format!("is {value}; must be a positive number of diameters"),
                );
            }
        }
        if !(self.fit_from_fraction >= 0.0
            && self.fit_from_fraction < self.fit_to_fraction
            && self.fit_to_fraction <= 1.0)
        {
            return bad(
                "fit_from_fraction",
                format!(
                    "and fit_to_fraction are {} and {}; need 0 ≤ from < to ≤ 1",
                    self.fit_from_fraction, self.fit_to_fraction
                ),
            );
        }
        if !(self.mesa_top_fraction > 0.0 && self.mesa_top_fraction < 1.0) {
            return bad(
                "mesa_top_fraction",
                format!("is {}; must lie in (0, 1)", self.mesa_top_fraction),
            );
        }
        if !(self.min_fitted_flank_fraction > 0.0 && self.min_fitted_flank_fraction <= 1.0) {
            return bad(
                "min_fitted_flank_fraction",
                format!("is {}; must lie in (0, 1]", self.min_fitted_flank_fraction),
            );
        }
        if self.min_points_per_fit < 3 {
            return bad(
                "min_points_per_fit",
                format!(
                    "is {}; a line fit with an R² needs at least 3 points",
                    self.min_points_per_fit
                ),
            );
        }
        Ok(())
    }
}

/// Line fit of one flank.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlankFit {
    /// Direction of the flank from the axis, degrees from +x towards +y, in [0, 360).
    pub azimuth_deg: f64,
    /// Flank angle `atan(−slope)`, degrees.
    pub angle_deg: f64,
    /// Coefficient of determination of the line fit (0 when the heights do not vary at all).
    pub r_squared: f64,
    /// Surface points in the fit.
    pub n_points: usize,
    /// Slope `dh/dρ` of the fitted line (dimensionless; negative on a heap).
    pub slope: f64,
    /// Height above the plate of the fitted line at the axis (ρ = 0), m.
    pub intercept_m: f64,
    /// Radial distance of the innermost point fitted, m.
    pub fit_from_m: f64,
    /// Radial distance of the outermost point fitted, m.
    pub fit_to_m: f64,
    /// Radius of the heap along this flank, m.
    pub radius_m: f64,
    /// Outermost distance at which the surface is in the heap's top band, m.
    pub top_half_width_m: f64,
}

/// Angle of repose of a heap and how it was measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReposeAngle {
    /// Mean of the flank angles, degrees.
    pub angle_deg: f64,
    /// Sample standard deviation of the flank angles, degrees.
    pub spread_deg: f64,
    /// Smallest flank angle, degrees.
    pub min_angle_deg: f64,
    /// Largest flank angle, degrees.
    pub max_angle_deg: f64,
    /// One fit per flank.
    pub flanks: Vec<FlankFit>,
    /// Top of the highest particle above the plate, m.
    pub heap_height_m: f64,
    /// Mean of the flank radii (the foot radius), m.
    pub heap_radius_m: f64,
    /// Cross-check: `atan(heap height / foot radius)`, degrees.
    pub atan_height_over_foot_deg: f64,
    /// Mean over flanks of the top band's half-width, m.
    pub top_half_width_m: f64,
    /// Heap axis (x, y), m.
    pub axis_xy_m: [f64; 2],
    /// Particle diameter used for the slab, bins and edge (twice the median radius), m.
    pub particle_diameter_m: f64,
    /// Half-thickness of the slabs, m.
    pub slab_half_thickness_m: f64,
    /// Width of the surface-height bins, m.
    pub bin_width_m: f64,
    /// Particles on the plate that the measurement used.
    pub n_particles: usize,
    /// Flanks left out of the mean, with the reason.
    pub skipped_flanks: Vec<String>,
}

/// Surface height above the plate per bin along one flank, keyed by bin index; bins without particles
/// are absent. Bin `i` is centred at `ρ = (i + ½)·bin_width`. Sparse, so a stray particle far away
/// (a blown-up simulation) costs one entry, not a huge array.
type FlankSurface = BTreeMap<u64, f64>;

fn flank_surface(
    heap: &Heap,
    axis: [f64; 2],
    azimuth_rad: f64,
    half_thickness: f64,
    bin_width: f64,
) -> FlankSurface {
    let (sin, cos) = azimuth_rad.sin_cos();
    let mut bins = FlankSurface::new();
    for (p, &r) in heap.positions.iter().zip(heap.radii) {
        if p[2] < heap.plate_z {
            continue;
        }
        let (dx, dy) = (p[0] - axis[0], p[1] - axis[1]);
        let along = dx * cos + dy * sin;
        let across = -dx * sin + dy * cos;
        if along < 0.0 || across.abs() > half_thickness {
            continue;
        }
        // Binned by distance from the axis, not by `along`: an off-plane particle sits lower on the
        // cone than its `along` suggests, which would flatten the inner part of the profile. For an
        // axisymmetric heap this is the profile the photo's silhouette shows. (`as` saturates.)
        let i = (dx.hypot(dy) / bin_width) as u64;
        let top = p[2] + r - heap.plate_z;
        bins.entry(i).and_modify(|h| *h = h.max(top)).or_insert(top);
    }
    bins
}

/// Surface points `(ρ, h)` of one flank, m, in order of ρ.
fn flank_points(surface: &FlankSurface, bin_width: f64) -> Vec<(f64, f64)> {
    surface
        .iter()
        .map(|(&i, &h)| ((i as f64 + 0.5) * bin_width, h))
        .collect()
}

/// Outer edge of the heap along a flank (see module docs, step 4), m; `None` if no bin near the axis
/// rises above the edge height.
fn flank_radius(surface: &FlankSurface, bin_width: f64, edge_height: f64) -> Option<f64> {
    const ALLOWED_GAP_BINS: u64 = 1;
    let mut last_above: Option<u64> = None;
    let mut i = 0;
    loop {
        if surface.get(&i).is_some_and(|&h| h > edge_height) {
            last_above = Some(i);
        } else {
            // Low or empty bins since the last one above the edge height, this one included.
            let gap = i + 1 - last_above.map_or(0, |a| a + 1);
            if gap > ALLOWED_GAP_BINS {
                break;
            }
        }
        i += 1;
    }
    last_above.map(|i| (i as f64 + 1.0) * bin_width)
}

/// Least-squares line `h = a + b·ρ`: `(a, b, R²)`. Needs at least two distinct ρ (bin centres are).
fn fit_line(points: &[(f64, f64)]) -> (f64, f64, f64) {
    let n = points.len() as f64;
    let mean_x = points.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    let syy: f64 = points.iter().map(|p| (p.1 - mean_y).powi(2)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let intercept = mean_y - slope * mean_x;
    let ss_res: f64 = points
        .iter()
        .map(|p| (p.1 - intercept - slope * p.0).powi(2))
        .sum();
    // Heights that do not vary leave nothing to explain; call that 0 rather than 0/0.
    let r_squared = if syy > 0.0 {
        (1.0 - ss_res / syy).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (intercept, slope, r_squared)
}

/// Checks the arrays: equal lengths, finite numbers, positive radii.
fn validate_heap(heap: &Heap) -> Result<()> {
    let input = |message: String| {
        Err(Error::Input {
            file: SOURCE.into(),
            message,
        })
    };
    if heap.positions.len() != heap.radii.len() {
        return input(format!(
            "{} positions but {} radii; need one radius per particle",
            heap.positions.len(),
            heap.radii.len()
        ));
    }
    if !heap.plate_z.is_finite() {
        return input(format!("plate height is {}; must be finite", heap.plate_z));
    }
    for (i, (p, &r)) in heap.positions.iter().zip(heap.radii).enumerate() {
        if !(p.iter().all(|c| c.is_finite()) && r.is_finite() && r > 0.0) {
            return input(format!(
                "particle {i} has position {p:?} and radius {r}; need finite numbers and a positive radius"
            ));
        }
    }
    Ok(())
}

/// The heap's silhouettes before any line fit: what the outcome classification and the angle
/// both read.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeapShape {
    /// Particles on the plate.
    pub n_particles: usize,
    /// Twice the median radius, m.
    pub particle_diameter_m: f64,
    /// Heap axis (x, y), m.
    pub axis_xy_m: [f64; 2],
    /// Top of the highest particle above the plate, m.
    pub heap_height_m: f64,
    /// Mean flank radius (the foot), m; 0 when no flank rises above the edge height.
    pub foot_radius_m: f64,
    /// Mean over flanks of the outermost distance at which the surface is in the top band, m.
    pub top_half_width_m: f64,
}

/// One flank's silhouette.
struct Flank {
    azimuth_deg: f64,
    surface: FlankSurface,
    radius: Option<f64>,
    top_half_width: f64,
}

/// Silhouettes of every flank (steps 1–4 and 7 of the module docs).
fn silhouettes(heap: &Heap, config: &ReposeConfig) -> Result<(HeapShape, Vec<Flank>)> {
    config.validate()?;
    validate_heap(heap)?;
    let on_plate: Vec<usize> = (0..heap.positions.len())
        .filter(|&i| heap.positions[i][2] >= heap.plate_z)
        .collect();
    let n = on_plate.len();
    if n < config.min_particles {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "only {n} particles on the plate (of {} given); need at least {} — generate more \
                 particles (a heap at least 10 diameters high)",
                heap.positions.len(),
                config.min_particles
            ),
        });
    }
    let mut radii: Vec<f64> = on_plate.iter().map(|&i| heap.radii[i]).collect();
    radii.sort_by(f64::total_cmp);
    let median_radius = if n % 2 == 1 {
        radii[n / 2]
    } else {
        0.5 * (radii[n / 2 - 1] + radii[n / 2])
    };
    let diameter = 2.0 * median_radius;

    // Axis: centroid of the highest centres.
    let mut by_height = on_plate.clone();
    by_height.sort_by(|&a, &b| heap.positions[b][2].total_cmp(&heap.positions[a][2]));
    let n_top = ((config.top_fraction * n as f64).ceil() as usize).clamp(1, n);
    let top = &by_height[..n_top];
    let axis = [
        top.iter().map(|&i| heap.positions[i][0]).sum::<f64>() / n_top as f64,
        top.iter().map(|&i| heap.positions[i][1]).sum::<f64>() / n_top as f64,
    ];
    let heap_height = on_plate
        .iter()
        .map(|&i| heap.positions[i][2] + heap.radii[i] - heap.plate_z)
        .fold(f64::NEG_INFINITY, f64::max);
    let half_thickness = config.slab_half_thickness_diameters * diameter;
    let bin_width = config.bin_width_diameters * diameter;
    let edge_height = config.edge_height_diameters * diameter;
    let top_band = (1.0 - config.mesa_top_fraction) * heap_height;

    let flanks: Vec<Flank> = (0..config.n_azimuths)
        .map(|k| {
            let azimuth_deg = 360.0 * k as f64 / config.n_azimuths as f64;
            let surface = flank_surface(
                heap,
                axis,
                azimuth_deg.to_radians(),
                half_thickness,
                bin_width,
            );
            let radius = flank_radius(&surface, bin_width, edge_height);
            let top_half_width = flank_points(&surface, bin_width)
                .into_iter()
                .filter(|&(rho, h)| radius.is_some_and(|r| rho <= r) && h >= top_band)
                .map(|(rho, _)| rho + 0.5 * bin_width)
                .fold(0.0, f64::max);
            Flank {
                azimuth_deg,
                surface,
                radius,
                top_half_width,
            }
        })
        .collect();
    let m = flanks.len() as f64;
    let shape = HeapShape {
        n_particles: n,
        particle_diameter_m: diameter,
        axis_xy_m: axis,
        heap_height_m: heap_height,
        foot_radius_m: flanks.iter().map(|f| f.radius.unwrap_or(0.0)).sum::<f64>() / m,
        top_half_width_m: flanks.iter().map(|f| f.top_half_width).sum::<f64>() / m,
    };
    Ok((shape, flanks))
}

/// The heap's height, foot radius and top width (no line fits; never fails on a flat or
/// flat-topped heap, only on too few particles or bad input).
pub fn heap_shape(heap: &Heap, config: &ReposeConfig) -> Result<HeapShape> {
    silhouettes(heap, config).map(|(shape, _)| shape)
}

/// Measures the angle of repose of `heap` (see the module docs for the method).
///
/// Errors when the input arrays are inconsistent, when fewer than `config.min_particles` particles lie
/// on the plate, when a flank has no bin above the edge height (no heap), or when a flank has fewer than
/// `config.min_points_per_fit` surface points in its fit range.
pub fn angle_of_repose(heap: &Heap, config: &ReposeConfig) -> Result<ReposeAngle> {
    let (shape, silhouettes) = silhouettes(heap, config)?;
    let input = |message: String| Error::Input {
        file: SOURCE.into(),
        message,
    };
    let n = shape.n_particles;
    let diameter = shape.particle_diameter_m;
    let heap_height = shape.heap_height_m;
    let bin_width = config.bin_width_diameters * diameter;
    let (h_from, h_to) = (
        config.fit_from_fraction * heap_height,
        config.fit_to_fraction * heap_height,
    );
    let mut flanks = Vec::with_capacity(config.n_azimuths);
    let mut skipped = Vec::new();
    for f in &silhouettes {
        let azimuth_deg = f.azimuth_deg;
        let radius = f.radius.ok_or_else(|| {
            input(format!(
                "no heap along azimuth {azimuth_deg:.0}°: no surface bin near the axis rises more than \
                 {:.1} diameters above the plate (heap height {:.1} diameters, {n} particles) — \
                 generate more particles so a heap forms",
                config.edge_height_diameters,
                heap_height / diameter
            ))
        })?;
        let points: Vec<(f64, f64)> = flank_points(&f.surface, bin_width)
            .into_iter()
            .filter(|&(rho, h)| rho <= radius && h >= h_from && h <= h_to)
            .collect();
        if points.len() < config.min_points_per_fit {
            skipped.push(format!(
                "flank at azimuth {azimuth_deg:.0}° has only {} surface point(s) between {:.1} and {:.1} mm \
                 high (heap radius {:.1} mm = {:.1} diameters, height {:.1} diameters, {n} particles); need \
                 at least {} — a steep-walled (mesa) or small heap has no flank to fit",
                points.len(),
                h_from * 1e3,
                h_to * 1e3,
                radius * 1e3,
                radius / diameter,
                heap_height / diameter,
                config.min_points_per_fit
            ));
            continue;
        }
        let (intercept, slope, r_squared) = fit_line(&points);
        flanks.push(FlankFit {
            azimuth_deg,
            angle_deg: (-slope).atan().to_degrees(),
            r_squared,
            n_points: points.len(),
            slope,
            intercept_m: intercept,
            fit_from_m: points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min),
            fit_to_m: points.iter().map(|p| p.0).fold(0.0, f64::max),
            radius_m: radius,
            top_half_width_m: f.top_half_width,
        });
    }

    let needed = ((config.min_fitted_flank_fraction * config.n_azimuths as f64).ceil() as usize)
        .clamp(1, config.n_azimuths);
    if flanks.len() < needed {
        return Err(input(format!(
            "only {} of {} flanks could be fitted (need {needed}): {}",
            flanks.len(),
            config.n_azimuths,
            skipped.join("; ")
        )));
    }
    let m = flanks.len() as f64;
    let angle_deg = flanks.iter().map(|f| f.angle_deg).sum::<f64>() / m;
    let spread_deg = if flanks.len() > 1 {
        (flanks
            .iter()
            .map(|f| (f.angle_deg - angle_deg).powi(2))
            .sum::<f64>()
            / (m - 1.0))
            .sqrt()
    } else {
        0.0
    };
    Ok(ReposeAngle {
        angle_deg,
        spread_deg,
        min_angle_deg: flanks
            .iter()
            .map(|f| f.angle_deg)
            .fold(f64::INFINITY, f64::min),
        max_angle_deg: flanks
            .iter()
            .map(|f| f.angle_deg)
            .fold(f64::NEG_INFINITY, f64::max),
        heap_radius_m: shape.foot_radius_m,
        atan_height_over_foot_deg: (heap_height / shape.foot_radius_m).atan().to_degrees(),
        top_half_width_m: shape.top_half_width_m,
        flanks,
        heap_height_m: heap_height,
        axis_xy_m: shape.axis_xy_m,
        particle_diameter_m: diameter,
        slab_half_thickness_m: config.slab_half_thickness_diameters * diameter,
        bin_width_m: bin_width,
        n_particles: n,
        skipped_flanks: skipped,
    })
}

/// Writes a PNG of the heap profile: the surface points of every flank (the two flanks of one plane
/// as one profile, radial coordinate signed, mm), the fitted lines over their fit ranges, and the
/// angle in the title. Axes are drawn to the same scale so the slopes look as steep as they are.
pub fn plot_profile(path: &Path, heap: &Heap, result: &ReposeAngle) -> Result<()> {
    use plotters::prelude::*;

    crate::io::font::ensure_font_registered();
    let draw_err =
        |e: &dyn std::fmt::Display| Error::io(path, std::io::Error::other(e.to_string()));

    // Profiles in mm, one per plane; `sign` puts a plane's second flank on the negative side.
    // Skipped flanks keep their azimuth's place: flank k of n lies at k·360°/n.
    let n_azimuths = (result.flanks.len() + result.skipped_flanks.len()).max(2);
    let planes = n_azimuths / 2;
    let mut profiles: Vec<Vec<(f64, f64)>> = vec![Vec::new(); planes];
    let mut lines: Vec<(usize, [(f64, f64); 2])> = Vec::new();
    let mut extent: f64 = 0.0;
    for flank in &result.flanks {
        let k = (flank.azimuth_deg / (360.0 / n_azimuths as f64)).round() as usize % n_azimuths;
        let plane = k % planes;
        let sign = if k < planes { 1.0 } else { -1.0 };
        let surface = flank_surface(
            heap,
            result.axis_xy_m,
            flank.azimuth_deg.to_radians(),
            result.slab_half_thickness_m,
            result.bin_width_m,
        );
        for (rho, h) in flank_points(&surface, result.bin_width_m) {
            extent = extent.max(rho);
            profiles[plane].push((sign * rho * 1e3, h * 1e3));
        }
        let at = |rho: f64| {
            (
                sign * rho * 1e3,
                (flank.intercept_m + flank.slope * rho) * 1e3,
            )
        };
        lines.push((plane, [at(flank.fit_from_m), at(flank.fit_to_m)]));
    }

    let x_max = (extent.max(result.heap_radius_m) * 1.1 * 1e3).max(1.0);
    let y_max = (result.heap_height_m * 1.15 * 1e3).max(1.0);
    // Same mm per pixel on both axes, within a sensible picture height.
    let plot_width = 1000.0;
    let plot_height = (plot_width * y_max / (2.0 * x_max)).clamp(200.0, 700.0);
    let size = ((plot_width + 110.0) as u32, (plot_height + 110.0) as u32);

    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let title = format!(
        "Angle of repose {:.1}° ± {:.1}° ({} flanks, {:.1}°–{:.1}°)",
        result.angle_deg,
        result.spread_deg,
        result.flanks.len(),
        result.min_angle_deg,
        result.max_angle_deg
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (crate::io::font::FAMILY, 22))
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(-x_max..x_max, 0.0..y_max)
        .map_err(|e| draw_err(&e))?;
    chart
        .configure_mesh()
        .x_desc("distance from the heap axis, one plane's two flanks signed (mm)")
        .y_desc("height above plate (mm)")
        .label_style((crate::io::font::FAMILY, 14))
        .draw()
        .map_err(|e| draw_err(&e))?;

    for (plane, points) in profiles.iter().enumerate() {
        let colour = Palette99::pick(plane).to_rgba();
        // Flank k and k + planes are the two sides of plane k.
        let side = |k: usize| result.flanks.get(k);
        let label = match (side(plane), side(plane + planes)) {
            (Some(a), Some(b)) => format!(
                "{:.0}°: {:.1}°, {:.0}°: {:.1}°",
                a.azimuth_deg, a.angle_deg, b.azimuth_deg, b.angle_deg
            ),
            (Some(a), None) => format!("{:.0}°: {:.1}°", a.azimuth_deg, a.angle_deg),
            _ => String::new(),
        };
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
            .map_err(|e| draw_err(&e))?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
    }
    for (plane, line) in &lines {
        let colour = Palette99::pick(*plane).to_rgba();
        chart
            .draw_series(LineSeries::new(
                line.iter().copied(),
                colour.stroke_width(2),
            ))
            .map_err(|e| draw_err(&e))?;
    }
    chart
        .configure_series_labels()
        .label_font((crate::io::font::FAMILY, 14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| draw_err(&e))?;
    root.present().map_err(|e| draw_err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests;
