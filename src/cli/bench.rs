//! `subsoil bench`.

use anyhow::Context;
use std::path::PathBuf;
use subsoil::dem::VectorUnits;
use subsoil::dem::contact::mindlin::TangentialModel;
use subsoil::scenario::bench_bed;
use subsoil::soil::SoilModel;

/// A benchmark case.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchCase {
    /// The settled bed, nothing moving.
    Settled,
    /// A plate dragged through the bed at 5 km/h.
    Plate,
}

impl BenchCase {
    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            BenchCase::Settled => "settled",
            BenchCase::Plate => "plate",
        }
    }
}

/// A benchmark contact model.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchModel {
    /// Hertz–Mindlin + JKR with the soil's surface energy.
    Jkr,
    /// Hertz–Mindlin, surface energy 0.
    Hm,
    /// Plain Hertz–Mindlin: no cohesion, no rolling friction, walls and plate of the soil's own
    /// material (the cross-code check of the plate force, `scripts/liggghts/plate_hm.sh`).
    Plain,
}

/// Which vector paths a bench run takes.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchVector {
    /// AVX2 where the processor has it.
    Detect,
    /// The portable paths only.
    Portable,
}

impl BenchVector {
    fn units(self) -> VectorUnits {
        match self {
            BenchVector::Detect => VectorUnits::Detect,
            BenchVector::Portable => VectorUnits::Portable,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Print one JSON document (an array of configurations) on stdout.
    #[arg(long)]
    json: bool,
    /// Bed size(s), particles (the peer deck has 20000 and 80000).
    #[arg(long, value_delimiter = ',', default_value = "20000")]
    particles: Vec<usize>,
    /// Thread count(s).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Timed steps (default: 3000 for ≤ 20k particles, 1500 above, as the peer deck).
    #[arg(long)]
    steps: Option<u64>,
    /// Untimed warm-up steps.
    #[arg(long, default_value_t = 300)]
    warmup: u64,
    /// Cases.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "settled,plate"
    )]
    cases: Vec<BenchCase>,
    /// Contact models.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "jkr,hm")]
    models: Vec<BenchModel>,
    /// Soil model (the plough layer is used).
    #[arg(long, default_value = "calibration/table1.json")]
    material: PathBuf,
    /// Where settled beds are cached.
    #[arg(long, default_value = "results/beds")]
    beds: PathBuf,
    /// Use the peer's own settled bed instead of ours: its plain particle list
    /// (`bed_<size>.dump` in the peer deck's work folder, e.g. /tmp/liggghts-bench/bed_80k.dump).
    /// May be repeated; replaces --particles.
    #[arg(long)]
    peer_bed: Vec<PathBuf>,
    /// Seed of the bed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Vector paths: `detect` (AVX2 where the processor has it), `portable`, or both to
    /// compare (the state hashes must agree).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "detect")]
    vector: Vec<BenchVector>,
    /// Tangential contact model: `edem` (ours, the default) or `liggghts-history` (LIGGGHTS's
    /// `tangential history` rule, for the cross-code check; every contact takes the scalar law,
    /// so it is slower), or both to compare.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "edem")]
    tangential: Vec<BenchTangential>,
}

/// The tangential contact model of a bench run (`dem::contact::mindlin::TangentialModel`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BenchTangential {
    Edem,
    LiggghtsHistory,
}

impl BenchTangential {
    fn model(self) -> TangentialModel {
        match self {
            BenchTangential::Edem => TangentialModel::Edem,
            BenchTangential::LiggghtsHistory => TangentialModel::LiggghtsHistory,
        }
    }

    /// The suffix of the model's name in the results.
    fn suffix(self) -> &'static str {
        match self {
            BenchTangential::Edem => "",
            BenchTangential::LiggghtsHistory => "+liggghts-tangential",
        }
    }
}

/// Where a bench bed comes from.
enum Bed {
    /// Ours, prepared (or cached) for this many particles.
    Ours(usize),
    /// The peer's, read from its dump.
    Peer(PathBuf),
}

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    let model = SoilModel::load(&a.material)?;
    let mut hm = model.clone();
    hm.layers[0].soil_soil.surface_energy_j_m2 = 0.0;
    let plain = bench_bed::plain_hertz_mindlin(&model);
    let mut results = Vec::new();
    let beds: Vec<Bed> = if a.peer_bed.is_empty() {
        a.particles.iter().map(|&n| Bed::Ours(n)).collect()
    } else {
        a.peer_bed.iter().cloned().map(Bed::Peer).collect()
    };
    for source in beds {
        let bed = match &source {
            Bed::Ours(n) => {
                let pb = super::progress_bar(1000, "‰ of 1 s settle");
                pb.set_message(format!("preparing the {n}-particle bed"));
                let bed = bench_bed::settled_bed(&model, *n, a.seed, &a.beds, |e| {
                    super::log_event(&pb, &e)
                })
                .with_context(|| format!("preparing the {n}-particle bench bed"))?;
                pb.finish_and_clear();
                bed
            }
            Bed::Peer(path) => bench_bed::bed_from_dump(&model, path)
                .with_context(|| format!("reading the peer bed {}", path.display()))?,
        };
        let n = bed.particles().len();
        let label = match &source {
            Bed::Ours(_) => "subsoil".to_string(),
            Bed::Peer(path) => path.display().to_string(),
        };
        let steps = a.steps.unwrap_or(if n <= 20_000 { 3000 } else { 1500 });
        for case in &a.cases {
            for m in &a.models {
                let (soil, name) = match m {
                    BenchModel::Jkr => (&model, bench_bed::model_name(true)),
                    BenchModel::Hm => (&hm, bench_bed::model_name(false)),
                    BenchModel::Plain => (&plain, "hm-plain"),
                };
                for ((&t, &v), &tangential) in a
                    .threads
                    .iter()
                    .flat_map(|t| a.vector.iter().map(move |v| (t, v)))
                    .flat_map(|tv| a.tangential.iter().map(move |m| (tv, m)))
                {
                    let mut sim = bed.clone();
                    sim.set_vector_units(v.units());
                    sim.set_materials(soil.material_set()?)?;
                    sim.set_tangential_model(tangential.model());
                    let name = format!("{name}{}", tangential.suffix());
                    if *case == BenchCase::Plate {
                        bench_bed::add_plate(&mut sim, soil.steel_index())?;
                    }
                    let r = bench_bed::time_steps(
                        &mut sim,
                        a.warmup,
                        steps,
                        t,
                        &name,
                        case.name(),
                        &label,
                    )?;
                    if !a.json {
                        println!(
                            "{:>7} particles  {:>2} thread(s)  {:<8} {:<11} {:<8} {:>6} steps  {:>7.2} s  {:>6.2} M particle-steps/s  {:.2} pairs, {:.2} contacts per particle  state {}",
                            r.particles,
                            r.threads,
                            r.case,
                            r.model,
                            r.vector_path,
                            r.steps,
                            r.wall_s,
                            r.particle_steps_per_s / 1e6,
                            r.pairs_per_particle,
                            r.contacts_per_particle,
                            r.state_hash
                        );
                        if let Some(f) = &r.tool_force_x_n {
                            println!(
                                "{:>7} plate force along travel {:.3} ± {:.3} N (batch-means SE, {} batches)",
                                "", f.mean, f.se, f.batches
                            );
                        }
                    }
                    results.push(r);
                }
            }
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
    }
    Ok(())
}
