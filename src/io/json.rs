//! Reading a settings file: the text, then its JSON, with errors that name the file and the
//! field's path (`factors[1].name: unknown variant ...`).

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use std::path::Path;

/// Reads `path` (or the built-in default of that name, [`crate::io::builtin`]) as JSON into
/// `T`; a missing file or a field that does not parse is an error naming the file, the
/// field's path and (from serde) the line.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = crate::io::builtin::read_text(path)?;
    from_json(&text, &path.display().to_string())
}

/// Parses `text` (from `source`) into `T`; an error names the field's path.
pub fn from_json<T: DeserializeOwned>(text: &str, source: &str) -> Result<T> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| parse_error(source, e))
}

/// Converts an already parsed document (from `source`) into `T`; an error names the field's
/// path.
pub fn from_value<T: DeserializeOwned>(value: serde_json::Value, source: &str) -> Result<T> {
    serde_path_to_error::deserialize(value).map_err(|e| parse_error(source, e))
}

fn parse_error(source: &str, e: serde_path_to_error::Error<serde_json::Error>) -> Error {
    let path = e.path().to_string();
    Error::Parse {
        file: source.into(),
        message: if path == "." {
            e.inner().to_string()
        } else {
            format!("{path}: {}", e.inner())
        },
    }
}
