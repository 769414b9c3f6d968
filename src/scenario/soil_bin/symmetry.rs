//! A pass on half the bin: the designs are mirror-symmetric about the plane of travel
//! (y = 0), so half the soil and half the tool against a symmetry wall on that plane carry the
//! whole pass at half the particles (`docs/convergence.md#symmetry-plane`).
//!
//! The continuum condition on a plane of symmetry is no shear across it: the wall is by
//! default frictionless, without rolling friction or cohesion ([`SymmetryWall`] names the
//! variants measured against it), and as stiff as steel (a rigid wall
//! gives a grain the normal stiffness its mirror image would). The half bed is the full bed's
//! +y half with the wall pressed onto the plane from outside it ([`half_bed`]), settled
//! briefly. Forces are reported for the whole
//! tool: draft and vertical force doubled, the side force and the torques about x and z zero
//! (they cancel between the halves). Disturbance is measured on the half mirrored back.

use super::bed::{Bed, settle};
use crate::dem::{Material, MaterialSet, PairCoefficients, PlaneWall, Simulation, TriMesh, Vec3};
use crate::design::ToolPart;
use crate::error::{Error, Result};
use crate::observe::{Event, Observer};

/// Largest mirror asymmetry of a tool's vertices accepted, m.
pub const SYMMETRY_TOLERANCE_M: f64 = 1e-6;

/// Name of the symmetry wall's material.
pub const SYMMETRY_MATERIAL: &str = "symmetry plane";

/// The +y half of a tool that is mirror-symmetric about y = 0, with each kept triangle's
/// part; an asymmetric tool is refused.
pub fn half_tool(
    name: &str,
    mesh: &TriMesh,
    parts: &[ToolPart],
) -> Result<(TriMesh, Vec<ToolPart>)> {
    let off = mesh.mirror_asymmetry_y();
    if off > SYMMETRY_TOLERANCE_M {
        return Err(Error::Input {
            file: format!("tool {name}"),
            message: format!(
                "the tool is not mirror-symmetric about its plane of travel (a vertex lies {:.3} mm from every mirror image); run it on a preset without symmetry_plane",
                off * 1e3
            ),
        });
    }
    let (half, origin) = mesh.clipped(&Vec3::zeros(), &Vec3::new(0.0, 1.0, 0.0));
    let half_parts = if parts.is_empty() {
        Vec::new()
    } else {
        origin.iter().map(|&t| parts[t]).collect()
    };
    Ok((half, half_parts))
}

/// How the symmetry wall holds the grains that touch it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SymmetryWall {
    /// No shear across the plane (the continuum condition): no friction, rolling friction or
    /// cohesion.
    #[default]
    Frictionless,
    /// No shear, but the cohesion a grain's mirror image would exert: half the soil's own
    /// surface energy (a grain against a rigid wall has twice the effective radius of the
    /// pair with its mirror image, and pull-off scales with γ R*).
    Cohesive,
    /// The soil's own friction and rolling friction and the mirror's cohesion: an upper bound,
    /// a grain held as by rough soil.
    Rough,
}

/// The bed's materials and a symmetry wall's: steel's elastic constants and, against each
/// soil, the coefficients `wall` says.
fn with_symmetry_material(
    materials: &MaterialSet,
    steel: usize,
    wall: SymmetryWall,
) -> Result<(MaterialSet, usize)> {
    let n = materials.len();
    let mut all: Vec<Material> = materials.materials().to_vec();
    all.push(Material {
        name: SYMMETRY_MATERIAL.into(),
        ..materials.material(steel).clone()
    });
    let set = MaterialSet::new(all, "symmetry plane", |i, j| {
        Ok(if j < n {
            *materials.coefficients(i, j)
        } else {
            let other = if i < n { i } else { steel };
            let soil = materials.coefficients(other, other);
            let (friction, rolling, energy) = match (wall, i < n && i != steel) {
                (_, false) | (SymmetryWall::Frictionless, _) => (0.0, 0.0, 0.0),
                (SymmetryWall::Cohesive, true) => (0.0, 0.0, 0.5 * soil.surface_energy),
                (SymmetryWall::Rough, true) => (
                    soil.static_friction,
                    soil.rolling_friction,
                    0.5 * soil.surface_energy,
                ),
            };
            PairCoefficients {
                restitution: materials.coefficients(other, steel).restitution,
                static_friction: friction,
                rolling_friction: rolling,
                surface_energy: energy,
            }
        })
    })?;
    Ok((set, n))
}

/// Time over which the symmetry wall is pushed from outside the half onto the plane, s.
const PUSH_S: f64 = 0.05;
/// Settling after the push, s.
const SETTLE_S: f64 = 0.05;

/// The half bed a symmetric pass starts from: the bed's grains whose centre lies at y ≥ 0 in
/// place, the −y side wall replaced by the symmetry wall. The wall starts the largest radius
/// below the plane (touching no grain) and is pushed onto it over 0.05 s: the grains poking
/// across the plane are pressed into the gaps the removed half left, so the soil against the
/// plane keeps about the bulk's density (a cut left in place, or moved off the plane, leaves a
/// loose slot exactly where the tool's edge enters). Then settled for 0.05 s; clock zeroed.
///
/// With a `slab` width the half is cut again at y = slab: the grains beyond are removed and
/// the +y side wall is replaced by a second wall of the symmetry wall's kind, pushed onto
/// that face from outside in the same way (plane strain between two walls that carry no
/// shear, for a blade spanning the slab).
pub fn half_bed(
    bed: &Bed,
    wall: SymmetryWall,
    slab: Option<f64>,
    observer: &mut dyn Observer<Event>,
) -> Result<Simulation> {
    let full = &bed.sim;
    let (materials, symmetry) =
        with_symmetry_material(full.materials(), bed.model.steel_index(), wall)?;
    let p = full.particles();
    let reach = p.radius.iter().copied().fold(0.0, f64::max);
    let mut config = full.config().clone();
    config.domain_min.y = -2.0 * reach;
    let mut sim = Simulation::new(config, materials)?;
    let mut plane = None;
    let mut far = None;
    for w in full.walls() {
        let mut w = w.clone();
        w.force = Vec3::zeros();
        if w.normal.y > 0.5 {
            w = PlaneWall::new(
                Vec3::new(0.0, -reach, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
                symmetry,
            );
            plane = Some(sim.walls().len());
        } else if let Some(s) = slab
            && w.normal.y < -0.5
        {
            w = PlaneWall::new(
                Vec3::new(0.0, s + reach, 0.0),
                Vec3::new(0.0, -1.0, 0.0),
                symmetry,
            );
            far = Some(sim.walls().len());
        }
        sim.add_wall(w);
    }
    let missing = |side: &str| Error::Input {
        file: format!("bed {}", bed.spec.name),
        message: format!("the bed has no side wall at {side} to replace by a symmetry wall"),
    };
    let plane = plane.ok_or_else(|| missing("−y"))?;
    if slab.is_some() && far.is_none() {
        return Err(missing("+y"));
    }
    let keep = |y: f64| y >= 0.0 && slab.is_none_or(|s| y <= s);
    for k in (0..p.len()).filter(|&k| keep(p.position[k].y)) {
        sim.add_particle(
            p.position[k],
            p.radius[k],
            usize::from(p.material[k]),
            p.tag[k],
        )?;
    }
    sim.sort_spatially();
    observer.observe(Event::Note(format!(
        "symmetry plane: {} of {} particles on the +y half, pressing the plane onto them",
        sim.particles().len(),
        p.len()
    )));
    // The wall moves in steps of at most a hundredth of the reach: overlaps grow gently.
    let dt = sim.config().time_step;
    let moves = 100_u32;
    let steps = ((PUSH_S / dt / f64::from(moves)).ceil() as u64).max(1);
    let place = |sim: &mut Simulation, gap: f64| -> Result<()> {
        let mut point = sim.walls()[plane].point;
        point.y = -gap;
        sim.move_wall(plane, point)?;
        if let (Some(f), Some(s)) = (far, slab) {
            let mut point = sim.walls()[f].point;
            point.y = s + gap;
            sim.move_wall(f, point)?;
        }
        Ok(())
    };
    for i in 1..=moves {
        place(&mut sim, reach * (1.0 - f64::from(i) / f64::from(moves)))?;
        sim.run(steps)?;
    }
    place(&mut sim, 0.0)?;
    settle(&mut sim, SETTLE_S, SETTLE_S, observer)?;
    sim.set_clock(0.0, 0);
    Ok(sim)
}

/// A half pass's tool force as the whole tool's: x and z doubled, y zero.
pub fn whole_force(f: Vec3) -> Vec3 {
    Vec3::new(2.0 * f.x, 0.0, 2.0 * f.z)
}

/// A half pass's torque about a point on the plane as the whole tool's: about y doubled,
/// about x and z zero.
pub fn whole_torque(t: Vec3) -> Vec3 {
    Vec3::new(0.0, 2.0 * t.y, 0.0)
}

/// Positions (and a per-particle column) of the half with their mirror images (y → −y)
/// appended: the whole bin's cross-section for the disturbance metrics.
pub fn mirrored<T: Copy>(positions: &[Vec3], column: &[T]) -> (Vec<Vec3>, Vec<T>) {
    let mut p = positions.to_vec();
    p.extend(positions.iter().map(|v| Vec3::new(v.x, -v.y, v.z)));
    let mut c = column.to_vec();
    c.extend_from_slice(column);
    (p, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_whole_tool_carries_twice_the_half_in_the_plane_of_travel() {
        let f = whole_force(Vec3::new(-1000.0, 37.0, 200.0));
        assert_eq!(f, Vec3::new(-2000.0, 0.0, 400.0));
        let t = whole_torque(Vec3::new(5.0, -120.0, 7.0));
        assert_eq!(t, Vec3::new(0.0, -240.0, 0.0));
    }

    #[test]
    fn an_asymmetric_tool_is_refused_and_a_symmetric_one_halved() {
        let sym = TriMesh::cuboid(Vec3::new(0.0, -0.004, -0.3), Vec3::new(0.2, 0.004, 0.0));
        let parts = vec![ToolPart::Shank; sym.len()];
        let (half, half_parts) = half_tool("plate", &sym, &parts).unwrap();
        assert_eq!(half.len(), half_parts.len());
        let (lo, hi) = half.bounding_box();
        assert!(lo.y.abs() < 1e-15 && (hi.y - 0.004).abs() < 1e-15);
        let skew = TriMesh::cuboid(Vec3::new(0.0, -0.004, -0.3), Vec3::new(0.2, 0.006, 0.0));
        let e = half_tool("skewed", &skew, &[]).unwrap_err().to_string();
        assert!(
            e.contains("not mirror-symmetric") && e.contains("2.000 mm"),
            "{e}"
        );
    }

    #[test]
    fn the_symmetry_wall_holds_no_shear_and_the_soil_keeps_its_own_laws() {
        let soil = Material {
            name: "soil".into(),
            density: 2600.0,
            shear_modulus: 1e6,
            poisson_ratio: 0.3,
        };
        let steel = Material {
            name: "steel".into(),
            density: 7800.0,
            shear_modulus: 7.9e10,
            poisson_ratio: 0.3,
        };
        let c = PairCoefficients {
            restitution: 0.4,
            static_friction: 0.5,
            rolling_friction: 0.1,
            surface_energy: 0.02,
        };
        let base = MaterialSet::new(vec![soil, steel], "test", |_, _| Ok(c)).unwrap();
        let (set, k) = with_symmetry_material(&base, 1, SymmetryWall::Frictionless).unwrap();
        assert_eq!((set.len(), k), (3, 2));
        let wall = set.coefficients(0, k);
        assert_eq!(
            (
                wall.static_friction,
                wall.rolling_friction,
                wall.surface_energy
            ),
            (0.0, 0.0, 0.0)
        );
        assert_eq!(wall.restitution, 0.4);
        assert_eq!(set.coefficients(0, 0), base.coefficients(0, 0));
        assert_eq!(set.material(k).shear_modulus, 7.9e10);
        let (cohesive, _) = with_symmetry_material(&base, 1, SymmetryWall::Cohesive).unwrap();
        let c = cohesive.coefficients(0, k);
        assert_eq!((c.static_friction, c.surface_energy), (0.0, 0.01));
        let (rough, _) = with_symmetry_material(&base, 1, SymmetryWall::Rough).unwrap();
        let r = rough.coefficients(0, k);
        assert_eq!((r.static_friction, r.rolling_friction), (0.5, 0.1));
        assert_eq!(rough.coefficients(1, k).surface_energy, 0.0);
    }
}
