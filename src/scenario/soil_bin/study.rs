//! The soil bin's studies: a *case* (one design at one speed on one bed, written to its case
//! folder: `subsoil till`, a cluster task) and the *comparison* (every design × speed on each
//! replicate bed: `subsoil compare`), here or as a Slurm job array. The CLI parses arguments,
//! watches the events and prints; everything else is here.
//!
//! A case folder is a view of the result cache of passes (`results/cache/pass`): a finished
//! folder whose inputs match is reused (and put into the cache if it is not there), a pass
//! in the cache is written out as a folder without running, and a pass that runs goes into
//! both.

use super::bed::{Bed, prepared_bed};
use super::comparison::{ComparisonPreset, write_comparison};
use super::outputs::{
    FinishedCase, VtkSeriesWriter, finished_case, read_case, read_forces_csv, write_particles,
    write_stored_pass, write_till_outputs,
};
use super::pass_case::{PassRun, StoredPass};
use super::spec::{BinSpec, PassSettings};
use super::tool_pass::{ForceSample, PassEvent, TillResult, pass_identity, run_tool_pass};
use crate::design::{Design, build_mesh, build_tool, features, load_design};
use crate::error::{Error, Result};
use crate::experiment::{Lookup, ResultCache, SlurmExecutor, absolute};
use crate::observe::{Event, Observer};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// What a case or a comparison reports while it runs.
pub enum StudyEvent<'a> {
    /// Worth telling the user (a case reused, a pass taken from the cache).
    Note(String),
    /// Something the study recovered from (a stale folder run again, a cache write that
    /// failed, a design feature below the grain size).
    Warning(String),
    /// Bed preparation.
    Bed(Event),
    /// The running pass.
    Pass(PassEvent<'a>),
    /// A case finished (run, reused or taken from the cache).
    Finished(&'a TillResult),
}

/// How a case runs.
#[derive(Debug, Clone, Copy, Default)]
pub struct CaseOptions {
    /// Write the VTK series (a pass then runs even if the cache has it: pictures are drawn
    /// only while it runs).
    pub vtk: bool,
    /// Run again even where a finished result exists.
    pub force: bool,
}

/// A comparison's case folder: `<design>-<speed>` on bed seed 1, `<design>-<speed>-seed<n>`
/// on another (`till`'s folder is the seed-1 name).
pub fn case_dir(root: &Path, design: &str, speed_kmh: f64, seed: u64) -> PathBuf {
    // A folder name a shell and a spreadsheet take as it is: "CSS depth-250" → "css-depth-250".
    let slug: String = design
        .to_lowercase()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect();
    let dir = root.join(format!("{slug}-{speed_kmh}"));
    if seed == 1 {
        dir
    } else {
        PathBuf::from(format!("{}-seed{seed}", dir.display()))
    }
}

/// Runs one case into `out`, or returns the finished result found there or in `passes`.
#[allow(clippy::too_many_arguments)]
pub fn run_case(
    bed: &Bed,
    pass: &PassSettings,
    design_path: &Path,
    speed_kmh: f64,
    out: &Path,
    options: CaseOptions,
    passes: &ResultCache,
    mut observer: impl for<'s> Observer<StudyEvent<'s>>,
) -> Result<TillResult> {
    let design = load_design(design_path)?;
    let (mesh, parts) = build_tool(&design)?;
    let inputs = pass_identity(
        bed,
        pass,
        design.name(),
        &mesh,
        design.working_depth_m(),
        speed_kmh,
    );
    let summary = out.join("summary.json");
    let mut say = |e: StudyEvent<'_>| observer.observe(e);
    if !options.force {
        match finished_case(out, &inputs) {
            FinishedCase::Reusable { result, note } => {
                say(StudyEvent::Note(format!(
                    "{}: finished earlier, reusing {}",
                    result.design,
                    summary.display()
                )));
                if let Some(n) = note {
                    say(StudyEvent::Warning(format!("{}: {n}", result.design)));
                }
                // A folder the cache lacks (a fresh clone's): the cache gets it too, so that
                // a design search on this bed finds it.
                if !passes.is_finished::<PassRun>(&inputs.key)
                    && let Ok(samples) = read_forces_csv(&out.join("forces.csv"))
                {
                    let stored = StoredPass {
                        result: (*result).clone(),
                        samples,
                    };
                    if let Err(e) = passes.put::<PassRun>(&inputs.key, Ok(&stored)) {
                        say(StudyEvent::Warning(format!(
                            "pass not stored in the result cache: {e}"
                        )));
                    }
                }
                say(StudyEvent::Finished(&result));
                return Ok(*result);
            }
            FinishedCase::Stale(done) => say(StudyEvent::Warning(format!(
                "{}: {} is of other inputs (the design, the bed, its preset or the speed changed since): running it again",
                done.design,
                summary.display()
            ))),
            FinishedCase::None => {}
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    // Another command (a comparison elsewhere, a design search) may have run this very pass.
    if !options.force && !options.vtk {
        match passes.get::<PassRun>(&inputs.key)? {
            Lookup::Hit(stored) => {
                let stored = stored.relabelled(&bed.spec.name);
                write_stored_pass(out, &stored)?;
                say(StudyEvent::Note(format!(
                    "{} at {speed_kmh} km/h: taken from the result cache {} (summary and forces written; pictures are drawn only when the pass runs)",
                    design.name(),
                    passes
                        .dir()
                        .map(|d| d.display().to_string())
                        .unwrap_or_default()
                )));
                say(StudyEvent::Finished(&stored.result));
                return Ok(stored.result);
            }
            Lookup::Corrupt(why) => say(StudyEvent::Warning(why)),
            Lookup::Failed(_) | Lookup::Miss => {}
        }
    }
    let mut vtk_writer = if options.vtk {
        Some(VtkSeriesWriter::new(&out.join("vtk"))?)
    } else {
        None
    };
    let vtk_every = bed.spec.preset.vtk_interval_s;
    let mut next_vtk = 0.0;
    let mut vtk_error: Option<Error> = None;
    let outcome = run_tool_pass(
        bed,
        pass,
        design.name(),
        &mesh,
        &parts,
        design.working_depth_m(),
        speed_kmh,
        Some(&out.join("resume.state")),
        |e: PassEvent<'_>| {
            let PassEvent::Sample { sim, sample, .. } = e;
            if let Some(w) = vtk_writer.as_mut()
                && sample.t_s + 1e-12 >= next_vtk
            {
                next_vtk += vtk_every;
                if let Err(e) = w.write(sim) {
                    vtk_error.get_or_insert(e);
                }
            }
            say(StudyEvent::Pass(e));
        },
    )?;
    for w in &outcome.warnings {
        say(StudyEvent::Warning(w.clone()));
    }
    if let Some(e) = vtk_error {
        say(StudyEvent::Warning(format!("VTK output failed: {e}")));
    }
    write_particles(&out.join("final_particles.vtp"), &outcome.sim)?;
    write_till_outputs(out, &outcome)?;
    if let Err(e) = passes.put::<PassRun>(&inputs.key, Ok(&StoredPass::of(&outcome))) {
        say(StudyEvent::Warning(format!(
            "pass not stored in the result cache: {e}"
        )));
    }
    say(StudyEvent::Finished(&outcome.result));
    Ok(outcome.result)
}

/// Where a bed comes from, as a cluster task must find it again: the bin file and preset, the
/// soil model in place of the preset's, the folder of saved beds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BedSource {
    /// Bin definition file.
    pub bin: PathBuf,
    /// Its preset.
    pub preset: String,
    /// Soil model in place of the preset's.
    pub soil: Option<PathBuf>,
    /// Folder of saved beds.
    pub beds: PathBuf,
}

impl BedSource {
    /// The preset, with the soil model in place where one is given.
    pub fn spec(&self) -> Result<BinSpec> {
        let spec = BinSpec::load(&self.bin, &self.preset)?;
        match &self.soil {
            Some(soil) => spec.with_soil_model(soil),
            None => Ok(spec),
        }
    }

    /// The same source with every path absolute (for a task on another machine).
    pub fn absolute(&self) -> Self {
        BedSource {
            bin: absolute(&self.bin),
            preset: self.preset.clone(),
            soil: self.soil.as_deref().map(absolute),
            beds: absolute(&self.beds),
        }
    }
}

/// The `format` of a tool pass's case file.
pub const PASS_FORMAT: &str = "subsoil-pass/2";

/// One tool pass of a comparison as a case file: where its bed comes from, the bed's seed,
/// the design, the speed and the case folder the pass writes (`summary.json` there is its
/// result). Paths absolute.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PassCase {
    /// [`PASS_FORMAT`].
    pub format: String,
    /// Where the bed comes from.
    pub source: BedSource,
    /// Bed seed.
    pub seed: u64,
    /// Design file.
    pub design: PathBuf,
    /// Travel speed, km/h.
    pub speed_kmh: f64,
    /// The case folder.
    pub out: PathBuf,
    /// Write the VTK series too.
    pub vtk: bool,
    /// The result cache of tool passes (none: the case folder alone).
    #[serde(default)]
    pub cache: Option<PathBuf>,
}

/// Runs the pass of a [`PassCase`] file (what a Slurm task runs); returns a one-line report.
pub fn run_pass_case_file(
    path: &Path,
    mut observer: impl for<'s> Observer<StudyEvent<'s>>,
) -> Result<String> {
    let case: PassCase = crate::io::json::read_json(path)?;
    let spec = case.source.spec()?;
    let bed = prepared_bed(&spec.bed, case.seed, &case.source.beds, |e: Event| {
        observer.observe(StudyEvent::Bed(e))
    })?;
    let cache = case
        .cache
        .as_ref()
        .map_or_else(ResultCache::disabled, ResultCache::in_dir);
    let r = run_case(
        &bed,
        &spec.pass,
        &case.design,
        case.speed_kmh,
        &case.out,
        CaseOptions {
            vtk: case.vtk,
            force: false,
        },
        &cache,
        observer,
    )?;
    Ok(format!(
        "{} at {} km/h, draft {:.1} N",
        r.design, r.speed_kmh, r.draft_n
    ))
}

/// A comparison: designs (their files and contents), speeds and replicate beds, and the
/// folder its cases and report go to.
pub struct Comparison<'a> {
    /// The preset.
    pub spec: &'a BinSpec,
    /// Where its beds come from (for cluster tasks).
    pub source: &'a BedSource,
    /// The design files and their designs.
    pub designs: &'a [(PathBuf, Design)],
    /// Travel speeds, km/h.
    pub speeds_kmh: &'a [f64],
    /// The report and the case folders ([`case_dir`]).
    pub root: &'a Path,
}

/// Every case of a comparison, in bed, design, speed order, with its force records (which
/// pair the designs on each bed).
pub struct ComparisonCases {
    /// The case summaries.
    pub cases: Vec<TillResult>,
    /// Each case's force records.
    pub series: Vec<Vec<ForceSample>>,
}

impl Comparison<'_> {
    /// Each design's features smaller than the preset's grain diameter: (design, what).
    pub fn unresolved_features(&self) -> Vec<(String, String)> {
        unresolved_features(self.designs, self.spec.bed.radius())
    }

    /// Runs (or reuses) every case on `beds`, here; with `slurm`, the unfinished ones go to
    /// Slurm first as one job array and come back through their case folders.
    pub fn run(
        &self,
        beds: &[Bed],
        options: CaseOptions,
        passes: &ResultCache,
        slurm: Option<&SlurmExecutor>,
        mut observer: impl for<'s> Observer<StudyEvent<'s>>,
    ) -> Result<ComparisonCases> {
        if let Some(slurm) = slurm {
            self.submit(slurm, beds, options, passes, &mut observer)?;
        }
        let mut out = ComparisonCases {
            cases: Vec::new(),
            series: Vec::new(),
        };
        for bed in beds {
            for (path, d) in self.designs {
                for &speed in self.speeds_kmh {
                    let dir = case_dir(self.root, d.name(), speed, bed.seed);
                    let r = run_case(
                        bed,
                        &self.spec.pass,
                        path,
                        speed,
                        &dir,
                        options,
                        passes,
                        |e: StudyEvent<'_>| observer.observe(e),
                    )?;
                    out.cases.push(r);
                    out.series.push(read_forces_csv(&dir.join("forces.csv"))?);
                }
            }
        }
        Ok(out)
    }

    /// The finished cases of `seeds` read from their folders (nothing runs); a missing case
    /// is an error that says so.
    pub fn read(&self, seeds: &[u64]) -> Result<ComparisonCases> {
        let mut out = ComparisonCases {
            cases: Vec::new(),
            series: Vec::new(),
        };
        for &seed in seeds {
            for (_, d) in self.designs {
                for &speed in self.speeds_kmh {
                    let dir = case_dir(self.root, d.name(), speed, seed);
                    let (r, s) = read_case(&dir).map_err(|e| Error::Input {
                        file: dir.display().to_string(),
                        message: format!(
                            "{} at {speed} km/h on bed {seed} is not finished ({e}); run the comparison",
                            d.name()
                        ),
                    })?;
                    out.cases.push(r);
                    out.series.push(s);
                }
            }
        }
        Ok(out)
    }

    /// Writes the comparison's tables and plots into its root.
    pub fn report(&self, cases: &ComparisonCases) -> Result<()> {
        write_comparison(
            self.root,
            &ComparisonPreset {
                name: self.spec.name(),
                note: &self.spec.bed.preset.note,
            },
            &cases.cases,
            &cases.series,
            &self.unresolved_features(),
        )
    }

    /// The passes not finished in their folders nor in the cache as one Slurm job array of
    /// [`PassCase`] files; returns when each has its `summary.json` (or an error naming the
    /// ones that kept failing).
    fn submit(
        &self,
        slurm: &SlurmExecutor,
        beds: &[Bed],
        options: CaseOptions,
        passes: &ResultCache,
        observer: &mut impl for<'s> Observer<StudyEvent<'s>>,
    ) -> Result<()> {
        let source = self.source.absolute();
        let mut pending = Vec::new();
        let mut finished_when = HashMap::new();
        for bed in beds {
            for (path, d) in self.designs {
                let mesh = build_mesh(d)?;
                for &speed in self.speeds_kmh {
                    let dir = case_dir(self.root, d.name(), speed, bed.seed);
                    let inputs = pass_identity(
                        bed,
                        &self.spec.pass,
                        d.name(),
                        &mesh,
                        d.working_depth_m(),
                        speed,
                    );
                    if matches!(finished_case(&dir, &inputs), FinishedCase::Reusable { .. }) {
                        continue;
                    }
                    // A pass in the result cache needs no task: its folder is written here.
                    if !options.vtk
                        && let Ok(Lookup::Hit(stored)) = passes.get::<PassRun>(&inputs.key)
                    {
                        write_stored_pass(&dir, &stored.relabelled(&bed.spec.name))?;
                        continue;
                    }
                    let id = dir
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    pending.push((
                        id.clone(),
                        PassCase {
                            format: PASS_FORMAT.into(),
                            source: source.clone(),
                            seed: bed.seed,
                            design: absolute(path),
                            speed_kmh: speed,
                            out: absolute(&dir),
                            vtk: options.vtk,
                            cache: passes.dir().map(absolute),
                        },
                    ));
                    finished_when.insert(id, (dir, inputs));
                }
            }
        }
        let finished = |id: &str| {
            finished_when.get(id).is_some_and(|(dir, inputs)| {
                matches!(finished_case(dir, inputs), FinishedCase::Reusable { .. })
            })
        };
        // `fill` reports through a shared closure; the observer is a mutable one.
        let observer = std::cell::RefCell::new(observer);
        slurm.fill(&slurm.work_dir(self.root), pending, &finished, &|n| {
            observer.borrow_mut().observe(StudyEvent::Note(n))
        })
    }
}

/// Each design's features smaller than a grain's diameter (`radius_m` the preset's grain
/// radius): (design, what), for the report and a warning.
pub fn unresolved_features(designs: &[(PathBuf, Design)], radius_m: f64) -> Vec<(String, String)> {
    let diameter_mm = 2e3 * radius_m;
    designs
        .iter()
        .filter_map(|(_, d)| {
            let below = features::unresolved(d, diameter_mm);
            (!below.is_empty()).then(|| (d.name().to_string(), features::describe(&below)))
        })
        .collect()
}
