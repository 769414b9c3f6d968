//! `subsoil compare` end to end on replicate beds: the `tiny` preset, two small tools, two bed
//! seeds, one speed. Checks the case folders, the pooled paired table, and that a second run
//! reuses every case. About half a minute in release mode.

mod common;

use common::{root, small_cbsa};
use std::process::Command;

#[test]
fn replicate_beds_give_seed_folders_a_pooled_paired_table_and_are_reused() {
    let dir = common::tmp("compare-cli", "seeds");
    let (css, cbsa) = (dir.join("css.json"), dir.join("cbsa.json"));
    std::fs::write(&css, small_cbsa("CSS", false).to_string()).unwrap();
    std::fs::write(&cbsa, small_cbsa("CBSA", true).to_string()).unwrap();
    let out = dir.join("out");
    let compare = || {
        let o = Command::new(env!("CARGO_BIN_EXE_subsoil"))
            .args([
                "compare",
                "--preset",
                "tiny",
                "--seeds",
                "7,8",
                "--speeds-kmh",
                "7",
                "--json",
            ])
            .arg("--bin")
            .arg(root().join("calibration/soil_bin.json"))
            .arg("--designs")
            .arg(format!("{},{}", css.display(), cbsa.display()))
            .arg("--beds")
            .arg(dir.join("beds"))
            .arg("--cache")
            .arg(dir.join("cache"))
            .arg("--out")
            .arg(&out)
            .current_dir(root())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{stderr}");
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (v, stderr)
    };
    let (first, _) = compare();
    let cases = first["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4, "two designs on two beds");
    let seeds: Vec<u64> = cases.iter().map(|c| c["seed"].as_u64().unwrap()).collect();
    assert_eq!(seeds, vec![7, 7, 8, 8]);
    for case in ["css-7-seed7", "cbsa-7-seed7", "css-7-seed8", "cbsa-7-seed8"] {
        assert!(out.join(case).join("summary.json").exists(), "{case}");
    }
    let md = std::fs::read_to_string(out.join("comparison.md")).unwrap();
    assert!(
        md.contains("| CSS | 7 | 2 |"),
        "two passes in the cell:\n{md}"
    );
    let (_, pooled) = md
        .split_once("## Paired, pooled over the beds")
        .expect("the pooled section");
    assert!(pooled.contains("| 7 | CBSA | 2 |"), "{pooled}");
    let rows = csv::Reader::from_path(out.join("paired_pooled.csv"))
        .unwrap()
        .records()
        .count();
    assert_eq!(rows, 1);
    // Run again: nothing is recomputed, the results are the same to the bit.
    let (second, stderr) = compare();
    assert_eq!(
        stderr.matches("finished earlier, reusing").count(),
        4,
        "{stderr}"
    );
    assert_eq!(second["cases"], first["cases"]);
    let _ = std::fs::remove_dir_all(&dir);
}
