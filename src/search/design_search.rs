//! Design search (`docs/physics.md#design-search`): the groove angle step, groove spacing and
//! edge-curve scaling of a base design tuned for the lowest simulated draft, with the
//! [`surrogate`](super::surrogate) optimiser around soil-bin tool passes.
//!
//! - One search file (`designs/search.json`) says what to vary, within which bounds, at which
//!   speeds, on which bed, with which budget; millimetres and km/h in the field names.
//! - Every candidate is pulled through ONE shared, settled bed (common random numbers: designs
//!   differ by their geometry, not by the particles they meet).
//! - Candidates of a batch run one after another: the DEM step is already rayon-parallel over
//!   pairs and particles, so running passes side by side would only split the same cores and
//!   multiply the memory by the batch size.
//! - Each finished evaluation is one JSON file under `<out>/evaluations/`, named after the bit
//!   pattern of its parameters and checked against a fingerprint of the evaluated geometry and
//!   bed; an interrupted search is resumed by feeding those files back to the optimiser as its
//!   history (and a pass cut off midway resumes from its own checkpoint).
//! - The noise of the objective is estimated from repeats of the box centre with the tool
//!   shifted sideways by fractions of a particle diameter (on a fixed bed a DEM pass is
//!   deterministic, so an identical repeat would tell nothing; a sub-particle shift meets the
//!   packing differently, as a design change does). The best design's advantage over the base
//!   design is compared with that noise.
//! - Baselines (CSS, CBSH, CBSA) run at the same speeds on the same bed; a baseline that is a
//!   member of the searched family shares the cache entry of that point.

mod case;
mod evaluate;
mod outputs;

use super::surrogate::{BatchMethod, InitialDesign, Role, StopReason, SurrogateConfig, minimise};
use crate::design::{Design, DesignVariable, load_design};
use crate::error::{Error, Result};
use crate::experiment::Executor;
use crate::observe::{Event, Observer};
use crate::scenario::soil_bin::bed::prepared_bed;
use crate::scenario::soil_bin::spec::BinSpec;
use crate::scenario::soil_bin::tool_pass::PassEvent;
pub use case::{SEARCH_CASE_FORMAT, run_search_case};
use evaluate::{Case, EvaluationRecord, Evaluator, Remote, SearchObjective};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One design variable of the search and its bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchVariable {
    /// A design variable (`angle_step_deg`, `spacing_mm`, `edge_scale`); its unit is in the name.
    /// Read as text and checked by [`DesignSearch::load`], whose message names the entry.
    pub name: String,
    /// `[lower, upper]`, in the variable's unit.
    pub bounds: [f64; 2],
    /// Candidates are snapped to this grid before they are evaluated (0 or absent: no snapping).
    #[serde(default)]
    pub resolution: Option<f64>,
}

/// The initial space-filling design, as written in the search file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum InitialDesignSpec {
    /// Seeded Latin hypercube.
    LatinHypercube {
        /// Number of runs (at least the quadratic's terms: 3, 6 or 10 for 1, 2 or 3 variables).
        runs: usize,
    },
    /// Box–Behnken design (3 variables): 12 edge midpoints plus the centre.
    BoxBehnken {
        /// Centre points (replicates share one evaluation).
        center_points: usize,
    },
}

/// Optional penalties added to the draft: objective = draft + `d_weight_n`·d + `q_weight_n`·q.
/// A negative weight rewards a larger value (e.g. more disturbance).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Penalties {
    /// Newtons per unit of the disturbance coefficient d = Ad/At.
    #[serde(default)]
    pub d_weight_n: f64,
    /// Newtons per unit of the bulkiness q = Ae/At.
    #[serde(default)]
    pub q_weight_n: f64,
}

fn default_min_radius() -> f64 {
    0.1
}

fn default_stall_iterations() -> usize {
    5
}

/// A search file (`designs/search.json`). Relative paths are relative to the file's folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchFile {
    /// Name of the search (the output folder `results/optimise/<name>/`).
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// The design whose variables are searched.
    pub base_design: PathBuf,
    /// Variables and their bounds.
    pub variables: Vec<SearchVariable>,
    /// Travel speeds, km/h: the objective is the mean steady draft over them.
    pub speeds_kmh: Vec<f64>,
    /// Soil-bin preset.
    pub preset: String,
    /// Bin definition file.
    pub bin: PathBuf,
    /// Soil model instead of the preset's (e.g. a calibrated material file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soil: Option<PathBuf>,
    /// Seed of the shared bed.
    pub bed_seed: u64,
    /// Evaluations the optimiser may make (initial design included; noise repeats, baselines
    /// and a final check of the answer come on top).
    pub budget: usize,
    /// Initial design.
    pub initial_design: InitialDesignSpec,
    /// Candidates per iteration after the initial design.
    pub batch_size: usize,
    /// How a batch's candidates after the surrogate optimum are chosen: `exploration` (seeded
    /// points around it, the default) or `constant_liar` (further minimisers of the surrogate,
    /// each refitted with the batch's earlier points as the worst value seen).
    #[serde(default)]
    pub batch_method: BatchMethod,
    /// Seed of the initial design and of the exploration points.
    pub seed: u64,
    /// Penalties on d and q (default none).
    #[serde(default)]
    pub penalties: Penalties,
    /// Extra runs of the box centre, shifted sideways, for the noise estimate (0: no estimate).
    pub centre_repeats: usize,
    /// Reference designs by name (e.g. CSS, CBSH, CBSA), run at the same speeds on the same bed.
    #[serde(default)]
    pub baselines: BTreeMap<String, PathBuf>,
    /// Smallest trust radius of the optimiser, coded units (the box is −1 … +1).
    #[serde(default = "default_min_radius")]
    pub min_radius: f64,
    /// The optimiser stops after this many stalled iterations in a row.
    #[serde(default = "default_stall_iterations")]
    pub stall_iterations: usize,
}

/// A loaded and validated search: the file (paths resolved) and the designs it names.
#[derive(Debug, Clone)]
pub struct DesignSearch {
    /// The file's contents, paths resolved against its folder.
    pub file: SearchFile,
    /// Where it came from (for messages).
    pub source: String,
    /// The base design.
    pub base: Design,
    /// Baselines by name.
    pub baselines: Vec<(String, Design)>,
    /// The searched variables, in the file's order.
    pub variables: Vec<DesignVariable>,
}

/// One evaluated design as reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluatedDesign {
    /// What it is (a baseline's name, `base`, `best`, or the search's role).
    pub label: String,
    /// Values of the design variables it has.
    pub variables: BTreeMap<String, f64>,
    /// Mean steady draft over the speeds, N.
    pub draft_n: f64,
    /// Mean over the speeds of the draft's standard deviation in the steady window, N.
    pub draft_sd_n: f64,
    /// Mean disturbance coefficient d.
    pub d: f64,
    /// Mean bulkiness q.
    pub q: f64,
    /// The objective, N.
    pub objective_n: f64,
    /// Wall time of its passes, s (as run, even when read back from the cache).
    pub wall_s: f64,
}

/// One row of the search history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryRow {
    /// Position in the history.
    pub index: usize,
    /// Optimiser iteration (0 = initial design).
    pub iteration: usize,
    /// Why it was evaluated.
    pub role: Role,
    /// The evaluation.
    pub design: EvaluatedDesign,
}

/// What a design search found.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SearchOutcome {
    /// Search name.
    pub name: String,
    /// Preset and bed seed.
    pub preset: String,
    /// Bed seed.
    pub bed_seed: u64,
    /// Speeds, km/h.
    pub speeds_kmh: Vec<f64>,
    /// Variable names, in the search's order.
    pub variables: Vec<String>,
    /// The answer: the optimiser's final, evaluation-confirmed surrogate optimum.
    pub best: EvaluatedDesign,
    /// The surrogate's prediction of the objective at `best`, N.
    pub predicted_objective_n: f64,
    /// The lowest single observation (noisier than `best`).
    pub best_observed: EvaluatedDesign,
    /// The base design at the same speeds and bed.
    pub base: EvaluatedDesign,
    /// Baselines by name.
    pub baselines: BTreeMap<String, EvaluatedDesign>,
    /// Standard deviation of the objective over the centre's repeats, N (`None` without repeats).
    pub noise_sd_n: Option<f64>,
    /// The centre's objective values (unshifted first), N.
    pub noise_samples_n: Vec<f64>,
    /// Base objective minus best objective, N (positive: the best is better).
    pub advantage_over_base_n: f64,
    /// Whether the advantage exceeds twice the noise of a difference of two runs (2·√2·sd,
    /// about a 95 % one-sided test); `None` without a noise estimate.
    pub advantage_exceeds_noise: Option<bool>,
    /// Evaluations in the search history.
    pub evaluations: usize,
    /// Tool-pass evaluations actually run in this call (the rest came from the cache).
    pub new_evaluations: usize,
    /// Why the optimiser stopped.
    pub stop: StopReason,
    /// Optimiser iterations after the initial design.
    pub iterations: usize,
    /// Every search evaluation in order.
    pub history: Vec<HistoryRow>,
    /// The best design as a design file.
    pub best_design_path: PathBuf,
    /// Wall time of this call, s.
    pub wall_s: f64,
}

/// What the search reports while it runs, to an [`Observer`].
#[derive(Clone)]
pub enum SearchEvent<'a> {
    /// From preparing the shared bed (only when it is not cached).
    Bed(Event),
    /// An evaluation starts (`cached`: read back from the cache, no pass run).
    Start {
        /// What is evaluated.
        label: &'a str,
        /// True when it comes from the cache.
        cached: bool,
    },
    /// From a tool pass of an evaluation.
    Pass {
        /// What is evaluated.
        label: &'a str,
        /// Speed of this pass, km/h.
        speed_kmh: f64,
        /// The pass's own event.
        event: PassEvent<'a>,
    },
    /// An evaluation finished.
    Done {
        /// What was evaluated.
        label: &'a str,
        /// Its objective, N.
        objective_n: f64,
    },
}

/// The search's observer as the evaluator takes it.
type SearchObserver<'o> = dyn for<'e> Observer<SearchEvent<'e>> + 'o;

/// Where a search reads its bed from and writes its results.
#[derive(Debug, Clone)]
pub struct SearchPaths {
    /// Folder of cached beds (`results/beds`).
    pub beds: PathBuf,
    /// Output folder (`results/optimise/<name>`).
    pub out: PathBuf,
    /// The result cache of tool passes (`results/cache/pass`, shared with `compare` and
    /// `till`); `None`: none.
    pub passes: Option<PathBuf>,
}

impl SearchPaths {
    /// `results/beds`, `results/optimise/<name>` and `results/cache/pass` under `root`.
    pub fn under(root: &Path, name: &str) -> Self {
        SearchPaths {
            beds: root.join("results/beds"),
            out: root.join("results/optimise").join(name),
            passes: Some(root.join("results/cache/pass")),
        }
    }

    /// The result cache of tool passes these paths name.
    pub fn pass_cache(&self) -> crate::experiment::ResultCache {
        self.passes
            .as_ref()
            .map_or_else(crate::experiment::ResultCache::disabled, |d| {
                crate::experiment::ResultCache::in_dir(d)
            })
    }
}

impl DesignSearch {
    /// Reads, resolves and validates a search file (loading the base design and baselines).
    pub fn load(path: &Path) -> Result<Self> {
        let source = path.display().to_string();
        let text = crate::io::builtin::read_text(path)?;
        let mut file: SearchFile = serde_json::from_str(&text).map_err(|e| Error::Parse {
            file: source.clone(),
            message: e.to_string(),
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &Path| {
            if p.is_relative() {
                dir.join(p)
            } else {
                p.to_path_buf()
            }
        };
        file.base_design = resolve(&file.base_design);
        file.bin = resolve(&file.bin);
        for p in file.baselines.values_mut() {
            *p = resolve(p);
        }
        let base = load_design(&file.base_design)
            .map_err(|e| Error::field(&source, "base_design", format!("cannot be loaded: {e}")))?;
        let baselines = file
            .baselines
            .iter()
            .map(|(name, p)| {
                load_design(p).map(|d| (name.clone(), d)).map_err(|e| {
                    Error::field(
                        &source,
                        format!("baselines.{name}"),
                        format!("cannot be loaded: {e}"),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut search = DesignSearch {
            file,
            source,
            base,
            baselines,
            variables: Vec::new(),
        };
        search.variables = search.typed_variables()?;
        search.validate()?;
        Ok(search)
    }

    fn field(&self, field: impl Into<String>, message: impl Into<String>) -> Error {
        Error::field(&self.source, field, message)
    }

    /// The file's variable names as [`DesignVariable`]s (the message names a bad entry).
    fn typed_variables(&self) -> Result<Vec<DesignVariable>> {
        let f = &self.file;
        f.variables
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v.name.parse().map_err(|e: Error| {
                    self.field(
                        format!("variables[{i}].name"),
                        format!("\"{}\": {e}", v.name),
                    )
                })
            })
            .collect()
    }

    /// Checks every field; call again after changing one (e.g. the budget from the command line).
    pub fn validate(&self) -> Result<()> {
        let f = &self.file;
        if f.name.is_empty() || f.name.contains(['/', '\\']) || f.name.starts_with('.') {
            return Err(self.field(
                "name",
                format!("is {:?}; it names the output folder, so it must be a plain, non-empty file name", f.name),
            ));
        }
        if f.variables.is_empty() {
            return Err(self.field(
                "variables",
                format!(
                    "is empty; name one or more of {}",
                    DesignVariable::ALL.map(DesignVariable::name).join(", ")
                ),
            ));
        }
        let typed = self.typed_variables()?;
        for (i, v) in f.variables.iter().enumerate() {
            if f.variables[..i].iter().any(|w| w.name == v.name) {
                return Err(self.field(
                    format!("variables[{i}].name"),
                    format!("\"{}\" is listed twice", v.name),
                ));
            }
            let var = typed[i];
            if let Err(e) = self.base.variable(var) {
                return Err(self.field(
                    format!("variables[{i}].name"),
                    format!(
                        "\"{}\" is not a variable of the base design \"{}\": {e}",
                        v.name,
                        self.base.name()
                    ),
                ));
            }
            let [lo, hi] = v.bounds;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(self.field(
                    format!("variables[{i}].bounds"),
                    format!("is [{lo}, {hi}]; the lower bound must be finite and below the upper"),
                ));
            }
            if let Some(r) = v.resolution
                && !(r.is_finite() && r >= 0.0 && r < hi - lo)
            {
                return Err(self.field(
                    format!("variables[{i}].resolution"),
                    format!("is {r}; it must be ≥ 0 and below the width of the bounds"),
                ));
            }
        }
        // Every corner of the box and its centre must make a valid design, so no candidate
        // the optimiser proposes fails for a reason the file could have told.
        let k = f.variables.len();
        let mut probes: Vec<Vec<f64>> = (0..1usize << k)
            .map(|m| {
                f.variables
                    .iter()
                    .enumerate()
                    .map(|(j, v)| v.bounds[(m >> j) & 1])
                    .collect()
            })
            .collect();
        probes.push(self.centre());
        for x in &probes {
            if let Err(e) = self.design_at(x) {
                return Err(self.field(
                    "variables",
                    format!("the base design cannot take the bounds' corner {x:?}: {e}"),
                ));
            }
        }
        if f.speeds_kmh.is_empty() || f.speeds_kmh.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(self.field(
                "speeds_kmh",
                format!("is {:?}; give one or more speeds > 0 km/h", f.speeds_kmh),
            ));
        }
        let p = (k + 1) * (k + 2) / 2;
        let initial_runs = match f.initial_design {
            InitialDesignSpec::LatinHypercube { runs } => {
                if runs < p {
                    return Err(self.field(
                        "initial_design.runs",
                        format!(
                            "is {runs}; a quadratic surrogate in {k} variables needs at least {p}"
                        ),
                    ));
                }
                runs
            }
            InitialDesignSpec::BoxBehnken { center_points } => {
                if k != 3 {
                    return Err(self.field(
                        "initial_design",
                        format!("is a Box–Behnken design, which needs 3 variables (the search has {k}); use a latin_hypercube"),
                    ));
                }
                2 * k * (k - 1) + center_points.min(1)
            }
        };
        if f.budget < initial_runs {
            return Err(self.field(
                "budget",
                format!(
                    "is {}, below the {initial_runs} runs of the initial design; raise it",
                    f.budget
                ),
            ));
        }
        if f.batch_size == 0 {
            return Err(self.field("batch_size", "is 0; it must be at least 1"));
        }
        if !(f.penalties.d_weight_n.is_finite() && f.penalties.q_weight_n.is_finite()) {
            return Err(self.field("penalties", "weights must be finite numbers"));
        }
        if !(f.min_radius > 0.0 && f.min_radius <= 1.0) {
            return Err(self.field(
                "min_radius",
                format!("is {}; it must lie in (0, 1]", f.min_radius),
            ));
        }
        let depth = self.base.working_depth_m();
        for (name, d) in &self.baselines {
            if (d.working_depth_m() - depth).abs() > 1e-9 {
                return Err(self.field(
                    format!("baselines.{name}"),
                    format!(
                        "works at {:.0} mm but the base design at {:.0} mm; compare designs at one depth",
                        d.working_depth_m() * 1e3,
                        depth * 1e3
                    ),
                ));
            }
        }
        BinSpec::load(&f.bin, &f.preset).map_err(|e| self.field("preset", e.to_string()))?;
        Ok(())
    }

    /// Names of the searched variables, in order.
    pub fn variable_names(&self) -> Vec<String> {
        self.file
            .variables
            .iter()
            .map(|v| v.name.to_string())
            .collect()
    }

    /// Centre of the bounds, real units.
    pub fn centre(&self) -> Vec<f64> {
        self.file
            .variables
            .iter()
            .map(|v| 0.5 * (v.bounds[0] + v.bounds[1]))
            .collect()
    }

    /// The base design with the searched variables set to `x` (real units, the search's order).
    pub fn design_at(&self, x: &[f64]) -> Result<Design> {
        let mut d = self.base.clone();
        for (v, value) in self.variables.iter().zip(x) {
            d.set_variable(*v, *value)?;
        }
        Ok(d)
    }

    /// The optimiser's settings.
    pub fn surrogate_config(&self) -> SurrogateConfig {
        let f = &self.file;
        let mut c = SurrogateConfig::new(
            f.variables.iter().map(|v| v.bounds[0]).collect(),
            f.variables.iter().map(|v| v.bounds[1]).collect(),
            f.budget,
        );
        c.initial = match f.initial_design {
            InitialDesignSpec::LatinHypercube { runs } => InitialDesign::LatinHypercube { runs },
            InitialDesignSpec::BoxBehnken { center_points } => {
                InitialDesign::BoxBehnken { center_points }
            }
        };
        c.batch_size = f.batch_size;
        c.batch_method = f.batch_method;
        c.seed = f.seed;
        c.min_radius = f.min_radius;
        c.stall_iterations = f.stall_iterations;
        if f.variables
            .iter()
            .any(|v| v.resolution.unwrap_or(0.0) > 0.0)
        {
            c.resolution = Some(
                f.variables
                    .iter()
                    .map(|v| v.resolution.unwrap_or(0.0))
                    .collect(),
            );
        }
        c
    }

    /// `x` snapped to the variables' resolution and clamped to the bounds, as the optimiser
    /// evaluates points.
    fn snapped(&self, x: &[f64]) -> Vec<f64> {
        self.file
            .variables
            .iter()
            .zip(x)
            .map(|(v, &value)| {
                let r = v.resolution.unwrap_or(0.0);
                let s = if r > 0.0 {
                    (value / r).round() * r
                } else {
                    value
                };
                s.clamp(v.bounds[0], v.bounds[1])
            })
            .collect()
    }

    /// The values of the searched variables a design has, or `None` if it is not the base
    /// design with other values of them (then it cannot share the search's cache entries).
    fn family_point(&self, design: &Design) -> Option<Vec<f64>> {
        let x: Vec<f64> = self
            .variables
            .iter()
            .map(|&v| design.variable(v))
            .collect::<Result<_>>()
            .ok()?;
        let candidate = self.design_at(&x).ok()?;
        (evaluate::geometry_json(&candidate) == evaluate::geometry_json(design)).then_some(x)
    }
}

/// Runs (or resumes) a design search: prepares or loads the shared bed, runs the optimiser with
/// the on-disk cache under `paths.out`, evaluates the answer, the noise repeats and the
/// baselines, and writes the CSV, the best design, the plots and `summary.json`.
pub fn run_design_search(
    search: &DesignSearch,
    paths: &SearchPaths,
    observer: impl for<'e> Observer<SearchEvent<'e>>,
) -> Result<SearchOutcome> {
    run_design_search_on(search, paths, &Executor::Local, observer)
}

/// [`run_design_search`] with its evaluations executed by `executor`: with Slurm, each batch
/// the optimiser asks for, and then the closing evaluations (the answer, the noise repeats, the
/// base and baselines), go to the cluster as one array first (`docs/cluster.md`) and are read
/// back from the result cache of passes.
pub fn run_design_search_on(
    search: &DesignSearch,
    paths: &SearchPaths,
    executor: &Executor,
    mut observer: impl for<'e> Observer<SearchEvent<'e>>,
) -> Result<SearchOutcome> {
    let observer: &mut SearchObserver = &mut observer;
    let started = std::time::Instant::now();
    search.validate()?;
    if !executor.is_local() && paths.passes.is_none() {
        // The tasks' passes come back through the result cache.
        return Err(Error::Input {
            file: search.source.clone(),
            message: "a cluster executor returns the passes through the result cache: drop \
                      --no-cache"
                .into(),
        });
    }
    let f = &search.file;
    let mut spec = BinSpec::load(&f.bin, &f.preset)?;
    if let Some(soil) = &f.soil {
        spec = spec.with_soil_model(soil)?;
    }
    let bed = prepared_bed(&spec.bed, f.bed_seed, &paths.beds, |e: Event| {
        observer.observe(SearchEvent::Bed(e))
    })?;
    let evaluator = Evaluator::new(search, &bed, &spec.pass, &paths.out, paths.pass_cache())?;
    let names = search.variable_names();

    // Resume: every cached point of this search's family becomes history the optimiser reuses.
    let previous = evaluator.cached_history()?;
    let config = search.surrogate_config();
    let remote = match executor {
        Executor::Local => None,
        Executor::Slurm(slurm) => Some(Remote {
            slurm,
            search,
            paths,
        }),
    };
    let mut objective = SearchObjective::new(&evaluator, observer, remote);
    let result = minimise(&config, &mut objective, &previous)?;
    let mut new_evaluations = objective.new_runs;
    let mut run = |case: Case, observer: &mut SearchObserver<'_>| -> Result<EvaluationRecord> {
        let (record, fresh) = evaluator.evaluate(&case, observer)?;
        new_evaluations += usize::from(fresh);
        Ok(record)
    };

    let mut history = Vec::with_capacity(result.history.len());
    for e in &result.history {
        let record = run(
            evaluator.point_case(&e.x, 0.0, &format!("{:?} {}", e.role, e.index))?,
            observer,
        )?;
        history.push(HistoryRow {
            index: e.index,
            iteration: e.iteration,
            role: e.role,
            design: evaluator.report(&record, &format!("{:?}", e.role)),
        });
    }
    let best_x = search.snapped(&result.surrogate_optimum);
    // The closing evaluations: the answer; noise (the box centre, then the same design
    // shifted sideways by fractions of a diameter); the base and the baselines.
    let best_case = evaluator.point_case(&best_x, 0.0, "best")?;
    let centre = search.snapped(&search.centre());
    let diameter = 2.0 * bed.spec.radius();
    let repeats = if f.centre_repeats > 0 {
        f.centre_repeats + 1
    } else {
        0
    };
    let noise_cases: Vec<(String, Case)> = (0..repeats)
        .map(|r| {
            let offset = diameter * r as f64 / repeats as f64;
            let label = format!("centre repeat {r}");
            let case = evaluator.point_case(&centre, offset, &label)?;
            Ok((label, case))
        })
        .collect::<Result<_>>()?;
    let outside_case = |design: &Design, name: &str| -> Result<Case> {
        match search.family_point(design) {
            Some(x) => evaluator.point_case(&x, 0.0, name),
            None => Ok(evaluator.design_case(design, name)),
        }
    };
    let base_case = outside_case(&search.base, "base")?;
    let baseline_cases: Vec<(String, Case)> = search
        .baselines
        .iter()
        .map(|(name, design)| Ok((name.clone(), outside_case(design, name)?)))
        .collect::<Result<_>>()?;
    if let Some(r) = remote {
        let all: Vec<&Case> = std::iter::once(&best_case)
            .chain(noise_cases.iter().map(|(_, c)| c))
            .chain(std::iter::once(&base_case))
            .chain(baseline_cases.iter().map(|(_, c)| c))
            .collect();
        case::fill(r.slurm, search, paths, &evaluator, &all)?;
    }

    let best_record = run(best_case, observer)?;
    let best = evaluator.report(&best_record, "best");
    let best_observed = history
        .get(result.best_observed.index)
        .map(|h| EvaluatedDesign {
            label: "best observed".into(),
            ..h.design.clone()
        })
        .ok_or_else(|| Error::Input {
            file: search.source.clone(),
            message: "the optimiser's best observation is missing from its history".into(),
        })?;

    let mut noise_samples = Vec::new();
    let mut extra = Vec::new();
    for (label, case) in noise_cases {
        let record = run(case, observer)?;
        let report = evaluator.report(&record, &label);
        noise_samples.push(report.objective_n);
        extra.push(("noise".to_string(), record.lateral_offset_mm, report));
    }
    let noise_sd_n = (noise_samples.len() > 1).then(|| sample_sd(&noise_samples));

    let base = evaluator.report(&run(base_case, observer)?, "base");
    extra.push(("base".to_string(), 0.0, base.clone()));
    let mut baselines = BTreeMap::new();
    for (name, case) in baseline_cases {
        let report = evaluator.report(&run(case, observer)?, &name);
        extra.push(("baseline".to_string(), 0.0, report.clone()));
        baselines.insert(name, report);
    }

    let advantage = base.objective_n - best.objective_n;
    std::fs::create_dir_all(&paths.out).map_err(|e| Error::io(&paths.out, e))?;
    let best_design_path = paths.out.join("best_design.json");
    let mut best_design = search.design_at(&best_x)?;
    if let Design::Parametric(p) = &mut best_design {
        p.name = format!("{} best", f.name);
        p.note = Some(format!(
            "Design search \"{}\" ({} preset, bed seed {}, {:?} km/h): surrogate optimum of {} = {:?}, draft {:.1} N (base {:.1} N).",
            f.name,
            f.preset,
            f.bed_seed,
            f.speeds_kmh,
            names.join(", "),
            best_x,
            best.draft_n,
            base.draft_n
        ));
    }
    best_design.save(&best_design_path)?;

    let outcome = SearchOutcome {
        name: f.name.clone(),
        preset: f.preset.clone(),
        bed_seed: f.bed_seed,
        speeds_kmh: f.speeds_kmh.clone(),
        variables: names,
        best,
        predicted_objective_n: result.predicted_optimum,
        best_observed,
        base,
        baselines,
        noise_sd_n,
        noise_samples_n: noise_samples,
        advantage_over_base_n: advantage,
        advantage_exceeds_noise: noise_sd_n
            .map(|sd| advantage > 2.0 * std::f64::consts::SQRT_2 * sd),
        evaluations: result.history.len(),
        new_evaluations,
        stop: result.stop,
        iterations: result.iterations,
        history,
        best_design_path,
        wall_s: started.elapsed().as_secs_f64(),
    };
    outputs::write_outputs(&paths.out, search, &outcome, &extra)?;
    Ok(outcome)
}

/// Sample standard deviation (n − 1).
fn sample_sd(v: &[f64]) -> f64 {
    crate::stats::mean_sd(v).1
}
