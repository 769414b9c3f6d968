//! A calibration run as a case file (`docs/cluster.md`): everything `subsoil run-case FILE`
//! needs to run it alone — the model at the design point, the layer, the seed, the virtual
//! test's settings — and the shared run cache its result goes to. [`fill`] is how a method
//! hands its missing runs to a non-local executor; the method then reads them from the cache
//! as cached runs, so the results are the local executor's bits.

use crate::calibration::cache::{Lookup, RunCache, RunKey};
use crate::calibration::pipeline::AngleOfRepose;
use crate::calibration::responses::{FunnelAngle, ShearQuantity, ShearResponse};
use crate::error::{Error, Result};
use crate::experiment::Executor;
use crate::scenario::repose::{HeapTestSpec, Outcome};
use crate::scenario::shear_box::ShearBoxSpec;
use crate::soil::SoilModel;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The `format` of a calibration run's case file.
pub const CASE_FORMAT: &str = "subsoil-calibration-run/1";

/// A virtual test as a case file holds it: the settings that make its
/// [`AngleOfRepose`] scenario.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ScenarioCase {
    /// A heap test ([`FunnelAngle`]).
    Heap {
        /// The test's settings.
        spec: HeapTestSpec,
        /// See [`FunnelAngle::require_settled`].
        require_settled: bool,
        /// See [`FunnelAngle::accept`].
        accept: Vec<Outcome>,
    },
    /// The direct-shear box ([`ShearResponse`]).
    Shear {
        /// The box's settings.
        spec: ShearBoxSpec,
        /// c or φ.
        quantity: ShearQuantity,
    },
}

impl ScenarioCase {
    /// The scenario these settings make.
    pub fn scenario(&self) -> Box<dyn AngleOfRepose + Sync> {
        match self {
            ScenarioCase::Heap {
                spec,
                require_settled,
                accept,
            } => Box::new(FunnelAngle {
                spec: spec.clone(),
                require_settled: *require_settled,
                accept: accept.clone(),
            }),
            ScenarioCase::Shear { spec, quantity } => Box::new(ShearResponse {
                spec: spec.clone(),
                quantity: *quantity,
            }),
        }
    }
}

/// One calibration run, as written for `subsoil run-case`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunCase {
    /// [`CASE_FORMAT`].
    pub format: String,
    /// The model at the run's design point.
    pub model: SoilModel,
    /// The tested layer.
    pub layer: usize,
    /// The run's seed.
    pub seed: u64,
    /// The virtual test.
    pub scenario: ScenarioCase,
    /// The shared run cache the result goes to.
    pub cache_dir: PathBuf,
    /// The run's cache key as the driver wrote it: a task that would compute another refuses.
    pub key_text: String,
}

/// What `run-case` did.
#[derive(Debug, Clone, PartialEq)]
pub enum CaseOutcome {
    /// The run's value, and whether it was in the cache already.
    Value(f64, bool),
    /// The run failed the way its inputs determine (a mesa, a clog); the failure is cached.
    Failed(String),
}

/// Runs the case in `path` into its cache. A failure the inputs determine is an outcome (it is
/// cached, like a value); any other error (unreadable file, I/O) is an error, and the
/// executor tries the case again.
pub fn run_case_file(path: &Path, warn: &dyn Fn(String)) -> Result<CaseOutcome> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let case: RunCase = serde_json::from_str(&text).map_err(|e| Error::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })?;
    if case.format != CASE_FORMAT {
        return Err(Error::Input {
            file: path.display().to_string(),
            message: format!(
                "case format `{}`; this build runs `{CASE_FORMAT}` (submit with the same build)",
                case.format
            ),
        });
    }
    let scenario = case.scenario.scenario();
    let key = RunKey::new(&case.model, case.layer, scenario.key(), case.seed)?;
    if key.canonical()? != case.key_text {
        return Err(Error::Input {
            file: path.display().to_string(),
            message: "the case's inputs give another cache key than the driver's: written by \
                      another build? Submit with the same build"
                .into(),
        });
    }
    let cache = RunCache::new(&case.cache_dir);
    let run = cache.get_or_run(
        &key,
        || scenario.angle_deg(&case.model, case.layer, case.seed, warn),
        warn,
    );
    match run {
        Ok((v, hit)) => Ok(CaseOutcome::Value(v, hit)),
        Err(e) => match cache.get(&key)? {
            Lookup::Failed(why) => Ok(CaseOutcome::Failed(why)),
            _ => Err(e),
        },
    }
}

/// Gets the runs `(model, layer, seed)` of `scenario` into `cache` through its executor: the
/// ones missing from the cache are written as case files and executed there (for the local
/// executor, nothing happens: the method evaluates each run as it reads it). `note` hears of
/// submissions.
pub fn fill(
    cache: &RunCache,
    scenario: &dyn AngleOfRepose,
    runs: &[(SoilModel, usize, u64)],
    note: &dyn Fn(String),
) -> Result<()> {
    let Executor::Slurm(slurm) = cache.executor() else {
        return Ok(());
    };
    let dir = cache.dir().ok_or_else(|| Error::Input {
        file: "run cache".into(),
        message: "the Slurm executor returns results through the run cache: drop --no-cache".into(),
    })?;
    let mut cases = Vec::new();
    let mut keys = BTreeMap::new();
    for (model, layer, seed) in runs {
        let key = RunKey::new(model, *layer, scenario.key(), *seed)?;
        if matches!(cache.get(&key)?, Lookup::Hit(_) | Lookup::Failed(_)) {
            continue;
        }
        let Some(file) = cache.path(&key)? else {
            continue;
        };
        let id = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let scenario_case = scenario.case().ok_or_else(|| Error::Input {
            file: "executor".into(),
            message: "this virtual test cannot be written as a case file, so it cannot run on \
                      Slurm: use --executor local"
                .into(),
        })?;
        let case = RunCase {
            format: CASE_FORMAT.into(),
            model: model.clone(),
            layer: *layer,
            seed: *seed,
            scenario: scenario_case,
            cache_dir: crate::experiment::absolute(dir),
            key_text: key.canonical()?,
        };
        keys.insert(id.clone(), key);
        cases.push((id, case));
    }
    let finished = |id: &str| {
        keys.get(id)
            .is_some_and(|k| matches!(cache.get(k), Ok(Lookup::Hit(_)) | Ok(Lookup::Failed(_))))
    };
    slurm.fill(&slurm.work_dir(dir), cases, &finished, note)
}
