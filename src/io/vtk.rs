//! VTK XML writers for ParaView: particles and triangle meshes as `.vtp`, time series as `.pvd`.
//!
//! Files use appended raw binary data (`<AppendedData encoding="raw">`, `header_type="UInt64"`,
//! little-endian, uncompressed): compact, fast to write and read by ParaView without any codec.
//! Each array in the appended block is an 8-byte byte count followed by the values; an array's
//! `offset` attribute counts bytes from the first byte after the block's leading `_`.
//!
//! The layer knows nothing of soil or tools: plain arrays in, files out.

use crate::dem::mesh::{TriMesh, Vec3};
use crate::error::{Error, Result};
use crate::io::write_atomic;
use std::collections::HashSet;
use std::fmt::Write as _;
use std::path::Path;

/// Values of one data array, one entry per point or per cell.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    /// Scalars, written as `Float64`.
    F64(Vec<f64>),
    /// 3-vectors (velocity, force), written as `Float64` with three components.
    F64x3(Vec<[f64; 3]>),
    /// Integer scalars (ids, tags), written as `Int32`.
    I32(Vec<i32>),
    /// Small integer scalars (material index, flags), written as `UInt8`.
    U8(Vec<u8>),
}

impl ArrayData {
    /// Number of tuples (points or cells covered).
    pub fn len(&self) -> usize {
        match self {
            ArrayData::F64(v) => v.len(),
            ArrayData::F64x3(v) => v.len(),
            ArrayData::I32(v) => v.len(),
            ArrayData::U8(v) => v.len(),
        }
    }

    /// True when there are no tuples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn vtk_type(&self) -> &'static str {
        match self {
            ArrayData::F64(_) | ArrayData::F64x3(_) => "Float64",
            ArrayData::I32(_) => "Int32",
            ArrayData::U8(_) => "UInt8",
        }
    }

    fn components(&self) -> usize {
        match self {
            ArrayData::F64x3(_) => 3,
            _ => 1,
        }
    }

    /// Appends the little-endian bytes of the values to `out`.
    fn append_le(&self, out: &mut Vec<u8>) {
        match self {
            ArrayData::F64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            ArrayData::F64x3(v) => v
                .iter()
                .flatten()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            ArrayData::I32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            ArrayData::U8(v) => out.extend_from_slice(v),
        }
    }

    fn byte_len(&self) -> usize {
        match self {
            ArrayData::F64(v) => 8 * v.len(),
            ArrayData::F64x3(v) => 24 * v.len(),
            ArrayData::I32(v) => 4 * v.len(),
            ArrayData::U8(v) => v.len(),
        }
    }
}

/// A named array attached to the points or cells of a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct DataArray {
    /// Name shown in ParaView (put the unit in it, e.g. `radius_m`).
    pub name: String,
    /// The values.
    pub data: ArrayData,
}

impl DataArray {
    /// A scalar `Float64` array.
    pub fn f64(name: impl Into<String>, values: Vec<f64>) -> Self {
        Self {
            name: name.into(),
            data: ArrayData::F64(values),
        }
    }

    /// A 3-component `Float64` array.
    pub fn vec3(name: impl Into<String>, values: Vec<[f64; 3]>) -> Self {
        Self {
            name: name.into(),
            data: ArrayData::F64x3(values),
        }
    }

    /// A 3-component `Float64` array from nalgebra vectors.
    pub fn from_vec3s(name: impl Into<String>, values: &[Vec3]) -> Self {
        Self::vec3(name, values.iter().map(|v| [v.x, v.y, v.z]).collect())
    }

    /// A scalar `Int32` array.
    pub fn i32(name: impl Into<String>, values: Vec<i32>) -> Self {
        Self {
            name: name.into(),
            data: ArrayData::I32(values),
        }
    }

    /// A scalar `UInt8` array.
    pub fn u8(name: impl Into<String>, values: Vec<u8>) -> Self {
        Self {
            name: name.into(),
            data: ArrayData::U8(values),
        }
    }
}

/// Writes particles as a VTK PolyData file with one vertex cell per point, so that ParaView's
/// Point Gaussian and Glyph representations work directly. `point_data` arrays must each have
/// one entry per point.
pub fn write_points_vtp(path: &Path, points: &[[f64; 3]], point_data: &[DataArray]) -> Result<()> {
    check_arrays(path, "point", points.len(), point_data)?;
    let n = points.len() as i64;
    let connectivity: Vec<i64> = (0..n).collect();
    let offsets: Vec<i64> = (1..=n).collect();

    let mut doc = VtpBuilder::new();
    doc.open_piece(points.len(), points.len(), 0);
    doc.attributes("PointData", point_data);
    doc.points(points);
    doc.topology("Verts", &connectivity, &offsets);
    doc.close_piece();
    write_atomic(path, &doc.finish())
}

/// Writes a triangle mesh as a VTK PolyData file with the triangles as polygons. `cell_data`
/// arrays need one entry per triangle (e.g. force on each triangle), `point_data` one per vertex.
pub fn write_mesh_vtp(
    path: &Path,
    mesh: &TriMesh,
    cell_data: &[DataArray],
    point_data: &[DataArray],
) -> Result<()> {
    let nv = mesh.vertices.len();
    if let Some((t, tri)) = mesh
        .triangles
        .iter()
        .enumerate()
        .find(|(_, tri)| tri.iter().any(|&i| i as usize >= nv))
    {
        return Err(input(
            path,
            format!(
                "triangle {t} refers to vertex {:?} but the mesh has only {nv} vertices",
                tri
            ),
        ));
    }
    check_arrays(path, "cell", mesh.triangles.len(), cell_data)?;
    check_arrays(path, "point", nv, point_data)?;

    let points: Vec<[f64; 3]> = mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    let connectivity: Vec<i64> = mesh
        .triangles
        .iter()
        .flatten()
        .map(|&i| i64::from(i))
        .collect();
    let offsets: Vec<i64> = (1..=mesh.triangles.len() as i64).map(|k| 3 * k).collect();

    let mut doc = VtpBuilder::new();
    doc.open_piece(nv, 0, mesh.triangles.len());
    doc.attributes("PointData", point_data);
    doc.attributes("CellData", cell_data);
    doc.points(&points);
    doc.topology("Polys", &connectivity, &offsets);
    doc.close_piece();
    write_atomic(path, &doc.finish())
}

/// One file of a `.pvd` time series.
#[derive(Debug, Clone, PartialEq)]
pub struct PvdEntry {
    /// Simulated time, s.
    pub time_s: f64,
    /// Which part of the scene (e.g. 0 = particles, 1 = tool); ParaView shows each part as a block.
    pub part: u32,
    /// File name relative to the `.pvd` file's folder.
    pub file: String,
}

/// A ParaView collection (`.pvd`) of time steps, possibly with several parts per step.
///
/// Call [`PvdSeries::record`] after writing each step's file: it rewrites the whole `.pvd`
/// (atomically), so a run killed at any moment still leaves a valid series of what was written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PvdSeries {
    entries: Vec<PvdEntry>,
}

impl PvdSeries {
    /// An empty series.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a file of part 0 at `time_s`.
    pub fn add(&mut self, time_s: f64, file: impl Into<String>) {
        self.add_part(time_s, 0, file);
    }

    /// Adds a file of part `part` at `time_s`.
    pub fn add_part(&mut self, time_s: f64, part: u32, file: impl Into<String>) {
        self.entries.push(PvdEntry {
            time_s,
            part,
            file: file.into(),
        });
    }

    /// Adds an entry and rewrites the collection at `path`.
    pub fn record(
        &mut self,
        path: &Path,
        time_s: f64,
        part: u32,
        file: impl Into<String>,
    ) -> Result<()> {
        self.add_part(time_s, part, file);
        self.write(path)
    }

    /// The entries in the order they were added.
    pub fn entries(&self) -> &[PvdEntry] {
        &self.entries
    }

    /// Writes the collection to `path` (replacing it atomically).
    pub fn write(&self, path: &Path) -> Result<()> {
        let mut xml = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for (k, e) in self.entries.iter().enumerate() {
            if !e.time_s.is_finite() {
                return Err(input(
                    path,
                    format!("entry {k} ({}) has a non-finite time {}", e.file, e.time_s),
                ));
            }
            if e.file.is_empty() {
                return Err(input(
                    path,
                    format!("entry {k} (t = {} s) has an empty file name", e.time_s),
                ));
            }
            let _ = writeln!(
                xml,
                "    <DataSet timestep=\"{}\" group=\"\" part=\"{}\" file=\"{}\"/>",
                e.time_s,
                e.part,
                escape(&e.file)
            );
        }
        xml.push_str("  </Collection>\n</VTKFile>\n");
        write_atomic(path, xml.as_bytes())
    }
}

/// Builds a PolyData document: the XML header and the appended binary block side by side, so
/// each array's offset is the block's length at the moment the array is added.
struct VtpBuilder {
    xml: String,
    blob: Vec<u8>,
}

impl VtpBuilder {
    fn new() -> Self {
        let xml = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PolyData>\n",
        );
        Self {
            xml,
            blob: Vec::new(),
        }
    }

    fn open_piece(&mut self, points: usize, verts: usize, polys: usize) {
        let _ = writeln!(
            self.xml,
            "    <Piece NumberOfPoints=\"{points}\" NumberOfVerts=\"{verts}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{polys}\">"
        );
    }

    fn close_piece(&mut self) {
        self.xml.push_str("    </Piece>\n");
    }

    /// Declares an array at the current end of the blob and appends its byte count and bytes.
    fn array(
        &mut self,
        vtk_type: &str,
        name: &str,
        components: usize,
        byte_len: usize,
        bytes: impl FnOnce(&mut Vec<u8>),
    ) {
        let _ = writeln!(
            self.xml,
            "        <DataArray type=\"{vtk_type}\" Name=\"{}\" NumberOfComponents=\"{components}\" format=\"appended\" offset=\"{}\"/>",
            escape(name),
            self.blob.len()
        );
        self.blob
            .extend_from_slice(&(byte_len as u64).to_le_bytes());
        let start = self.blob.len();
        bytes(&mut self.blob);
        debug_assert_eq!(self.blob.len() - start, byte_len);
    }

    fn attributes(&mut self, section: &str, arrays: &[DataArray]) {
        if arrays.is_empty() {
            return;
        }
        let _ = writeln!(self.xml, "      <{section}>");
        for a in arrays {
            self.array(
                a.data.vtk_type(),
                &a.name,
                a.data.components(),
                a.data.byte_len(),
                |out| a.data.append_le(out),
            );
        }
        let _ = writeln!(self.xml, "      </{section}>");
    }

    fn points(&mut self, points: &[[f64; 3]]) {
        self.xml.push_str("      <Points>\n");
        self.array("Float64", "Points", 3, 24 * points.len(), |out| {
            points
                .iter()
                .flatten()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes()))
        });
        self.xml.push_str("      </Points>\n");
    }

    fn topology(&mut self, section: &str, connectivity: &[i64], offsets: &[i64]) {
        let _ = writeln!(self.xml, "      <{section}>");
        for (name, values) in [("connectivity", connectivity), ("offsets", offsets)] {
            self.array("Int64", name, 1, 8 * values.len(), |out| {
                values
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_le_bytes()))
            });
        }
        let _ = writeln!(self.xml, "      </{section}>");
    }

    fn finish(self) -> Vec<u8> {
        let mut out = self.xml.into_bytes();
        out.extend_from_slice(b"  </PolyData>\n  <AppendedData encoding=\"raw\">\n_");
        out.extend_from_slice(&self.blob);
        out.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
        out
    }
}

/// Every array needs a distinct, non-empty name and exactly `count` tuples.
fn check_arrays(path: &Path, kind: &str, count: usize, arrays: &[DataArray]) -> Result<()> {
    let mut seen = HashSet::new();
    for a in arrays {
        if a.name.trim().is_empty() {
            return Err(input(
                path,
                format!("a {kind} data array has an empty name"),
            ));
        }
        if !seen.insert(a.name.as_str()) {
            return Err(input(
                path,
                format!("{kind} data array `{}` is given twice", a.name),
            ));
        }
        if a.data.len() != count {
            return Err(input(
                path,
                format!(
                    "{kind} data array `{}` has {} values but there are {count} {kind}s",
                    a.name,
                    a.data.len()
                ),
            ));
        }
    }
    Ok(())
}

fn input(path: &Path, message: String) -> Error {
    Error::Input {
        file: path.display().to_string(),
        message,
    }
}

/// Escapes text for an XML attribute value.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn appended_offsets_point_at_each_arrays_byte_count() {
        let mut doc = VtpBuilder::new();
        doc.open_piece(2, 2, 0);
        doc.attributes(
            "PointData",
            &[
                DataArray::f64("r", vec![1.0, 2.0]),
                DataArray::u8("m", vec![3, 4]),
            ],
        );
        doc.points(&[[0.0; 3], [1.0; 3]]);
        doc.close_piece();
        // r: 8 + 16 bytes from 0; m: 8 + 2 bytes from 24; Points from 34.
        assert!(
            doc.xml
                .contains("Name=\"r\" NumberOfComponents=\"1\" format=\"appended\" offset=\"0\"")
        );
        assert!(
            doc.xml
                .contains("Name=\"m\" NumberOfComponents=\"1\" format=\"appended\" offset=\"24\"")
        );
        assert!(doc.xml.contains(
            "Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"34\""
        ));
        assert_eq!(doc.blob.len(), 34 + 8 + 48);
        assert_eq!(u64::from_le_bytes(doc.blob[24..32].try_into().unwrap()), 2);
    }

    #[test]
    fn pvd_lists_every_part_and_time() {
        let dir = std::env::temp_dir().join(format!("subsoil_pvd_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.pvd");
        let mut s = PvdSeries::new();
        s.record(&path, 0.0, 0, "particles_0000.vtp").unwrap();
        s.record(&path, 0.0, 1, "tool_0000.vtp").unwrap();
        s.record(&path, 0.0025, 0, "particles_0001.vtp").unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.matches("<DataSet ").count(), 3);
        assert!(
            text.contains("timestep=\"0.0025\" group=\"\" part=\"0\" file=\"particles_0001.vtp\"")
        );
        assert!(text.contains("part=\"1\" file=\"tool_0000.vtp\""));
        assert!(!dir.join("run.pvd.tmp").exists());
        s.add(f64::NAN, "bad.vtp");
        assert!(matches!(s.write(&path), Err(Error::Input { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn names_are_escaped() {
        assert_eq!(escape("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&apos;");
    }
}
