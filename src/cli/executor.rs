//! `--executor local|slurm` and `--slurm-config FILE`: where a command's runs execute
//! (`docs/cluster.md`), shared by `calibrate`, `table1 --check` and `compare`.

use std::path::PathBuf;
use subsoil::experiment::{Executor, SlurmConfig, SlurmExecutor};

#[derive(clap::Args, Debug, Clone)]
pub struct ExecutorArgs {
    /// Where the runs execute: `local` (this machine) or `slurm` (job arrays of `subsoil
    /// run-case`, settings from --slurm-config; `docs/cluster.md`).
    #[arg(long, value_enum, default_value = "local")]
    pub executor: ExecutorKind,
    /// Slurm settings (partition, account, time limit, CPUs per task, throttle), with
    /// --executor slurm; e.g. calibration/slurm.example.json.
    #[arg(long)]
    pub slurm_config: Option<PathBuf>,
}

/// Where runs execute.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExecutorKind {
    /// This machine, in parallel.
    Local,
    /// Slurm job arrays.
    Slurm,
}

impl ExecutorArgs {
    /// The executor, checked (config file, Slurm's commands on the PATH) before anything runs.
    pub fn executor(&self) -> anyhow::Result<Executor> {
        Ok(match (self.executor, &self.slurm_config) {
            (ExecutorKind::Local, None) => Executor::Local,
            (ExecutorKind::Local, Some(_)) => {
                anyhow::bail!("--slurm-config is for --executor slurm")
            }
            (ExecutorKind::Slurm, None) => anyhow::bail!(
                "--executor slurm needs --slurm-config FILE (partition, time limit, …; see \
                 calibration/slurm.example.json)"
            ),
            (ExecutorKind::Slurm, Some(path)) => {
                let config = SlurmConfig::load(path)?;
                Executor::Slurm(SlurmExecutor::new(config).map_err(|e| {
                    anyhow::anyhow!(e).context(format!("the Slurm settings of {}", path.display()))
                })?)
            }
        })
    }
}
