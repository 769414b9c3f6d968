//! `subsoil run-case FILE`: one case of a cluster batch (`docs/cluster.md`), run alone into
//! the shared cache its file names. What a Slurm task runs; a user rarely does.

use anyhow::Context;
use std::path::PathBuf;
use subsoil::calibration::case::{CaseOutcome, run_case_file};

#[derive(clap::Args, Debug)]
pub struct RunCaseArgs {
    /// The case file (written by the driver under the executor's work directory, `cases/`).
    file: PathBuf,
}

pub fn run(a: RunCaseArgs) -> anyhow::Result<()> {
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
