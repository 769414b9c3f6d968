//! Funnel, lifted tube and plate of the virtual angle-of-repose tests (`docs/repose.md`), in SI
//! units.
//!
//! Coordinates: the plate's top surface is `z = 0`, the funnel (or tube) axis is the z axis. The
//! funnel is a cone frustum (orifice at the bottom), optionally with a vertical tube of the top
//! diameter on its rim; the lifted cylinder is a tube standing on the plate. Each is one steel
//! shell: a single-layer triangle mesh open at both ends. Sphere–triangle contact
//! is by unsigned closest-point distance, so a single layer pushes from both sides and nothing passes
//! through it (a particle moves ~10⁻⁴ of its radius per step, far from tunnelling).
//!
//! The plate is a steel plane wall at `z = 0` (infinite); its finite radius is applied by the
//! scenario, which removes particles whose centre has moved beyond it (they would fall off a real
//! plate) — see `run.rs`.

use crate::dem::mesh::{TriMesh, Vec3};
use std::f64::consts::PI;

/// The test's solid boundaries, metres and radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FunnelGeometry {
    /// Inner radius of the cone's top rim and of the feed tube, m.
    pub top_radius: f64,
    /// Radius of the orifice, m.
    pub orifice_radius: f64,
    /// Cone half-angle from the vertical axis, rad.
    pub half_angle: f64,
    /// Height of the orifice above the plate, m.
    pub orifice_height: f64,
    /// Plate radius, m.
    pub plate_radius: f64,
    /// Height of the feed tube above the cone's rim, m (0: no tube).
    pub tube_height: f64,
}

impl FunnelGeometry {
    /// Height of the cone from orifice to rim, m.
    pub fn cone_height(&self) -> f64 {
        (self.top_radius - self.orifice_radius) / self.half_angle.tan()
    }

    /// Height of the cone's rim above the plate, m.
    pub fn rim_z(&self) -> f64 {
        self.orifice_height + self.cone_height()
    }

    /// Height of the top of the feed tube (or of the rim without a tube) above the plate, m.
    pub fn top_z(&self) -> f64 {
        self.rim_z() + self.tube_height
    }

    /// Inner radius of the shell at height `z` (orifice radius below the orifice), m.
    pub fn radius_at(&self, z: f64) -> f64 {
        if z <= self.orifice_height {
            self.orifice_radius
        } else if z >= self.rim_z() {
            self.top_radius
        } else {
            self.orifice_radius + (z - self.orifice_height) * self.half_angle.tan()
        }
    }

    /// Whether a sphere centred at `p` lies inside the funnel or tube, above the orifice plane and
    /// below the top, at least `clearance` from the shell (measured normal to the cone or tube wall).
    pub fn holds(&self, p: &Vec3, clearance: f64) -> bool {
        if p.z < self.orifice_height + clearance || p.z > self.top_z() - clearance {
            return false;
        }
        let rho = p.x.hypot(p.y);
        let wall_gap = self.radius_at(p.z) - rho;
        if p.z < self.rim_z() {
            wall_gap * self.half_angle.cos() >= clearance
        } else {
            wall_gap >= clearance
        }
    }

    /// Whether `p` (a particle centre) is inside the funnel or tube, above the orifice plane.
    pub fn is_inside(&self, p: &Vec3) -> bool {
        p.z >= self.orifice_height && p.z <= self.top_z() && p.x.hypot(p.y) <= self.radius_at(p.z)
    }

    /// Inner volume of the cone frustum plus the tube, m³.
    pub fn volume(&self) -> f64 {
        let (r1, r2) = (self.orifice_radius, self.top_radius);
        PI * self.cone_height() / 3.0 * (r1 * r1 + r1 * r2 + r2 * r2)
            + PI * r2 * r2 * self.tube_height
    }

    /// The shell as one open triangle mesh: `segments` facets around, rows no taller than
    /// `max_row` (m) along the wall. Rings share vertices, so neighbouring facets share edges.
    pub fn shell_mesh(&self, segments: usize, max_row: f64) -> TriMesh {
        let segments = segments.max(8);
        let max_row = max_row.max(1e-4);
        // Ring heights: cone rows by slant length, tube rows by height.
        let slant = self.cone_height() / self.half_angle.cos();
        let cone_rows = ((slant / max_row).ceil() as usize).max(1);
        let tube_rows = if self.tube_height > 0.0 {
            ((self.tube_height / max_row).ceil() as usize).max(1)
        } else {
            0
        };
        let mut rings: Vec<(f64, f64)> = (0..=cone_rows)
            .map(|k| {
                let z = self.orifice_height + self.cone_height() * k as f64 / cone_rows as f64;
                (z, self.radius_at(z))
            })
            .collect();
        for k in 1..=tube_rows {
            let z = self.rim_z() + self.tube_height * k as f64 / tube_rows as f64;
            rings.push((z, self.top_radius));
        }
        rings_mesh(&rings, segments)
    }
}

/// A disc of radius `radius` at `z = 0` (for pictures only; contact is with a plane wall).
pub fn plate_disc(radius: f64, segments: usize) -> TriMesh {
    let segments = segments.max(8);
    let mut vertices = vec![Vec3::zeros()];
    for j in 0..segments {
        let phi = 2.0 * PI * j as f64 / segments as f64;
        vertices.push(Vec3::new(radius * phi.cos(), radius * phi.sin(), 0.0));
    }
    let triangles = (0..segments as u32)
        .map(|j| [0, 1 + j, 1 + (j + 1) % segments as u32])
        .collect();
    TriMesh::new(vertices, triangles)
}

/// An open surface of revolution through `rings` of (height, radius), `segments` facets around.
/// Rings share vertices, so neighbouring facets share edges.
fn rings_mesh(rings: &[(f64, f64)], segments: usize) -> TriMesh {
    let mut vertices = Vec::with_capacity(rings.len() * segments);
    for &(z, r) in rings {
        for j in 0..segments {
            let phi = 2.0 * PI * j as f64 / segments as f64;
            vertices.push(Vec3::new(r * phi.cos(), r * phi.sin(), z));
        }
    }
    let id = |ring: usize, j: usize| (ring * segments + j % segments) as u32;
    let mut triangles = Vec::with_capacity(2 * (rings.len() - 1) * segments);
    for i in 0..rings.len() - 1 {
        for j in 0..segments {
            // Counter-clockwise seen from outside the shell.
            triangles.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
        }
    }
    TriMesh::new(vertices, triangles)
}

/// The lifted cylinder: a vertical steel tube standing on the plate, open at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TubeGeometry {
    /// Inner radius, m.
    pub radius: f64,
    /// Height, m.
    pub height: f64,
    /// Plate radius, m.
    pub plate_radius: f64,
}

impl TubeGeometry {
    /// The tube as one open triangle mesh from `z = 0` to its height, rows no taller than
    /// `max_row` (m).
    pub fn shell_mesh(&self, segments: usize, max_row: f64) -> TriMesh {
        let segments = segments.max(8);
        let rows = ((self.height / max_row.max(1e-4)).ceil() as usize).max(1);
        let rings: Vec<(f64, f64)> = (0..=rows)
            .map(|k| (self.height * k as f64 / rows as f64, self.radius))
            .collect();
        rings_mesh(&rings, segments)
    }

    /// Whether a particle centre `p` is inside the tube whose bottom is at `bottom_z`.
    pub fn is_inside(&self, p: &Vec3, bottom_z: f64) -> bool {
        p.z >= bottom_z && p.z <= bottom_z + self.height && p.x.hypot(p.y) <= self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_geometry() -> FunnelGeometry {
        FunnelGeometry {
            top_radius: 0.05,
            orifice_radius: 0.015,
            half_angle: 30f64.to_radians(),
            orifice_height: 0.08,
            plate_radius: 0.2,
            tube_height: 0.1,
        }
    }

    #[test]
    fn cone_height_follows_from_diameters_and_half_angle() {
        let g = default_geometry();
        assert!((g.cone_height() - 0.035 / 30f64.to_radians().tan()).abs() < 1e-12);
        assert!((g.cone_height() - 0.060622).abs() < 1e-6);
        assert!((g.top_z() - (0.08 + 0.060622 + 0.1)).abs() < 1e-6);
        assert!((g.radius_at(g.orifice_height + 0.5 * g.cone_height()) - 0.0325).abs() < 1e-12);
    }

    #[test]
    fn shell_is_an_open_tube_with_two_boundary_rings_and_matching_area() {
        let g = default_geometry();
        let m = g.shell_mesh(64, 0.01);
        let topo = m.topology(1e-12);
        // Open at both ends: exactly the two end rings are boundary edges; nothing else.
        assert_eq!(topo.boundary_edges, 2 * 64);
        assert_eq!(topo.non_manifold_edges, 0);
        assert_eq!(topo.misoriented_edges, 0);
        let slant = g.cone_height() / g.half_angle.cos();
        let exact = PI * (g.top_radius + g.orifice_radius) * slant
            + 2.0 * PI * g.top_radius * g.tube_height;
        // A 64-gon has (64/π)·sin(π/64) = 99.96 % of the circle's perimeter.
        assert!(
            (m.area() / exact - 0.99960).abs() < 2e-4,
            "{}",
            m.area() / exact
        );
        let (lo, hi) = m.bounding_box();
        assert!((lo.z - 0.08).abs() < 1e-12 && (hi.z - g.top_z()).abs() < 1e-12);
    }

    #[test]
    fn tube_is_open_at_both_ends_with_the_cylinder_area() {
        let t = TubeGeometry {
            radius: 0.08,
            height: 0.3,
            plate_radius: 0.5,
        };
        let m = t.shell_mesh(64, 0.02);
        let topo = m.topology(1e-12);
        assert_eq!(topo.boundary_edges, 2 * 64);
        assert_eq!(topo.non_manifold_edges, 0);
        let exact = 2.0 * PI * t.radius * t.height;
        assert!(
            (m.area() / exact - 0.99960).abs() < 2e-4,
            "{}",
            m.area() / exact
        );
        assert!(t.is_inside(&Vec3::new(0.05, 0.0, 0.1), 0.0));
        assert!(!t.is_inside(&Vec3::new(0.05, 0.0, 0.1), 0.2));
        assert!(!t.is_inside(&Vec3::new(0.09, 0.0, 0.1), 0.0));
    }

    #[test]
    fn holds_respects_the_clearance_from_the_cone_wall() {
        let g = default_geometry();
        let z = g.orifice_height + 0.5 * g.cone_height();
        let r = g.radius_at(z);
        let c = 0.004;
        let inner = r - c / g.half_angle.cos();
        assert!(g.holds(&Vec3::new(inner - 1e-6, 0.0, z), c));
        assert!(!g.holds(&Vec3::new(inner + 1e-6, 0.0, z), c));
        assert!(!g.holds(&Vec3::new(0.0, 0.0, g.orifice_height + 0.5 * c), c));
        assert!(g.is_inside(&Vec3::new(0.0, 0.0, g.orifice_height + 1e-3)));
        assert!(!g.is_inside(&Vec3::new(0.0, 0.0, g.orifice_height - 1e-3)));
    }
}
