//! `subsoil verify`.

use anyhow::Context;
use std::path::PathBuf;
use subsoil::verification::CaseResult;

#[derive(clap::Args, Debug)]
pub struct VerifyArgs {
    /// Print one JSON document on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Where to write the CSV table.
    #[arg(long, default_value = "results/verification.csv")]
    csv: PathBuf,
}

/// What `subsoil verify --json` prints.
#[derive(serde::Serialize)]
struct VerifyDoc<'a> {
    passed: usize,
    total: usize,
    cases: &'a [CaseResult],
}

pub fn run(a: VerifyArgs) -> anyhow::Result<()> {
    let cases = subsoil::verification::run_all().context("verification suite")?;
    if let Some(dir) = a.csv.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut w =
        csv::Writer::from_path(&a.csv).with_context(|| format!("writing {}", a.csv.display()))?;
    for c in &cases {
        w.serialize(c)?;
    }
    w.flush()?;
    let passed = cases.iter().filter(|c| c.pass).count();
    if a.json {
        let doc = VerifyDoc {
            passed,
            total: cases.len(),
            cases: &cases,
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "{:<58} {:>13} {:>13} {:>9}  result",
            "case", "expected", "got", "error"
        );
        for c in &cases {
            println!(
                "{:<58} {:>13.6e} {:>13.6e} {:>9.2e}  {}",
                c.name,
                c.expected,
                c.got,
                c.rel_error,
                if c.pass { "pass" } else { "FAIL" }
            );
        }
        println!(
            "\n{passed} of {} cases pass; table written to {}",
            cases.len(),
            a.csv.display()
        );
    }
    if passed != cases.len() {
        anyhow::bail!("{} verification case(s) failed", cases.len() - passed);
    }
    Ok(())
}
