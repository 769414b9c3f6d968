//! `subsoil run-case FILE`: one case of a cluster batch (`docs/cluster.md`), run alone into
//! the shared cache or case folder its file names. What a Slurm task runs; a user rarely does.
//!
//! Three kinds, told apart by the file's `format`: a calibration run
//! (`subsoil::calibration::case`), a tool pass of `compare` ([`PassCase`]) and an evaluation of
//! the design search (`subsoil::search::design_search::run_search_case`).

use super::bed::{BedArgs, bed_for};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use subsoil::calibration::case::{CASE_FORMAT, CaseOutcome, run_case_file};
use subsoil::experiment::ResultCache;
use subsoil::search::design_search::{SEARCH_CASE_FORMAT, run_search_case};

/// The `format` of a tool pass's case file.
pub const PASS_FORMAT: &str = "subsoil-pass/1";

/// One tool pass of `compare` as a case file: the bed (bin file, preset, seed, soil, beds
/// folder: the driver has prepared it there), the design, the speed and the case folder the
/// pass writes (`summary.json` there is its result). Paths absolute.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PassCase {
    /// [`PASS_FORMAT`].
    pub format: String,
    /// Bin definition file.
    pub bin: PathBuf,
    /// Its preset.
    pub preset: String,
    /// Bed seed.
    pub seed: u64,
    /// Soil model in place of the preset's.
    pub soil: Option<PathBuf>,
    /// Folder of saved beds.
    pub beds: PathBuf,
    /// Design file.
    pub design: PathBuf,
    /// Travel speed, km/h.
    pub speed_kmh: f64,
    /// The case folder.
    pub out: PathBuf,
    /// Write the VTK series too.
    pub vtk: bool,
    /// The result cache of tool passes (absent in case files written before it: none).
    #[serde(default)]
    pub cache: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct RunCaseArgs {
    /// The case file (written by the driver under the executor's work directory, `cases/`).
    file: PathBuf,
}

pub fn run(a: RunCaseArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&a.file)
        .with_context(|| format!("reading the case {}", a.file.display()))?;
    let format = serde_json::from_str::<serde_json::Value>(&text)
        .with_context(|| format!("{} is not JSON", a.file.display()))?["format"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    if format == PASS_FORMAT {
        let case: PassCase = serde_json::from_str(&text)
            .with_context(|| format!("reading the pass case {}", a.file.display()))?;
        let (spec, bed) = bed_for(&BedArgs {
            preset: case.preset.clone(),
            bin: case.bin.clone(),
            seed: Some(case.seed),
            soil: case.soil.clone(),
            beds: case.beds.clone(),
            json: false,
        })?;
        let r = super::till::run_case(
            &bed,
            &spec.pass,
            &case.design,
            case.speed_kmh,
            &case.out,
            case.vtk,
            false,
            &case
                .cache
                .as_ref()
                .map_or_else(ResultCache::disabled, ResultCache::in_dir),
        )?;
        println!(
            "{}: {} at {} km/h, draft {:.1} N",
            a.file.display(),
            r.design,
            r.speed_kmh,
            r.draft_n
        );
        return Ok(());
    }
    if format == SEARCH_CASE_FORMAT {
        run_search_case(&a.file)
            .with_context(|| format!("running the search case {}", a.file.display()))?;
        println!("{}: evaluated", a.file.display());
        return Ok(());
    }
    if format != CASE_FORMAT {
        anyhow::bail!(
            "{}: case format `{format}`; this build runs `{CASE_FORMAT}`, `{PASS_FORMAT}` and `{SEARCH_CASE_FORMAT}` (submit with the same build)",
            a.file.display()
        );
    }
    let warn = |w: String| eprintln!("warning: {w}");
    let outcome = run_case_file(&a.file, &warn)
        .with_context(|| format!("running the case {}", a.file.display()))?;
    // A failure the inputs determine is a result: cached, and the task succeeds.
    match outcome {
        CaseOutcome::Value(v, true) => println!("{}: {v} (already in the cache)", a.file.display()),
        CaseOutcome::Value(v, false) => println!("{}: {v}", a.file.display()),
        CaseOutcome::Failed(why) => println!("{}: failed (cached): {why}", a.file.display()),
    }
    Ok(())
}
