//! Soil-bin scenario on the `tiny` preset: bed densities and bands, tool-pass behaviour,
//! and clear errors on bad input; the design search (`design_search`) on the same bed.
//!
//! One test binary for both, so the tiny bed is prepared once (it is the largest cost of either).

mod design_search;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use subsoil::dem::contact::rolling::RollingModel;
use subsoil::dem::mesh::{TriMesh, Vec3};
use subsoil::design::{ToolPart, build_tool, load_design};
use subsoil::scenario::soil_bin::bed::{Bed, MARKER_BIT, layer_of, prepared_bed};
use subsoil::scenario::soil_bin::outputs::{FinishedCase, finished_case, write_forces_csv};
use subsoil::scenario::soil_bin::spec::{BinSpec, PassSettings};
use subsoil::scenario::soil_bin::symmetry::SymmetryWall;
use subsoil::scenario::soil_bin::tool_pass::{
    PassEnd, PassEvent, PassIdentity, PassKey, TillOutcome, TillResult, pass_identity, pass_inputs,
    run_tool_pass,
};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn bed() -> &'static Bed {
    static BED: OnceLock<Bed> = OnceLock::new();
    BED.get_or_init(|| prepared_bed(&spec().bed, 7, &bed_dir(), |_| {}).unwrap())
}

/// The `tiny` preset.
fn spec() -> &'static BinSpec {
    static SPEC: OnceLock<BinSpec> = OnceLock::new();
    SPEC.get_or_init(|| BinSpec::load(&root().join("calibration/soil_bin.json"), "tiny").unwrap())
}

/// The `tiny` preset's pass settings.
fn tiny_pass() -> PassSettings {
    spec().pass.clone()
}

/// Where the shared bed is saved; the design search reads it from here too.
fn bed_dir() -> PathBuf {
    std::env::temp_dir().join(format!("subsoil-bin-test-{}", std::process::id()))
}

#[test]
fn saved_bed_loads_back_identical() {
    let bed = bed();
    let loaded = Bed::load(&Bed::cache_path(&bed_dir(), "tiny", 7)).unwrap();
    assert_eq!(loaded.sim.particles().len(), bed.sim.particles().len());
    assert_eq!(
        loaded.sim.particles().position(),
        bed.sim.particles().position()
    );
    assert_eq!(loaded.model, bed.model);
}

/// A vertical steel plate 10 mm thick, `width` wide, reaching `depth` below the surface.
fn plate(width: f64, depth: f64) -> TriMesh {
    TriMesh::cuboid(
        Vec3::new(-0.01, -0.5 * width, -depth),
        Vec3::new(0.0, 0.5 * width, 0.08),
    )
}

fn pass(mesh: &TriMesh, depth: f64, speed: f64) -> TillOutcome {
    pass_on(bed(), &tiny_pass(), mesh, &[], depth, speed).unwrap()
}

/// A quiet pass of `mesh` (its triangles labelled by `parts`, or none) through `bed`.
fn pass_on(
    bed: &Bed,
    settings: &PassSettings,
    mesh: &TriMesh,
    parts: &[ToolPart],
    depth: f64,
    speed: f64,
) -> subsoil::Result<TillOutcome> {
    let mut quiet = |_: PassEvent<'_>| {};
    run_tool_pass(
        bed, settings, "plate", mesh, parts, depth, speed, None, &mut quiet,
    )
}

#[test]
fn a_pass_is_reused_only_for_the_same_inputs() {
    // What `till` and `compare` compare with a finished pass before reusing it.
    let bed = bed();
    let mesh = plate(0.1, 0.06);
    let tiny = tiny_pass();
    let key =
        |bed: &Bed, pass: &PassSettings, name: &str, mesh: &TriMesh, depth: f64, speed: f64| {
            pass_inputs(bed, pass, name, mesh, depth, speed)
        };
    let base = key(bed, &tiny, "plate", &mesh, 0.06, 5.0);
    assert_eq!(base, key(bed, &tiny, "plate", &mesh.clone(), 0.06, 5.0));
    let mut edited = mesh.clone();
    edited.vertices[3].z += 1e-4;
    let mut rebuilt = bed.clone();
    let v = rebuilt.sim.particles().velocity()[0] + Vec3::new(1e-9, 0.0, 0.0);
    rebuilt.sim.set_velocity(0, v).unwrap();
    for (what, other) in [
        (
            "tool geometry",
            key(bed, &tiny, "plate", &edited, 0.06, 5.0),
        ),
        ("tool name", key(bed, &tiny, "plate 2", &mesh, 0.06, 5.0)),
        ("depth", key(bed, &tiny, "plate", &mesh, 0.061, 5.0)),
        ("speed", key(bed, &tiny, "plate", &mesh, 0.06, 5.5)),
        ("bed", key(&rebuilt, &tiny, "plate", &mesh, 0.06, 5.0)),
    ] {
        assert_ne!(base, other, "a changed {what} must not reuse the pass");
    }
    // The key is the preset's content, not its name: a preset of the same values shares the
    // pass, one value changed (a pass setting or a bed value) does not.
    let mut renamed = bed.clone();
    renamed.spec.name = "tiny-copy".into();
    renamed.spec.preset.note = "another note".into();
    assert_eq!(base, key(&renamed, &tiny, "plate", &mesh, 0.06, 5.0));
    let mut longer = bed.clone();
    longer.spec.preset.max_duration_s += 0.1;
    assert_ne!(
        base,
        key(&longer, &tiny, "plate", &mesh, 0.06, 5.0),
        "a changed longest pass must not reuse the pass"
    );
    let dry = PassSettings {
        rolling_model: Some(RollingModel::OwnSpinImplicit),
        ..tiny.clone()
    };
    let stepped = PassSettings {
        time_step_fraction: Some(0.1),
        ..tiny.clone()
    };
    let adhesive = PassSettings {
        soil_steel_surface_energy: Some(3.0),
        ..tiny.clone()
    };
    for (what, other) in [
        ("rolling model", &dry),
        ("time step", &stepped),
        ("soil-steel surface energy", &adhesive),
    ] {
        assert_ne!(
            base,
            key(bed, other, "plate", &mesh, 0.06, 5.0),
            "a changed {what} must not reuse the pass"
        );
    }
}

#[test]
fn bed_layers_sit_in_their_bands_near_their_densities() {
    let bed = bed();
    let bands = bed.spec.layer_bands();
    for (k, report) in bed.layers.iter().enumerate() {
        let rel = (report.bulk_density_kg_m3 - report.target_bulk_density_kg_m3)
            / report.target_bulk_density_kg_m3;
        eprintln!(
            "{}: {:.0} kg/m3 (target {:.0}, {:+.1} %), depth {:?}",
            report.name,
            report.bulk_density_kg_m3,
            report.target_bulk_density_kg_m3,
            100.0 * rel,
            report.depth_m
        );
        assert!(
            rel.abs() < 0.03,
            "{} bulk density {:.0} vs target {:.0}",
            report.name,
            report.bulk_density_kg_m3,
            report.target_bulk_density_kg_m3
        );
        // The reported interfaces lie within one diameter of the nominal band, and the median
        // depth of the layer's particles inside it.
        let d = 2.0 * bed.spec.radius();
        assert!(
            (report.depth_m.0 - bands[k].0).abs() < d && (report.depth_m.1 - bands[k].1).abs() < d,
            "{}: depth {:?} vs band {:?}",
            report.name,
            report.depth_m,
            bands[k]
        );
        let mut z: Vec<f64> = (0..bed.sim.particles().len())
            .filter(|&i| layer_of(bed.sim.particles().tag()[i]) as usize == k)
            .map(|i| -bed.sim.particles().position()[i].z)
            .collect();
        z.sort_by(|a, b| a.total_cmp(b));
        let median = z[z.len() / 2];
        assert!(
            median > bands[k].0 && median < bands[k].1,
            "{}: median depth {median} outside {:?}",
            report.name,
            bands[k]
        );
    }
    assert!(
        bed.sim.particles().position().iter().all(|p| p.z < 0.01),
        "surface trimmed at z = 0"
    );
}

#[test]
fn draft_is_zero_before_contact_positive_steady_and_rises_with_speed() {
    let mesh = plate(0.1, 0.1);
    let slow = pass(&mesh, 0.1, 3.0);
    let fast = pass(&mesh, 0.1, 7.0);
    let first = slow.samples[0];
    assert!(
        first.force_n.iter().all(|f| f.abs() < 1e-9),
        "force before the plate reaches soil: {:?}",
        first.force_n
    );
    for o in [&slow, &fast] {
        let r = &o.result;
        assert!(r.draft_n > 0.0, "draft {}", r.draft_n);
        assert!(
            r.draft_sd_n < r.draft_n,
            "unsteady: {} ± {}",
            r.draft_n,
            r.draft_sd_n
        );
        assert!(r.window_s[1] > r.window_s[0]);
        let se = r.draft_se_n.expect("a new pass has its draft SE");
        assert!(
            se > 0.0 && se <= r.draft_sd_n,
            "SE {se}, sd {}",
            r.draft_sd_n
        );
        assert!(r.vertical_se_n.is_some_and(|v| v > 0.0));
        // The folder as `till` and `compare` see it: a summary of the same inputs is reused,
        // one of other inputs is not, an empty folder holds nothing.
        let dir = bed_dir().join(format!("case-{}", r.speed_kmh));
        std::fs::create_dir_all(&dir).unwrap();
        write_forces_csv(&dir.join("forces.csv"), &o.samples).unwrap();
        let id = pass_identity(bed(), &tiny_pass(), "plate", &mesh, 0.1, r.speed_kmh);
        assert_eq!(id.key, r.inputs);
        assert!(matches!(finished_case(&dir, &id), FinishedCase::None));
        let write = |t: &TillResult| {
            std::fs::write(dir.join("summary.json"), serde_json::to_string(t).unwrap()).unwrap()
        };
        let stored = || -> TillResult {
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap()
        };
        write(r);
        match finished_case(&dir, &id) {
            FinishedCase::Reusable { result, note } => {
                assert!(note.is_none(), "{note:?}");
                assert_eq!(result.draft_se_n, Some(se));
            }
            other => panic!("a finished case of the same inputs: {other:?}"),
        }
        let other_inputs = PassIdentity {
            key: PassKey::default(),
            preset: id.preset.clone(),
        };
        assert!(matches!(
            finished_case(&dir, &other_inputs),
            FinishedCase::Stale(_)
        ));
        // The same content under another preset's name is reused and relabelled.
        let renamed = PassIdentity {
            preset: "tiny-copy".into(),
            ..id.clone()
        };
        match finished_case(&dir, &renamed) {
            FinishedCase::Reusable { result, .. } => assert_eq!(result.preset, "tiny-copy"),
            other => panic!("the same content under another name: {other:?}"),
        }
        assert_eq!(stored().inputs, id.key);
        assert_eq!(stored().preset, "tiny-copy");
    }
    assert!(
        fast.result.draft_n > slow.result.draft_n,
        "7 km/h {} N vs 3 km/h {} N",
        fast.result.draft_n,
        slow.result.draft_n
    );
}

#[test]
fn flat_plate_draft_rises_with_immersed_area() {
    let shallow = pass(&plate(0.1, 0.06), 0.06, 5.0);
    let deep = pass(&plate(0.1, 0.14), 0.14, 5.0);
    assert!(
        deep.result.draft_n > 1.3 * shallow.result.draft_n,
        "deep {} N vs shallow {} N",
        deep.result.draft_n,
        shallow.result.draft_n
    );
    assert!(deep.result.ad_mm2 > 0.0);
}

#[test]
fn bad_input_gives_clear_errors() {
    let error = |mesh: &TriMesh, parts: &[ToolPart], depth: f64, speed: f64| {
        pass_on(bed(), &tiny_pass(), mesh, parts, depth, speed)
            .err()
            .unwrap()
            .to_string()
    };
    let e = error(&plate(0.1, 0.1), &[], 0.1, 0.0);
    assert!(e.contains("speed_kmh"), "{e}");
    let e = error(&plate(0.1, 0.35), &[], 0.35, 5.0);
    assert!(e.contains("deeper than"), "{e}");
    let e = error(&plate(0.5, 0.1), &[], 0.1, 5.0);
    assert!(e.contains("wide"), "{e}");
    // Part labels must cover every triangle of the tool (a cuboid has 12).
    let e = error(&plate(0.1, 0.1), &[ToolPart::Tine; 5], 0.1, 5.0);
    assert!(e.contains("5 part labels for 12 triangles"), "{e}");
    let e = Bed::load(Path::new("/nonexistent/quick-1.bed"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("not found") && e.contains("subsoil bed"), "{e}");
    let e = BinSpec::load(&root().join("calibration/soil_bin.json"), "huge")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("quick"), "{e}");
}

#[test]
fn a_pass_too_short_to_leave_passed_soil_is_refused_before_it_runs() {
    // 0.1 s at 5 km/h: immersed, but the plate's front only 130 mm in, short of the 148 mm
    // the disturbance slabs need (100 mm clear of the entry, the plate and two diameters).
    let mut short = bed().clone();
    short.spec.preset.max_duration_s = 0.1;
    let mut records = 0;
    let mut count = |_: PassEvent<'_>| records += 1;
    let Err(e) = run_tool_pass(
        &short,
        &tiny_pass(),
        "plate",
        &plate(0.1, 0.06),
        &[],
        0.06,
        5.0,
        None,
        &mut count,
    ) else {
        panic!("the pass ran");
    };
    let e = e.to_string();
    assert!(
        e.contains("no soil behind the tool") && e.contains("max_duration_s"),
        "{e}"
    );
    assert_eq!(records, 0, "refused before the first step");
}

#[test]
fn a_pass_may_step_finer_than_its_bed() {
    // `pass_time_step_fraction`: the bed as prepared, the pass at
    // half its step — twice the steps for the same travel, its own cache key, and a draft
    // within this small bed's run-to-run scatter (±25 %).
    let mesh = plate(0.1, 0.06);
    let coarse = pass(&mesh, 0.06, 5.0);
    let fine = PassSettings {
        time_step_fraction: Some(0.5 * bed().spec.preset.time_step_fraction),
        ..tiny_pass()
    };
    assert_ne!(
        pass_inputs(bed(), &tiny_pass(), "plate", &mesh, 0.06, 5.0),
        pass_inputs(bed(), &fine, "plate", &mesh, 0.06, 5.0),
        "a pass at another time step must not reuse one at the bed's"
    );
    let r = pass_on(bed(), &fine, &mesh, &[], 0.06, 5.0).unwrap();
    let ratio = r.result.steps as f64 / coarse.result.steps as f64;
    assert!((ratio - 2.0).abs() < 0.01, "steps fine/coarse {ratio}");
    let draft = r.result.draft_n / coarse.result.draft_n;
    assert!((draft - 1.0).abs() < 0.25, "draft fine/coarse {draft}");
    // Beyond 40 % of the Rayleigh step is refused before anything runs.
    let wild = PassSettings {
        time_step_fraction: Some(0.9),
        ..tiny_pass()
    };
    let e = pass_on(bed(), &wild, &mesh, &[], 0.06, 5.0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("time_step"), "{e}");
}

#[test]
fn a_pass_may_apply_rolling_friction_as_dry_friction_on_an_explicit_bed() {
    // `pass_rolling_model`: the bed as prepared, the pass's rolling friction as dry
    // friction: its own cache key, the same steps, and a soil no weaker (grains that the
    // explicit torque lets creep are held; here within 1 %, the bound allows this small bed's scatter).
    let mesh = plate(0.1, 0.06);
    let explicit = pass(&mesh, 0.06, 5.0);
    let dry = PassSettings {
        rolling_model: Some(RollingModel::OwnSpinImplicit),
        ..tiny_pass()
    };
    assert_ne!(
        pass_inputs(bed(), &tiny_pass(), "plate", &mesh, 0.06, 5.0),
        pass_inputs(bed(), &dry, "plate", &mesh, 0.06, 5.0),
        "a pass under another rolling model must not reuse one under the bed's"
    );
    // Naming the bed's own model changes nothing, the key included.
    let same = PassSettings {
        rolling_model: Some(RollingModel::OwnSpin),
        ..tiny_pass()
    };
    assert_eq!(
        pass_inputs(bed(), &tiny_pass(), "plate", &mesh, 0.06, 5.0),
        pass_inputs(bed(), &same, "plate", &mesh, 0.06, 5.0)
    );
    let r = pass_on(bed(), &dry, &mesh, &[], 0.06, 5.0).unwrap();
    assert_eq!(r.result.steps, explicit.result.steps);
    let ratio = r.result.draft_n / explicit.result.draft_n;
    eprintln!(
        "draft dry {:.1} N, explicit {:.1} N",
        r.result.draft_n, explicit.result.draft_n
    );
    assert!((0.9..2.0).contains(&ratio), "draft dry/explicit {ratio}");
}

#[test]
fn the_draft_splits_over_edge_shank_and_tine_and_sums_to_the_total() {
    let path = bed_dir().join("small-cbsa.json");
    std::fs::create_dir_all(bed_dir()).unwrap();
    std::fs::write(&path, design_search::small_cbsa().to_string()).unwrap();
    let design = load_design(&path).unwrap();
    let (mesh, parts) = build_tool(&design).unwrap();
    assert_eq!(parts.len(), mesh.len());
    let count = |p: ToolPart| parts.iter().filter(|&&q| q == p).count();
    // The tine is a triangular prism: 2 faces + 3 quads.
    assert_eq!(count(ToolPart::Tine), 8);
    assert!(count(ToolPart::Edge) >= 8 && count(ToolPart::Shank) > count(ToolPart::Edge));
    // Every edge triangle is a bevel strip: it touches the edge line (y = 0) and lies within
    // the shank's half thickness.
    for (t, _) in parts
        .iter()
        .enumerate()
        .filter(|(_, p)| **p == ToolPart::Edge)
    {
        let c = mesh.corners(t);
        assert!(c.iter().any(|v| v.y.abs() < 1e-12), "{c:?}");
        assert!(c.iter().all(|v| v.y.abs() <= 0.008 + 1e-12), "{c:?}");
    }
    let out = pass_on(
        bed(),
        &tiny_pass(),
        &mesh,
        &parts,
        design.working_depth_m(),
        5.0,
    )
    .unwrap();
    for s in &out.samples {
        let p = s.part_force_n.expect("a parametric tool has parts");
        for k in 0..3 {
            let sum: f64 = p.iter().map(|f| f[k]).sum();
            let scale = s.force_n.iter().map(|f| f.abs()).sum::<f64>() + 1e-9;
            assert!(
                (sum - s.force_n[k]).abs() <= 1e-9 * scale,
                "{k}: {sum} vs {}",
                s.force_n[k]
            );
        }
    }
    let split = out
        .result
        .parts
        .as_ref()
        .expect("the result carries the split");
    let total: f64 = split.iter().map(|p| p.draft_n).sum();
    assert!(
        (total - out.result.draft_n).abs() <= 1e-6 * out.result.draft_n.abs(),
        "{total} vs {}",
        out.result.draft_n
    );
    // The tine leads into undisturbed soil and carries draft; so does the edge.
    let tine = split.iter().find(|p| p.part == ToolPart::Tine).unwrap();
    let edge = split.iter().find(|p| p.part == ToolPart::Edge).unwrap();
    assert!(tine.draft_n > 2.0 * tine.draft_se_n, "{tine:?}");
    assert!(edge.draft_n > 0.0, "{edge:?}");
    // A plate has no parts: no split.
    assert!(pass(&plate(0.1, 0.06), 0.06, 5.0).result.parts.is_none());
}

#[test]
fn a_pass_in_the_result_cache_runs_once_and_serves_any_preset_of_the_same_values() {
    use std::cell::RefCell;
    use subsoil::experiment::ResultCache;
    use subsoil::scenario::soil_bin::pass_case::PassRun;
    let cache = ResultCache::in_dir(bed_dir().join("pass-cache"));
    let mesh = plate(0.08, 0.05);
    let tiny = tiny_pass();
    let run_on = |bed: &'static Bed| PassRun {
        bed,
        pass: &tiny,
        design_name: "plate",
        mesh: &mesh,
        parts: &[],
        working_depth_m: 0.05,
        speed_kmh: 7.0,
        resume: None,
        observer: RefCell::new(Box::new(|_: PassEvent<'_>| {})),
    };
    let (first, cached) = cache.get_or_run(&run_on(bed()), &|_| {}).unwrap();
    assert!(!cached);
    let (again, cached) = cache.get_or_run(&run_on(bed()), &|_| {}).unwrap();
    assert!(cached, "the second ask is a hit");
    assert_eq!(
        again.result.draft_n.to_bits(),
        first.result.draft_n.to_bits()
    );
    assert_eq!(again.samples.len(), first.samples.len());
    // The same pass straight from the pass code: the cache holds what it measured.
    let direct = pass_on(bed(), &tiny_pass(), &mesh, &[], 0.05, 7.0).unwrap();
    assert_eq!(
        direct.result.draft_n.to_bits(),
        first.result.draft_n.to_bits()
    );
    // Another preset name with the same values finds it, relabelled.
    let renamed: &'static Bed = Box::leak(Box::new({
        let mut b = bed().clone();
        b.spec.name = "tiny-again".into();
        b
    }));
    let (theirs, cached) = cache.get_or_run(&run_on(renamed), &|_| {}).unwrap();
    assert!(cached);
    assert_eq!(theirs.relabelled("tiny-again").result.preset, "tiny-again");
}

/// A folder `name` under the test's bed folder with its own `calibration/` (the soil model
/// copied in, for a bin file written there), and the `tiny` preset's entry to build on.
fn tiling_folder(name: &str) -> (PathBuf, serde_json::Value) {
    let dir = bed_dir().join(name);
    std::fs::create_dir_all(dir.join("calibration")).unwrap();
    std::fs::copy(
        root().join("calibration/table1.json"),
        dir.join("calibration/table1.json"),
    )
    .unwrap();
    let text = std::fs::read_to_string(root().join("calibration/soil_bin.json")).unwrap();
    let file: serde_json::Value = serde_json::from_str(&text).unwrap();
    (dir, file["presets"]["tiny"].clone())
}

#[test]
fn a_tiled_bed_is_its_source_repeated_in_plan_with_the_seams_settled() {
    let source = bed();
    // A bin file of its own (its soil model beside it): tiny, and tiny twice each way.
    let (dir, tiny) = tiling_folder("tiled");
    let mut four = tiny.clone();
    four["length_mm"] = 800.0.into();
    four["width_mm"] = 720.0.into();
    four["tiled_from"] = serde_json::json!({ "preset": "tiny", "nx": 2, "ny": 2 });
    let bin = dir.join("calibration/bin.json");
    let presets = serde_json::json!({ "description": "tiling test",
        "presets": { "tiny": tiny, "tiny-2x2": four } });
    std::fs::write(&bin, presets.to_string()).unwrap();
    let spec = BinSpec::load(&bin, "tiny-2x2").unwrap();
    // The source is the shared tiny bed (same values, same soil): taken, not prepared again.
    let tiled = prepared_bed(&spec.bed, 7, &bed_dir(), |_| {}).unwrap();

    let (p, n) = (tiled.sim.particles(), source.sim.particles().len());
    assert_eq!(p.len(), 4 * n);
    let far = tiled
        .sim
        .walls()
        .iter()
        .find(|w| w.normal.x < -0.5)
        .unwrap();
    let sides: Vec<f64> = tiled
        .sim
        .walls()
        .iter()
        .filter(|w| w.normal.y.abs() > 0.5)
        .map(|w| w.point.y)
        .collect();
    assert_eq!((far.point.x, sides.len()), (0.8, 2));
    assert!(
        sides.iter().all(|y| (y.abs() - 0.36).abs() < 1e-12),
        "{sides:?}"
    );
    // Each quarter holds one copy, markers included, and nothing left the bin.
    for (qx, qy) in [(false, false), (false, true), (true, false), (true, true)] {
        let here = |i: &usize| (p.position()[*i].x > 0.4) == qx && (p.position()[*i].y > 0.0) == qy;
        let count = (0..p.len()).filter(here).count();
        assert!(
            count.abs_diff(n) < n / 50,
            "quarter {qx} {qy}: {count} of {n}"
        );
        let markers = (0..p.len())
            .filter(here)
            .filter(|&i| p.tag()[i] & MARKER_BIT != 0)
            .count();
        assert!(markers > 0, "quarter {qx} {qy} has marker columns");
    }
    assert!(
        p.position()
            .iter()
            .zip(p.radius())
            .all(|(x, r)| { x.x > -0.1 * r && x.x < 0.8 + 0.1 * r && x.y.abs() < 0.36 + 0.1 * r })
    );
    // The seams settled, the layers are the source's.
    let mass = p.mass().iter().sum::<f64>() / p.len() as f64;
    assert!(p.kinetic_energy() / (p.len() as f64) < 0.5 * mass * 0.005f64.powi(2));
    assert_eq!(tiled.bed_depth_m, source.bed_depth_m);
    for (a, b) in tiled.layers.iter().zip(&source.layers) {
        let rel = a.bulk_density_kg_m3 / b.bulk_density_kg_m3 - 1.0;
        assert!(rel.abs() < 0.03, "{}: {rel:+.3}", a.name);
    }
    let again = prepared_bed(&spec.bed, 7, &bed_dir(), |_| {}).unwrap();
    assert_eq!(again.sim.particles().position(), p.position());
}

#[test]
fn a_pass_on_a_symmetry_plane_reports_the_whole_tool_from_half_the_bin() {
    let full_bed = bed();
    let half_bed = PassSettings {
        symmetry: Some(SymmetryWall::Frictionless),
        ..tiny_pass()
    };
    let mesh = plate(0.1, 0.06);
    assert_ne!(
        pass_inputs(full_bed, &tiny_pass(), "plate", &mesh, 0.06, 5.0),
        pass_inputs(full_bed, &half_bed, "plate", &mesh, 0.06, 5.0),
        "a pass on the symmetry plane must not reuse the full bin's"
    );
    let full = pass(&mesh, 0.06, 5.0);
    let half = pass_on(full_bed, &half_bed, &mesh, &[], 0.06, 5.0).unwrap();
    let ratio = half.result.particles as f64 / full.result.particles as f64;
    assert!(
        (ratio - 0.5).abs() < 0.03,
        "half bin holds {ratio:.3} of the particles"
    );
    // The halves' side forces and torques about x and z cancel: exactly zero.
    assert!(
        half.samples
            .iter()
            .all(|s| s.force_n[1] == 0.0 && s.torque_nm[0] == 0.0 && s.torque_nm[2] == 0.0)
    );
    // The whole plate's draft, not half of it (12 mm grains on a 100 mm plate cannot tell a
    // bias of the plane from noise; that is measured on quick and at 4 mm,
    // results/convergence/symmetry.md), and the whole cross-section's areas.
    let draft = half.result.draft_n / full.result.draft_n;
    assert!((0.45..1.5).contains(&draft), "draft ratio {draft:.3}");
    // The disturbed width is the mirrored section's (half a section would give about 0.5).
    let at = half.result.at_mm2 / full.result.at_mm2;
    assert!((0.8..2.5).contains(&at), "At ratio {at:.3}");
    // A tool that is not mirror-symmetric is refused before it runs.
    let mut skewed = mesh.clone();
    skewed.translate(&Vec3::new(0.0, 0.005, 0.0));
    match pass_on(full_bed, &half_bed, &skewed, &[], 0.06, 5.0) {
        Err(e) => assert!(e.to_string().contains("not mirror-symmetric"), "{e}"),
        Ok(_) => panic!("an asymmetric tool ran on the symmetry plane"),
    }
}

#[test]
fn a_slab_pass_holds_the_soil_between_two_shear_free_walls_for_a_blade_spanning_it() {
    // The 2-D blade's slab (docs/validation.md#2-d-blade): the half bin cut at 100 mm.
    let full_bed = bed();
    let half = PassSettings {
        symmetry: Some(SymmetryWall::Frictionless),
        ..tiny_pass()
    };
    let slab = PassSettings {
        slab_width: Some(0.1),
        ..half.clone()
    };
    let blade = plate(0.24, 0.06);
    assert_ne!(
        pass_inputs(full_bed, &half, "plate", &blade, 0.06, 5.0),
        pass_inputs(full_bed, &slab, "plate", &blade, 0.06, 5.0),
        "a slab pass must not reuse the half bin's"
    );
    // A tool that does not reach the slab's far wall is refused before it runs.
    match pass_on(full_bed, &slab, &plate(0.1, 0.06), &[], 0.06, 5.0) {
        Err(e) => assert!(e.to_string().contains("reaches its far wall"), "{e}"),
        Ok(_) => panic!("a tool narrower than the slab ran in it"),
    }
    let out = pass_on(full_bed, &slab, &blade, &[], 0.06, 5.0).unwrap();
    // The grains of the half whose centres lie within 100 mm of the plane: about 100/180 of
    // the half (tiny is 360 mm wide), less the cut's few.
    let n = full_bed.sim.particles().len() as f64;
    let ratio = out.result.particles as f64 / n;
    assert!(
        (0.22..0.29).contains(&ratio),
        "the slab holds {ratio:.3} of the bed's particles"
    );
    // Whole-blade forces: side force zero, and a draft from a full slab of soil.
    assert!(out.samples.iter().all(|s| s.force_n[1] == 0.0));
    assert!(out.result.draft_n > 0.0, "draft {}", out.result.draft_n);
}

#[test]
fn a_pass_jammed_against_the_far_wall_keeps_its_records_and_says_a_guard_ended_it() {
    let mut jammed = bed().clone();
    // The plate driven 60 mm into the far wall: the grains between are crushed until the
    // overlap guard trips.
    jammed.spec.preset.far_wall_margin_mm = -60.0;
    let out = pass_on(&jammed, &tiny_pass(), &plate(0.1, 0.06), &[], 0.06, 5.0).unwrap();
    assert_eq!(out.result.ended_by, Some(PassEnd::Guard));
    assert!(
        out.warnings.iter().any(|w| w.contains("ended early")),
        "{:?}",
        out.warnings
    );
    // The records up to the jam are kept: the tool travelled most of the bin.
    let last = out.samples.last().unwrap();
    assert!(last.tool_x_m > 0.25, "last record at x = {}", last.tool_x_m);
    assert!(out.result.draft_n > 0.0);
}

#[test]
fn a_slab_needs_a_symmetry_plane_and_a_width_inside_the_half() {
    let (dir, tiny) = tiling_folder("slab-presets");
    let mut no_plane = tiny.clone();
    no_plane["slab_width_mm"] = 100.0.into();
    let mut too_wide = no_plane.clone();
    too_wide["symmetry_plane"] = true.into();
    too_wide["slab_width_mm"] = 200.0.into();
    let mut good = too_wide.clone();
    good["slab_width_mm"] = 100.0.into();
    let bin = dir.join("calibration/bin.json");
    let presets = serde_json::json!({ "description": "slab test",
        "presets": { "no-plane": no_plane, "too-wide": too_wide, "good": good } });
    std::fs::write(&bin, presets.to_string()).unwrap();
    for name in ["no-plane", "too-wide"] {
        let e = BinSpec::load(&bin, name).unwrap_err().to_string();
        assert!(e.contains("slab_width_mm") && e.contains("(0, 180)"), "{e}");
    }
    let spec = BinSpec::load(&bin, "good").unwrap();
    assert_eq!(spec.pass.slab_width, Some(0.1));
}

#[test]
fn a_bed_tiled_with_its_copies_shifted_keeps_a_whole_copy_on_the_plane_of_travel() {
    let source = bed();
    let (dir, tiny) = tiling_folder("tiled-offset");
    let mut plain = tiny.clone();
    plain["width_mm"] = 720.0.into();
    plain["tiled_from"] = serde_json::json!({ "preset": "tiny", "nx": 1, "ny": 2 });
    let mut wide = plain.clone();
    wide["tiled_from"]["offset_y_fraction"] = 0.5.into();
    let bin = dir.join("calibration/bin.json");
    let presets = serde_json::json!({ "description": "offset tiling test",
        "presets": { "tiny": tiny, "tiny-1x2": plain, "tiny-1x2-offset": wide } });
    std::fs::write(&bin, presets.to_string()).unwrap();
    // The unshifted bed of the same values first: the shifted one must not be taken for it.
    let unshifted = BinSpec::load(&bin, "tiny-1x2").unwrap();
    let first = prepared_bed(&unshifted.bed, 7, &bed_dir(), |_| {}).unwrap();
    assert_eq!(
        first.sim.particles().len(),
        2 * source.sim.particles().len()
    );
    let spec = BinSpec::load(&bin, "tiny-1x2-offset").unwrap();
    let tiled = prepared_bed(&spec.bed, 7, &bed_dir(), |_| {}).unwrap();
    let (p, n) = (tiled.sim.particles(), source.sim.particles().len());
    // Two copies' worth: a whole one in the middle, two halves cut at the side walls, less
    // the grains whose centres lie within a radius of a side wall (2 × 12 mm of a 360 mm copy
    // here: 6.7 % of one copy at the mean density, a little more in the bulk where the cut is).
    let lost = 2 * n - p.len();
    assert!(p.len() < 2 * n && lost < n / 10, "{} of {}", p.len(), 2 * n);
    // The middle copy is the source where it stood: as many grains within its width.
    let middle = p.position().iter().filter(|x| x.y.abs() < 0.18).count();
    assert!(middle.abs_diff(n) < n / 50, "{middle} of {n}");
    assert!(
        p.position()
            .iter()
            .zip(p.radius())
            .all(|(x, r)| x.y.abs() < 0.36 + 0.1 * r)
    );
    // The bed file stores how it was tiled: another name with the same tiling finds this
    // bed, and a preset whose tiling is edited under its old name gets a bed of its own.
    let mut edited = presets.clone();
    edited["presets"]["tiny-1x2-offset-again"] = wide.clone();
    edited["presets"]["tiny-1x2"]["tiled_from"]["offset_y_fraction"] = 0.25.into();
    std::fs::write(&bin, edited.to_string()).unwrap();
    let again = BinSpec::load(&bin, "tiny-1x2-offset-again").unwrap();
    let mut notes = Vec::new();
    let found = prepared_bed(&again.bed, 7, &bed_dir(), |e| {
        if let subsoil::observe::Event::Note(n) = e {
            notes.push(n)
        }
    })
    .unwrap();
    assert!(
        notes.iter().any(|n| n.contains("tiny-1x2-offset-7.bed")),
        "{notes:?}"
    );
    assert_eq!(found.spec.name, "tiny-1x2-offset-again");
    assert_eq!(found.sim.particles().position(), p.position());
    let moved = BinSpec::load(&bin, "tiny-1x2").unwrap();
    let remade = prepared_bed(&moved.bed, 7, &bed_dir(), |_| {}).unwrap();
    assert_eq!(remade.spec.tiling, moved.bed.tiling);
    assert_ne!(
        remade.sim.particles().position(),
        first.sim.particles().position()
    );
    // A shift of a whole copy or more is refused.
    let mut bad = presets.clone();
    bad["presets"]["tiny-1x2-offset"]["tiled_from"]["offset_y_fraction"] = 1.0.into();
    std::fs::write(&bin, bad.to_string()).unwrap();
    let e = BinSpec::load(&bin, "tiny-1x2-offset")
        .unwrap_err()
        .to_string();
    assert!(e.contains("offset_y_fraction"), "{e}");
}
