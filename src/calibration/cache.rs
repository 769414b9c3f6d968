//! The calibration's runs in the one result cache (`crate::experiment::cache`, kind
//! `calibration`): one small JSON file per run, so an interrupted
//! calibration resumes and a repeated one is free.
//!
//! A run is identified by its full key (the layer's parameters, the steel, the scenario's key and
//! the seed) written as canonical JSON (object keys sorted); the file name is a 64-bit FNV-1a hash
//! of that text. The key is stored in the file and compared on read, so a hash collision or a
//! hand-edited file is never taken for another run's result.

use crate::error::{Error, Result};
use crate::experiment::{Executor, Experiment, ResultCache};
use crate::soil::SoilModel;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// Result of looking a run up: its value, its failure, nothing, or an unusable file.
pub type Lookup = crate::experiment::Lookup<f64>;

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

/// A calibration run as a case of the one result cache: `RunKey` → the run's value (an angle,
/// degrees, or a strength, kPa), which must lie in (0, 90).
struct CalibrationRun<'f> {
    key: &'f RunKey,
    evaluate: RefCell<Option<Evaluate<'f>>>,
}

/// What computes a run's value, taken once.
type Evaluate<'f> = Box<dyn FnOnce() -> Result<f64> + 'f>;

impl Experiment for CalibrationRun<'_> {
    const KIND: &'static str = "calibration";
    type Key = RunKey;
    type Output = f64;

    fn key(&self) -> Result<RunKey> {
        Ok(self.key.clone())
    }

    fn run(&self, _warn: &dyn Fn(String)) -> Result<f64> {
        let evaluate = self
            .evaluate
            .borrow_mut()
            .take()
            .ok_or_else(|| Error::Input {
                file: "run cache".into(),
                message: "a calibration run was asked for twice".into(),
            })?;
        evaluate()
    }

    fn check(value: &f64) -> std::result::Result<(), String> {
        (value.is_finite() && *value > 0.0 && *value < 90.0)
            .then_some(())
            .ok_or_else(|| format!("holds {value}, outside (0, 90) (degrees or kPa)"))
    }
}

/// A directory of cached runs, or a disabled cache that never hits; with the executor that
/// fills it (`crate::experiment`: this machine by default, or Slurm). The runs are cases of the
/// one result cache ([`ResultCache`], kind `calibration`).
#[derive(Debug, Clone)]
pub struct RunCache {
    cache: ResultCache,
    executor: Executor,
}

impl RunCache {
    /// A cache in `dir` (created on first write).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        RunCache {
            cache: ResultCache::in_dir(dir),
            executor: Executor::Local,
        }
    }

    /// A cache that stores nothing.
    pub fn disabled() -> Self {
        RunCache {
            cache: ResultCache::disabled(),
            executor: Executor::Local,
        }
    }

    /// The cache with its missing runs executed by `executor`; any but the local one needs a
    /// directory (the results come back through it).
    pub fn with_executor(self, executor: Executor) -> Result<Self> {
        if self.cache.dir().is_none() && !executor.is_local() {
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
        self.cache.dir()
    }

    /// The file that holds `key`.
    pub fn path(&self, key: &RunKey) -> Result<Option<PathBuf>> {
        Ok(self.cache.path_of(&key.canonical()?))
    }

    /// Looks `key` up.
    pub fn get(&self, key: &RunKey) -> Result<Lookup> {
        self.cache.get::<CalibrationRun>(key)
    }

    /// The run of `key`: a hit, or `evaluate`d (it must return a value in (0, 90), the range the
    /// cache holds) and stored. `warn` hears of a corrupt entry or a failed store, which do not
    /// stop the run. Ok((value, taken from the cache)).
    pub fn get_or_run<'f>(
        &self,
        key: &'f RunKey,
        evaluate: impl FnOnce() -> Result<f64> + 'f,
        warn: impl Fn(String),
    ) -> Result<(f64, bool)> {
        let run = CalibrationRun {
            key,
            evaluate: RefCell::new(Some(Box::new(evaluate))),
        };
        self.cache.get_or_run(&run, &warn)
    }

    /// Stores a run's value (written to a temporary file, then renamed, so an interrupted write
    /// never leaves a half file under the entry's name).
    pub fn put(&self, key: &RunKey, angle_deg: f64) -> Result<()> {
        self.cache.put::<CalibrationRun>(key, Ok(&angle_deg))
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
    fn entries_written_before_the_shared_cache_still_hit() {
        // The calibration cache's own format (a value called `angle_deg`, a failure with 0).
        let dir = tmp("old");
        let cache = RunCache::new(&dir);
        let key = RunKey::new(&table1(), 2, "s".into(), 9).unwrap();
        let failed = RunKey::new(&table1(), 2, "s".into(), 10).unwrap();
        for (k, angle, error) in [(&key, 41.5, None), (&failed, 0.0, Some("a mesa"))] {
            let old = serde_json::json!({
                "version": 1, "key_text": k.canonical().unwrap(), "key": k,
                "angle_deg": angle, "error": error,
            });
            let path = cache.path(k).unwrap().unwrap();
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, serde_json::to_string(&old).unwrap()).unwrap();
        }
        assert_eq!(cache.get(&key).unwrap(), Lookup::Hit(41.5));
        assert_eq!(cache.get(&failed).unwrap(), Lookup::Failed("a mesa".into()));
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
        assert!(matches!(cache.get(&key).unwrap(), Lookup::Corrupt(m) if m.contains("run again")));
        // A valid file that holds another key is refused too.
        let other = RunKey::new(&table1(), 1, "s".into(), 2).unwrap();
        cache.put(&other, 20.0).unwrap();
        std::fs::copy(cache.path(&other).unwrap().unwrap(), &path).unwrap();
        assert!(matches!(cache.get(&key).unwrap(), Lookup::Corrupt(m) if m.contains("another")));
        assert_eq!(RunCache::disabled().get(&key).unwrap(), Lookup::Miss);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
