//! Triangle meshes: the one surface type shared by walls, tools (designs) and STL files.
//!
//! Coordinates are SI (metres). Triangles are indexed into a shared vertex list so that
//! topology (shared edges and vertices) is explicit; outward normals follow the
//! right-hand rule (counter-clockwise seen from outside).

use nalgebra::Vector3;
use std::collections::HashMap;

/// A 3-vector in metres (or metres per second, newtons: SI everywhere inside the library).
pub type Vec3 = Vector3<f64>;

/// An indexed triangle mesh.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TriMesh {
    /// Vertex positions, metres.
    pub vertices: Vec<Vec3>,
    /// Triangles as counter-clockwise (seen from outside) vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// Result of a watertightness check.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshTopology {
    /// Edges used by exactly one triangle (holes).
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges traversed twice in the same direction (inconsistent orientation).
    pub misoriented_edges: usize,
    /// Triangles whose area is below the tolerance.
    pub degenerate_triangles: usize,
}

impl MeshTopology {
    /// Closed, 2-manifold, consistently oriented and free of degenerate triangles.
    pub fn is_watertight(&self) -> bool {
        self.boundary_edges == 0
            && self.non_manifold_edges == 0
            && self.misoriented_edges == 0
            && self.degenerate_triangles == 0
    }
}

impl TriMesh {
    /// A mesh from vertices and triangles.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            vertices,
            triangles,
        }
    }

    /// A closed axis-aligned box with outward normals (12 triangles).
    pub fn cuboid(lo: Vec3, hi: Vec3) -> Self {
        let v = |x: bool, y: bool, z: bool| {
            Vec3::new(
                if x { hi.x } else { lo.x },
                if y { hi.y } else { lo.y },
                if z { hi.z } else { lo.z },
            )
        };
        let vertices = vec![
            v(false, false, false),
            v(true, false, false),
            v(true, true, false),
            v(false, true, false),
            v(false, false, true),
            v(true, false, true),
            v(true, true, true),
            v(false, true, true),
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2], // bottom (−z)
            [4, 5, 6],
            [4, 6, 7], // top (+z)
            [0, 1, 5],
            [0, 5, 4], // front (−y)
            [2, 3, 7],
            [2, 7, 6], // back (+y)
            [1, 2, 6],
            [1, 6, 5], // +x
            [0, 4, 7],
            [0, 7, 3], // −x
        ];
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// True when the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The three corner positions of triangle `t`.
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Unit outward normal of triangle `t` (zero for a degenerate triangle).
    pub fn normal(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.corners(t);
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len > 0.0 { n / len } else { Vec3::zeros() }
    }

    /// Area of triangle `t`, m².
    pub fn triangle_area(&self, t: usize) -> f64 {
        let [a, b, c] = self.corners(t);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Total surface area, m².
    pub fn area(&self) -> f64 {
        (0..self.len()).map(|t| self.triangle_area(t)).sum()
    }

    /// Signed enclosed volume, m³ (positive for a closed mesh with outward normals).
    pub fn signed_volume(&self) -> f64 {
        (0..self.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// Axis-aligned bounding box `(min, max)`; zeros for an empty mesh.
    pub fn bounding_box(&self) -> (Vec3, Vec3) {
        if self.vertices.is_empty() {
            return (Vec3::zeros(), Vec3::zeros());
        }
        let mut lo = self.vertices[0];
        let mut hi = self.vertices[0];
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    /// Moves every vertex by `d`.
    pub fn translate(&mut self, d: &Vec3) {
        for v in &mut self.vertices {
            *v += d;
        }
    }

    /// Multiplies every coordinate by `s` (unit conversion).
    pub fn scale(&mut self, s: f64) {
        for v in &mut self.vertices {
            *v *= s;
        }
    }

    /// Appends another mesh (its vertices are not merged with ours).
    pub fn append(&mut self, other: &TriMesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + off, t[1] + off, t[2] + off]),
        );
    }

    /// Merges vertices closer than `tol` metres, so triangles share indices (as after an STL read),
    /// and drops triangles that collapse.
    pub fn weld(&mut self, tol: f64) {
        let inv = 1.0 / tol.max(f64::MIN_POSITIVE);
        let mut map: HashMap<[i64; 3], u32> = HashMap::new();
        let mut remap = Vec::with_capacity(self.vertices.len());
        let mut verts = Vec::new();
        for v in &self.vertices {
            let key = [
                (v.x * inv).round() as i64,
                (v.y * inv).round() as i64,
                (v.z * inv).round() as i64,
            ];
            let id = *map.entry(key).or_insert_with(|| {
                verts.push(*v);
                (verts.len() - 1) as u32
            });
            remap.push(id);
        }
        self.vertices = verts;
        self.triangles = self
            .triangles
            .iter()
            .map(|t| {
                [
                    remap[t[0] as usize],
                    remap[t[1] as usize],
                    remap[t[2] as usize],
                ]
            })
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
    }

    /// Edge-use statistics: is the mesh closed, manifold and consistently oriented?
    /// `min_area` (m²) is the degenerate-triangle tolerance.
    pub fn topology(&self, min_area: f64) -> MeshTopology {
        // Directed edge -> count; an oriented closed manifold uses each directed edge once
        // and its reverse once.
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        let mut boundary = 0;
        let mut non_manifold = 0;
        let mut misoriented = 0;
        let mut undirected: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
        for (&(a, b), &n) in &directed {
            let key = (a.min(b), a.max(b));
            let e = undirected.entry(key).or_insert((0, 0));
            if a < b { e.0 += n } else { e.1 += n }
        }
        for &(fwd, back) in undirected.values() {
            let total = fwd + back;
            if total == 1 {
                boundary += 1;
            } else if total > 2 {
                non_manifold += 1;
            } else if fwd != 1 || back != 1 {
                misoriented += 1;
            }
        }
        let degenerate = (0..self.len())
            .filter(|&t| self.triangle_area(t) <= min_area)
            .count();
        MeshTopology {
            boundary_edges: boundary,
            non_manifold_edges: non_manifold,
            misoriented_edges: misoriented,
            degenerate_triangles: degenerate,
        }
    }

    /// The part of the mesh on the side of the plane through `point` where `normal` points
    /// (points on the plane included), each triangle that crosses the plane cut along it; and
    /// for each kept triangle the index of the triangle it came from. Triangles lying in the
    /// plane are dropped. The cut leaves the mesh open along the plane: where a symmetry wall
    /// stands on that plane, nothing reaches the open side.
    pub fn clipped(&self, point: &Vec3, normal: &Vec3) -> (TriMesh, Vec<usize>) {
        let n = normal.normalize();
        // Distances within this of the plane count as on it (no slivers of round-off).
        let eps = 1e-12 * (1.0 + point.norm());
        let side = |v: &Vec3| {
            let d = (v - point).dot(&n);
            if d.abs() <= eps { 0.0 } else { d }
        };
        let mut out = TriMesh::default();
        let mut origin = Vec::new();
        for t in 0..self.len() {
            let c = self.corners(t);
            let d = [side(&c[0]), side(&c[1]), side(&c[2])];
            if d.iter().all(|&x| x == 0.0) || d.iter().all(|&x| x <= 0.0) {
                continue;
            }
            if d.iter().all(|&x| x >= 0.0) {
                let base = out.vertices.len() as u32;
                out.vertices.extend_from_slice(&c);
                out.triangles.push([base, base + 1, base + 2]);
                origin.push(t);
                continue;
            }
            // Sutherland–Hodgman against one plane: a triangle gives 3 or 4 corners, kept in
            // order, so the fan keeps the triangle's orientation.
            let mut poly: Vec<Vec3> = Vec::with_capacity(4);
            for k in 0..3 {
                let (a, b) = (c[k], c[(k + 1) % 3]);
                let (da, db) = (d[k], d[(k + 1) % 3]);
                if da >= 0.0 {
                    poly.push(a);
                }
                if (da > 0.0 && db < 0.0) || (da < 0.0 && db > 0.0) {
                    poly.push(a + (b - a) * (da / (da - db)));
                }
            }
            let base = out.vertices.len() as u32;
            out.vertices.extend_from_slice(&poly);
            for k in 1..poly.len() - 1 {
                // A cut through a corner leaves a zero-length edge: no triangle there.
                let shortest = [(0, k), (k, k + 1), (k + 1, 0)]
                    .iter()
                    .map(|&(i, j)| (poly[i] - poly[j]).norm())
                    .fold(f64::INFINITY, f64::min);
                if shortest > 1e-8 {
                    let k = k as u32;
                    out.triangles.push([base, base + k, base + k + 1]);
                    origin.push(t);
                }
            }
        }
        // Shared corners become shared vertices again; no kept triangle has corners this
        // close, so none collapses and `origin` stays aligned.
        out.weld(1e-9);
        debug_assert_eq!(out.triangles.len(), origin.len());
        (out, origin)
    }

    /// The largest distance from a vertex to the nearest mirror image (y → −y) of a vertex,
    /// m: zero for a mesh mirror-symmetric about the plane y = 0 (to the vertex positions).
    pub fn mirror_asymmetry_y(&self) -> f64 {
        let mut worst: f64 = 0.0;
        let mut sorted: Vec<Vec3> = self.vertices.clone();
        sorted.sort_by(|a, b| a.x.total_cmp(&b.x));
        for v in &self.vertices {
            let m = Vec3::new(v.x, -v.y, v.z);
            // Nearest by a scan outwards in x from the mirror's place in the sorted list.
            let start = sorted.partition_point(|p| p.x < m.x);
            let mut best = f64::INFINITY;
            for p in sorted[start..].iter() {
                if p.x - m.x > best {
                    break;
                }
                best = best.min((p - m).norm());
            }
            for p in sorted[..start].iter().rev() {
                if m.x - p.x > best {
                    break;
                }
                best = best.min((p - m).norm());
            }
            worst = worst.max(best);
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_cut_on_its_mid_plane_keeps_half_its_side_area_and_every_normal() {
        let m = TriMesh::cuboid(Vec3::new(0.0, -0.1, 0.0), Vec3::new(0.3, 0.1, 0.2));
        let (half, origin) = m.clipped(&Vec3::zeros(), &Vec3::new(0.0, 1.0, 0.0));
        // Kept: the +y face (0.3 × 0.2) and half of the four faces crossing the plane
        // (2 × 0.3 × 0.1 + 2 × 0.2 × 0.1); the −y face dropped.
        let expected = 0.06 + 0.06 + 0.04;
        assert!((half.area() - expected).abs() < 1e-12, "{}", half.area());
        assert_eq!(origin.len(), half.len());
        for (t, &o) in origin.iter().enumerate() {
            assert!((half.normal(t) - m.normal(o)).norm() < 1e-12);
            assert!(half.corners(t).iter().all(|c| c.y >= -1e-15));
        }
        // Open along the cut, nowhere else: the cut's four edges are its boundary.
        let top = half.topology(1e-15);
        assert!(
            top.boundary_edges >= 4 && top.non_manifold_edges == 0,
            "{top:?}"
        );
        assert_eq!(top.misoriented_edges, 0);
    }

    #[test]
    fn a_mesh_wholly_on_one_side_is_kept_or_dropped_whole() {
        let m = TriMesh::cuboid(Vec3::new(0.0, 0.05, 0.0), Vec3::new(0.1, 0.1, 0.1));
        let y = Vec3::new(0.0, 1.0, 0.0);
        let (kept, _) = m.clipped(&Vec3::zeros(), &y);
        assert_eq!(kept.len(), 12);
        assert!((kept.area() - m.area()).abs() < 1e-15);
        let (dropped, _) = m.clipped(&Vec3::zeros(), &(-y));
        assert!(dropped.is_empty());
    }

    #[test]
    fn mirror_asymmetry_measures_the_worst_vertex() {
        let sym = TriMesh::cuboid(Vec3::new(0.0, -0.1, 0.0), Vec3::new(0.3, 0.1, 0.2));
        assert!(sym.mirror_asymmetry_y() < 1e-15);
        let off = TriMesh::cuboid(Vec3::new(0.0, -0.1, 0.0), Vec3::new(0.3, 0.13, 0.2));
        assert!((off.mirror_asymmetry_y() - 0.03).abs() < 1e-12);
    }
}
