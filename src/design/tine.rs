//! The sweep tine: a triangular plate (tip forward) of the plate thickness, its lower face
//! through the tool's lowest point and rising rearward at the lift angle. A closed shell of its
//! own that overlaps the shank's foot (the shank is cut at the plate's mid-plane).

use super::ToolPart;
use super::file::Dims;
use super::shell::MeshBuilder;
use crate::dem::mesh::{TriMesh, Vec3};

/// Corners of the tine's lower face: tip, rear-left (+y), rear-right (−y), metres.
pub(crate) fn lower_face(d: &Dims) -> [Vec3; 3] {
    let tip = Vec3::new(0.0, 0.0, -d.depth);
    let back = Vec3::new(-d.lift.cos(), 0.0, d.lift.sin()) * d.tine_length;
    let half = Vec3::new(0.0, 0.5 * d.tine_width, 0.0);
    [tip, tip + back + half, tip + back - half]
}

/// Upward unit normal of the plate.
pub(crate) fn plate_normal(d: &Dims) -> Vec3 {
    Vec3::new(d.lift.sin(), 0.0, d.lift.cos())
}

/// The tine as a closed, outward-oriented prism, and its triangles' part (all
/// [`ToolPart::Tine`]).
pub(crate) fn tine_shell(d: &Dims) -> (TriMesh, Vec<ToolPart>) {
    let lo = lower_face(d);
    let up = plate_normal(d) * d.tine_thickness;
    let mut m = MeshBuilder::default();
    m.part = ToolPart::Tine;
    let l: Vec<u32> = lo.iter().map(|p| m.vertex(*p)).collect();
    let u: Vec<u32> = lo.iter().map(|p| m.vertex(p + up)).collect();
    let centre = (lo[0] + lo[1] + lo[2]) / 3.0 + 0.5 * up;
    m.tri_away(l[0], l[1], l[2], centre);
    m.tri_away(u[0], u[1], u[2], centre);
    for k in 0..3 {
        let j = (k + 1) % 3;
        m.quad_away(l[k], l[j], u[j], u[k], centre);
    }
    m.finish()
}
