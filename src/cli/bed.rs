//! `subsoil bed`: prepare (or show) the settled soil bed of a preset.

use anyhow::Context;
use std::path::PathBuf;
use subsoil::observe::Event;
use subsoil::scenario::soil_bin::bed::{Bed, LayerReport, prepared_bed};
use subsoil::scenario::soil_bin::spec::BinSpec;

#[derive(clap::Args, Debug)]
pub struct BedArgs {
    /// Preset of the bin file: quick, standard, paper (or tiny, for tests).
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// Bin definition.
    #[arg(long, default_value = "calibration/soil_bin.json")]
    pub bin: PathBuf,
    /// Seed of the particle placement [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Soil model to fill the bin with instead of the preset's (e.g. a file written by
    /// `subsoil calibrate`); the bed and results go under `<preset>+<file stem>`.
    #[arg(long)]
    pub soil: Option<PathBuf>,
    /// Where beds are kept.
    #[arg(long, default_value = "results/beds")]
    pub beds: PathBuf,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
}

impl BedArgs {
    /// The seed asked for, 1 when none was.
    pub fn seed(&self) -> u64 {
        self.seed.unwrap_or(1)
    }
}

/// Loads the preset and returns its (cached or freshly prepared) bed, with a progress bar.
pub fn bed_for(a: &BedArgs) -> anyhow::Result<(BinSpec, Bed)> {
    let spec = spec_for(a)?;
    let bed = bed_of(a, &spec, a.seed())?;
    Ok((spec, bed))
}

/// The preset the arguments name, with `--soil`'s model where given.
pub fn spec_for(a: &BedArgs) -> anyhow::Result<BinSpec> {
    super::note_source(&a.bin);
    let mut spec = BinSpec::load(&a.bin, &a.preset)?;
    super::note_source(&spec.bed.soil_model_path);
    if let Some(soil) = &a.soil {
        spec = spec.with_soil_model(soil)?;
        eprintln!("soil model {} (preset {})", soil.display(), spec.name());
    }
    Ok(spec)
}

/// The bed of `spec` (the preset `a` names) and `seed`.
pub fn bed_of(a: &BedArgs, spec: &BinSpec, seed: u64) -> anyhow::Result<Bed> {
    let pb = super::progress_bar(1000, "‰ of the stage");
    pb.set_message(format!("preparing the {} bed (seed {seed})", a.preset));
    let bed = prepared_bed(&spec.bed, seed, &a.beds, |e: Event| {
        super::log_event(&pb, &e)
    })
    .with_context(|| format!("preparing the {} bed", a.preset))?;
    pb.finish_and_clear();
    Ok(bed)
}

/// What `subsoil bed --json` prints.
#[derive(serde::Serialize)]
struct BedDoc<'a> {
    preset: &'a str,
    seed: u64,
    particles: usize,
    bed_depth_m: f64,
    settle_time_s: f64,
    layers: &'a [LayerReport],
    path: PathBuf,
}

pub fn run(a: BedArgs) -> anyhow::Result<()> {
    let (_, bed) = bed_for(&a)?;
    if a.json {
        let doc = BedDoc {
            preset: &a.preset,
            seed: a.seed(),
            particles: bed.sim.particles().len(),
            bed_depth_m: bed.bed_depth_m,
            settle_time_s: bed.settle_time_s,
            layers: &bed.layers,
            path: Bed::cache_path(&a.beds, &bed.spec.name, a.seed()),
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "bed {} (seed {}): {} particles, depth {:.0} mm, settled {:.2} s, saved to {}",
            bed.spec.name,
            a.seed(),
            bed.sim.particles().len(),
            bed.bed_depth_m * 1e3,
            bed.settle_time_s,
            Bed::cache_path(&a.beds, &bed.spec.name, a.seed()).display()
        );
        println!(
            "{:<14} {:>9} {:>16} {:>14} {:>14}",
            "layer", "particles", "depth (mm)", "target kg/m3", "achieved kg/m3"
        );
        for l in &bed.layers {
            println!(
                "{:<14} {:>9} {:>7.0} – {:<7.0} {:>14.0} {:>14.0}",
                l.name,
                l.particles,
                l.depth_m.0 * 1e3,
                l.depth_m.1 * 1e3,
                l.target_bulk_density_kg_m3,
                l.bulk_density_kg_m3
            );
        }
    }
    Ok(())
}
