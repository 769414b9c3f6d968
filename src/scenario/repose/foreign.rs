//! Heaps poured by other codes (LAMMPS, EDEM exports), measured and classified exactly as our
//! funnel runs are: the same silhouette angle, the same outcome classes, the same funnel settings.
//!
//! Input: the final particle set, SI units, plate top at `z = 0`, funnel axis at `x = y = 0`, as
//! - a CSV file whose header names `x_m`, `y_m`, `z_m` and `radius_m` (any order, other columns
//!   ignored; blank lines and lines starting with `#` skipped), or
//! - a LAMMPS text dump (`dump custom … x y z radius`, `units si`); of several snapshots the last
//!   is read.
//!
//! The format is told by the first non-blank line (`ITEM:` opens a LAMMPS dump). What a file cannot
//! say is derived from positions: the particles left in the funnel are the centres inside its
//! cone above the orifice, as in our runs. Whether the run came to rest is the caller's to say.

use super::outcome::{FinalState, Outcome, read_heap};
use super::silhouette::{HeapShape, ReposeAngle};
use super::spec::{HeapTestSpec, TestKind};
use crate::dem::mesh::Vec3;
use crate::error::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// The file formats read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ForeignFormat {
    /// CSV with header `x_m,y_m,z_m,radius_m`.
    Csv,
    /// LAMMPS `dump custom` text with columns `x y z radius`.
    LammpsDump,
}

/// A particle set read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleSet {
    /// Which format the file was in.
    pub format: ForeignFormat,
    /// Centres, m.
    pub positions: Vec<[f64; 3]>,
    /// Radii, m.
    pub radii: Vec<f64>,
}

/// Reads a final particle set (CSV or LAMMPS dump, see the module docs).
pub fn read_particles(path: &Path) -> Result<ParticleSet> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_particles(&text, &path.display().to_string())
}

/// Parses a particle set from `text`; `source` names it in errors.
pub fn parse_particles(text: &str, source: &str) -> Result<ParticleSet> {
    let first = text.lines().map(str::trim).find(|l| !l.is_empty());
    let set = match first {
        None => return Err(parse_error(source, "the file is empty: no particles")),
        Some(l) if l.starts_with("ITEM:") => parse_lammps_dump(text, source)?,
        Some(_) => parse_csv(text, source)?,
    };
    if set.positions.is_empty() {
        return Err(parse_error(
            source,
            "no particles: the file has a header but no rows",
        ));
    }
    Ok(set)
}

fn parse_error(source: &str, message: impl Into<String>) -> Error {
    Error::Parse {
        file: source.into(),
        message: message.into(),
    }
}

/// Column indices of x, y, z and radius in `names`, or a message naming what is missing.
fn columns(names: &[&str], wanted: [&str; 4]) -> std::result::Result<[usize; 4], String> {
    let mut idx = [0; 4];
    for (k, w) in wanted.iter().enumerate() {
        idx[k] = names.iter().position(|n| n == w).ok_or_else(|| {
            format!(
                "the header must name the columns {}; `{w}` is missing (found: {})",
                wanted.join(", "),
                names.join(", ")
            )
        })?;
    }
    Ok(idx)
}

/// One row's x, y, z, radius from its fields; `line` is 1-based, for messages.
fn row(
    fields: &[&str],
    idx: &[usize; 4],
    names: [&str; 4],
    line: usize,
    source: &str,
) -> Result<([f64; 3], f64)> {
    let mut v = [0.0; 4];
    for (k, &i) in idx.iter().enumerate() {
        let text = fields.get(i).ok_or_else(|| {
            parse_error(
                source,
                format!(
                    "line {line}: {} fields, but column `{}` is field {}",
                    fields.len(),
                    names[k],
                    i + 1
                ),
            )
        })?;
        v[k] = text.trim().parse::<f64>().map_err(|_| {
            parse_error(
                source,
                format!("line {line}: `{}` is `{text}`, not a number", names[k]),
            )
        })?;
        if !v[k].is_finite() {
            return Err(parse_error(
                source,
                format!("line {line}: `{}` is {text}; must be finite", names[k]),
            ));
        }
    }
    if v[3] <= 0.0 {
        return Err(parse_error(
            source,
            format!("line {line}: radius {} m; must be > 0", v[3]),
        ));
    }
    Ok(([v[0], v[1], v[2]], v[3]))
}

fn parse_csv(text: &str, source: &str) -> Result<ParticleSet> {
    const NAMES: [&str; 4] = ["x_m", "y_m", "z_m", "radius_m"];
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (_, header) = lines
        .next()
        .ok_or_else(|| parse_error(source, "no header line"))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let idx = columns(&names, NAMES).map_err(|m| parse_error(source, m))?;
    let (mut positions, mut radii) = (Vec::new(), Vec::new());
    for (line, l) in lines {
        let fields: Vec<&str> = l.split(',').collect();
        let (p, r) = row(&fields, &idx, NAMES, line, source)?;
        positions.push(p);
        radii.push(r);
    }
    Ok(ParticleSet {
        format: ForeignFormat::Csv,
        positions,
        radii,
    })
}

fn parse_lammps_dump(text: &str, source: &str) -> Result<ParticleSet> {
    const NAMES: [&str; 4] = ["x", "y", "z", "radius"];
    let lines: Vec<&str> = text.lines().collect();
    // The last snapshot: from its `ITEM: TIMESTEP` on.
    let start = lines
        .iter()
        .rposition(|l| l.trim_start().starts_with("ITEM: TIMESTEP"))
        .ok_or_else(|| parse_error(source, "a LAMMPS dump needs an `ITEM: TIMESTEP` line"))?;
    let find = |item: &str| {
        (start..lines.len())
            .find(|&i| lines[i].trim_start().starts_with(item))
            .ok_or_else(|| parse_error(source, format!("the last snapshot has no `{item}` line")))
    };
    let n_line = find("ITEM: NUMBER OF ATOMS")?;
    let count_text = lines.get(n_line + 1).map_or("", |l| l.trim());
    let count: usize = count_text.parse().map_err(|_| {
        parse_error(
            source,
            format!(
                "line {}: number of atoms is `{count_text}`, not a count",
                n_line + 2
            ),
        )
    })?;
    let atoms = find("ITEM: ATOMS")?;
    let names: Vec<&str> = lines[atoms]
        .trim_start()
        .trim_start_matches("ITEM: ATOMS")
        .split_whitespace()
        .collect();
    let idx = columns(&names, NAMES)
        .map_err(|m| parse_error(source, format!("line {}: {m}", atoms + 1)))?;
    let rows: Vec<(usize, &str)> = (atoms + 1..lines.len())
        .map(|i| (i + 1, lines[i].trim()))
        .take_while(|(_, l)| !l.starts_with("ITEM:"))
        .filter(|(_, l)| !l.is_empty())
        .collect();
    if rows.len() != count {
        return Err(parse_error(
            source,
            format!(
                "the last snapshot announces {count} atoms but has {} rows (a truncated dump?)",
                rows.len()
            ),
        ));
    }
    let (mut positions, mut radii) = (Vec::with_capacity(count), Vec::with_capacity(count));
    for (line, l) in rows {
        let fields: Vec<&str> = l.split_whitespace().collect();
        let (p, r) = row(&fields, &idx, NAMES, line, source)?;
        positions.push(p);
        radii.push(r);
    }
    Ok(ParticleSet {
        format: ForeignFormat::LammpsDump,
        positions,
        radii,
    })
}

/// A foreign heap, measured and classified.
#[derive(Debug, Clone, Serialize)]
pub struct ForeignHeapResult {
    /// The file's format.
    pub format: ForeignFormat,
    /// Nominal particle radius the funnel was scaled with, m.
    pub particle_radius_m: f64,
    /// Outcome class.
    pub outcome: Outcome,
    /// Silhouette angle, degrees (NaN, written as `null`, when no flank could be fitted).
    pub angle_deg: f64,
    /// Spread of the flank angles, degrees.
    pub spread_deg: f64,
    /// Cross-check `atan(H / R_foot)`, degrees.
    pub atan_height_over_foot_deg: f64,
    /// Heap height, particle diameters.
    pub heap_height_diameters: f64,
    /// Foot radius, particle diameters.
    pub foot_radius_diameters: f64,
    /// Half-width of the heap's top band, particle diameters.
    pub top_half_width_diameters: f64,
    /// Particles in the file.
    pub particles: usize,
    /// Particles in the heap.
    pub particles_in_heap: usize,
    /// Particles inside the funnel (centres in the cone above the orifice).
    pub particles_in_funnel: usize,
    /// Particles whose centre lies below the plate (they fell past its edge).
    pub particles_below_plate: usize,
    /// As the caller said: the run met its rest criterion.
    pub settled: bool,
    /// The heap grew up to the orifice.
    pub heap_reaches_orifice: bool,
    /// The silhouettes, when enough particles reached the plate.
    pub shape: Option<HeapShape>,
    /// The flank fits, when they could be made.
    pub repose: Option<ReposeAngle>,
    /// Anything the user should know.
    pub warnings: Vec<String>,
    /// Centres of the heap's particles, m (for the silhouette plot).
    #[serde(skip)]
    pub heap_positions: Vec<[f64; 3]>,
    /// Radii of the heap's particles, m.
    #[serde(skip)]
    pub heap_radii: Vec<f64>,
}

/// Measures `set` as the end of a funnel test with settings `spec` and nominal radius `radius_m`;
/// `settled`: the foreign run met its rest criterion (an arch is only called at rest).
pub fn measure_funnel_heap(
    set: &ParticleSet,
    spec: &HeapTestSpec,
    radius_m: f64,
    settled: bool,
) -> Result<ForeignHeapResult> {
    const SOURCE: &str = "foreign heap";
    spec.validate(SOURCE)?;
    if spec.test != TestKind::Funnel {
        return Err(Error::field(
            SOURCE,
            "test",
            format!(
                "is `{}`; only a funnel heap can be measured from a file (the cylinder's tube \
                 moves, and a file does not say where it ended)",
                spec.test.as_str()
            ),
        ));
    }
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(Error::field(
            SOURCE,
            "radius_mm",
            format!("is {} mm; must be > 0", radius_m * 1e3),
        ));
    }
    if set.positions.len() != set.radii.len() || set.positions.is_empty() {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "{} positions and {} radii; need one radius per particle and at least one particle",
                set.positions.len(),
                set.radii.len()
            ),
        });
    }
    let d = 2.0 * radius_m;
    let mut g = spec.funnel_geometry(spec.funnel_shape(SOURCE)?, d);
    if spec.fill == super::spec::FillMode::AtOnce {
        // The other code's feed tube stands on the rim; whatever is left in it is in the funnel.
        g.tube_height = f64::INFINITY;
    }
    let inside: Vec<bool> = set
        .positions
        .iter()
        .map(|p| g.is_inside(&Vec3::new(p[0], p[1], p[2])))
        .collect();
    let reading = read_heap(
        &FinalState {
            positions: &set.positions,
            radii: &set.radii,
            inside: &inside,
            heap_ceiling_m: g.orifice_height,
            orifice_height_m: g.orifice_height,
            radius_m,
            settled,
        },
        &spec.repose,
    );
    let mut warnings = reading.warnings;
    let below = set.positions.iter().filter(|p| p[2] < 0.0).count();
    if below > 0 {
        warnings.push(format!(
            "{below} particles lie below the plate (they fell past its edge) and are not measured"
        ));
    }
    if !settled {
        warnings.push("the foreign run did not meet its rest criterion: no arch is called".into());
    }
    let shape = reading.shape;
    let diameters = |m: f64| m / d;
    Ok(ForeignHeapResult {
        format: set.format,
        particle_radius_m: radius_m,
        outcome: reading.outcome,
        angle_deg: reading.repose.as_ref().map_or(f64::NAN, |r| r.angle_deg),
        spread_deg: reading.repose.as_ref().map_or(f64::NAN, |r| r.spread_deg),
        atan_height_over_foot_deg: shape
            .as_ref()
            .filter(|s| s.foot_radius_m > 0.0)
            .map_or(f64::NAN, |s| {
                (s.heap_height_m / s.foot_radius_m).atan().to_degrees()
            }),
        heap_height_diameters: shape.as_ref().map_or(0.0, |s| diameters(s.heap_height_m)),
        foot_radius_diameters: shape.as_ref().map_or(0.0, |s| diameters(s.foot_radius_m)),
        top_half_width_diameters: shape
            .as_ref()
            .map_or(0.0, |s| diameters(s.top_half_width_m)),
        particles: set.positions.len(),
        particles_in_heap: reading.heap_positions.len(),
        particles_in_funnel: reading.particles_in_funnel,
        particles_below_plate: below,
        settled,
        heap_reaches_orifice: reading.heap_reaches_orifice,
        shape,
        repose: reading.repose,
        warnings,
        heap_positions: reading.heap_positions,
        heap_radii: reading.heap_radii,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::fmt::Write as _;

    const R: f64 = 0.004;
    const D: f64 = 2.0 * R;

    fn spec() -> HeapTestSpec {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/funnel.json");
        HeapTestSpec::load(&path).expect("calibration/funnel.json")
    }

    /// A jittered lattice of particles (radii ±5 %) filling a cone of base angle `angle_deg`, `h`
    /// high to the particle tops, on the plate at the funnel's axis.
    fn cone(angle_deg: f64, h: f64, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tan = angle_deg.to_radians().tan();
        let n = (h / tan / D).ceil() as i64 + 1;
        let (mut p, mut r) = (Vec::new(), Vec::new());
        for i in -n..=n {
            for j in -n..=n {
                for k in 0..(h / D).ceil() as i64 {
                    let rad = R * rng.random_range(0.95..1.05);
                    let mut jit = || 0.3 * D * rng.random_range(-1.0..1.0);
                    let (x, y) = (i as f64 * D + jit(), j as f64 * D + jit());
                    let z = R + (k as f64 * D + jit()).max(0.0);
                    if z + rad <= h - x.hypot(y) * tan {
                        p.push([x, y, z]);
                        r.push(rad);
                    }
                }
            }
        }
        (p, r)
    }

    fn csv(p: &[[f64; 3]], r: &[f64]) -> String {
        let mut s = String::from("x_m,y_m,z_m,radius_m\n");
        for (p, r) in p.iter().zip(r) {
            writeln!(s, "{:.9},{:.9},{:.9},{:.9}", p[0], p[1], p[2], r).unwrap();
        }
        s
    }

    fn dump(p: &[[f64; 3]], r: &[f64]) -> String {
        // An earlier, different snapshot first: the last one must be read.
        let mut s = String::from(
            "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS ff ff ff\n-1 1\n-1 1\n-1 1\n\
             ITEM: ATOMS id type x y z radius\n1 1 0 0 5 0.004\n",
        );
        write!(
            s,
            "ITEM: TIMESTEP\n1000\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS ff ff ff\n\
             -1 1\n-1 1\n-1 1\nITEM: ATOMS id type radius x y z\n",
            p.len()
        )
        .unwrap();
        for (k, (p, r)) in p.iter().zip(r).enumerate() {
            writeln!(
                s,
                "{} 1 {:.9} {:.9} {:.9} {:.9}",
                k + 1,
                r,
                p[0],
                p[1],
                p[2]
            )
            .unwrap();
        }
        s
    }

    #[test]
    fn a_cone_written_to_csv_reads_back_at_its_angle() {
        let (p, r) = cone(40.0, 14.0 * D, 7);
        let dir = std::env::temp_dir().join(format!("subsoil_foreign_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("heap.csv");
        std::fs::write(&path, csv(&p, &r)).unwrap();
        let set = read_particles(&path).expect("CSV reads");
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(set.format, ForeignFormat::Csv);
        assert_eq!(set.positions.len(), p.len());
        let m = measure_funnel_heap(&set, &spec(), R, true).expect("measures");
        assert_eq!(m.outcome, Outcome::Cone, "{m:#?}");
        assert!((m.angle_deg - 40.0).abs() < 2.0, "angle {}", m.angle_deg);
        // The sharp apex of a lattice cone stands a little below its nominal height.
        assert!(
            (12.0..=14.0).contains(&m.heap_height_diameters),
            "{}",
            m.heap_height_diameters
        );
        assert_eq!((m.particles_in_funnel, m.particles_in_heap), (0, p.len()));
    }

    #[test]
    fn a_lammps_dump_reads_its_last_snapshot_and_measures_as_the_csv() {
        let (p, r) = cone(35.0, 12.0 * D, 3);
        let from_dump = parse_particles(&dump(&p, &r), "dump").expect("dump parses");
        let from_csv = parse_particles(&csv(&p, &r), "csv").expect("csv parses");
        assert_eq!(from_dump.format, ForeignFormat::LammpsDump);
        assert_eq!(from_dump.positions, from_csv.positions);
        assert_eq!(from_dump.radii, from_csv.radii);
        let (a, b) = (
            measure_funnel_heap(&from_dump, &spec(), R, true).unwrap(),
            measure_funnel_heap(&from_csv, &spec(), R, true).unwrap(),
        );
        assert_eq!(a.angle_deg, b.angle_deg);
        assert!((a.angle_deg - 35.0).abs() < 2.0, "angle {}", a.angle_deg);
    }

    #[test]
    fn particles_held_in_the_cone_over_a_low_heap_are_a_clog() {
        let s = spec();
        let g = s.funnel_geometry(s.funnel.as_ref().unwrap(), D);
        let (mut p, mut r) = cone(40.0, 8.0 * D, 5);
        // A plug resting in the cone just above the orifice (12 d tall; the cone is 15.6 d).
        for k in 0..12 {
            p.push([0.0, 0.0, g.orifice_height + R + k as f64 * D]);
            r.push(R);
        }
        let set = ParticleSet {
            format: ForeignFormat::Csv,
            positions: p,
            radii: r,
        };
        let m = measure_funnel_heap(&set, &s, R, true).unwrap();
        assert_eq!((m.outcome, m.particles_in_funnel), (Outcome::Clogged, 12));
        // Not at rest: no arch is called.
        let m = measure_funnel_heap(&set, &s, R, false).unwrap();
        assert_eq!(m.outcome, Outcome::Cone);
    }

    fn message(text: &str) -> String {
        parse_particles(text, "t")
            .expect_err("must be refused")
            .to_string()
    }

    #[test]
    fn bad_files_are_errors_that_say_what_is_wrong() {
        let missing = read_particles(Path::new("/nonexistent/heap.csv")).unwrap_err();
        assert!(matches!(missing, Error::Io { .. }), "{missing}");
        assert!(message("").contains("empty"));
        assert!(message("x,y,z,r\n0,0,0,1\n").contains("`x_m` is missing"));
        assert!(message("x_m,y_m,z_m,radius_m\n").contains("no particles"));
        let m = message("x_m,y_m,z_m,radius_m\n0,0,0.004,0.004\n0,abc,0.004,0.004\n");
        assert!(m.contains("line 3") && m.contains("`y_m` is `abc`"), "{m}");
        assert!(message("x_m,y_m,z_m,radius_m\n0,0,0.004\n").contains("line 2"));
        assert!(message("x_m,y_m,z_m,radius_m\n0,0,0.004,-1\n").contains("must be > 0"));
        assert!(message("x_m,y_m,z_m,radius_m\n0,0,inf,0.004\n").contains("finite"));
        let truncated =
            "ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n3\nITEM: ATOMS x y z radius\n0 0 0 0.004\n";
        assert!(message(truncated).contains("announces 3 atoms but has 1"));
        assert!(
            message("ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n1\nITEM: ATOMS x y z\n0 0 0\n")
                .contains("`radius` is missing")
        );
        assert!(
            message("ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\nmany\n").contains("not a count")
        );
    }

    #[test]
    fn a_cylinder_spec_or_a_bad_radius_is_refused() {
        let set = parse_particles("x_m,y_m,z_m,radius_m\n0,0,0.004,0.004\n", "t").unwrap();
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/cylinder.json");
        let cyl = HeapTestSpec::load(&path).unwrap();
        assert!(
            measure_funnel_heap(&set, &cyl, R, true)
                .unwrap_err()
                .to_string()
                .contains("only a funnel")
        );
        assert!(measure_funnel_heap(&set, &spec(), 0.0, true).is_err());
        // One particle is no heap: a class, not a panic.
        assert_eq!(
            measure_funnel_heap(&set, &spec(), R, true).unwrap().outcome,
            Outcome::Spread
        );
    }
}
