//! Tool geometry: design files (`docs/physics.md#tool-geometry`) → closed triangle meshes,
//! summaries and drawings.
//!
//! A parametric design is one family — curved shank, sweep tine, arc or badger-claw edge,
//! optional grooves — which covers CSS, CBSH and CBSA; a user tool is an STL file with a unit
//! and a placement. Millimetres and degrees live only in the files ([`file`]); everything here
//! is metres. Mesh frame: x = travel (the leading edge faces +x), z up, tool mid-plane y = 0,
//! soil surface z = 0, lowest tine point at z = −working depth, tine tip at x = 0.
//!
//! The mesh is two closed shells, each outward-oriented and edge-manifold: the shank and the
//! tine. The shank's foot is cut at the tine plate's mid-plane, so the shells overlap there by
//! half the plate thickness; volumes are the sum of the shells. Grooves are exact rectangles
//! (closed slots, see [`grooves`]), not a staircase.

pub mod claw;
pub mod drawing;
pub mod features;
pub mod file;
pub mod grooves;
pub mod shank;
mod shell;
mod tine;
mod triangulate;

pub use drawing::draw;
pub use file::{EdgeSpec, GrooveSpec, ParametricDesign, ShankSpec, StlDesign, StlSource, TineSpec};
pub use grooves::Groove;
pub use shank::Profile;

use crate::dem::mesh::{TriMesh, Vec3};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A design-search variable: a field of the parametric family that a search may change
/// (files name it in snake case, unit in the name: `angle_step_deg`, `spacing_mm`,
/// `edge_scale`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DesignVariable {
    /// Step of the groove angle from one groove to the next, degrees.
    AngleStepDeg,
    /// Spacing of the grooves along the shank, mm.
    SpacingMm,
    /// Scale of the badger-claw edge.
    EdgeScale,
}

impl DesignVariable {
    /// Every variable, in the order files list them.
    pub const ALL: [DesignVariable; 3] = [
        DesignVariable::AngleStepDeg,
        DesignVariable::SpacingMm,
        DesignVariable::EdgeScale,
    ];

    /// The name files use.
    pub fn name(self) -> &'static str {
        match self {
            DesignVariable::AngleStepDeg => "angle_step_deg",
            DesignVariable::SpacingMm => "spacing_mm",
            DesignVariable::EdgeScale => "edge_scale",
        }
    }
}

impl std::fmt::Display for DesignVariable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for DesignVariable {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        DesignVariable::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| {
                Error::field(
                    "design variable",
                    s,
                    format!(
                        "unknown design variable; known: {}",
                        DesignVariable::ALL.map(DesignVariable::name).join(", ")
                    ),
                )
            })
    }
}

/// A tool: a member of the parametric family or a user STL.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Design {
    /// Generated from parameters.
    Parametric(ParametricDesign),
    /// Read from an STL file.
    Stl(StlDesign),
}

/// What `design show` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSummary {
    /// Tool name.
    pub name: String,
    /// Side (x–z) area of the shank profile, mm² (for an STL: half the x–z projected area of
    /// the whole surface).
    pub side_area_mm2: f64,
    /// Grooves per lateral face.
    pub groove_count: usize,
    /// Triangles in the mesh.
    pub triangles: usize,
    /// Bounding box `[[xmin, ymin, zmin], [xmax, ymax, zmax]]`, mm.
    pub bbox_mm: [[f64; 3]; 2],
    /// Enclosed volume (sum of the closed shells), mm³.
    pub volume_mm3: f64,
}

/// Everything the geometry of a parametric design resolves to, before meshing.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Shank side profile on its mesh stations.
    pub profile: Profile,
    /// Grooves on each lateral face (both faces carry the same pattern).
    pub grooves: Vec<Groove>,
    /// Tine lower-face corners (tip, rear +y, rear −y), metres.
    pub tine_lower_face: [Vec3; 3],
    /// Tine plate upward normal.
    pub tine_normal: Vec3,
    /// Tine plate thickness, m.
    pub tine_thickness: f64,
    /// Shank plate thickness, m.
    pub shank_thickness: f64,
    /// Groove depth, m (0 without grooves).
    pub groove_depth: f64,
}

fn label(d: &Design) -> String {
    format!("design \"{}\"", d.name())
}

/// Reads, parses and validates a design file (including the geometry checks that need the
/// layout, and for an STL, reading the mesh).
pub fn load_design(path: &Path) -> Result<Design> {
    let file = path.display().to_string();
    let text = crate::io::builtin::read_text(path)?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::Parse {
        file: file.clone(),
        message: e.to_string(),
    })?;
    // Dispatch on the `stl` key so serde's messages name the missing or unknown field.
    let is_stl = value.get("stl").is_some();
    let parse_err = |e: serde_json::Error| Error::Parse {
        file: file.clone(),
        message: e.to_string(),
    };
    let mut design = if is_stl {
        let mut s: StlDesign = serde_json::from_value(value).map_err(parse_err)?;
        s.validate_fields(&file)?;
        // Resolve against the design file and make absolute, so a saved copy works anywhere.
        if s.stl.path.is_relative() {
            let dir = path.parent().unwrap_or(Path::new("."));
            s.stl.path =
                std::path::absolute(dir.join(&s.stl.path)).map_err(|e| Error::io(path, e))?;
        }
        Design::Stl(s)
    } else {
        let p: ParametricDesign = serde_json::from_value(value).map_err(parse_err)?;
        p.validate_fields(&file)?;
        Design::Parametric(p)
    };
    check(&mut design, &file)?;
    Ok(design)
}

/// Geometry-level validation: builds the layout (or reads the STL).
fn check(design: &mut Design, file: &str) -> Result<()> {
    match design {
        Design::Parametric(p) => layout_labelled(p, file).map(|_| ()),
        Design::Stl(s) => stl_mesh(s, file).map(|_| ()),
    }
}

impl Design {
    /// Tool name.
    pub fn name(&self) -> &str {
        match self {
            Design::Parametric(p) => &p.name,
            Design::Stl(s) => &s.name,
        }
    }

    /// Working depth (tine tip below the soil surface), m.
    pub fn working_depth_m(&self) -> f64 {
        1e-3 * match self {
            Design::Parametric(p) => p.working_depth_mm,
            Design::Stl(s) => s.working_depth_mm,
        }
    }

    /// Sets a design-search variable and re-validates; on error the design is left unchanged.
    pub fn set_variable(&mut self, name: DesignVariable, value: f64) -> Result<()> {
        let lbl = label(self);
        let Design::Parametric(p) = self else {
            return Err(Error::field(
                lbl,
                name.name(),
                "an STL design has no design variables",
            ));
        };
        let mut trial = p.clone();
        *slot(&mut trial, name, &lbl)? = value;
        trial.validate_fields(&lbl)?;
        layout_labelled(&trial, &lbl)?;
        *p = trial;
        Ok(())
    }

    /// Current value of a design-search variable.
    pub fn variable(&self, name: DesignVariable) -> Result<f64> {
        let lbl = label(self);
        let Design::Parametric(p) = self else {
            return Err(Error::field(
                lbl,
                name.name(),
                "an STL design has no design variables",
            ));
        };
        let mut p = p.clone();
        Ok(*slot(&mut p, name, &lbl)?)
    }

    /// Writes the design as pretty JSON (the same form [`load_design`] reads).
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
    }
}

fn slot<'a>(p: &'a mut ParametricDesign, name: DesignVariable, lbl: &str) -> Result<&'a mut f64> {
    let missing = |what: &str| Error::field(lbl, name.name(), format!("design has no {what}"));
    match name {
        DesignVariable::AngleStepDeg => p
            .grooves
            .as_mut()
            .map(|g| &mut g.angle_step_deg)
            .ok_or_else(|| missing("grooves")),
        DesignVariable::SpacingMm => p
            .grooves
            .as_mut()
            .map(|g| &mut g.spacing_mm)
            .ok_or_else(|| missing("grooves")),
        DesignVariable::EdgeScale => match &mut p.edge {
            EdgeSpec::BadgerClaw { edge_scale, .. } => Ok(edge_scale),
            EdgeSpec::Arc => Err(missing("badger-claw edge")),
        },
    }
}

fn layout_labelled(p: &ParametricDesign, file: &str) -> Result<Layout> {
    let d = p.dims();
    let gd = p.groove_dims();
    let fine_until = gd.map_or(f64::NEG_INFINITY, |g| -d.depth + g.band[1] + 0.01);
    let profile = shank::build_profile(d, p.claw(), fine_until, file)?;
    let grooves = match gd {
        Some(g) => {
            let z_top = profile.lead.last().map_or(0.0, |v| v.y) - profile.tip.y;
            let z_foot = profile.foot.y - profile.tip.y;
            if g.band[0] < z_foot || g.band[1] > z_top {
                return Err(Error::field(
                    file,
                    "grooves.band_mm",
                    format!(
                        "[{:.1}, {:.1}] mm lies outside the shank, which spans {:.1}..{:.1} mm above the tine tip",
                        g.band[0] * 1e3,
                        g.band[1] * 1e3,
                        z_foot * 1e3,
                        z_top * 1e3
                    ),
                ));
            }
            grooves::layout(&profile, g, file)?
        }
        None => Vec::new(),
    };
    Ok(Layout {
        profile,
        grooves,
        tine_lower_face: tine::lower_face(&d),
        tine_normal: tine::plate_normal(&d),
        tine_thickness: d.tine_thickness,
        shank_thickness: d.thickness,
        groove_depth: gd.map_or(0.0, |g| g.depth),
    })
}

/// The resolved geometry of a parametric design (errors for an STL design).
pub fn layout(design: &Design) -> Result<Layout> {
    match design {
        Design::Parametric(p) => layout_labelled(p, &label(design)),
        Design::Stl(_) => Err(Error::Input {
            file: label(design),
            message: "an STL design has no parametric layout".into(),
        }),
    }
}

fn stl_mesh(s: &StlDesign, file: &str) -> Result<TriMesh> {
    let mut mesh = crate::io::stl::read_stl(&s.stl.path, s.stl.unit_mm * 1e-3)?;
    let t = s.stl.translate_mm;
    mesh.translate(&(Vec3::new(t[0], t[1], t[2]) * 1e-3));
    if s.stl.require_closed {
        let topo = mesh.topology(0.0);
        if topo.boundary_edges + topo.non_manifold_edges + topo.misoriented_edges > 0
            || mesh.signed_volume() <= 0.0
        {
            return Err(Error::field(
                file,
                "stl.require_closed",
                format!(
                    "{} is not a closed, outward-oriented manifold ({} open, {} non-manifold, {} mis-oriented \
                     edges, volume {:.3e} m³): repair it in CAD or set require_closed to false",
                    s.stl.path.display(),
                    topo.boundary_edges,
                    topo.non_manifold_edges,
                    topo.misoriented_edges,
                    mesh.signed_volume()
                ),
            ));
        }
    }
    Ok(mesh)
}

/// A part of a parametric tool, for splitting the force on it (the soil-bin pass reports
/// the draft on each).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ToolPart {
    /// The shank's leading edge: the bevel (or blunt-edge) strips from the edge line to the
    /// lateral faces.
    Edge,
    /// The rest of the shank: lateral faces (grooves included), rear strip, caps.
    #[default]
    Shank,
    /// The sweep tine.
    Tine,
}

impl ToolPart {
    /// Every part, in the order of [`ToolPart::index`].
    pub const ALL: [ToolPart; 3] = [ToolPart::Edge, ToolPart::Shank, ToolPart::Tine];

    /// Position in [`ToolPart::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name, as in file columns.
    pub fn name(self) -> &'static str {
        match self {
            ToolPart::Edge => "edge",
            ToolPart::Shank => "shank",
            ToolPart::Tine => "tine",
        }
    }
}

/// The tool's triangle mesh in metres (frame in the module doc).
pub fn build_mesh(design: &Design) -> Result<TriMesh> {
    Ok(build_tool(design)?.0)
}

/// The tool's mesh and the part of each of its triangles (empty for an STL design, whose
/// parts are unknown).
pub fn build_tool(design: &Design) -> Result<(TriMesh, Vec<ToolPart>)> {
    let lbl = label(design);
    match design {
        Design::Stl(s) => Ok((stl_mesh(s, &lbl)?, Vec::new())),
        Design::Parametric(p) => {
            let lay = layout_labelled(p, &lbl)?;
            let d = p.dims();
            let (mut mesh, mut parts) =
                shell::shank_shell(&lay.profile, &lay.grooves, &d, p.groove_dims(), &lbl)?;
            let (tine, tine_parts) = tine::tine_shell(&d);
            mesh.append(&tine);
            parts.extend(tine_parts);
            Ok((mesh, parts))
        }
    }
}

/// Side area, groove count, size, box and volume of a design and its mesh.
pub fn summary(design: &Design, mesh: &TriMesh) -> DesignSummary {
    let (side_area, grooves) = match design {
        Design::Parametric(_) => match layout(design) {
            Ok(l) => (l.profile.side_area(), l.grooves.len()),
            Err(_) => (f64::NAN, 0),
        },
        Design::Stl(_) => {
            let projected: f64 = (0..mesh.len())
                .map(|t| mesh.triangle_area(t) * mesh.normal(t).y.abs())
                .sum();
            (0.5 * projected, 0)
        }
    };
    let (lo, hi) = mesh.bounding_box();
    DesignSummary {
        name: design.name().to_string(),
        side_area_mm2: side_area * 1e6,
        groove_count: grooves,
        triangles: mesh.len(),
        bbox_mm: [
            [lo.x * 1e3, lo.y * 1e3, lo.z * 1e3],
            [hi.x * 1e3, hi.y * 1e3, hi.z * 1e3],
        ],
        volume_mm3: mesh.signed_volume() * 1e9,
    }
}

/// Path of a design's STL (for an STL design), resolved against the design file.
pub fn stl_path(design: &Design) -> Option<PathBuf> {
    match design {
        Design::Stl(s) => Some(s.stl.path.clone()),
        Design::Parametric(_) => None,
    }
}
