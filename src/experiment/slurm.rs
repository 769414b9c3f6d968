//! Slurm job arrays as an executor (`docs/cluster.md`): one `sbatch --array` per batch, one
//! task per case (`subsoil run-case FILE`), the driver waiting on `squeue`.
//!
//! Restart-safe through one state file in the work directory (`jobs.json`, written
//! atomically): every submitted job with its cases in task order. A driver that starts again
//! first waits for its earlier jobs still queued or running, then submits only the cases that
//! are still unfinished; a case is retried until it has been submitted `max_attempts` times,
//! then reported with its last log. One driver per work directory at a time.

use super::{PendingCase, absolute, write_json_atomic};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// The cluster settings (a JSON file, e.g. `calibration/slurm.example.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmConfig {
    /// What this configuration is for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// The partition the arrays go to (`sinfo` lists them). Required.
    #[serde(default)]
    pub partition: String,
    /// The account charged, where the cluster wants one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub account: Option<String>,
    /// Wall-time limit of one task, minutes.
    #[serde(default = "default_time_limit")]
    pub time_limit_minutes: u32,
    /// CPUs of one task (its thread count; results do not depend on it).
    #[serde(default = "one")]
    pub cpus_per_task: u32,
    /// At most this many tasks of an array run at once (`--array=…%N`); none: no limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub array_throttle: Option<u32>,
    /// Submissions of one case before it is reported as failing.
    #[serde(default = "three")]
    pub max_attempts: u32,
    /// How often the driver asks `squeue`, s.
    #[serde(default = "default_poll")]
    pub poll_interval_s: f64,
    /// The `subsoil` binary the tasks run (default: the driver's own); it must be reachable from
    /// the compute nodes at this path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub program: Option<PathBuf>,
    /// Case files, task lists and logs (default: `slurm/` beside the run cache); on the shared
    /// filesystem.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub work_dir: Option<PathBuf>,
    /// Further `sbatch` arguments, as given (e.g. `["--qos=short"]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sbatch_args: Vec<String>,
}

fn default_time_limit() -> u32 {
    60
}
fn one() -> u32 {
    1
}
fn three() -> u32 {
    3
}
fn default_poll() -> f64 {
    5.0
}

impl SlurmConfig {
    /// Reads and checks a configuration file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let c: SlurmConfig = serde_json::from_str(&text).map_err(|e| Error::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        c.validate(&path.display().to_string())?;
        Ok(c)
    }

    /// Checks the settings; `source` names them in errors.
    pub fn validate(&self, source: &str) -> Result<()> {
        let bad = |field: &str, message: &str| Error::field(source, field, message);
        if self.partition.trim().is_empty() {
            return Err(bad(
                "partition",
                "is missing: name the partition the job arrays go to (`sinfo` lists them)",
            ));
        }
        if self.time_limit_minutes == 0 {
            return Err(bad("time_limit_minutes", "must be at least 1"));
        }
        if self.cpus_per_task == 0 {
            return Err(bad("cpus_per_task", "must be at least 1"));
        }
        if self.array_throttle == Some(0) {
            return Err(bad(
                "array_throttle",
                "must be at least 1 (leave it out for no limit)",
            ));
        }
        if self.max_attempts == 0 {
            return Err(bad("max_attempts", "must be at least 1"));
        }
        if !(self.poll_interval_s.is_finite() && self.poll_interval_s > 0.0) {
            return Err(bad(
                "poll_interval_s",
                "must be a positive number of seconds",
            ));
        }
        Ok(())
    }
}

/// The Slurm executor: a checked configuration and the program its tasks run.
#[derive(Debug, Clone)]
pub struct SlurmExecutor {
    config: SlurmConfig,
    program: PathBuf,
}

/// One submitted job array, as the state file keeps it.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct JobRecord {
    job_id: String,
    /// Case ids in task order (task k ran `cases[k]`).
    cases: Vec<String>,
}

/// The work directory's `jobs.json`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct JobState {
    jobs: Vec<JobRecord>,
}

impl SlurmExecutor {
    /// Checks `config` and that Slurm's commands are on the PATH, before anything is written
    /// or submitted.
    pub fn new(config: SlurmConfig) -> Result<Self> {
        config.validate("Slurm configuration")?;
        for cmd in ["sbatch", "squeue"] {
            if find_on_path(cmd).is_none() {
                return Err(Error::Cluster {
                    message: format!(
                        "no `{cmd}` on the PATH: run on a Slurm login node (Debian: apt-get \
                         install slurm-client), or use --executor local"
                    ),
                });
            }
        }
        let program = match &config.program {
            Some(p) => p.clone(),
            None => std::env::current_exe().map_err(|e| Error::Cluster {
                message: format!(
                    "cannot tell which subsoil binary the tasks should run ({e}): set `program`"
                ),
            })?,
        };
        if !program.is_file() {
            return Err(Error::field(
                "Slurm configuration",
                "program",
                format!("{} is not a file", program.display()),
            ));
        }
        Ok(SlurmExecutor { config, program })
    }

    /// The settings.
    pub fn config(&self) -> &SlurmConfig {
        &self.config
    }

    /// The work directory for a cache in `cache_dir`.
    pub fn work_dir(&self, cache_dir: &Path) -> PathBuf {
        self.config
            .work_dir
            .clone()
            .unwrap_or_else(|| cache_dir.join("slurm"))
    }

    /// The one way a method hands its missing runs to Slurm: writes each case's document as
    /// `work_dir/cases/<id>.json` (an id repeated is written once) and gets them finished
    /// ([`SlurmExecutor::run`]); `finished(id)` says when a case's result is in the cache. The
    /// method leaves out the cases it already has.
    pub fn fill<C: serde::Serialize>(
        &self,
        work_dir: &Path,
        cases: impl IntoIterator<Item = (String, C)>,
        finished: &dyn Fn(&str) -> bool,
        note: &dyn Fn(String),
    ) -> Result<()> {
        let mut pending: Vec<PendingCase> = Vec::new();
        for (id, case) in cases {
            if pending.iter().any(|p| p.id == id) {
                continue;
            }
            let path = work_dir.join("cases").join(format!("{id}.json"));
            super::write_json_atomic(&path, &case)?;
            pending.push(PendingCase { id, path });
        }
        if pending.is_empty() {
            return Ok(());
        }
        self.run(work_dir, &pending, &|c| finished(&c.id), note)
    }

    /// Gets every case of `cases` finished (`finished` says when: its result is in the cache):
    /// first waits for jobs of an earlier driver that hold any of them, then submits the
    /// unfinished ones as arrays until each is finished or has been submitted `max_attempts`
    /// times. `note` hears of each submission.
    pub fn run(
        &self,
        work_dir: &Path,
        cases: &[PendingCase],
        finished: &dyn Fn(&PendingCase) -> bool,
        note: &dyn Fn(String),
    ) -> Result<()> {
        let state_path = work_dir.join("jobs.json");
        let mut state = load_state(&state_path)?;
        let ours: HashSet<&str> = cases.iter().map(|c| c.id.as_str()).collect();
        let earlier: Vec<String> = state
            .jobs
            .iter()
            .filter(|j| j.cases.iter().any(|c| ours.contains(c.as_str())))
            .map(|j| j.job_id.clone())
            .collect();
        let live = self.live(&earlier)?;
        if !live.is_empty() {
            note(format!(
                "waiting for Slurm job(s) {} of an earlier run",
                live.join(", ")
            ));
            self.wait(&live)?;
        }
        loop {
            let todo: Vec<&PendingCase> = cases.iter().filter(|c| !finished(c)).collect();
            if todo.is_empty() {
                return Ok(());
            }
            let attempts = |id: &str| {
                state
                    .jobs
                    .iter()
                    .filter(|j| j.cases.iter().any(|c| c == id))
                    .count() as u32
            };
            let exhausted: Vec<&PendingCase> = todo
                .iter()
                .copied()
                .filter(|c| attempts(&c.id) >= self.config.max_attempts)
                .collect();
            if !exhausted.is_empty() {
                return Err(self.failure(work_dir, &state, &exhausted));
            }
            let job_id = self.submit(work_dir, state.jobs.len() + 1, &todo)?;
            note(format!(
                "submitted Slurm job array {job_id}: {} case(s); logs in {}",
                todo.len(),
                work_dir.join("logs").display()
            ));
            state.jobs.push(JobRecord {
                job_id: job_id.clone(),
                cases: todo.iter().map(|c| c.id.clone()).collect(),
            });
            write_json_atomic(&state_path, &state)?;
            self.wait(&[job_id])?;
        }
    }

    /// Submits `todo` as one array (the `seq`-th of the work directory); its job id.
    fn submit(&self, work_dir: &Path, seq: usize, todo: &[&PendingCase]) -> Result<String> {
        let lists = work_dir.join("lists");
        let logs = work_dir.join("logs");
        for d in [&lists, &logs] {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        let list = lists.join(format!("{seq:04}.txt"));
        let text: String = todo
            .iter()
            .map(|c| format!("{}\n", absolute(&c.path).display()))
            .collect();
        std::fs::write(&list, text).map_err(|e| Error::io(&list, e))?;
        let script = work_dir.join("run-case.sh");
        let body = format!(
            "#!/bin/sh\n# One task of a subsoil job array: the case on line SLURM_ARRAY_TASK_ID + 1 \
             of the list file.\nset -eu\ncase_file=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" \"$1\")\n\
             export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\nexec {} run-case \"$case_file\"\n",
            shell_quote(&absolute(&self.program).display().to_string())
        );
        std::fs::write(&script, body).map_err(|e| Error::io(&script, e))?;
        let c = &self.config;
        let throttle = c
            .array_throttle
            .map(|t| format!("%{t}"))
            .unwrap_or_default();
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable")
            .arg(format!("--array=0-{}{throttle}", todo.len() - 1))
            .arg(format!("--partition={}", c.partition))
            .arg(format!("--time={}", c.time_limit_minutes))
            .arg(format!("--cpus-per-task={}", c.cpus_per_task))
            .arg("--job-name=subsoil")
            .arg(format!("--output={}/%A_%a.out", absolute(&logs).display()));
        if let Some(a) = &c.account {
            cmd.arg(format!("--account={a}"));
        }
        cmd.args(&c.sbatch_args).arg(&script).arg(absolute(&list));
        let out = run(&mut cmd, "sbatch")?;
        let id = out.split(';').next().unwrap_or("").trim().to_string();
        if id.is_empty() || !id.chars().all(|ch| ch.is_ascii_digit()) {
            return Err(Error::Cluster {
                message: format!("sbatch printed `{}`, not a job id", out.trim()),
            });
        }
        Ok(id)
    }

    /// Of `jobs`, those with a task still queued or running.
    fn live(&self, jobs: &[String]) -> Result<Vec<String>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        // %F: the array's job id on every row of its tasks; all users' jobs, so no unknown-id
        // error for a job that has left the queue.
        let out = run(Command::new("squeue").args(["-h", "-o", "%F"]), "squeue")?;
        let queued: HashSet<&str> = out.lines().map(str::trim).collect();
        Ok(jobs
            .iter()
            .filter(|j| queued.contains(j.as_str()))
            .cloned()
            .collect())
    }

    /// Returns when no task of `jobs` is queued or running.
    fn wait(&self, jobs: &[String]) -> Result<()> {
        let pause = Duration::from_secs_f64(self.config.poll_interval_s);
        while !self.live(jobs)?.is_empty() {
            std::thread::sleep(pause);
        }
        Ok(())
    }

    /// The error for cases that kept failing: each with its last task's log and its tail.
    fn failure(&self, work_dir: &Path, state: &JobState, cases: &[&PendingCase]) -> Error {
        let mut lines = Vec::new();
        for c in cases {
            let last = state.jobs.iter().rev().find_map(|j| {
                let k = j.cases.iter().position(|x| *x == c.id)?;
                Some(work_dir.join("logs").join(format!("{}_{k}.out", j.job_id)))
            });
            let (log, tail) = match last {
                Some(p) => {
                    let tail = std::fs::read_to_string(&p)
                        .map(|t| {
                            let l: Vec<&str> = t.lines().collect();
                            l[l.len().saturating_sub(3)..].join(" / ")
                        })
                        .unwrap_or_else(|_| "no log".into());
                    (p.display().to_string(), tail)
                }
                None => ("-".into(), String::new()),
            };
            lines.push(format!(
                "  {} ({}): log {log}: {tail}",
                c.id,
                c.path.display()
            ));
        }
        Error::Cluster {
            message: format!(
                "{} case(s) did not finish after {} submission(s) each; the rest are in the cache, \
                 and rerunning the same command resubmits only these:\n{}",
                cases.len(),
                self.config.max_attempts,
                lines.join("\n")
            ),
        }
    }
}

fn load_state(path: &Path) -> Result<JobState> {
    match std::fs::read_to_string(path) {
        Ok(t) => serde_json::from_str(&t).map_err(|e| Error::Corrupt {
            file: path.display().to_string(),
            message: format!(
                "not a job state file ({e}); remove it if no job of this work directory is \
                 still queued"
            ),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(JobState::default()),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// Runs a scheduler command; its standard output, or an error with its standard error.
fn run(cmd: &mut Command, name: &str) -> Result<String> {
    let out = cmd.output().map_err(|e| Error::Cluster {
        message: format!("cannot run `{name}`: {e}"),
    })?;
    if !out.status.success() {
        return Err(Error::Cluster {
            message: format!(
                "`{name}` failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn find_on_path(cmd: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH")?)
        .map(|d| d.join(cmd))
        .find(|p| p.is_file())
}

/// `s` in single quotes for sh.
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(text: &str) -> Result<SlurmConfig> {
        let c: SlurmConfig = serde_json::from_str(text).map_err(|e| Error::Parse {
            file: "t.json".into(),
            message: e.to_string(),
        })?;
        c.validate("t.json")?;
        Ok(c)
    }

    #[test]
    fn a_config_needs_a_partition_and_sane_limits() {
        let c = config(r#"{"partition": "short"}"#).unwrap();
        assert_eq!(
            (c.time_limit_minutes, c.cpus_per_task, c.max_attempts),
            (60, 1, 3)
        );
        let e = config("{}").unwrap_err().to_string();
        assert!(e.contains("partition") && e.contains("sinfo"), "{e}");
        let e = config(r#"{"partition": "p", "array_throttle": 0}"#).unwrap_err();
        assert_eq!(e.field_path(), Some("array_throttle"));
        let e = config(r#"{"partition": "p", "colour": 1}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("colour"), "{e}");
    }

    #[test]
    fn quoting_survives_a_quote() {
        assert_eq!(shell_quote("/a b/it's"), r"'/a b/it'\''s'");
    }
}
