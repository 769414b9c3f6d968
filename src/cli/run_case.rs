//! `subsoil run-case FILE`: one case of a cluster batch (`docs/cluster.md`), run alone into
//! the shared cache or case folder its file names, by the kind its `format` names
//! (`subsoil::cases`). What a Slurm task runs; a user rarely does.

use anyhow::Context;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct RunCaseArgs {
    /// The case file (written by the driver under the executor's work directory, `cases/`).
    file: PathBuf,
}

pub fn run(a: RunCaseArgs) -> anyhow::Result<()> {
    let report = subsoil::cases::run_case(&a.file, &|line| eprintln!("{line}"))
        .with_context(|| format!("running the case {}", a.file.display()))?;
    println!("{}: {report}", a.file.display());
    Ok(())
}
