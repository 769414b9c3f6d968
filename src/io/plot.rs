//! General PNG charts (line, grouped bar, scatter, heat map) drawn with plotters.
//!
//! Plain data and a path in, a 1000×700 PNG out. Text uses the bundled font (see
//! [`crate::io::font`]), so plots render the same on any machine. Non-finite points are left
//! out of a chart; a chart with nothing finite to show is an input error.

use crate::error::{Error, Result};
use crate::io::font::{FAMILY, ensure_font_registered};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor;
use std::path::Path;

/// Image size, pixels.
const SIZE: (u32, u32) = (1000, 700);
const TITLE_PT: u32 = 30;
const AXIS_DESC_PT: u32 = 22;
const LABEL_PT: u32 = 17;
const LEGEND_PT: u32 = 17;

/// Tableau 10: distinct hues that stay apart in print and for common colour blindness.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// One named line of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points in drawing order.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series from a name and its points.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
        }
    }
}

/// Lines with a legend; `shade` marks an x-interval (e.g. a steady window) as a shaded band.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    shade: Option<(f64, f64)>,
) -> Result<()> {
    let all = || series.iter().flat_map(|s| s.points.iter().copied());
    let (x_range, y_range) = data_ranges(path, all())?;
    let corner = emptiest_corner(finite_iter(all()), &x_range, &y_range);
    if let Some((a, b)) = shade
        && !(a.is_finite() && b.is_finite() && a < b)
    {
        return Err(input(
            path,
            format!("shaded interval [{a}, {b}] must be finite and increasing"),
        ));
    }
    let err = draw_err(path);
    let root = open(path)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, title_pt(title)))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x_range.clone(), y_range.clone())
        .map_err(&err)?;
    style_mesh(&mut chart, x_label, y_label).map_err(&err)?;

    if let Some((a, b)) = shade {
        let band = RGBColor(120, 120, 120).mix(0.18);
        let (a, b) = (a.max(x_range.start), b.min(x_range.end));
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a, y_range.start), (b, y_range.end)],
                band.filled(),
            )))
            .map_err(&err)?
            .label(format!("window [{}, {}]", short(a), short(b)))
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], band.filled()));
    }
    for (k, s) in series.iter().enumerate() {
        let c = colour(k);
        chart
            .draw_series(LineSeries::new(finite(&s.points), c.stroke_width(2)))
            .map_err(&err)?
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    legend(&mut chart, corner).map_err(&err)?;
    root.present().map_err(&err)
}

/// Bars side by side per group with a legend; `values[series][group]`.
pub fn grouped_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[String],
    series_names: &[String],
    values: &[Vec<f64>],
) -> Result<()> {
    bars(path, title, y_label, groups, series_names, values, None)
}

/// [`grouped_bars`] with an error bar on each bar: `value ± half_widths[series][group]` (a
/// non-finite half width draws none). Say in the title or axis label what the bars span.
pub fn grouped_bars_with_errors(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[String],
    series_names: &[String],
    values: &[Vec<f64>],
    half_widths: &[Vec<f64>],
) -> Result<()> {
    bars(
        path,
        title,
        y_label,
        groups,
        series_names,
        values,
        Some(half_widths),
    )
}

fn bars(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[String],
    series_names: &[String],
    values: &[Vec<f64>],
    half_widths: Option<&[Vec<f64>]>,
) -> Result<()> {
    let (ng, ns) = (groups.len(), series_names.len());
    if ng == 0 || ns == 0 {
        return Err(input(
            path,
            "a bar chart needs at least one group and one series".into(),
        ));
    }
    if values.len() != ns {
        return Err(input(
            path,
            format!("{} value rows for {ns} series", values.len()),
        ));
    }
    if let Some((s, row)) = values.iter().enumerate().find(|(_, row)| row.len() != ng) {
        return Err(input(
            path,
            format!(
                "series `{}` has {} values for {ng} groups",
                series_names[s],
                row.len()
            ),
        ));
    }
    if let Some(e) = half_widths
        && (e.len() != ns || e.iter().any(|row| row.len() != ng))
    {
        return Err(input(
            path,
            format!("error bars must be {ns} rows of {ng} half widths, like the values"),
        ));
    }
    // The error bar of bar (s, g), where there is one.
    let error = |s: usize, g: usize| {
        half_widths
            .map(|e| e[s][g])
            .filter(|e| e.is_finite() && values[s][g].is_finite())
            .map(f64::abs)
    };
    // Bars grow from zero, so zero is always inside the value axis; so are the error bars.
    let finite_values = (0..ns).flat_map(|s| {
        (0..ng).flat_map(move |g| {
            let v = values[s][g];
            let e = error(s, g).unwrap_or(0.0);
            [v - e, v + e]
        })
    });
    let finite_values = finite_values.filter(|v| v.is_finite());
    let (lo, hi) = finite_values.fold((0.0_f64, 0.0_f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let y_range = padded(lo, hi);
    let y_range = (if lo < 0.0 { y_range.start } else { 0.0 })..y_range.end;

    let err = draw_err(path);
    let root = open(path)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, title_pt(title)))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..ng as f64, y_range.clone())
        .map_err(&err)?;
    // Group names are drawn by hand under each group's centre: plotters' own x labels fall at
    // round numbers, not at the categories.
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc(y_label)
        .label_style((FAMILY, LABEL_PT))
        .axis_desc_style((FAMILY, AXIS_DESC_PT))
        .draw()
        .map_err(&err)?;
    let name_style = TextStyle::from((FAMILY, LABEL_PT + 1).into_font()).pos(
        text_anchor::Pos::new(text_anchor::HPos::Center, text_anchor::VPos::Top),
    );
    for (g, name) in groups.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(g as f64 + 0.5, y_range.start));
        root.draw(&Text::new(name.as_str(), (px, py + 12), name_style.clone()))
            .map_err(&err)?;
    }
    if lo < 0.0 {
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (ng as f64, 0.0)],
                BLACK.stroke_width(1),
            ))
            .map_err(&err)?;
    }

    // Each group spans one unit; its bars share the middle 80 % of it.
    let width = 0.8 / ns as f64;
    // The legend goes where neither bars nor error bars are.
    let error = &error;
    let bar_samples = values.iter().enumerate().flat_map(|(s, row)| {
        row.iter().enumerate().flat_map(move |(g, &v)| {
            let x = g as f64 + 0.1 + (s as f64 + 0.5) * width;
            let top = v + error(s, g).unwrap_or(0.0);
            (0..=10)
                .map(move |k| (x, v * k as f64 / 10.0))
                .chain(std::iter::once((x, top)))
        })
    });
    let corner = emptiest_corner(finite_iter(bar_samples), &(0.0..ng as f64), &y_range);
    for (s, row) in values.iter().enumerate() {
        let c = colour(s);
        let bars = row
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(g, &v)| {
                let x0 = g as f64 + 0.1 + s as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width * 0.92, v)], c.filled())
            });
        chart
            .draw_series(bars)
            .map_err(&err)?
            .label(series_names[s].as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], c.filled()));
    }
    // Error bars: a vertical line with caps at a quarter of the bar's width.
    for (s, row) in values.iter().enumerate() {
        let whiskers = row.iter().enumerate().filter_map(|(g, &v)| {
            let e = error(s, g)?;
            let x = g as f64 + 0.1 + (s as f64 + 0.46) * width;
            let cap = 0.25 * width;
            Some([
                PathElement::new(vec![(x, v - e), (x, v + e)], BLACK.stroke_width(2)),
                PathElement::new(
                    vec![(x - cap, v - e), (x + cap, v - e)],
                    BLACK.stroke_width(2),
                ),
                PathElement::new(
                    vec![(x - cap, v + e), (x + cap, v + e)],
                    BLACK.stroke_width(2),
                ),
            ])
        });
        chart.draw_series(whiskers.flatten()).map_err(&err)?;
    }
    legend(&mut chart, corner).map_err(&err)?;
    root.present().map_err(&err)
}

/// Scatter sets (markers) with optional overlaid lines, one legend for both.
pub fn scatter_xy(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    sets: &[(String, Vec<(f64, f64)>)],
    lines: &[Series],
) -> Result<()> {
    let all = || {
        sets.iter()
            .flat_map(|(_, p)| p.iter().copied())
            .chain(lines.iter().flat_map(|s| s.points.iter().copied()))
    };
    let (x_range, y_range) = data_ranges(path, all())?;
    let corner = emptiest_corner(finite_iter(all()), &x_range, &y_range);
    let err = draw_err(path);
    let root = open(path)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, title_pt(title)))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x_range, y_range)
        .map_err(&err)?;
    style_mesh(&mut chart, x_label, y_label).map_err(&err)?;

    for (k, (name, pts)) in sets.iter().enumerate() {
        let c = colour(k);
        chart
            .draw_series(finite(pts).map(|p| Circle::new(p, 4, c.filled())))
            .map_err(&err)?
            .label(name.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    }
    // Lines take the colours after the sets' so a fit never looks like one of the sets.
    for (k, s) in lines.iter().enumerate() {
        let c = colour(sets.len() + k);
        chart
            .draw_series(LineSeries::new(finite(&s.points), c.stroke_width(2)))
            .map_err(&err)?
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    legend(&mut chart, corner).map_err(&err)?;
    root.present().map_err(&err)
}

/// A colour map of `values` (row-major, `ny` rows of `nx`, row 0 at `y_range.0`) over the
/// rectangle `x_range` × `y_range`, with a colour scale and optional marked `points`.
/// Non-finite cells are drawn grey.
#[allow(clippy::too_many_arguments)] // the chart's natural inputs; a struct would only rename them
pub fn heatmap(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    nx: usize,
    ny: usize,
    values: &[f64],
    points: &[(f64, f64)],
) -> Result<()> {
    for (axis, (a, b)) in [("x", x_range), ("y", y_range)] {
        if !(a.is_finite() && b.is_finite() && a < b) {
            return Err(input(
                path,
                format!("{axis} range [{a}, {b}] must be finite and increasing"),
            ));
        }
    }
    if nx == 0 || ny == 0 || values.len() != nx * ny {
        return Err(input(
            path,
            format!(
                "{} values for a {nx}×{ny} grid (need nx·ny > 0)",
                values.len()
            ),
        ));
    }
    let (vmin, vmax) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if vmin > vmax {
        return Err(input(path, "no finite value to colour".into()));
    }
    // A flat field still needs a non-empty scale.
    let (vmin, vmax) = if vmax > vmin {
        (vmin, vmax)
    } else {
        (vmin - 0.5, vmax + 0.5)
    };

    let err = draw_err(path);
    let root = open(path)?;
    let (main, scale) = root.split_horizontally(SIZE.0 - 150);
    let mut chart = ChartBuilder::on(&main)
        .caption(title, (FAMILY, title_pt(title)))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(&err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FAMILY, LABEL_PT))
        .axis_desc_style((FAMILY, AXIS_DESC_PT))
        .draw()
        .map_err(&err)?;
    let (dx, dy) = (
        (x_range.1 - x_range.0) / nx as f64,
        (y_range.1 - y_range.0) / ny as f64,
    );
    let cells = values.iter().enumerate().map(|(k, &v)| {
        let (i, j) = ((k % nx) as f64, (k / nx) as f64);
        let x0 = x_range.0 + i * dx;
        let y0 = y_range.0 + j * dy;
        let fill = if v.is_finite() {
            viridis((v - vmin) / (vmax - vmin))
        } else {
            RGBColor(190, 190, 190)
        };
        Rectangle::new([(x0, y0), (x0 + dx, y0 + dy)], fill.filled())
    });
    chart.draw_series(cells).map_err(&err)?;
    let marks = finite(points).filter(|&(x, y)| {
        (x_range.0..=x_range.1).contains(&x) && (y_range.0..=y_range.1).contains(&y)
    });
    chart
        .draw_series(marks.map(|p| {
            EmptyElement::at(p)
                + Circle::new((0, 0), 7, WHITE.filled())
                + Circle::new((0, 0), 7, BLACK.stroke_width(2))
        }))
        .map_err(&err)?;

    // Colour scale: a column of thin bands with its own value axis, aligned with the plot area.
    let (_, plot_rows) = chart.plotting_area().get_pixel_range();
    let mut bar = ChartBuilder::on(&scale)
        .margin_top(plot_rows.start.max(0) as u32)
        .margin_bottom(SIZE.1.saturating_sub(plot_rows.end.max(0) as u32))
        .margin_right(25)
        .y_label_area_size(85)
        .build_cartesian_2d(0.0..1.0, vmin..vmax)
        .map_err(&err)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .label_style((FAMILY, LABEL_PT))
        .draw()
        .map_err(&err)?;
    let steps = 200;
    let band = (vmax - vmin) / steps as f64;
    bar.draw_series((0..steps).map(|k| {
        let v0 = vmin + k as f64 * band;
        Rectangle::new(
            [(0.0, v0), (1.0, v0 + band)],
            viridis((k as f64 + 0.5) / steps as f64).filled(),
        )
    }))
    .map_err(&err)?;
    root.present().map_err(&err)
}

/// Viridis colour map at `t` in [0, 1] (linear between 9 reference colours).
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 45, 123),
        (59, 82, 139),
        (44, 114, 142),
        (33, 145, 140),
        (40, 174, 128),
        (94, 201, 98),
        (173, 220, 48),
        (253, 231, 37),
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f64;
    let lerp = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// What plotters' drawing calls return on the bitmap backend.
type DrawResult = std::result::Result<
    (),
    DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>,
>;

type Chart<'a, X, Y> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>;

fn style_mesh(
    chart: &mut Chart<
        '_,
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
    x_label: &str,
    y_label: &str,
) -> DrawResult {
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FAMILY, LABEL_PT))
        .axis_desc_style((FAMILY, AXIS_DESC_PT))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
}

fn legend<X: Ranged, Y: Ranged>(
    chart: &mut Chart<'_, X, Y>,
    corner: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(corner)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, LEGEND_PT))
        .draw()
}

/// The corner of the plot (a quarter of each axis) holding the fewest points, so the legend
/// hides as little data as it can.
fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)>,
    x: &std::ops::Range<f64>,
    y: &std::ops::Range<f64>,
) -> SeriesLabelPosition {
    let (xl, xr) = (
        x.start + 0.3 * (x.end - x.start),
        x.end - 0.3 * (x.end - x.start),
    );
    let (yb, yt) = (
        y.start + 0.3 * (y.end - y.start),
        y.end - 0.3 * (y.end - y.start),
    );
    // Order = preference on ties: upper right first, as readers expect.
    let mut counts = [0usize; 4];
    for (px, py) in points {
        let right = px >= xr;
        let left = px <= xl;
        let top = py >= yt;
        let bottom = py <= yb;
        counts[0] += usize::from(right && top);
        counts[1] += usize::from(left && top);
        counts[2] += usize::from(right && bottom);
        counts[3] += usize::from(left && bottom);
    }
    match (0..4).min_by_key(|&k| counts[k]) {
        Some(1) => SeriesLabelPosition::UpperLeft,
        Some(2) => SeriesLabelPosition::LowerRight,
        Some(3) => SeriesLabelPosition::LowerLeft,
        _ => SeriesLabelPosition::UpperRight,
    }
}

/// Title size: [`TITLE_PT`], smaller for a title that would not fit the width (a glyph is
/// about half its point size wide).
fn title_pt(title: &str) -> u32 {
    let fit = 0.9 * SIZE.0 as f64 / (0.5 * title.chars().count().max(1) as f64);
    (fit as u32).clamp(14, TITLE_PT)
}

fn open(path: &Path) -> Result<DrawingArea<BitMapBackend<'_>, Shift>> {
    ensure_font_registered();
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    Ok(root)
}

/// Finite x and y ranges covering `points`, padded by 5 % so markers are not cut at the frame.
fn data_ranges(
    path: &Path,
    points: impl Iterator<Item = (f64, f64)>,
) -> Result<(std::ops::Range<f64>, std::ops::Range<f64>)> {
    let inf = f64::INFINITY;
    let (x0, x1, y0, y1) = points
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .fold((inf, -inf, inf, -inf), |(x0, x1, y0, y1), (x, y)| {
            (x0.min(x), x1.max(x), y0.min(y), y1.max(y))
        });
    if x0 > x1 {
        return Err(input(path, "no finite point to plot".into()));
    }
    Ok((padded(x0, x1), padded(y0, y1)))
}

fn padded(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.05 * span
    } else {
        0.1 * lo.abs().max(1e-12) + 1e-12
    };
    (lo - pad)..(hi + pad)
}

fn finite(points: &[(f64, f64)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    finite_iter(points.iter().copied())
}

fn finite_iter(points: impl Iterator<Item = (f64, f64)>) -> impl Iterator<Item = (f64, f64)> {
    points.filter(|(x, y)| x.is_finite() && y.is_finite())
}

/// Four significant digits, no trailing noise.
fn short(v: f64) -> String {
    let s = format!("{:.4}", v);
    if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-3) {
        format!("{:.3e}", v)
    } else {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

fn input(path: &Path, message: String) -> Error {
    Error::Input {
        file: path.display().to_string(),
        message,
    }
}

/// Plotters reports drawing and encoding failures as one error type; they end as I/O errors on
/// the image file (the bitmap backend only fails on writing or encoding it).
fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> Error + '_ {
    move |e| Error::io(path, std::io::Error::other(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// Plots stay in `target/plot-tests/` so a developer can look at them.
    fn out(name: &str) -> PathBuf {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("target")
            .join("plot-tests");
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    /// A PNG of the chart size with enough bytes to hold axes, text and data.
    fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((w, h), SIZE);
        assert!(
            bytes.len() > 15_000,
            "only {} bytes: nearly blank image?",
            bytes.len()
        );
    }

    #[test]
    fn line_chart_writes_png_with_shaded_window() {
        let p = out("line.png");
        let t: Vec<f64> = (0..200).map(|k| k as f64 * 0.01).collect();
        let draft = Series::new(
            "draft Fx",
            t.iter()
                .map(|&t| (t, 800.0 * (1.0 - (-3.0 * t).exp())))
                .collect(),
        );
        let lift = Series::new(
            "vertical Fz",
            t.iter().map(|&t| (t, -200.0 * (5.0 * t).sin())).collect(),
        );
        line_chart(
            &p,
            "Force on tool",
            "time (s)",
            "force (N)",
            &[draft, lift],
            Some((0.8, 1.6)),
        )
        .unwrap();
        assert_png(&p);
    }

    #[test]
    fn grouped_bars_writes_png() {
        let p = out("bars.png");
        let groups: Vec<String> = ["CSS", "CBSH", "CBSA"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let names = vec!["draft (N)".to_string(), "vertical (N)".to_string()];
        let values = vec![vec![820.0, 760.0, 705.0], vec![-120.0, 95.0, 80.0]];
        grouped_bars(&p, "Tool forces", "force (N)", &groups, &names, &values).unwrap();
        assert_png(&p);
    }

    #[test]
    fn grouped_bars_with_error_bars_writes_png_and_checks_their_shape() {
        let p = out("bars_errors.png");
        let groups: Vec<String> = ["3 km/h", "5 km/h", "7 km/h"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let names: Vec<String> = ["CSS", "CBSH", "CBSA"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let values = vec![
            vec![1614.0, 1662.0, 1832.0],
            vec![1432.0, 1752.0, 1866.0],
            vec![1626.0, 1578.0, f64::NAN],
        ];
        let errors = vec![
            vec![50.0, 48.0, 90.0],
            vec![39.0, f64::NAN, 61.0],
            vec![66.0, 57.0, 70.0],
        ];
        grouped_bars_with_errors(
            &p,
            "Steady draft (bars ±1.96 SE)",
            "draft (N)",
            &groups,
            &names,
            &values,
            &errors,
        )
        .unwrap();
        assert_png(&p);
        let never = out("never_errors.png");
        let short = vec![vec![1.0, 2.0, 3.0]; 2];
        assert!(matches!(
            grouped_bars_with_errors(&never, "t", "y", &groups, &names, &values, &short),
            Err(Error::Input { .. })
        ));
        assert!(!never.exists());
    }

    #[test]
    fn scatter_xy_writes_png_with_lines() {
        let p = out("scatter.png");
        let left: Vec<(f64, f64)> = (0..30)
            .map(|k| (-0.1 + k as f64 * 0.003, 0.01 + k as f64 * 0.0018))
            .collect();
        let right: Vec<(f64, f64)> = (0..30)
            .map(|k| (0.01 + k as f64 * 0.003, 0.063 - k as f64 * 0.0018))
            .collect();
        let fit = Series::new("fit 31.0°", vec![(-0.1, 0.01), (-0.013, 0.0622)]);
        let sets = [
            ("left flank".to_string(), left),
            ("right flank".to_string(), right),
        ];
        scatter_xy(&p, "Heap profile", "r (m)", "z (m)", &sets, &[fit]).unwrap();
        assert_png(&p);
    }

    #[test]
    fn heatmap_writes_png_and_checks_grid_size() {
        let p = out("heatmap.png");
        let (nx, ny) = (40, 30);
        let values: Vec<f64> = (0..nx * ny)
            .map(|k| {
                let (x, y) = (
                    (k % nx) as f64 / nx as f64 - 0.5,
                    (k / nx) as f64 / ny as f64 - 0.5,
                );
                30.0 + 8.0 * x - 5.0 * y + 12.0 * x * x + 6.0 * x * y
            })
            .collect();
        heatmap(
            &p,
            "Angle of repose (°)",
            "μ_r",
            "μ_s",
            (0.0, 1.0),
            (0.2, 0.8),
            nx,
            ny,
            &values,
            &[(0.5, 0.5)],
        )
        .unwrap();
        assert_png(&p);
        let bad = heatmap(
            &p,
            "x",
            "x",
            "y",
            (0.0, 1.0),
            (0.0, 1.0),
            nx,
            ny,
            &values[1..],
            &[],
        );
        assert!(matches!(bad, Err(Error::Input { .. })));
    }

    #[test]
    fn charts_refuse_bad_input_without_panicking() {
        let p = out("never.png");
        let nan = Series::new("nan", vec![(f64::NAN, 1.0)]);
        assert!(matches!(
            line_chart(&p, "t", "x", "y", &[nan], None),
            Err(Error::Input { .. })
        ));
        let ok = Series::new("ok", vec![(0.0, 1.0), (1.0, 2.0)]);
        assert!(matches!(
            line_chart(&p, "t", "x", "y", &[ok], Some((2.0, 1.0))),
            Err(Error::Input { .. })
        ));
        let g = vec!["a".to_string()];
        assert!(matches!(
            grouped_bars(&p, "t", "y", &g, &g, &[vec![1.0, 2.0]]),
            Err(Error::Input { .. })
        ));
        assert!(!p.exists());
    }

    #[test]
    fn legend_avoids_the_crowded_corner() {
        let rising: Vec<(f64, f64)> = (0..=10).map(|k| (k as f64, k as f64)).collect();
        let c = emptiest_corner(rising.into_iter(), &(0.0..10.0), &(0.0..10.0));
        assert!(matches!(c, SeriesLabelPosition::UpperLeft));
        let c = emptiest_corner(std::iter::empty(), &(0.0..1.0), &(0.0..1.0));
        assert!(matches!(c, SeriesLabelPosition::UpperRight));
    }

    #[test]
    fn viridis_runs_dark_purple_to_yellow() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(0.5), RGBColor(33, 145, 140));
    }
}
