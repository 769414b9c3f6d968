//! Design search on the `tiny` preset: a small CBSA-family tool (the tiny bin holds only a
//! ~60 mm long tool at 100 mm depth), searched over `edge_scale` alone with a budget of 7.
//! Pins: the answer is no worse than the start on the same bed, a search interrupted and
//! resumed in the same folder reproduces the uninterrupted one, and bad files are refused
//! with the field named. The search runs on the binary's shared tiny bed (`super::bed`).

use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use subsoil::search::design_search::{
    DesignSearch, SearchEvent, SearchOutcome, SearchPaths, run_design_search,
};

use super::root;

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("subsoil-search-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// CBSA scaled down to fit the tiny bin at 100 mm depth.
pub(crate) fn small_cbsa() -> Value {
    let text = std::fs::read_to_string(root().join("designs/cbsa.json")).unwrap();
    let mut d: Value = serde_json::from_str(&text).unwrap();
    d["name"] = json!("small CBSA");
    d["working_depth_mm"] = json!(100.0);
    d["shank"] = json!({ "thickness_mm": 16.0, "width_mm": 25.0, "arc_radius_mm": 80.0, "arc_angle_deg": 20.0,
                         "height_above_surface_mm": 40.0, "bevel_mm": 5.0 });
    d["tine"] = json!({ "width_mm": 80.0, "length_mm": 60.0, "lift_angle_deg": 23.0, "thickness_mm": 5.0, "lead_mm": 8.0 });
    d["edge"]["top_above_surface_mm"] = json!(20.0);
    d["grooves"]["band_mm"] = json!([30.0, 90.0]);
    d
}

fn search_file(budget: usize) -> Value {
    json!({
        "name": "tiny-edge",
        "base_design": "base.json",
        "variables": [ { "name": "edge_scale", "bounds": [0.8, 1.2], "resolution": 0.005 } ],
        "speeds_kmh": [7.0],
        "preset": "tiny",
        "bin": root().join("calibration/soil_bin.json"),
        "bed_seed": 7,
        "budget": budget,
        "initial_design": { "type": "latin_hypercube", "runs": 5 },
        "batch_size": 2,
        "seed": 3,
        "centre_repeats": 1,
        "baselines": { "CBSA": "base.json" }
    })
}

/// Writes the base design and a search file (edited by `edit`) into a fresh folder.
fn write_search(folder: &str, budget: usize, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let dir = scratch().join(folder);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("base.json"), small_cbsa().to_string()).unwrap();
    let mut s = search_file(budget);
    edit(&mut s);
    let path = dir.join("search.json");
    std::fs::write(&path, s.to_string()).unwrap();
    path
}

fn run(path: &Path, out: &str) -> SearchOutcome {
    let search = DesignSearch::load(path).unwrap();
    // The tiny bed with seed 7, prepared once for the whole binary and read back by the search.
    super::bed();
    let paths = SearchPaths {
        beds: super::bed_dir(),
        out: scratch().join(out),
        passes: Some(scratch().join(out).join("pass-cache")),
    };
    run_design_search(&search, &paths, |_: SearchEvent<'_>| {}).unwrap()
}

#[test]
fn search_beats_or_matches_the_start_and_resumes_to_the_same_answer() {
    let path = write_search("search", 7, |_| {});
    let full = run(&path, "full");
    eprintln!(
        "best edge_scale {:?}: {:.1} N; base {:.1} N; noise sd {:?}; {} evaluations, {:.0} s",
        full.best.variables,
        full.best.draft_n,
        full.base.draft_n,
        full.noise_sd_n,
        full.evaluations,
        full.wall_s
    );
    assert_eq!(full.evaluations, 7);
    // 7 search runs + the centre and its shifted repeat; base and baseline are the centre (cached).
    assert!(
        full.new_evaluations >= 8 && full.new_evaluations <= 9,
        "{}",
        full.new_evaluations
    );
    let sd = full.noise_sd_n.unwrap();
    assert!(sd.is_finite() && sd > 0.0, "noise sd {sd}");
    // The start (edge_scale 1.0, the box centre) on the same bed; the answer is no worse.
    assert_eq!(full.base.variables["edge_scale"], 1.0);
    assert_eq!(full.base.draft_n, full.baselines["CBSA"].draft_n);
    assert!(
        full.best.draft_n <= full.base.draft_n,
        "best {} N vs start {} N",
        full.best.draft_n,
        full.base.draft_n
    );
    assert!(full.best_observed.objective_n <= full.best.objective_n);
    assert!(full.advantage_exceeds_noise.is_some());
    // The best design is a design file `subsoil till --design` accepts, with the answer's value.
    let best = subsoil::design::load_design(&full.best_design_path).unwrap();
    assert!(
        (best
            .variable(subsoil::design::DesignVariable::EdgeScale)
            .unwrap()
            - full.best.variables["edge_scale"])
            .abs()
            < 1e-12
    );
    let out = scratch().join("full");
    for f in [
        "evaluations.csv",
        "convergence.png",
        "surface.png",
        "summary.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("evaluations.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 7 + 1 + 2 + 1 + 1, "{csv}");

    // Interrupted after the initial design, then resumed with the full budget in the same folder.
    let short = write_search("short", 5, |_| {});
    let first = run(&short, "resumed");
    assert_eq!(first.evaluations, 5);
    let resumed = run(&path, "resumed");
    // The same points and values to the last bit (wall times differ, of course).
    let trace = |o: &SearchOutcome| -> Vec<(usize, String, Vec<u64>, u64)> {
        o.history
            .iter()
            .map(|h| {
                (
                    h.iteration,
                    format!("{:?}", h.role),
                    h.design.variables.values().map(|v| v.to_bits()).collect(),
                    h.design.objective_n.to_bits(),
                )
            })
            .collect()
    };
    assert_eq!(trace(&resumed), trace(&full));
    assert_eq!(resumed.best.variables, full.best.variables);
    assert_eq!(resumed.best.draft_n.to_bits(), full.best.draft_n.to_bits());
    assert_eq!(resumed.noise_sd_n, full.noise_sd_n);
    // Nothing the interrupted run finished was run again.
    assert_eq!(
        first.new_evaluations + resumed.new_evaluations,
        full.new_evaluations
    );
    // A third call finds everything cached.
    assert_eq!(run(&path, "resumed").new_evaluations, 0);
}

#[test]
fn bad_search_files_are_refused_naming_the_field() {
    // The field at fault, as the error names it (not parsed from the text), and the message.
    let err = |folder: &str, edit: fn(&mut Value)| {
        let e = DesignSearch::load(&write_search(folder, 7, edit)).unwrap_err();
        assert!(e.input().unwrap().ends_with("search.json"), "{e}");
        (e.field_path().map(String::from), e.to_string())
    };
    let field = |f: &str| Some(f.to_string());
    let (f, e) = err("reversed", |s| {
        s["variables"][0]["bounds"] = json!([1.2, 0.8])
    });
    assert_eq!(f, field("variables[0].bounds"));
    assert!(e.contains("[1.2, 0.8]"), "{e}");
    let (f, e) = err("unknown", |s| {
        s["variables"][0]["name"] = json!("groove_depth_mm")
    });
    assert_eq!(f, field("variables[0].name"));
    assert!(e.contains("groove_depth_mm"), "{e}");
    let (f, e) = err("budget", |s| s["budget"] = json!(4));
    assert_eq!(f, field("budget"));
    assert!(e.contains("5 runs"), "{e}");
    let (f, _) = err("runs", |s| s["initial_design"]["runs"] = json!(2));
    assert_eq!(f, field("initial_design.runs"));
    let (f, e) = err("bb", |s| {
        s["initial_design"] = json!({ "type": "box_behnken", "center_points": 1 })
    });
    assert_eq!(f, field("initial_design"));
    assert!(e.contains("3 variables"), "{e}");
    let (f, _) = err("speed", |s| s["speeds_kmh"] = json!([0.0]));
    assert_eq!(f, field("speeds_kmh"));
    // A bound the family cannot take (a 1 mm groove spacing is narrower than the 5 mm groove).
    let (f, e) = err("corner", |s| {
        s["variables"] = json!([{ "name": "spacing_mm", "bounds": [1.0, 25.0] }])
    });
    assert_eq!(f, field("variables"));
    assert!(e.contains("corner"), "{e}");
    let (f, e) = err("depth", |s| {
        s["baselines"] = json!({ "CSS": root().join("designs/css.json") })
    });
    assert_eq!(f, field("baselines.CSS"));
    assert!(e.contains("350 mm"), "{e}");
    // An unknown batch method is a parse error that lists the methods.
    let (_, e) = err("batch", |s| s["batch_method"] = json!("random"));
    assert!(e.contains("`random`") && e.contains("constant_liar"), "{e}");
    let liar = DesignSearch::load(&write_search("liar", 7, |s| {
        s["batch_method"] = json!("constant_liar")
    }))
    .unwrap();
    assert_eq!(
        liar.surrogate_config().batch_method,
        subsoil::search::surrogate::BatchMethod::ConstantLiar
    );
    let (f, e) = err("preset", |s| s["preset"] = json!("huge"));
    assert_eq!(f, field("preset"));
    assert!(e.contains("quick"), "{e}");
    // The budget of the command line is checked again.
    let mut s = DesignSearch::load(&write_search("override", 7, |_| {})).unwrap();
    s.file.budget = 3;
    assert_eq!(s.validate().unwrap_err().field_path(), Some("budget"));
}
