//! DEM core behaviour: exact restart, thread-count and vector-path independence, guards with
//! clear errors.

use rand::SeedableRng;
use subsoil::dem::VectorUnits;
use subsoil::dem::mesh::{TriMesh, Vec3};
use subsoil::dem::simulation::{SimConfig, Simulation, time_step_from_fraction};
use subsoil::dem::surface::{Motion, MovingMesh, PlaneWall};
use subsoil::scenario::packing::{LatticeFill, fill_lattice};
use subsoil::soil::SoilModel;

fn table1() -> SoilModel {
    SoilModel::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/table1.json"),
    )
    .unwrap()
}

/// A small cohesive box of soil with a steel plate moving through it.
fn small_system() -> Simulation {
    let model = table1();
    let set = model.material_set().unwrap();
    let r = 0.004;
    let dt = time_step_from_fraction(&set, &[(0, 0.95 * r)], 0.2).unwrap();
    let mut sim = Simulation::new(
        SimConfig::new(dt, 1e-3, Vec3::repeat(-0.1), Vec3::new(0.2, 0.2, 0.4)),
        set,
    )
    .unwrap();
    let steel = model.steel_index();
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::z(), steel));
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::x(), steel));
    sim.add_wall(PlaneWall::new(
        Vec3::new(0.06, 0.06, 0.0),
        -Vec3::x(),
        steel,
    ));
    sim.add_wall(PlaneWall::new(Vec3::zeros(), Vec3::y(), steel));
    sim.add_wall(PlaneWall::new(
        Vec3::new(0.06, 0.06, 0.0),
        -Vec3::y(),
        steel,
    ));
    let fill = LatticeFill {
        lo: Vec3::repeat(0.0045),
        hi: Vec3::new(0.0555, 0.0555, 0.1),
        radius: r,
        spread: 0.05,
        material: 0,
        pitch_factor: 1.05,
        fcc_packing_fraction: None,
        max_count: 300,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    // Two layers of material, so pairs between layers use the mean rule.
    let (plo, phi) = (Vec3::new(0.02, 0.01, 0.0), Vec3::new(0.03, 0.05, 0.02));
    let clear_of_plate =
        |p: &Vec3, r: f64| (plo - p).sup(&(p - phi)).sup(&Vec3::zeros()).norm() > 1.01 * r;
    fill_lattice(&mut sim, &fill, &mut rng, clear_of_plate, |p| {
        (p.z > 0.03) as u32
    })
    .unwrap();
    for i in 0..sim.particles().len() {
        if sim.particles().tag()[i] == 1 {
            sim.set_material(i, 1).unwrap();
        }
    }
    let plate = TriMesh::cuboid(plo, phi);
    sim.add_mesh(MovingMesh::new(
        "plate",
        plate,
        steel,
        Motion::ConstantVelocity(Vec3::new(0.5, 0.0, 0.0)),
        Vec3::zeros(),
    ));
    sim
}

fn state(sim: &Simulation) -> Vec<u64> {
    let p = &sim.particles();
    p.position()
        .iter()
        .chain(p.velocity())
        .chain(p.omega())
        .flat_map(|v| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
        .collect()
}

#[test]
fn restart_continues_bit_for_bit() {
    let mut a = small_system();
    a.run(600).unwrap();
    let mut b = small_system();
    b.run(300).unwrap();
    let dir = std::env::temp_dir().join(format!("subsoil-restart-{}", std::process::id()));
    let path = dir.join("half.bed");
    b.save_checkpoint(&path).unwrap();
    let mut c = Simulation::load_checkpoint(&path).unwrap();
    c.run(300).unwrap();
    assert!(a.particles().kinetic_energy() > 0.0);
    assert_eq!(
        state(&a),
        state(&c),
        "restarted run differs from the uninterrupted one"
    );
    assert_eq!(
        a.meshes()[0].force.map(f64::to_bits),
        c.meshes()[0].force.map(f64::to_bits)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn edits_between_steps_take_effect() {
    // A step ends by kicking and drifting the particles ahead for the next one; an edit of
    // the particles in between must replace that head start.
    let mut a = small_system();
    a.run(50).unwrap();
    let mut b = a.clone();
    let kick = 0.1;
    let v = b.particles().velocity()[0] + Vec3::new(kick, 0.0, 0.0);
    b.set_velocity(0, v).unwrap();
    a.step().unwrap();
    b.step().unwrap();
    let dx = b.particles().position()[0].x - a.particles().position()[0].x;
    let expected = kick * a.config().time_step;
    assert!(
        (dx - expected).abs() < 1e-6 * expected,
        "moved {dx:e} m further, expected {expected:e} m"
    );
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = small_system();
            s.run(400).unwrap();
            // The fingerprint adds the wall and plate force records to the state.
            (state(&s), s.state_hash())
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn the_avx2_paths_give_the_portable_paths_bits() {
    let run = |units| {
        let mut s = small_system();
        s.set_vector_units(units);
        s.run(400).unwrap();
        (state(&s), s.state_hash())
    };
    let portable = run(VectorUnits::Portable);
    if !VectorUnits::Detect.avx2() {
        eprintln!("no AVX2 on this processor: both runs take the portable paths");
    }
    // Two layers (batches of one law and of mixed laws), walls and a moving plate.
    assert_eq!(run(VectorUnits::Detect), portable);
}

#[test]
fn the_state_hash_sees_a_single_bit() {
    let mut a = small_system();
    a.run(100).unwrap();
    let b = a.clone();
    assert_eq!(a.state_hash(), b.state_hash());
    let mut c = b.clone();
    let mut v = c.particles().velocity()[7];
    v.y = v.y.next_up();
    c.set_velocity(7, v).unwrap();
    assert_ne!(a.state_hash(), c.state_hash(), "a velocity one ulp off");
}

#[test]
fn corrupt_checkpoint_is_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("subsoil-corrupt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.bed");
    std::fs::write(&path, b"SUBSOIL\x01garbage").unwrap();
    let e = Simulation::load_checkpoint(&path).unwrap_err().to_string();
    assert!(e.contains("bad.bed") && e.contains("delete it"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn time_step_above_40_percent_is_refused() {
    let set = table1().material_set().unwrap();
    let e = time_step_from_fraction(&set, &[(0, 0.004)], 0.45)
        .unwrap_err()
        .to_string();
    assert!(e.contains("time_step_fraction") && e.contains("40"), "{e}");
    let dt = time_step_from_fraction(&set, &[(0, 0.004)], 0.2).unwrap();
    let mut sim = Simulation::new(
        SimConfig::new(3.0 * dt, 1e-3, Vec3::repeat(-1.0), Vec3::repeat(1.0)),
        set,
    )
    .unwrap();
    sim.add_particle(Vec3::zeros(), 0.004, 0, 0).unwrap();
    let e = sim.step().unwrap_err().to_string();
    assert!(e.contains("Rayleigh"), "{e}");
}

#[test]
fn overlapping_start_and_escape_are_reported_with_cause() {
    let set = table1().material_set().unwrap();
    let dt = time_step_from_fraction(&set, &[(0, 0.004)], 0.2).unwrap();
    let mut sim = Simulation::new(
        SimConfig::new(dt, 1e-3, Vec3::repeat(-1.0), Vec3::repeat(1.0)),
        set.clone(),
    )
    .unwrap();
    sim.add_particle(Vec3::zeros(), 0.004, 0, 0).unwrap();
    sim.add_particle(Vec3::new(0.006, 0.0, 0.0), 0.004, 0, 0)
        .unwrap();
    let e = sim.step().unwrap_err().to_string();
    assert!(e.contains("overlap") && e.contains("time step"), "{e}");

    let mut sim = Simulation::new(
        SimConfig::new(dt, 1e-3, Vec3::repeat(-0.01), Vec3::repeat(0.01)),
        set,
    )
    .unwrap();
    sim.add_particle(Vec3::zeros(), 0.004, 0, 0).unwrap();
    sim.set_velocity(0, Vec3::new(100.0, 0.0, 0.0)).unwrap();
    let e = sim.run(1000).unwrap_err().to_string();
    assert!(e.contains("left the domain"), "{e}");
}

#[test]
fn the_overlap_error_names_the_worst_pair() {
    // Three overlapping pairs far apart, 10 %, 40 % and 30 % of the radius; ids are 0..6 in
    // order. The kernel tracks the worst pair only in batches with an overlap near the limit
    // (20 %): the one reported must still be the worst of all, and a 10 % overlap alone
    // must pass.
    let set = table1().material_set().unwrap();
    let dt = time_step_from_fraction(&set, &[(0, 0.004)], 0.2).unwrap();
    let system = |overlaps: &[f64]| {
        let mut cfg = SimConfig::new(dt, 1e-3, Vec3::repeat(-1.0), Vec3::repeat(1.0));
        cfg.max_overlap_fraction = 0.2;
        cfg.gravity = Vec3::zeros();
        let mut sim = Simulation::new(cfg, set.clone()).unwrap();
        for (k, &f) in overlaps.iter().enumerate() {
            let x = 0.1 * k as f64;
            sim.add_particle(Vec3::new(x, 0.0, 0.0), 0.004, 0, 0)
                .unwrap();
            sim.add_particle(Vec3::new(x, 0.008 - f * 0.004, 0.0), 0.004, 0, 0)
                .unwrap();
        }
        sim
    };
    let e = system(&[0.1, 0.4, 0.3]).step().unwrap_err().to_string();
    assert!(e.contains("overlap by 40.0 %"), "{e}");
    let ids = |s: &Simulation| s.particles().id().to_vec();
    let sim = system(&[0.1, 0.4, 0.3]);
    let (a, b) = (ids(&sim)[2], ids(&sim)[3]);
    assert!(e.contains(&format!("particles {a} and {b} ")), "{e}");
    system(&[0.1]).step().expect("10 % is below the limit");
}

#[test]
fn plate_records_force_per_triangle_summing_to_total() {
    let mut sim = small_system();
    sim.run(1500).unwrap();
    let m = &sim.meshes()[0];
    let sum: Vec3 = m.triangle_force.iter().sum();
    assert!(m.force.norm() > 0.0, "the plate touches soil");
    assert!((sum - m.force).norm() <= 1e-9 * m.force.norm());
}

/// The force recorded on the plate (and on the walls) is exactly what the particles receive:
/// over a step, the particles' momentum changes by dt times the mean of the external forces at
/// the step's two ends (velocity Verlet), the external forces being gravity and minus the
/// recorded wall and plate forces; pair forces cancel.
#[test]
fn recorded_boundary_forces_are_the_reactions_on_the_particles() {
    let mut sim = small_system();
    sim.run(1500).unwrap();
    let external = |s: &Simulation| -> Vec3 {
        let weight: f64 = s.particles().mass().iter().sum();
        let on_walls: Vec3 = s.walls().iter().map(|w| w.force).sum();
        let on_meshes: Vec3 = s.meshes().iter().map(|m| m.force).sum();
        s.config().gravity * weight - on_walls - on_meshes
    };
    let momentum = |s: &Simulation| -> Vec3 {
        let p = s.particles();
        p.velocity().iter().zip(p.mass()).map(|(v, m)| v * *m).sum()
    };
    let dt = sim.config().time_step;
    let mut checked = 0;
    for _ in 0..50 {
        let (p0, f0) = (momentum(&sim), external(&sim));
        sim.step().unwrap();
        let (p1, f1) = (momentum(&sim), external(&sim));
        let expected = (f0 + f1) * (0.5 * dt);
        let plate = sim.meshes()[0].force;
        assert!(plate.norm() > 0.0, "the plate touches soil");
        let scale = dt * (plate.norm() + f1.norm());
        assert!(
            (p1 - p0 - expected).norm() <= 1e-9 * scale,
            "momentum change {:?} against impulse {:?}",
            p1 - p0,
            expected
        );
        checked += 1;
    }
    assert_eq!(checked, 50);
}
