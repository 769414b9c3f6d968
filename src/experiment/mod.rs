//! Where a method's runs are executed (`docs/cluster.md`).
//!
//! A method (a calibration design, the Table 1 round trip) knows which runs it needs; each run
//! is identified by its content key and its result lands in a shared cache directory. The
//! [`Executor`] decides how the runs that are not in the cache yet get there:
//!
//! - [`Executor::Local`] (the default): the method evaluates them itself, in parallel on this
//!   machine — today's behaviour, bit for bit.
//! - [`Executor::Slurm`]: each missing run is written as a *case file* that `subsoil run-case
//!   FILE` runs alone, and the batch goes to Slurm as one job array ([`slurm`]); the method
//!   waits, then reads every result from the cache as it would a cached run. The method never
//!   runs a case itself, so the results are the local executor's bits.
//!
//! This module knows nothing of what a case computes: the method writes the files and says
//! when a case is finished (its result is in the cache).

pub mod cache;
pub mod slurm;

pub use cache::{Experiment, Lookup, ResultCache};
pub use slurm::{SlurmConfig, SlurmExecutor};

use crate::error::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// How the runs missing from a method's cache are executed.
#[derive(Debug, Clone, Default)]
pub enum Executor {
    /// By the method itself, on this machine (rayon).
    #[default]
    Local,
    /// As Slurm job arrays, one `subsoil run-case` task per run.
    Slurm(SlurmExecutor),
}

impl Executor {
    /// True for [`Executor::Local`].
    pub fn is_local(&self) -> bool {
        matches!(self, Executor::Local)
    }
}

/// One run handed to an executor: an identifier (the cache entry's name) and its case file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PendingCase {
    /// Unique within the batch (the run's cache file stem).
    pub id: String,
    /// The case file, readable by the tasks (on the shared filesystem).
    pub path: PathBuf,
}

/// `p` made absolute (a case file is read by a task that may start elsewhere); as given when
/// that fails.
pub fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Writes `value` as pretty JSON to `path` through a temporary file and a rename, so a reader
/// on a shared filesystem sees the old file or the whole new one, never a part.
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })?;
    // Host and process in the name: many writers may share the directory.
    let host = std::env::var("HOSTNAME").unwrap_or_default();
    let tmp = path.with_extension(format!("tmp.{host}.{}", std::process::id()));
    std::fs::write(&tmp, text + "\n").map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_atomic_write_leaves_the_whole_file_and_no_temporary() {
        let dir = std::env::temp_dir().join(format!("subsoil-atomic-{}", std::process::id()));
        let path = dir.join("a/b.json");
        write_json_atomic(&path, &serde_json::json!({"x": 1.5})).unwrap();
        write_json_atomic(&path, &serde_json::json!({"x": 2.5})).unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(v["x"], 2.5);
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("b.json")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
