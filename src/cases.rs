//! The case kinds a cluster task runs (`subsoil run-case FILE`, `docs/cluster.md`): each
//! method that sends runs to an executor registers its case file's `format` and the function
//! that runs one, here, in one table. A task reads the file's `format` and runs that kind.

use crate::calibration::case::{CASE_FORMAT, CaseOutcome, run_case_file};
use crate::error::{Error, Result};
use crate::scenario::soil_bin::study::{PASS_FORMAT, StudyEvent, run_pass_case_file};
use crate::search::design_search::{SEARCH_CASE_FORMAT, run_search_case};
use std::path::Path;

/// One registered kind: the `format` its case files carry, what it is, and how one runs
/// (lines for the task's log go to the callback, warnings marked so; the result is a
/// one-line report).
pub struct CaseKind {
    /// The `format` field of its case files.
    pub format: &'static str,
    /// What a case of this kind is.
    pub what: &'static str,
    /// Runs one case file.
    pub run: fn(&Path, &dyn Fn(String)) -> Result<String>,
}

/// Every kind this build runs.
pub const KINDS: [CaseKind; 3] = [
    CaseKind {
        format: CASE_FORMAT,
        what: "a calibration run (a virtual test of one soil model, layer and seed)",
        run: run_calibration,
    },
    CaseKind {
        format: PASS_FORMAT,
        what: "a tool pass of a comparison",
        run: run_pass,
    },
    CaseKind {
        format: SEARCH_CASE_FORMAT,
        what: "an evaluation of the design search",
        run: run_search,
    },
];

/// Runs the case file at `path` by the kind its `format` names; returns the kind's report.
pub fn run_case(path: &Path, log: &dyn Fn(String)) -> Result<String> {
    #[derive(serde::Deserialize)]
    struct Format {
        format: String,
    }
    let format: Format = crate::io::json::read_json(path)?;
    let kind = KINDS
        .iter()
        .find(|k| k.format == format.format)
        .ok_or_else(|| Error::Input {
            file: path.display().to_string(),
            message: format!(
                "case format `{}`; this build runs {} (submit with the same build)",
                format.format,
                KINDS
                    .iter()
                    .map(|k| format!("`{}`", k.format))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        })?;
    (kind.run)(path, log)
}

fn run_calibration(path: &Path, log: &dyn Fn(String)) -> Result<String> {
    // A failure the inputs determine is a result: cached, and the task succeeds.
    Ok(
        match run_case_file(path, &|w| log(format!("warning: {w}")))? {
            CaseOutcome::Value(v, true) => format!("{v} (already in the cache)"),
            CaseOutcome::Value(v, false) => format!("{v}"),
            CaseOutcome::Failed(why) => format!("failed (cached): {why}"),
        },
    )
}

fn run_pass(path: &Path, log: &dyn Fn(String)) -> Result<String> {
    run_pass_case_file(path, |e: StudyEvent<'_>| match e {
        StudyEvent::Note(n) => log(n),
        StudyEvent::Warning(w) => log(format!("warning: {w}")),
        _ => {}
    })
}

fn run_search(path: &Path, _: &dyn Fn(String)) -> Result<String> {
    run_search_case(path)?;
    Ok("evaluated".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_has_its_own_format_and_an_unknown_one_is_refused_by_name() {
        let mut formats: Vec<_> = KINDS.iter().map(|k| k.format).collect();
        formats.sort_unstable();
        formats.dedup();
        assert_eq!(formats.len(), KINDS.len());
        let dir = std::env::temp_dir().join(format!("subsoil-cases-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("case.json");
        std::fs::write(&file, r#"{ "format": "subsoil-teapot/9" }"#).unwrap();
        let e = run_case(&file, &|_| {}).unwrap_err().to_string();
        assert!(
            e.contains("subsoil-teapot/9") && e.contains(PASS_FORMAT),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
