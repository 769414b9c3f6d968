//! `subsoil controls`: the positive controls' verdicts from a finished comparison
//! (`docs/validation.md#positive-controls`).

use std::path::PathBuf;
use subsoil::scenario::soil_bin::controls::{ControlPlan, assess, markdown, write_report};

#[derive(clap::Args, Debug)]
pub struct ControlsArgs {
    /// Control plan: the factors, their known direction and one design file per level.
    #[arg(long, default_value = "designs/controls/plan.json")]
    plan: PathBuf,
    /// The comparison's output folder holding every level's case (as
    /// scripts/validation/positive_controls.sh writes it); controls.md, controls.json and
    /// controls.png are written there.
    #[arg(long, default_value = "results/validation/controls/standard")]
    results: PathBuf,
    /// Print the report as JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

pub fn run(a: ControlsArgs) -> anyhow::Result<()> {
    let plan = ControlPlan::load(&a.plan)?;
    let report = assess(&plan, &a.results)?;
    write_report(&a.results, &report)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", markdown(&report));
    }
    eprintln!(
        "controls.md, controls.json, controls.png in {}",
        a.results.display()
    );
    Ok(())
}
