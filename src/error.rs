//! Library errors: each says what was wrong, where, and what to do about it.

use std::path::Path;

/// Result alias for the library.
pub type Result<T> = std::result::Result<T, Error>;

/// Everything the library can refuse or fail at.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    // The OS error is part of the message and deliberately not the `source()`: the CLI
    // prints the chain of sources, which repeated it ("…: No such file …: No such file …").
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        error: std::io::Error,
    },
    /// A data file could not be parsed.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// What the parser said.
        message: String,
    },
    /// A value in a data file (or on the command line) is out of its valid range.
    #[error("{file}: field `{field}` {message}")]
    InvalidField {
        /// Where the value came from (a file path or "command line").
        file: String,
        /// The field, with its path (e.g. `layers.plough_layer.poisson_ratio`).
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// Input that is wrong as a whole (not one field).
    #[error("{file}: {message}")]
    Input {
        /// Where the input came from.
        file: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// The simulation became unphysical; the message names the cause and where.
    #[error("simulation stopped at step {step} (t = {time_s:.6} s): {message}")]
    Simulation {
        /// Step number at which the guard tripped.
        step: u64,
        /// Simulated time, s.
        time_s: f64,
        /// What happened, where, and the likely cause.
        message: String,
    },
    /// Work sent to a cluster did not come back: a scheduler command failed, or a case kept
    /// failing (the message names it and its log).
    #[error("{message}")]
    Cluster {
        /// What failed, where its log is, and what to do.
        message: String,
    },
    /// A checkpoint or cache file is corrupt or from another version.
    #[error("{file}: {message}")]
    Corrupt {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
}

impl Error {
    /// The input the error is about (a file path, `command line`, `settings`), where it is
    /// about one: what a caller matches on instead of the message text.
    pub fn input(&self) -> Option<&str> {
        match self {
            Error::Io { path, .. } => Some(path),
            Error::Parse { file, .. }
            | Error::InvalidField { file, .. }
            | Error::Input { file, .. }
            | Error::Corrupt { file, .. } => Some(file),
            Error::Simulation { .. } | Error::Cluster { .. } => None,
        }
    }

    /// The field at fault, with its path in the input (`variables[0].bounds`), where one
    /// field is.
    pub fn field_path(&self) -> Option<&str> {
        match self {
            Error::InvalidField { field, .. } => Some(field),
            _ => None,
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.display().to_string(),
            error: source,
        }
    }

    /// A field-range error.
    pub fn field(
        file: impl Into<String>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::InvalidField {
            file: file.into(),
            field: field.into(),
            message: message.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_file_is_named_once_with_its_os_error() {
        let path = Path::new("no/such/material.json");
        let e = Error::io(path, std::fs::File::open(path).unwrap_err());
        // What the CLI prints: the message and its chain of sources, joined by ": ".
        let shown = format!("{:#}", anyhow::Error::from(e));
        assert!(shown.starts_with("no/such/material.json: "), "{shown}");
        assert_eq!(shown.matches("os error").count(), 1, "{shown}");
    }
}
