//! On-disk cache of angle-of-repose runs: one small JSON file per run, so an interrupted
//! calibration resumes and a repeated one is free.
//!
//! A run is identified by its full key (the layer's parameters, the steel, the scenario's key and
//! the seed) written as canonical JSON (object keys sorted); the file name is a 64-bit FNV-1a hash
//! of that text. The key is stored in the file and compared on read, so a hash collision or a
//! hand-edited file is never taken for another run's result.

use crate::error::{Error, Result};
use crate::experiment::{Executor, write_json_atomic};
use crate::soil::SoilModel;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Bumped when the meaning of a cached angle changes; older files are then misses.
const CACHE_VERSION: u32 = 1;

/// What identifies one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunKey {
    /// The tested layer's physical parameters and the steel, as canonical JSON values.
    pub parameters: serde_json::Value,
    /// The scenario's configuration ([`crate::calibration::pipeline::AngleOfRepose::key`]).
    pub scenario: String,
    /// Seed of the run.
    pub seed: u64,
}

impl RunKey {
    /// The key of a run of `layer` of `model` in `scenario` with `seed`. Descriptive fields
    /// (names, notes, provenance) are left out: they do not change the physics.
    pub fn new(model: &SoilModel, layer: usize, scenario: String, seed: u64) -> Result<Self> {
        let l = model.layers.get(layer).ok_or_else(|| Error::Input {
            file: "run cache".into(),
            message: format!(
                "layer index {layer} of a model with {} layers",
                model.layers.len()
            ),
        })?;
        let mut layer_value = to_value(l)?;
        if let Some(obj) = layer_value.as_object_mut() {
            for k in ["name", "provenance", "particles_in_bin"] {
                obj.remove(k);
            }
        }
        let mut steel = to_value(&model.steel)?;
        if let Some(obj) = steel.as_object_mut() {
            obj.remove("name");
        }
        Ok(RunKey {
            parameters: serde_json::json!({
                "layer": layer_value,
                "steel": steel,
                "radius_spread_percent": model.radius_spread_percent,
            }),
            scenario,
            seed,
        })
    }

    /// Canonical JSON text (serde_json's maps are sorted by key).
    pub fn canonical(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| Error::Parse {
            file: "run cache".into(),
            message: e.to_string(),
        })
    }
}

fn to_value<T: Serialize>(v: &T) -> Result<serde_json::Value> {
    serde_json::to_value(v).map_err(|e| Error::Parse {
        file: "run cache".into(),
        message: e.to_string(),
    })
}

/// A stable fingerprint of `text` ([`crate::dem::Fingerprint`], FNV-1a: the same across Rust
/// versions and platforms, which std's hasher is not promised to be).
fn fnv1a64(text: &str) -> u64 {
    let mut h = crate::dem::Fingerprint::default();
    h.bytes(text.as_bytes());
    h.value()
}

/// One cache file.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Entry {
    version: u32,
    /// The key's canonical text, compared on read as text: no float parsing in the way.
    key_text: String,
    /// The same key, readable.
    key: RunKey,
    angle_deg: f64,
    /// Why the run failed (then `angle_deg` is 0): a failure is as reproducible as a result.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// Result of looking a run up.
#[derive(Debug, Clone, PartialEq)]
pub enum Lookup {
    /// The run's angle, degrees.
    Hit(f64),
    /// The run failed, for this reason (a failure is as reproducible as a result).
    Failed(String),
    /// Not in the cache.
    Miss,
    /// A file exists but cannot be used (unreadable, other key, other version, bad angle): the
    /// message says why; the run must be repeated.
    Corrupt(String),
}

/// A directory of cached runs, or a disabled cache that never hits; with the executor that
/// fills it (`crate::experiment`: this machine by default, or Slurm).
#[derive(Debug, Clone)]
pub struct RunCache {
    dir: Option<PathBuf>,
    executor: Executor,
}

impl RunCache {
    /// A cache in `dir` (created on first write).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        RunCache {
            dir: Some(dir.into()),
            executor: Executor::Local,
        }
    }

    /// A cache that stores nothing.
    pub fn disabled() -> Self {
        RunCache {
            dir: None,
            executor: Executor::Local,
        }
    }

    /// The cache with its missing runs executed by `executor`; any but the local one needs a
    /// directory (the results come back through it).
    pub fn with_executor(self, executor: Executor) -> Result<Self> {
        if self.dir.is_none() && !executor.is_local() {
            return Err(Error::Input {
                file: "run cache".into(),
                message: "a cluster executor returns results through the run cache: drop \
                          --no-cache"
                    .into(),
            });
        }
        Ok(RunCache { executor, ..self })
    }

    /// Who executes the runs missing from the cache.
    pub fn executor(&self) -> &Executor {
        &self.executor
    }

    /// The folder, if enabled.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// The file that holds `key`.
    pub fn path(&self, key: &RunKey) -> Result<Option<PathBuf>> {
        let Some(dir) = &self.dir else {
            return Ok(None);
        };
        Ok(Some(
            dir.join(format!("{:016x}.json", fnv1a64(&key.canonical()?))),
        ))
    }

    /// Looks `key` up.
    pub fn get(&self, key: &RunKey) -> Result<Lookup> {
        let Some(path) = self.path(key)? else {
            return Ok(Lookup::Miss);
        };
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Lookup::Miss),
            Err(e) => {
                return Ok(Lookup::Corrupt(format!(
                    "{}: cannot be read ({e}); the run is repeated",
                    path.display()
                )));
            }
        };
        let corrupt = |why: String| {
            Lookup::Corrupt(format!("{}: {why}; the run is repeated", path.display()))
        };
        let entry: Entry = match serde_json::from_str(&text) {
            Ok(e) => e,
            Err(e) => return Ok(corrupt(format!("is not a valid cache entry ({e})"))),
        };
        if entry.version != CACHE_VERSION {
            return Ok(corrupt(format!(
                "is cache version {}, this program writes {CACHE_VERSION}",
                entry.version
            )));
        }
        if entry.key_text != key.canonical()? {
            return Ok(corrupt(
                "holds another run's parameters (hash collision or edited file)".into(),
            ));
        }
        if let Some(why) = entry.error {
            return Ok(Lookup::Failed(why));
        }
        if !(entry.angle_deg.is_finite() && entry.angle_deg > 0.0 && entry.angle_deg < 90.0) {
            return Ok(corrupt(format!(
                "holds angle {} outside (0°, 90°)",
                entry.angle_deg
            )));
        }
        Ok(Lookup::Hit(entry.angle_deg))
    }

    /// The run of `key`: a hit, or `evaluate`d (it must return a value in (0, 90), the range the
    /// cache holds) and stored. `warn` hears of a corrupt entry or a failed store, which do not
    /// stop the run. Ok((value, taken from the cache)).
    pub fn get_or_run(
        &self,
        key: &RunKey,
        evaluate: impl FnOnce() -> Result<f64>,
        warn: impl Fn(String),
    ) -> Result<(f64, bool)> {
        match self.get(key)? {
            Lookup::Hit(a) => return Ok((a, true)),
            Lookup::Failed(why) => {
                return Err(Error::Input {
                    file: "run cache".into(),
                    message: format!("{why} (failed before; kept in the cache)"),
                });
            }
            Lookup::Corrupt(why) => warn(format!("corrupt cache entry: {why}")),
            Lookup::Miss => {}
        }
        let value = match evaluate() {
            Ok(v) => v,
            // A simulation's failure (a mesa, a clog, a guard) is determined by its inputs and
            // seed; an I/O error is not, and is not remembered.
            Err(e) if !matches!(e, Error::Io { .. }) => {
                if let Err(w) = self.write(key, 0.0, Some(e.to_string())) {
                    warn(format!("failed run not cached: {w}"));
                }
                return Err(e);
            }
            Err(e) => return Err(e),
        };
        if !(value.is_finite() && value > 0.0 && value < 90.0) {
            return Err(Error::Input {
                file: "calibration scenario".into(),
                message: format!("returned {value}, outside (0, 90) (degrees or kPa)"),
            });
        }
        if let Err(e) = self.put(key, value) {
            warn(format!("run not cached: {e}"));
        }
        Ok((value, false))
    }

    /// Stores a run's angle (written to a temporary file, then renamed, so an interrupted write
    /// never leaves a half file under the entry's name).
    pub fn put(&self, key: &RunKey, angle_deg: f64) -> Result<()> {
        self.write(key, angle_deg, None)
    }

    fn write(&self, key: &RunKey, angle_deg: f64, error: Option<String>) -> Result<()> {
        let Some(path) = self.path(key)? else {
            return Ok(());
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let entry = Entry {
            version: CACHE_VERSION,
            key_text: key.canonical()?,
            key: key.clone(),
            angle_deg,
            error,
        };
        // Through a temporary file and a rename: many tasks may write one shared directory.
        write_json_atomic(&path, &entry)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table1() -> SoilModel {
        SoilModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/table1.json"))
            .unwrap()
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("subsoil-cache-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn floats_survive_json_bit_for_bit() {
        // Caches here (runs, tool passes, search points) are matched by the exact bits of the
        // parameters read back from JSON; serde_json's default float parser is off by an ulp for
        // about one value in eight, so the crate enables its `float_roundtrip` feature.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = 2.5 + (x >> 11) as f64 / (1u64 << 53) as f64 * 20.0;
            let text = serde_json::to_string(&v).unwrap();
            let back: f64 = serde_json::from_str(&text).unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v:e} came back as {back:e}");
            let value: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_eq!(value.as_f64().unwrap().to_bits(), v.to_bits());
        }
    }

    #[test]
    fn key_ignores_provenance_but_not_parameters_or_seed() {
        let m = table1();
        let k = RunKey::new(&m, 0, "s".into(), 3).unwrap();
        let mut m2 = m.clone();
        m2.layers[0].provenance = Some("edited".into());
        assert_eq!(k, RunKey::new(&m2, 0, "s".into(), 3).unwrap());
        m2.layers[0].soil_soil.rolling_friction += 1e-9;
        assert_ne!(k, RunKey::new(&m2, 0, "s".into(), 3).unwrap());
        assert_ne!(k, RunKey::new(&m, 0, "s".into(), 4).unwrap());
        assert_ne!(k, RunKey::new(&m, 0, "t".into(), 3).unwrap());
        assert!(RunKey::new(&m, 7, "s".into(), 3).is_err());
    }

    #[test]
    fn a_failed_run_is_remembered_and_an_io_error_is_not() {
        let dir = tmp("failed");
        let cache = RunCache::new(&dir);
        let key = RunKey::new(&table1(), 0, "s".into(), 5).unwrap();
        let fail = || -> Result<f64> {
            Err(Error::Input {
                file: "heap test".into(),
                message: "the heap is a mesa".into(),
            })
        };
        assert!(cache.get_or_run(&key, fail, |_| {}).is_err());
        assert!(matches!(cache.get(&key).unwrap(), Lookup::Failed(m) if m.contains("mesa")));
        // Not run again: the evaluation would panic.
        let e = cache
            .get_or_run(&key, || panic!("ran again"), |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("mesa") && e.contains("failed before"), "{e}");
        let other = RunKey::new(&table1(), 0, "s".into(), 6).unwrap();
        let io = || -> Result<f64> {
            Err(Error::io(
                Path::new("x"),
                std::io::Error::other("disk full"),
            ))
        };
        assert!(cache.get_or_run(&other, io, |_| {}).is_err());
        assert_eq!(cache.get(&other).unwrap(), Lookup::Miss);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn put_get_and_corrupt_entries() {
        let dir = tmp("rt");
        let cache = RunCache::new(&dir);
        let key = RunKey::new(&table1(), 1, "s".into(), 1).unwrap();
        assert_eq!(cache.get(&key).unwrap(), Lookup::Miss);
        cache.put(&key, 33.25).unwrap();
        assert_eq!(cache.get(&key).unwrap(), Lookup::Hit(33.25));
        let path = cache.path(&key).unwrap().unwrap();
        std::fs::write(&path, "{ not json").unwrap();
        assert!(matches!(cache.get(&key).unwrap(), Lookup::Corrupt(m) if m.contains("repeated")));
        // A valid file that holds another key is refused too.
        let other = RunKey::new(&table1(), 1, "s".into(), 2).unwrap();
        cache.put(&other, 20.0).unwrap();
        std::fs::copy(cache.path(&other).unwrap().unwrap(), &path).unwrap();
        assert!(matches!(cache.get(&key).unwrap(), Lookup::Corrupt(m) if m.contains("another")));
        assert_eq!(RunCache::disabled().get(&key).unwrap(), Lookup::Miss);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
