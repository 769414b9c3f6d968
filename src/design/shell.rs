//! The shank as one closed shell on its profile stations: lateral faces at y = ±t/2 (grooves
//! recessed into both), bevel strips from the edge line (y = 0) to the faces, the rear strip,
//! and the top and foot caps. Every triangle is oriented by an outward hint and checked later by
//! `TriMesh::topology`.

use super::ToolPart;
use super::claw::P2;
use super::file::{Dims, GrooveDims};
use super::grooves::Groove;
use super::shank::Profile;
use super::triangulate::triangulate;
use crate::dem::mesh::{TriMesh, Vec3};
use crate::error::{Error, Result};

/// Collects vertices and outward-oriented triangles, each labelled with the tool part
/// (`part`) current when it was added.
#[derive(Debug, Default)]
pub(crate) struct MeshBuilder {
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    parts: Vec<ToolPart>,
    /// Part of the triangles added from now on.
    pub(crate) part: ToolPart,
}

impl MeshBuilder {
    pub(crate) fn vertex(&mut self, p: Vec3) -> u32 {
        self.vertices.push(p);
        (self.vertices.len() - 1) as u32
    }

    /// Triangle whose normal is turned to agree with `outward`.
    pub(crate) fn tri(&mut self, a: u32, b: u32, c: u32, outward: Vec3) {
        let (pa, pb, pc) = (
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        );
        let n = (pb - pa).cross(&(pc - pa));
        self.parts.push(self.part);
        if n.dot(&outward) >= 0.0 {
            self.triangles.push([a, b, c]);
        } else {
            self.triangles.push([a, c, b]);
        }
    }

    /// Triangle facing away from the interior point `inside`.
    pub(crate) fn tri_away(&mut self, a: u32, b: u32, c: u32, inside: Vec3) {
        let centroid =
            (self.vertices[a as usize] + self.vertices[b as usize] + self.vertices[c as usize])
                / 3.0;
        self.tri(a, b, c, centroid - inside);
    }

    /// Quad `a b c d` (in order around it) split on its shorter diagonal, facing `outward`.
    pub(crate) fn quad(&mut self, a: u32, b: u32, c: u32, d: u32, outward: Vec3) {
        let p = |i: u32| self.vertices[i as usize];
        if (p(a) - p(c)).norm() <= (p(b) - p(d)).norm() {
            self.tri(a, b, c, outward);
            self.tri(a, c, d, outward);
        } else {
            self.tri(a, b, d, outward);
            self.tri(b, c, d, outward);
        }
    }

    pub(crate) fn quad_away(&mut self, a: u32, b: u32, c: u32, d: u32, inside: Vec3) {
        let centre = (self.vertices[a as usize]
            + self.vertices[b as usize]
            + self.vertices[c as usize]
            + self.vertices[d as usize])
            / 4.0;
        self.quad(a, b, c, d, centre - inside);
    }

    /// The mesh and the part of each triangle.
    pub(crate) fn finish(self) -> (TriMesh, Vec<ToolPart>) {
        (TriMesh::new(self.vertices, self.triangles), self.parts)
    }
}

fn v3(p: P2, y: f64) -> Vec3 {
    Vec3::new(p.x, y, p.y)
}

fn xz(p: P2) -> Vec3 {
    Vec3::new(p.x, 0.0, p.y)
}

/// Station range `[lo, hi]` whose rulings enclose the groove band with 1 mm to spare.
fn band_stations(p: &Profile, grooves: &[Groove]) -> Option<(usize, usize)> {
    let z_min = grooves
        .iter()
        .flat_map(|g| g.corners.iter().map(|c| c.y))
        .fold(f64::INFINITY, f64::min);
    let z_max = grooves
        .iter()
        .flat_map(|g| g.corners.iter().map(|c| c.y))
        .fold(f64::NEG_INFINITY, f64::max);
    let n = p.lead.len();
    let top = |i: usize| p.front[i].y.max(p.rear[i].y);
    let bot = |i: usize| p.front[i].y.min(p.rear[i].y);
    let lo = (0..n).rev().find(|&i| top(i) <= z_min - 1e-3).unwrap_or(0);
    let hi = (lo + 1..n)
        .find(|&i| bot(i) >= z_max + 1e-3)
        .unwrap_or(n - 1);
    Some((lo, hi))
}

/// Builds the shank shell and the part of each triangle (the bevel strips are the
/// [`ToolPart::Edge`], the rest [`ToolPart::Shank`]); `file` labels errors.
pub(crate) fn shank_shell(
    p: &Profile,
    grooves: &[Groove],
    d: &Dims,
    g: Option<GrooveDims>,
    file: &str,
) -> Result<(TriMesh, Vec<ToolPart>)> {
    let n = p.lead.len();
    let h = 0.5 * d.thickness;
    let mut m = MeshBuilder::default();
    let a: Vec<u32> = p.lead.iter().map(|&q| m.vertex(v3(q, 0.0))).collect();
    let side = |m: &mut MeshBuilder, pts: &[P2], y: f64| -> Vec<u32> {
        pts.iter().map(|&q| m.vertex(v3(q, y))).collect()
    };
    let f = [side(&mut m, &p.front, h), side(&mut m, &p.front, -h)];
    let b = [side(&mut m, &p.rear, h), side(&mut m, &p.rear, -h)];
    let ys = [Vec3::y(), -Vec3::y()];
    let ruling = |i: usize| xz((p.rear[i] - p.lead[i]).normalize());
    for i in 0..n - 1 {
        let back = ruling(i) + ruling(i + 1);
        // Bevel (or blunt-edge) strip, then the rear strip.
        m.part = ToolPart::Edge;
        for s in 0..2 {
            m.quad(a[i], a[i + 1], f[s][i + 1], f[s][i], ys[s] - back);
        }
        m.part = ToolPart::Shank;
        m.quad(b[0][i], b[0][i + 1], b[1][i + 1], b[1][i], back);
    }
    // Caps: fan from the edge point over the ruling's pentagon.
    for (i, out) in [
        (0, xz(p.lead[0] - p.lead[1])),
        (n - 1, xz(p.lead[n - 1] - p.lead[n - 2])),
    ] {
        m.tri(a[i], f[0][i], b[0][i], out);
        m.tri(a[i], b[0][i], b[1][i], out);
        m.tri(a[i], b[1][i], f[1][i], out);
    }
    let band = if grooves.is_empty() {
        None
    } else {
        band_stations(p, grooves)
    };
    for i in 0..n - 1 {
        if band.is_some_and(|(lo, hi)| i >= lo && i < hi) {
            continue;
        }
        for s in 0..2 {
            m.quad(f[s][i], f[s][i + 1], b[s][i + 1], b[s][i], ys[s]);
        }
    }
    if let (Some((lo, hi)), Some(g)) = (band, g) {
        // 2-D points: fronts, rears, groove corners.
        let mut pts: Vec<P2> = p.front.clone();
        pts.extend_from_slice(&p.rear);
        for gr in grooves {
            pts.extend_from_slice(&gr.corners);
        }
        let outline: Vec<usize> = (lo..=hi).chain((lo..=hi).rev().map(|i| n + i)).collect();
        let holes: Vec<Vec<usize>> = (0..grooves.len())
            .map(|k| (0..4).map(|c| 2 * n + 4 * k + c).collect())
            .collect();
        let tris = triangulate(&pts, &outline, &holes).ok_or_else(|| Error::Input {
            file: file.to_string(),
            message:
                "could not triangulate the grooved band of the lateral face; change grooves.band_mm"
                    .into(),
        })?;
        for s in 0..2 {
            let y = if s == 0 { h } else { -h };
            let yf = if s == 0 { h - g.depth } else { -(h - g.depth) };
            let mut ids: Vec<u32> = Vec::with_capacity(pts.len());
            ids.extend_from_slice(&f[s]);
            ids.extend_from_slice(&b[s]);
            let mut floors = Vec::new();
            for gr in grooves {
                let rim: Vec<u32> = gr.corners.iter().map(|&c| m.vertex(v3(c, y))).collect();
                let floor: Vec<u32> = gr.corners.iter().map(|&c| m.vertex(v3(c, yf))).collect();
                ids.extend_from_slice(&rim);
                floors.push((rim, floor, gr.corners));
            }
            for t in &tris {
                m.tri(ids[t[0]], ids[t[1]], ids[t[2]], ys[s]);
            }
            for (rim, floor, c) in floors {
                m.quad(floor[0], floor[1], floor[2], floor[3], ys[s]);
                let centre = (c[0] + c[1] + c[2] + c[3]) / 4.0;
                for j in 0..4 {
                    let k = (j + 1) % 4;
                    let mid = 0.5 * (c[j] + c[k]);
                    m.quad(rim[j], rim[k], floor[k], floor[j], xz(centre - mid));
                }
            }
        }
    }
    Ok(m.finish())
}
