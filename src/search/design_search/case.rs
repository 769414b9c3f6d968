//! A design-search evaluation as a case file (`docs/cluster.md`): a Slurm task evaluates one
//! point (or the base design, or a baseline) on the shared bed into the search's evaluation
//! cache, and the driver reads it back as a cached evaluation.

use super::evaluate::{Case, Evaluator};
use super::{DesignSearch, SearchEvent, SearchObserver, SearchPaths};
use crate::error::{Error, Result};
use crate::experiment::absolute;
use crate::experiment::{ResultCache, SlurmExecutor};
use crate::scenario::soil_bin::bed::prepared_bed;
use crate::scenario::soil_bin::spec::BinSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The `format` of a search evaluation's case file.
pub const SEARCH_CASE_FORMAT: &str = "subsoil-search-point/1";

/// Which design a case evaluates.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Point {
    /// The base design with the variables at `x`, shifted sideways by `offset_m`.
    Family { x: Vec<f64>, offset_m: f64 },
    /// A design outside the family: the base (`"base"`) or a baseline, by name.
    Design { name: String },
}

/// One evaluation, as written for `subsoil run-case`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SearchCase {
    format: String,
    /// The search file, and the command line's overrides of it that change an evaluation.
    search_file: PathBuf,
    preset: String,
    soil: Option<PathBuf>,
    beds: PathBuf,
    out: PathBuf,
    /// The result cache of tool passes (absent in case files written before it: none).
    #[serde(default)]
    passes: Option<PathBuf>,
    point: Point,
    label: String,
}

/// Gets the evaluations of `cases` not yet in the result cache of passes done as one Slurm array.
pub(super) fn fill(
    slurm: &SlurmExecutor,
    search: &DesignSearch,
    paths: &SearchPaths,
    evaluator: &Evaluator<'_>,
    cases: &[&Case],
) -> Result<()> {
    let mut pending = Vec::new();
    for case in cases {
        if evaluator.is_finished(case) {
            continue;
        }
        let point = match &case.x {
            Some(x) => Point::Family {
                x: x.clone(),
                offset_m: case.lateral_offset_m,
            },
            None => Point::Design {
                name: case.label.clone(),
            },
        };
        let file = SearchCase {
            format: SEARCH_CASE_FORMAT.into(),
            search_file: absolute(Path::new(&search.source)),
            preset: search.file.preset.clone(),
            soil: search.file.soil.as_deref().map(absolute),
            beds: absolute(&paths.beds),
            out: absolute(&paths.out),
            passes: paths.passes.as_deref().map(absolute),
            point,
            label: case.label.clone(),
        };
        pending.push((case.key.clone(), file));
    }
    let by_id = |id: &str| cases.iter().find(|c| c.key == id);
    slurm.fill(
        &slurm.work_dir(&paths.out),
        pending,
        &|id| by_id(id).is_some_and(|c| evaluator.is_finished(c)),
        &|_| {},
    )
}

/// Runs the search evaluation in `path` into the result cache of passes (and its search's evaluation log) (what a Slurm task does).
pub fn run_search_case(path: &Path) -> Result<()> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let c: SearchCase = serde_json::from_str(&text).map_err(|e| Error::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })?;
    let mut search = DesignSearch::load(&c.search_file)?;
    search.file.preset = c.preset.clone();
    search.file.soil = c.soil.clone();
    let f = &search.file;
    let mut spec = BinSpec::load(&f.bin, &f.preset)?;
    if let Some(soil) = &f.soil {
        spec = spec.with_soil_model(soil)?;
    }
    let bed = prepared_bed(&spec.bed, f.bed_seed, &c.beds, |_| {})?;
    let passes = c
        .passes
        .as_ref()
        .map_or_else(ResultCache::disabled, ResultCache::in_dir);
    let evaluator = Evaluator::new(&search, &bed, &spec.pass, &c.out, passes)?;
    let mut case = match &c.point {
        Point::Family { x, offset_m } => evaluator.point_case(x, *offset_m, "")?,
        Point::Design { name } => {
            let design = if name == "base" {
                &search.base
            } else {
                &search
                    .baselines
                    .iter()
                    .find(|(n, _)| n == name)
                    .ok_or_else(|| Error::Input {
                        file: path.display().to_string(),
                        message: format!("the search has no baseline `{name}`"),
                    })?
                    .1
            };
            evaluator.design_case(design, name)
        }
    };
    case.label = c.label.clone();
    let mut quiet = |_: SearchEvent<'_>| {};
    let observer: &mut SearchObserver = &mut quiet;
    evaluator.evaluate(&case, observer)?;
    Ok(())
}
