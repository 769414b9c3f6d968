//! Sleeping particles (`subsoil::dem::sleep`): with no sleeper a run is the awake run bit for
//! bit; sleepers do not move; a plate wakes the particles it reaches; results do not depend on
//! the thread count or a restart.

use std::path::PathBuf;
use std::sync::OnceLock;
use subsoil::dem::mesh::{TriMesh, Vec3};
use subsoil::dem::simulation::Simulation;
use subsoil::dem::sleep::SleepSettings;
use subsoil::dem::surface::{Motion, MovingMesh};
use subsoil::scenario::bench_bed;
use subsoil::soil::SoilModel;

const PARTICLES: usize = 800;

fn table1() -> SoilModel {
    SoilModel::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/table1.json"),
    )
    .unwrap()
}

/// A settled bed of 800 Table 1 grains (4 mm) in the bench's box, made once per test run.
fn bed() -> Simulation {
    static BED: OnceLock<Simulation> = OnceLock::new();
    BED.get_or_init(|| {
        let dir: PathBuf =
            std::env::temp_dir().join(format!("subsoil-sleep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let sim = bench_bed::settled_bed(&table1(), PARTICLES, 5, &dir, |_| ()).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        sim
    })
    .clone()
}

/// Sleep after 50 calm steps (the default thresholds otherwise).
fn settings() -> SleepSettings {
    SleepSettings {
        calm_steps: 50,
        ..SleepSettings::default()
    }
}

fn steps(sim: &Simulation, seconds: f64) -> u64 {
    (seconds / sim.config().time_step).round() as u64
}

fn top(sim: &Simulation) -> f64 {
    sim.particles()
        .position
        .iter()
        .map(|x| x.z)
        .fold(f64::MIN, f64::max)
}

/// A 40 × 40 mm steel plate 8 mm above the bed, pressed down at 0.2 m/s; its vertical force
/// averaged over its last `window` seconds of `seconds`.
fn pressed(mut sim: Simulation, sleep: bool, seconds: f64, window: f64) -> (f64, Simulation) {
    if sleep {
        sim.set_sleep(Some(settings())).unwrap();
    }
    let (lo, hi) = bed_extent(&sim);
    let c = (lo + hi) / 2.0;
    let z0 = top(&sim) + 0.008;
    let plate = TriMesh::cuboid(
        Vec3::new(c.x - 0.02, c.y - 0.02, z0),
        Vec3::new(c.x + 0.02, c.y + 0.02, z0 + 0.01),
    );
    let steel = table1().steel_index();
    sim.add_mesh(MovingMesh::new(
        "plate",
        plate,
        steel,
        Motion::ConstantVelocity(Vec3::new(0.0, 0.0, -0.2)),
        c,
    ));
    let (total, tail) = (steps(&sim, seconds), steps(&sim, window));
    sim.run(total - tail).unwrap();
    let mut sum = 0.0;
    for _ in 0..tail {
        sim.step().unwrap();
        sum += sim.meshes()[0].force.z;
    }
    (sum / tail as f64, sim)
}

fn bed_extent(sim: &Simulation) -> (Vec3, Vec3) {
    let p = &sim.particles().position;
    let lo = p.iter().fold(Vec3::repeat(f64::MAX), |a, x| a.inf(x));
    let hi = p.iter().fold(Vec3::repeat(f64::MIN), |a, x| a.sup(x));
    (lo, hi)
}

fn bits(sim: &Simulation) -> Vec<u64> {
    let p = sim.particles();
    p.position
        .iter()
        .chain(&p.velocity)
        .chain(&p.omega)
        .chain(&p.force)
        .flat_map(|v| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
        .collect()
}

#[test]
fn with_no_particle_asleep_a_run_is_the_awake_run_bit_for_bit() {
    let never = SleepSettings {
        calm_steps: u32::MAX,
        ..settings()
    };
    let (mut awake, mut sleepy) = (bed(), bed());
    sleepy.set_sleep(Some(never)).unwrap();
    awake.run(300).unwrap();
    sleepy.run(300).unwrap();
    assert_eq!(sleepy.asleep_count(), 0);
    assert!(bits(&awake) == bits(&sleepy));
}

#[test]
fn sleepers_stay_exactly_where_they_fell_asleep() {
    let mut sim = bed();
    sim.set_sleep(Some(settings())).unwrap();
    let n = steps(&sim, 0.03);
    sim.run(n).unwrap();
    let before: Vec<bool> = (0..PARTICLES).map(|i| sim.is_asleep(i)).collect();
    let x0 = sim.particles().position.clone();
    // Fewer steps than a window: a particle asleep at both ends slept throughout.
    sim.run(40).unwrap();
    let still: Vec<usize> = (0..PARTICLES)
        .filter(|&i| before[i] && sim.is_asleep(i))
        .collect();
    assert!(still.len() >= 10, "{} asleep throughout", still.len());
    for &i in &still {
        assert_eq!(
            sim.particles().position[i],
            x0[i],
            "particle {i} moved asleep"
        );
        assert_eq!(sim.particles().velocity[i], Vec3::zeros());
    }
}

#[test]
fn a_plate_wakes_the_particles_it_reaches() {
    let (_, sim) = pressed(bed(), true, 0.08, 0.005);
    let plate = &sim.meshes()[0].mesh;
    let (lo, hi) = plate.bounding_box();
    let r = sim.particles().radius_range().1;
    let near: Vec<usize> = (0..PARTICLES)
        .filter(|&i| {
            let x = sim.particles().position[i];
            (lo - x).sup(&(x - hi)).sup(&Vec3::zeros()).norm() < 1.5 * r
        })
        .collect();
    assert!(near.len() > 10, "{} particles at the plate", near.len());
    assert!(near.iter().all(|&i| !sim.is_asleep(i)));
    assert!(
        sim.asleep_count() > 0,
        "away from the plate some still sleep"
    );
}

#[test]
fn sleeping_results_do_not_depend_on_thread_count_or_a_restart() {
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut sim = bed();
                sim.set_sleep(Some(settings())).unwrap();
                let n = steps(&sim, 0.03);
                sim.run(n).unwrap();
                sim
            })
    };
    let (one, two) = (run(1), run(2));
    assert!(one.asleep_count() > 0);
    assert_eq!(one.state_hash(), two.state_hash());
    // Restart mid-way through the waking: the same state as the run that went on.
    let dir = std::env::temp_dir().join(format!("subsoil-sleep-restart-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mid.state");
    one.save_checkpoint(&path).unwrap();
    let mut restarted = Simulation::load_checkpoint(&path).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(restarted.state_hash(), one.state_hash());
    let mut cont = one;
    let n = steps(&cont, 0.01);
    cont.run(n).unwrap();
    restarted.run(n).unwrap();
    assert_eq!(restarted.state_hash(), cont.state_hash());
    assert_eq!(restarted.asleep_count(), cont.asleep_count());
}
