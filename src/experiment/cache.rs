//! The one result cache every method reads: a directory per kind of experiment, one small JSON
//! file per finished case, named by its content key.
//!
//! A case is identified by its key — every input that changes its result — written as
//! canonical JSON (serde_json sorts object keys and writes floats exactly); the file name is a
//! 64-bit FNV-1a fingerprint of that text. The text is stored in the file and compared on read,
//! so a fingerprint collision or a hand-edited file is never taken for another case's result.
//! Writes go through a temporary file and a rename ([`write_json_atomic`]), so many tasks on a
//! shared filesystem may fill one directory.
//!
//! A case that fails for a reason its inputs fix (a heap that stands as a mesa, a soil that
//! jams the tool) is as reproducible as a result: it is stored as a failure and not run again.
//! An I/O error is not the case's own and is not stored.

use super::write_json_atomic;
use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Bumped when the meaning of a stored result changes; older files are then misses.
const CACHE_VERSION: u32 = 1;

/// One kind of case: inputs (and a seed among them) → a result, identified by its content.
///
/// The methods (a calibration design, a comparison, a design search) ask for cases; whether a
/// case's result comes from the cache, from this machine or from a cluster task is not theirs
/// to decide ([`super::Executor`]).
pub trait Experiment {
    /// The cache's subfolder for this kind (`calibration`, `pass`).
    const KIND: &'static str;
    /// What identifies a case: every input that changes its result, nothing descriptive.
    type Key: Serialize;
    /// What a case measures.
    type Output: Serialize + DeserializeOwned;
    /// The case's key.
    fn key(&self) -> Result<Self::Key>;
    /// Runs the case; what it warns of goes to `warn` (a fresh run's only: the cache keeps the
    /// result, not the warnings).
    fn run(&self, warn: &dyn Fn(String)) -> Result<Self::Output>;
    /// Whether a stored result is one this kind can hold (`Err`: why not; the case is run
    /// again). By default every result that reads is.
    fn check(_output: &Self::Output) -> std::result::Result<(), String> {
        Ok(())
    }
}

/// A stored case.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Entry<K, V> {
    version: u32,
    /// The key's canonical text, compared on read as text: no float parsing in the way.
    key_text: String,
    /// The same key, readable.
    key: K,
    /// The result (absent for a failed case). Files of the calibration cache before it was this
    /// cache call it `angle_deg`.
    #[serde(alias = "angle_deg")]
    result: Option<V>,
    /// Why the case failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// Result of looking a case up.
#[derive(Debug, Clone, PartialEq)]
pub enum Lookup<V> {
    /// The case's result.
    Hit(V),
    /// The case failed, for this reason.
    Failed(String),
    /// Not in the cache.
    Miss,
    /// A file exists but cannot be used (unreadable, another key, another version, a result the
    /// kind cannot hold): the message says why; the case must be run again.
    Corrupt(String),
}

/// A directory of finished cases of one kind, or a disabled cache that never hits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResultCache {
    dir: Option<PathBuf>,
}

/// A stable fingerprint of `text` ([`crate::dem::Fingerprint`], FNV-1a: the same across Rust
/// versions and platforms, which std's hasher is not promised to be).
fn fnv1a64(text: &str) -> u64 {
    let mut h = crate::dem::Fingerprint::default();
    h.bytes(text.as_bytes());
    h.value()
}

fn parse_error(e: serde_json::Error) -> Error {
    Error::Parse {
        file: "result cache".into(),
        message: e.to_string(),
    }
}

/// The canonical text of a key (serde_json's maps are sorted by key).
pub fn canonical<K: Serialize>(key: &K) -> Result<String> {
    serde_json::to_string(key).map_err(parse_error)
}

impl ResultCache {
    /// The cache of `kind` under the cache root `root` (`<root>/<kind>/`, created on first write).
    pub fn of_kind(root: &Path, kind: &str) -> Self {
        ResultCache {
            dir: Some(root.join(kind)),
        }
    }

    /// A cache in exactly `dir`.
    pub fn in_dir(dir: impl Into<PathBuf>) -> Self {
        ResultCache {
            dir: Some(dir.into()),
        }
    }

    /// A cache that stores nothing.
    pub fn disabled() -> Self {
        ResultCache { dir: None }
    }

    /// The folder, if enabled.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// The file that holds the case of key text `key_text`.
    pub fn path_of(&self, key_text: &str) -> Option<PathBuf> {
        self.dir
            .as_ref()
            .map(|d| d.join(format!("{:016x}.json", fnv1a64(key_text))))
    }

    /// Looks a case of kind `E` up by its key.
    pub fn get<E: Experiment>(&self, key: &E::Key) -> Result<Lookup<E::Output>> {
        let key_text = canonical(key)?;
        let Some(path) = self.path_of(&key_text) else {
            return Ok(Lookup::Miss);
        };
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Lookup::Miss),
            Err(e) => {
                return Ok(Lookup::Corrupt(format!(
                    "{}: cannot be read ({e}); the case is run again",
                    path.display()
                )));
            }
        };
        let corrupt = |why: String| {
            Lookup::Corrupt(format!("{}: {why}; the case is run again", path.display()))
        };
        let entry: Entry<serde_json::Value, E::Output> = match serde_json::from_str(&text) {
            Ok(e) => e,
            Err(e) => return Ok(corrupt(format!("is not a valid cache entry ({e})"))),
        };
        if entry.version != CACHE_VERSION {
            return Ok(corrupt(format!(
                "is cache version {}, this program writes {CACHE_VERSION}",
                entry.version
            )));
        }
        if entry.key_text != key_text {
            return Ok(corrupt(
                "holds another case's inputs (fingerprint collision or edited file)".into(),
            ));
        }
        match (entry.error, entry.result) {
            (Some(why), _) => Ok(Lookup::Failed(why)),
            (None, Some(v)) => Ok(match E::check(&v) {
                Ok(()) => Lookup::Hit(v),
                Err(why) => corrupt(why),
            }),
            (None, None) => Ok(corrupt("holds neither a result nor a failure".into())),
        }
    }

    /// Stores a case's result (`Ok`) or the reason it failed (`Err`).
    pub fn put<E: Experiment>(
        &self,
        key: &E::Key,
        outcome: std::result::Result<&E::Output, String>,
    ) -> Result<()> {
        let key_text = canonical(key)?;
        let Some(path) = self.path_of(&key_text) else {
            return Ok(());
        };
        let (result, error) = match outcome {
            Ok(v) => (Some(v), None),
            Err(why) => (None, Some(why)),
        };
        write_json_atomic(
            &path,
            &Entry {
                version: CACHE_VERSION,
                key_text,
                key,
                result,
                error,
            },
        )
    }

    /// Whether the case of `key` is finished (a result or a failure is stored).
    pub fn is_finished<E: Experiment>(&self, key: &E::Key) -> bool {
        matches!(self.get::<E>(key), Ok(Lookup::Hit(_) | Lookup::Failed(_)))
    }

    /// The result of `case`: from the cache, or run and stored. A failure the case's inputs
    /// fix is stored and returned as the error it was, now and on every later call; `warn`
    /// hears of a corrupt entry or a failed store, which do not stop the run.
    /// Ok((result, taken from the cache)).
    pub fn get_or_run<E: Experiment>(
        &self,
        case: &E,
        warn: &dyn Fn(String),
    ) -> Result<(E::Output, bool)> {
        let key = case.key()?;
        match self.get::<E>(&key)? {
            Lookup::Hit(v) => return Ok((v, true)),
            Lookup::Failed(why) => {
                return Err(Error::Input {
                    file: format!("{} case", E::KIND),
                    message: format!("{why} (failed before; kept in the cache)"),
                });
            }
            Lookup::Corrupt(why) => warn(format!("corrupt cache entry: {why}")),
            Lookup::Miss => {}
        }
        let value = match case.run(warn) {
            Ok(v) => v,
            // A simulation's failure (a mesa, a clog, a guard) is determined by its inputs and
            // seed; an I/O error is not, and is not remembered.
            Err(e) if !matches!(e, Error::Io { .. }) => {
                if let Err(w) = self.put::<E>(&key, Err(e.to_string())) {
                    warn(format!("failed case not cached: {w}"));
                }
                return Err(e);
            }
            Err(e) => return Err(e),
        };
        if let Err(why) = E::check(&value) {
            return Err(Error::Input {
                file: format!("{} case", E::KIND),
                message: why,
            });
        }
        if let Err(e) = self.put::<E>(&key, Ok(&value)) {
            warn(format!("case not cached: {e}"));
        }
        Ok((value, false))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// x → x², failing for negative x, counting its runs.
    struct Square<'a> {
        x: f64,
        runs: &'a Cell<usize>,
    }

    impl Experiment for Square<'_> {
        const KIND: &'static str = "square";
        type Key = serde_json::Value;
        type Output = f64;
        fn key(&self) -> Result<Self::Key> {
            Ok(serde_json::json!({ "x": self.x, "b": "second", "a": "first" }))
        }
        fn run(&self, _warn: &dyn Fn(String)) -> Result<f64> {
            self.runs.set(self.runs.get() + 1);
            if self.x < 0.0 {
                return Err(Error::Input {
                    file: "square".into(),
                    message: "negative".into(),
                });
            }
            Ok(self.x * self.x)
        }
        fn check(v: &f64) -> std::result::Result<(), String> {
            (*v < 1e6)
                .then_some(())
                .ok_or_else(|| format!("{v} too large"))
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("subsoil-rcache-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_case_runs_once_and_its_failure_is_remembered() {
        let root = tmp("once");
        let cache = ResultCache::of_kind(&root, Square::KIND);
        let runs = Cell::new(0);
        let case = Square {
            x: 1.5,
            runs: &runs,
        };
        assert_eq!(cache.get_or_run(&case, &|_| {}).unwrap(), (2.25, false));
        assert_eq!(cache.get_or_run(&case, &|_| {}).unwrap(), (2.25, true));
        assert_eq!(runs.get(), 1);
        assert!(cache.is_finished::<Square>(&case.key().unwrap()));
        let bad = Square {
            x: -1.0,
            runs: &runs,
        };
        assert!(cache.get_or_run(&bad, &|_| {}).is_err());
        let again = cache.get_or_run(&bad, &|_| {}).unwrap_err().to_string();
        assert!(
            again.contains("negative") && again.contains("failed before"),
            "{again}"
        );
        assert_eq!(runs.get(), 2, "the failure is not run again");
        // One file per case, under the kind's folder, none left half-written.
        let names: Vec<_> = std::fs::read_dir(root.join("square")).unwrap().collect();
        assert_eq!(names.len(), 2);
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn corrupt_other_and_out_of_range_entries_are_run_again() {
        let root = tmp("corrupt");
        let cache = ResultCache::of_kind(&root, Square::KIND);
        let runs = Cell::new(0);
        let case = Square {
            x: 3.0,
            runs: &runs,
        };
        let key = case.key().unwrap();
        let path = cache.path_of(&canonical(&key).unwrap()).unwrap();
        cache.put::<Square>(&key, Ok(&9.0)).unwrap();
        assert_eq!(cache.get::<Square>(&key).unwrap(), Lookup::Hit(9.0));
        std::fs::write(&path, "{ not json").unwrap();
        assert!(
            matches!(cache.get::<Square>(&key).unwrap(), Lookup::Corrupt(m) if m.contains("run again"))
        );
        // Another case's file under this name.
        let other = Square {
            x: 4.0,
            runs: &runs,
        };
        cache
            .put::<Square>(&other.key().unwrap(), Ok(&16.0))
            .unwrap();
        let other_path = cache
            .path_of(&canonical(&other.key().unwrap()).unwrap())
            .unwrap();
        std::fs::copy(&other_path, &path).unwrap();
        assert!(
            matches!(cache.get::<Square>(&key).unwrap(), Lookup::Corrupt(m) if m.contains("another"))
        );
        // A result the kind cannot hold.
        cache.put::<Square>(&key, Ok(&1e9)).unwrap();
        assert!(
            matches!(cache.get::<Square>(&key).unwrap(), Lookup::Corrupt(m) if m.contains("too large"))
        );
        let warned = Cell::new(false);
        assert_eq!(
            cache.get_or_run(&case, &|_| warned.set(true)).unwrap(),
            (9.0, false)
        );
        assert!(warned.get());
        assert_eq!(
            ResultCache::disabled().get::<Square>(&key).unwrap(),
            Lookup::Miss
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn keys_are_canonical_whatever_the_order_of_their_fields() {
        let a: serde_json::Value = serde_json::from_str(r#"{"b": 1, "a": [1.5, 2]}"#).unwrap();
        let b: serde_json::Value = serde_json::from_str(r#"{"a": [1.5, 2], "b": 1}"#).unwrap();
        assert_eq!(canonical(&a).unwrap(), canonical(&b).unwrap());
        assert_eq!(canonical(&a).unwrap(), r#"{"a":[1.5,2],"b":1}"#);
    }
}
