//! File formats and pictures, used from the edges (scenarios, CLI), never from contact laws.

pub mod builtin;
pub mod font;
pub mod json;
pub mod plot;
pub mod stl;
pub mod vtk;

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Writes through a temporary file and a rename, so readers never see a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = PathBuf::from(path);
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    tmp.set_file_name(name);
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Writes a CSV file of `header` and `rows` (through [`write_atomic`]).
pub fn write_csv<H: AsRef<str>>(
    path: &Path,
    header: &[H],
    rows: impl IntoIterator<Item = Vec<String>>,
) -> Result<()> {
    let err = |e: csv::Error| Error::Input {
        file: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header.iter().map(|h| h.as_ref()))
        .map_err(err)?;
    for r in rows {
        w.write_record(&r).map_err(err)?;
    }
    let bytes = w.into_inner().map_err(|e| Error::Input {
        file: path.display().to_string(),
        message: e.to_string(),
    })?;
    write_atomic(path, &bytes)
}
