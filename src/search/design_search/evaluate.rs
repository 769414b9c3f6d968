//! Evaluating one design on the shared bed, with the on-disk cache of finished evaluations.

use super::{DesignSearch, EvaluatedDesign, SearchEvent, SearchObserver};
use crate::dem::mesh::TriMesh;
use crate::dem::mesh::Vec3;
use crate::design::ToolPart;
use crate::design::{Design, DesignVariable, build_tool};
use crate::error::{Error, Result};
use crate::experiment::{Lookup, ResultCache};
use crate::scenario::soil_bin::bed::Bed;
use crate::scenario::soil_bin::pass_case::PassRun;
use crate::scenario::soil_bin::spec::PassSettings;
use crate::scenario::soil_bin::tool_pass::{PassEvent, TillResult, pass_inputs};
use crate::search::surrogate::{BatchObjective, Evaluation, Role};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// A float written as its shortest round-trip decimal string: serde_json's number parser is
/// not correctly rounded (without its `float_roundtrip` feature), and a resumed search needs
/// the cached values to the last bit to retrace its trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Exact(f64);

impl Serialize for Exact {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.0.to_string())
    }
}

impl<'de> Deserialize<'de> for Exact {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        // A plain number is accepted too (a hand-written or older file), at JSON precision.
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Form {
            Text(String),
            Number(f64),
        }
        match Form::deserialize(d)? {
            Form::Text(t) => t.parse().map(Exact).map_err(serde::de::Error::custom),
            Form::Number(v) => Ok(Exact(v)),
        }
    }
}

mod exact {
    use super::Exact;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        Exact(*v).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Exact::deserialize(d).map(|e| e.0)
    }
}

mod exact_point {
    use super::Exact;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub fn serialize<S: Serializer>(v: &Option<Vec<f64>>, s: S) -> Result<S::Ok, S::Error> {
        v.as_ref()
            .map(|v| v.iter().map(|x| Exact(*x)).collect::<Vec<_>>())
            .serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<f64>>, D::Error> {
        Option::<Vec<Exact>>::deserialize(d)
            .map(|v| v.map(|v| v.into_iter().map(|e| e.0).collect()))
    }
}

mod exact_map {
    use super::Exact;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::collections::BTreeMap;
    pub fn serialize<S: Serializer>(v: &BTreeMap<String, f64>, s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|(k, x)| (k.clone(), Exact(*x)))
            .collect::<BTreeMap<_, _>>()
            .serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        BTreeMap::<String, Exact>::deserialize(d)
            .map(|m| m.into_iter().map(|(k, e)| (k, e.0)).collect())
    }
}

/// What one tool pass of an evaluation measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PassRecord {
    /// Travel speed, km/h.
    #[serde(with = "exact")]
    pub speed_kmh: f64,
    /// Mean steady draft, N.
    #[serde(with = "exact")]
    pub draft_n: f64,
    /// Standard deviation of the draft in the steady window, N.
    #[serde(with = "exact")]
    pub draft_sd_n: f64,
    /// Disturbance coefficient Ad/At.
    #[serde(with = "exact")]
    pub d: f64,
    /// Bulkiness Ae/At.
    #[serde(with = "exact")]
    pub q: f64,
    /// Wall time of the pass, s.
    #[serde(with = "exact")]
    pub wall_s: f64,
}

/// One cached evaluation (`<out>/evaluations/<key>.json`); floats are exact decimal strings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluationRecord {
    /// What was evaluated.
    pub label: String,
    /// The searched variables' names, when the design is a point of the searched family.
    pub variable_names: Vec<String>,
    /// The point, real units, when the design is a point of the searched family.
    #[serde(with = "exact_point")]
    pub x: Option<Vec<f64>>,
    /// Values of the design variables the design has.
    #[serde(with = "exact_map")]
    pub design_variables: BTreeMap<String, f64>,
    /// Sideways shift of the tool, mm (noise repeats; 0 otherwise).
    #[serde(with = "exact")]
    pub lateral_offset_mm: f64,
    /// Fingerprint of the evaluated geometry (name and notes excluded).
    pub geometry: String,
    /// Fingerprint of the bed (preset values, seed, particles).
    pub bed: String,
    /// One pass per speed.
    pub passes: Vec<PassRecord>,
}

/// A design to evaluate and the name of its cache file.
pub(super) struct Case {
    pub(super) key: String,
    pub(super) label: String,
    pub(super) design: Design,
    pub(super) x: Option<Vec<f64>>,
    pub(super) lateral_offset_m: f64,
}

/// A stable fingerprint of `text` ([`crate::dem::Fingerprint`]; std's hasher may change
/// between releases).
fn fingerprint(text: &str) -> String {
    let mut h = crate::dem::Fingerprint::default();
    h.bytes(text.as_bytes());
    format!("{:016x}", h.value())
}

/// The design as JSON without its name and notes: equal strings, equal tools.
pub(super) fn geometry_json(design: &Design) -> String {
    let mut d = design.clone();
    if let Design::Parametric(p) = &mut d {
        p.name.clear();
        p.note = None;
        p.placeholders.clear();
    }
    if let Design::Stl(s) = &mut d {
        s.name.clear();
        s.note = None;
    }
    serde_json::to_string(&d).unwrap_or_default()
}

fn bits(v: f64) -> u64 {
    // +0.0 and −0.0 are the same parameter (as in the optimiser's cache).
    if v == 0.0 { 0 } else { v.to_bits() }
}

/// Runs and caches evaluations on one bed.
pub(super) struct Evaluator<'a> {
    search: &'a DesignSearch,
    bed: &'a Bed,
    pass: &'a PassSettings,
    dir: PathBuf,
    running: PathBuf,
    bed_id: String,
    passes: ResultCache,
    memo: RefCell<HashMap<String, EvaluationRecord>>,
}

impl<'a> Evaluator<'a> {
    pub(super) fn new(
        search: &'a DesignSearch,
        bed: &'a Bed,
        pass: &'a PassSettings,
        out: &Path,
        passes: ResultCache,
    ) -> Result<Self> {
        let dir = out.join("evaluations");
        let running = out.join("running");
        for d in [&dir, &running] {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        let preset = serde_json::to_string(&bed.spec.preset).unwrap_or_default();
        let bed_id = fingerprint(&format!(
            "{}|{preset}|{}|{}|{:016x}",
            bed.spec.name,
            bed.seed,
            bed.sim.particles().len(),
            bed.settle_time_s.to_bits()
        ));
        Ok(Evaluator {
            search,
            bed,
            pass,
            dir,
            running,
            bed_id,
            passes,
            memo: RefCell::new(HashMap::new()),
        })
    }

    /// The base design with the variables at `x`, shifted sideways by `offset_m`.
    pub(super) fn point_case(&self, x: &[f64], offset_m: f64, label: &str) -> Result<Case> {
        let mut key = String::from("x");
        for v in x {
            key.push_str(&format!("-{:016x}", bits(*v)));
        }
        if offset_m != 0.0 {
            key.push_str(&format!("-dy{:016x}", bits(offset_m)));
        }
        let names = self.search.variable_names();
        let described: Vec<String> = names
            .iter()
            .zip(x)
            .map(|(n, v)| format!("{n} {v:.4}"))
            .collect();
        Ok(Case {
            key,
            label: format!("{label} ({})", described.join(", ")),
            design: self.search.design_at(x)?,
            x: Some(x.to_vec()),
            lateral_offset_m: offset_m,
        })
    }

    /// A design outside the searched family (e.g. CSS), cached under its name.
    pub(super) fn design_case(&self, design: &Design, name: &str) -> Case {
        let safe: String = name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        Case {
            key: format!("design-{safe}"),
            label: name.to_string(),
            design: design.clone(),
            x: None,
            lateral_offset_m: 0.0,
        }
    }

    fn path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.json"))
    }

    /// The tool of `case`, placed as it is pulled.
    fn tool(&self, case: &Case) -> Result<(TriMesh, Vec<ToolPart>)> {
        let (mut mesh, parts) = build_tool(&case.design)?;
        // Unshifted, the mesh keeps its bits (a zero shift would turn −0.0 into +0.0): its pass
        // is then the one `compare` and `till` key for the same design.
        if case.lateral_offset_m != 0.0 {
            mesh.translate(&Vec3::new(0.0, case.lateral_offset_m, 0.0));
        }
        Ok((mesh, parts))
    }

    /// The record of `case` with every pass the result cache of passes holds for it (the one
    /// rule by which a finished pass is reused, whoever ran it), possibly none.
    fn cached(&self, case: &Case) -> Result<EvaluationRecord> {
        let mut record = self.new_record(case);
        let (mesh, _) = self.tool(case)?;
        let depth = case.design.working_depth_m();
        for &speed in &self.search.file.speeds_kmh {
            let key = pass_inputs(self.bed, self.pass, case.design.name(), &mesh, depth, speed);
            if let Lookup::Hit(stored) = self.passes.get::<PassRun>(&key)? {
                record.passes.push(pass_record(speed, &stored.result));
            }
        }
        Ok(record)
    }

    /// An evaluation record of `case` without passes.
    fn new_record(&self, case: &Case) -> EvaluationRecord {
        EvaluationRecord {
            label: case.label.clone(),
            variable_names: if case.x.is_some() {
                self.search.variable_names()
            } else {
                Vec::new()
            },
            x: case.x.clone(),
            design_variables: DesignVariable::ALL
                .into_iter()
                .filter_map(|n| case.design.variable(n).ok().map(|v| (n.to_string(), v)))
                .collect(),
            lateral_offset_mm: case.lateral_offset_m * 1e3,
            geometry: fingerprint(&format!(
                "{}|{:016x}",
                geometry_json(&case.design),
                bits(case.lateral_offset_m)
            )),
            bed: self.bed_id.clone(),
            passes: Vec::new(),
        }
    }

    /// Whether the result cache holds `case` at every speed of the search (nothing left to run).
    pub(super) fn is_finished(&self, case: &Case) -> bool {
        self.cached(case)
            .is_ok_and(|r| r.passes.len() == self.search.file.speeds_kmh.len())
    }

    /// The record of `case`: from memory, from the cache, or by running the missing passes.
    /// The flag says whether a tool pass was run.
    pub(super) fn evaluate(
        &self,
        case: &Case,
        observer: &mut SearchObserver<'_>,
    ) -> Result<(EvaluationRecord, bool)> {
        if let Some(r) = self.memo.borrow().get(&case.key) {
            return Ok((r.clone(), false));
        }
        let speeds = &self.search.file.speeds_kmh;
        let mut record = self.cached(case)?;
        let missing: Vec<f64> = speeds
            .iter()
            .copied()
            .filter(|s| !record.passes.iter().any(|p| p.speed_kmh == *s))
            .collect();
        let fresh = !missing.is_empty();
        observer.observe(SearchEvent::Start {
            label: &case.label,
            cached: !fresh,
        });
        if fresh {
            let (mesh, parts) = self.tool(case)?;
            let depth = case.design.working_depth_m();
            for speed in missing {
                let resume = self.running.join(format!("{}-{speed}.state", case.key));
                let pass_observer = |event: PassEvent<'_>| {
                    observer.observe(SearchEvent::Pass {
                        label: &case.label,
                        speed_kmh: speed,
                        event,
                    })
                };
                // Through the result cache of passes: a pass that `compare` or another search
                // ran on this bed (the same tool, depth and speed) is not run again.
                let run = PassRun {
                    bed: self.bed,
                    pass: self.pass,
                    design_name: case.design.name(),
                    mesh: &mesh,
                    parts: &parts,
                    working_depth_m: depth,
                    speed_kmh: speed,
                    resume: Some(&resume),
                    observer: RefCell::new(Box::new(pass_observer)),
                };
                let (stored, _) =
                    self.passes
                        .get_or_run(&run, &|_| {})
                        .map_err(|e| Error::Input {
                            file: format!("design search \"{}\"", self.search.file.name),
                            message: format!("tool pass of {} at {speed} km/h: {e}", case.label),
                        })?;
                record.passes.push(pass_record(speed, &stored.result));
                // Written after every pass, so an interruption loses at most the pass running.
                let path = self.path(&case.key);
                let text = serde_json::to_string_pretty(&record).map_err(|e| Error::Parse {
                    file: path.display().to_string(),
                    message: e.to_string(),
                })?;
                std::fs::write(&path, text + "\n").map_err(|e| Error::io(&path, e))?;
            }
        }
        observer.observe(SearchEvent::Done {
            label: &case.label,
            objective_n: self.objective(&record),
        });
        self.memo
            .borrow_mut()
            .insert(case.key.clone(), record.clone());
        Ok((record, fresh))
    }

    /// The passes of `record` at the search's speeds, in their order.
    fn passes<'r>(&self, record: &'r EvaluationRecord) -> Vec<&'r PassRecord> {
        self.search
            .file
            .speeds_kmh
            .iter()
            .filter_map(|s| record.passes.iter().find(|p| p.speed_kmh == *s))
            .collect()
    }

    /// Objective: mean draft over the speeds plus the penalties on d and q, N.
    pub(super) fn objective(&self, record: &EvaluationRecord) -> f64 {
        let r = self.report(record, "");
        r.objective_n
    }

    /// The record as reported.
    pub(super) fn report(&self, record: &EvaluationRecord, label: &str) -> EvaluatedDesign {
        let passes = self.passes(record);
        let n = passes.len().max(1) as f64;
        let mean = |f: fn(&PassRecord) -> f64| passes.iter().map(|p| f(p)).sum::<f64>() / n;
        let draft = mean(|p| p.draft_n);
        let d = mean(|p| p.d);
        let q = mean(|p| p.q);
        let w = self.search.file.penalties;
        EvaluatedDesign {
            label: label.to_string(),
            variables: record.design_variables.clone(),
            draft_n: draft,
            draft_sd_n: mean(|p| p.draft_sd_n),
            d,
            q,
            objective_n: draft + w.d_weight_n * d + w.q_weight_n * q,
            wall_s: passes.iter().map(|p| p.wall_s).sum(),
        }
    }

    /// Every cached, still valid, unshifted point of the searched family: the history an
    /// interrupted search resumes from.
    pub(super) fn cached_history(&self) -> Result<Vec<Evaluation>> {
        let entries = std::fs::read_dir(&self.dir).map_err(|e| Error::io(&self.dir, e))?;
        let names = self.search.variable_names();
        let mut points: Vec<Vec<f64>> = Vec::new();
        for entry in entries.flatten() {
            let Ok(text) = std::fs::read_to_string(entry.path()) else {
                continue;
            };
            let Ok(r) = serde_json::from_str::<EvaluationRecord>(&text) else {
                continue;
            };
            if let Some(x) = r.x
                && r.variable_names == names
                && r.lateral_offset_mm == 0.0
                && x.iter().all(|v| v.is_finite())
            {
                points.push(x);
            }
        }
        // Read in a fixed order, so the memo and the messages do not depend on the directory.
        points.sort_by(|a, b| {
            a.iter()
                .zip(b)
                .map(|(u, v)| u.total_cmp(v))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let mut history = Vec::new();
        for x in points {
            // A point the base design cannot take (an old file) is simply not reused.
            let Ok(case) = self.point_case(&x, 0.0, "cached") else {
                continue;
            };
            let Ok(r) = self.cached(&case) else {
                continue;
            };
            if self.passes(&r).len() != self.search.file.speeds_kmh.len() {
                continue;
            }
            history.push(Evaluation {
                index: history.len(),
                iteration: 0,
                role: Role::Initial,
                x,
                value: self.objective(&r),
            });
            self.memo.borrow_mut().insert(case.key, r);
        }
        Ok(history)
    }
}

/// What the search keeps of a pass.
fn pass_record(speed_kmh: f64, r: &TillResult) -> PassRecord {
    PassRecord {
        speed_kmh,
        draft_n: r.draft_n,
        draft_sd_n: r.draft_sd_n,
        d: r.d,
        q: r.q,
        wall_s: r.wall_s,
    }
}

/// The optimiser's objective: the search's objective at each point of a batch, in order.
pub(super) struct SearchObjective<'e, 'a, 'p> {
    evaluator: &'e Evaluator<'a>,
    observer: &'p mut SearchObserver<'p>,
    /// Tool-pass evaluations run so far.
    pub(super) new_runs: usize,
    /// Where a batch's missing evaluations run first (Slurm), if not here.
    remote: Option<Remote<'e>>,
}

/// A cluster executor with what its case files need.
#[derive(Clone, Copy)]
pub(super) struct Remote<'r> {
    pub(super) slurm: &'r crate::experiment::SlurmExecutor,
    pub(super) search: &'r DesignSearch,
    pub(super) paths: &'r super::SearchPaths,
}

impl<'e, 'a, 'p> SearchObjective<'e, 'a, 'p> {
    pub(super) fn new(
        evaluator: &'e Evaluator<'a>,
        observer: &'p mut SearchObserver<'p>,
        remote: Option<Remote<'e>>,
    ) -> Self {
        SearchObjective {
            evaluator,
            observer,
            new_runs: 0,
            remote,
        }
    }
}

impl BatchObjective for SearchObjective<'_, '_, '_> {
    fn evaluate_batch(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>> {
        if let Some(r) = self.remote {
            // The whole batch as one array first; below, every point is then a cached one.
            let cases: Vec<Case> = points
                .iter()
                .map(|x| self.evaluator.point_case(x, 0.0, "candidate"))
                .collect::<Result<_>>()?;
            let refs: Vec<&Case> = cases.iter().collect();
            super::case::fill(r.slurm, r.search, r.paths, self.evaluator, &refs)?;
        }
        points
            .iter()
            .map(|x| {
                let case = self.evaluator.point_case(x, 0.0, "candidate")?;
                let (record, fresh) = self.evaluator.evaluate(&case, self.observer)?;
                self.new_runs += usize::from(fresh);
                Ok(self.evaluator.objective(&record))
            })
            .collect()
    }
}
