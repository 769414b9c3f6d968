//! The command line: parses arguments, calls the library, prints tables or JSON. Thin by
//! design; `anyhow` lives here and only here.

mod bed;
mod bench;
mod blade;
mod calibrate;
mod controls;
mod design;
mod draft_model;
mod executor;
mod inspect;
mod optimise;
mod repose;
mod run_case;
mod shear;
mod steady;
mod table1;
mod till;
mod verify;

use clap::{Parser, Subcommand};

/// subsoil — design soil-engaging tools with DEM.
#[derive(Parser, Debug)]
#[command(name = "subsoil", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the verification suite (Chung & Ooi, JKR, statics) and write results/verification.csv.
    Verify(verify::VerifyArgs),
    /// Pull one design through the soil bin at one speed: draft, disturbance, plots, VTK.
    Till(till::TillArgs),
    /// The study's comparison: CSS, CBSH, CBSA at 3, 5, 7 km/h on one shared bed (the main job).
    Compare(till::CompareArgs),
    /// Judge finished passes by the steady rule: a table and a plot of the draft along travel.
    Steady(steady::SteadyArgs),
    /// Positive controls: does a finished comparison rank depth, tine width and lift angle the known way?
    Controls(controls::ControlsArgs),
    /// Virtual angle-of-repose test of one layer by metered pour (funnel or lifted cylinder): outcome, silhouette angle, PNG, VTK.
    Repose(repose::ReposeArgs),
    /// Virtual direct-shear box of one soil layer: Mohr–Coulomb c and φ (curves, plots, result.json).
    Shear(shear::ShearArgs),
    /// Design search: minimise simulated draft over groove angle, groove spacing and edge scaling.
    Optimise(optimise::OptimiseArgs),
    /// Calibrate a soil layer (or a measured profile) from a measured response: DOE, response surface, inverse solve, interval.
    Calibrate(calibrate::CalibrateArgs),
    /// Print Table 1 from the material file; --check runs the funnel round trip.
    Table1(table1::Table1Args),
    /// Prepare (or show) the settled three-layer soil bed of a preset.
    Bed(bed::BedArgs),
    /// Subsoiler designs: show a summary, export STL and a drawing.
    #[command(subcommand)]
    Design(design::DesignCommand),
    /// Particle-steps per second on the peer's benchmark bed (settled and with a dragged plate).
    Bench(bench::BenchArgs),
    /// How much of a saved bed or pass checkpoint is moving, by slab along travel.
    Inspect(inspect::InspectArgs),
    /// Run one case of a cluster batch into its shared cache (what a Slurm task runs).
    RunCase(run_case::RunCaseArgs),
    /// Analytic draft of a design from the soil's own c and φ (McKyes wedge, Godwin–Spoor crescents), by speed and component.
    DraftModel(draft_model::DraftModelArgs),
    /// The 2-D blade check: DEM force per metre of flat blades against McKyes' plane-strain wedge.
    BladeCheck(blade::BladeArgs),
}

/// Entry point of the binary.
pub fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Verify(a) => verify::run(a),
        Command::Bench(a) => bench::run(a),
        Command::RunCase(a) => run_case::run(a),
        Command::Bed(a) => bed::run(a),
        Command::Optimise(a) => optimise::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Table1(a) => table1::run(a),
        Command::Repose(a) => repose::run(a),
        Command::Shear(a) => shear::run(a),
        Command::Till(a) => till::run(a),
        Command::Compare(a) => till::compare(a),
        Command::Steady(a) => steady::run(a),
        Command::Controls(a) => controls::run(a),
        Command::Design(c) => design::run(c),
        Command::DraftModel(a) => draft_model::run(a),
        Command::BladeCheck(a) => blade::run(a),
        Command::Inspect(a) => inspect::run(a),
    }
}

/// Says on stderr when an input is read from the binary's built-in defaults
/// ([`subsoil::io::builtin`]) because no file of that name is in the working folder.
pub(crate) fn note_source(path: &std::path::Path) {
    if !path.exists() && subsoil::io::builtin::builtin(path).is_some() {
        let here = std::env::current_dir().map_or_else(|_| ".".into(), |d| d.display().to_string());
        eprintln!(
            "{}: not in {here}, using the built-in default",
            path.display()
        );
    }
}

/// A progress bar on stderr in the house style.
pub(crate) fn progress_bar(len: u64, unit: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template(&format!(
        "{{spinner}} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} {unit} {{msg}} (ETA {{eta}})"
    ))
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    pb.set_style(style);
    pb.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    pb
}

/// A library [`Event`](subsoil::observe::Event) on `pb` (progress) or above it (notes, warnings).
pub(crate) fn log_event(pb: &indicatif::ProgressBar, e: &subsoil::observe::Event) {
    use subsoil::observe::Event;
    match e {
        Event::Progress {
            done,
            total,
            status,
        } => {
            if pb.length() != Some(1000) {
                pb.set_length(1000);
            }
            pb.set_position((1000.0 * (done / total).clamp(0.0, 1.0)) as u64);
            pb.set_message(status.clone());
        }
        Event::Note(m) => pb.suspend(|| eprintln!("note: {m}")),
        Event::Warning(m) => pb.suspend(|| eprintln!("warning: {m}")),
    }
}
