//! The comparison's tables, letters and sections on constructed passes.
use super::*;
use crate::scenario::soil_bin::tool_pass::PartForce;
use crate::scenario::soil_bin::tool_pass::tests::example;
use std::path::PathBuf;

fn temp_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target")
        .join("comparison-tests")
        .join(name);
    std::fs::remove_dir_all(&dir).ok();
    dir
}

/// The nine cases: CSS, CBSH, CBSA at 3, 5, 7 km/h, one pass each, `draft[design][speed]`
/// with batch-means SE `se`.
fn nine(draft: [[f64; 3]; 3], se: f64) -> Vec<TillResult> {
    let mut cases = Vec::new();
    for (d, name) in ["CSS", "CBSH", "CBSA"].iter().enumerate() {
        for (s, speed) in [3.0, 5.0, 7.0].iter().enumerate() {
            cases.push(example(name, *speed, draft[d][s], se));
        }
    }
    cases
}

/// The first line of `md` that starts with `prefix`.
fn line<'a>(md: &'a str, prefix: &str) -> &'a str {
    md.lines()
        .find(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no line {prefix:?} in\n{md}"))
}

fn md_row<'a>(md: &'a str, design: &str, speed: &str) -> &'a str {
    md.lines()
        .find(|l| l.starts_with(&format!("| {design} | {speed} |")))
        .unwrap_or_else(|| panic!("no row {design} {speed} in\n{md}"))
}

fn csv_rows(dir: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(dir.join("comparison.csv")).unwrap();
    r.records().map(|r| r.unwrap()).collect()
}

#[test]
fn the_header_states_the_preset_as_its_note_does() {
    let dir = temp_dir("preset-note");
    let cases = nine([[1600.0, 1700.0, 1800.0]; 3], 100.0);
    let noted = ComparisonPreset {
        name: "quick",
        note: "Not converged: the draft rises 20 % at 10 % of the step.",
    };
    write_comparison(&dir, &noted, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    let head: Vec<&str> = md.lines().take(3).collect();
    assert_eq!(head[0], "# Soil-bin comparison (quick preset)");
    assert_eq!(
        head[2],
        "**The preset, as its note states it:** Not converged: the draft rises 20 % at 10 % of the step."
    );
}

#[test]
fn passes_that_are_not_steady_are_marked_in_every_table() {
    let dir = temp_dir("steadiness");
    let mut cases = nine([[1600.0, 1700.0, 1800.0]; 3], 100.0);
    let rule = crate::scenario::soil_bin::steady_rule::SteadyRule::default();
    let x: Vec<f64> = (0..=80).map(|i| i as f64 * 0.005).collect();
    let flat = rule.assess(&x, &vec![1700.0; x.len()]).unwrap();
    let rising: Vec<f64> = x.iter().map(|v| 1700.0 + 2000.0 * v).collect();
    let not = rule.assess(&x, &rising).unwrap();
    assert!(flat.steady && !not.steady);
    for c in cases.iter_mut() {
        c.steadiness = Some(if c.design == "CBSA" { not } else { flat });
    }
    // One of CSS's passes never judged: not counted steady.
    cases[0].steadiness = None;
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(
        md.contains("Steady passes (docs/convergence.md): 5 of 9."),
        "{md}"
    );
    assert!(md_row(&md, "CSS", "3").contains(" ‡ |"));
    assert!(!md_row(&md, "CSS", "5").contains('‡'));
    assert!(md_row(&md, "CBSA", "7").contains(" ‡ |"));
    assert!(line(&md, "| CSS | 3 | 1 | not judged").contains("not judged"));
    assert!(md.contains("| CBSA | 5 | 1 | not steady |"));
    let rows = csv_rows(&dir);
    let css5 = rows
        .iter()
        .find(|r| &r[0] == "CSS" && &r[1] == "5")
        .unwrap();
    let cbsa5 = rows
        .iter()
        .find(|r| &r[0] == "CBSA" && &r[1] == "5")
        .unwrap();
    let n = css5.len();
    assert_eq!((&css5[n - 2], &css5[n - 1]), ("1", "0"));
    assert_eq!((&cbsa5[n - 2], &cbsa5[n - 1]), ("0", ""));
}

#[test]
fn replication_is_planned_from_the_measured_noise() {
    let dir = temp_dir("replication");
    let cases = nine([[1600.0, 1700.0, 1800.0]; 3], 100.0);
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    // σ = 100 N, δ = 5 % of 1600 = 80 N: 2 (2.8016 · 100 / 80)² = 24.5 → 25 passes; one pass
    // detects 2.8016 · 100 · √2 = 396 N = 24.8 % of 1600.
    let row = line(&md, "| 3 | 100 |");
    assert!(
        row.contains("| 80 | 25 | 396 N (24.8 %) with 1 | — |"),
        "{row}"
    );
    assert!(!md.contains("Paired on the shared bed") && !dir.join("paired.csv").exists());
    assert!(!md.contains("Draft along the reported window"));
    // With the records: CBSH 30 N below CSS on the same bed, CBSA level with it.
    use crate::scenario::soil_bin::paired::tests::shifted;
    use crate::scenario::soil_bin::tool_pass::tests::records;
    let series: Vec<_> = (0..9u64)
        .map(|i| match i / 3 {
            0 => records(i % 3),
            1 => shifted(i % 3, -30.0, 10 + i),
            _ => shifted(i % 3, 0.0, 10 + i),
        })
        .collect();
    write_comparison(&dir, &QUICK, &cases, &series, &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    let h3 = line(&md, "| 3 | CBSH | 1 | 61 |");
    assert!(h3.ends_with("| lower draft |"), "{h3}");
    let a3 = line(&md, "| 3 | CBSA | 1 | 61 |");
    assert!(a3.ends_with("| no difference resolved |"), "{a3}");
    assert_eq!(
        csv::Reader::from_path(dir.join("paired.csv"))
            .unwrap()
            .records()
            .count(),
        6
    );
    // Paired SEs of a few N: one bed resolves 5 % (80 N).
    let row = line(&md, "| 3 | 100 |");
    assert!(row.ends_with("| 1 |"), "{row}");
    // Replicate passes: the sd between them is the scatter (here 2 passes, sd 40 N).
    let mut cases = nine([[1600.0, 1700.0, 1800.0]; 3], 100.0);
    cases.extend(nine([[1680.0, 1780.0, 1880.0]; 3], 100.0));
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    // Within-cell sd: |1600 − 1680| / √2 = 56.6 N; δ = 5 % of 1640 = 82 N → 2 (2.8016 · 0.690)² = 7.5 → 8.
    let row = line(&md, "| 3 | 57 | sd between passes |");
    assert!(row.contains("| 82 | 8 |"), "{row}");
    // Each cell's SE from the scatter pooled over the speed's cells: 80 N apart in every
    // cell, MS = 3200 N², SE of a two-pass mean √(3200 / 2) = 40 N. One cell made alike
    // (its passes equal) does not get an SE of 0: the pooled MS is then 2133 N² → 32.7 N.
    assert!(
        md_row(&md, "CSS", "3").contains("| 1640.0 ± 40.0 |"),
        "{md}"
    );
    let mut alike = cases.clone();
    alike[9].draft_n = 1600.0;
    write_comparison(&dir, &QUICK, &alike, &[], &[]).unwrap();
    let md_alike = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(
        md_row(&md_alike, "CSS", "3").contains("| 1600.0 ± 32.7 |"),
        "{md_alike}"
    );
    assert!(!dir.join("paired_pooled.csv").exists());
    // Two beds with their records: CBSH 30 N below CSS on each, pooled over the two.
    for c in &mut cases[9..] {
        c.seed = 2;
    }
    let bed_series = |bed: u64| -> Vec<Vec<ForceSample>> {
        (0..9u64)
            .map(|i| match i / 3 {
                0 => records(10 * bed + i % 3),
                1 => shifted(10 * bed + i % 3, -30.0, 100 * bed + i),
                _ => shifted(10 * bed + i % 3, 0.0, 100 * bed + i),
            })
            .collect()
    };
    let mut series = bed_series(1);
    series.extend(bed_series(2));
    write_comparison(&dir, &QUICK, &cases, &series, &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(md.contains("| 7 | CBSA | 2 | 61 |"), "{md}");
    let (_, pooled_section) = md.split_once("## Paired, pooled over the beds").unwrap();
    let pooled = line(pooled_section.trim_start(), "| 3 | CBSH | 2 | ");
    assert!(pooled.ends_with("| lower draft |"), "{pooled}");
    let level = line(pooled_section.trim_start(), "| 3 | CBSA | 2 | ");
    assert!(level.ends_with("| no difference resolved |"), "{level}");
    let rows = csv::Reader::from_path(dir.join("paired_pooled.csv"))
        .unwrap()
        .records()
        .count();
    assert_eq!(rows, 6);
}

#[test]
fn a_lower_draft_reads_as_a_negative_change_with_its_letters() {
    let dir = temp_dir("nine");
    // CBSH 11.2 % below CSS at 3 km/h, SE 20 N each: clearly apart. At 5 km/h all within
    // noise; at 7 km/h CBSA above.
    let cases = nine(
        [
            [1614.0, 1662.0, 1832.0],
            [1433.0, 1672.0, 1840.0],
            [1620.0, 1655.0, 2100.0],
        ],
        20.0,
    );
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    let css3 = md_row(&md, "CSS", "3");
    let cbsh3 = md_row(&md, "CBSH", "3");
    assert!(css3.contains("1614.0 ± 20.0"), "{css3}");
    // −181 N = −11.2 % of 1614; interval ±(q(3, 18)/√2)·√2·20 N ≈ ±72 N ≈ ±4.5 %.
    assert!(cbsh3.contains("−181 N, −11.2 % [−15."), "{cbsh3}");
    assert!(cbsh3.contains("−6."), "{cbsh3}");
    // CSS and CBSA share a (highest), CBSH alone b.
    assert!(
        css3.contains("| a |") && cbsh3.contains("| b |"),
        "{css3}\n{cbsh3}"
    );
    assert!(md_row(&md, "CBSA", "3").contains("| a |"));
    for d in ["CSS", "CBSH", "CBSA"] {
        assert!(
            md_row(&md, d, "5").contains("| a |"),
            "{}",
            md_row(&md, d, "5")
        );
    }
    let cbsa7 = md_row(&md, "CBSA", "7");
    assert!(
        cbsa7.contains("+268 N, +14.6 %") && cbsa7.contains("| a |"),
        "{cbsa7}"
    );
    assert!(md_row(&md, "CSS", "7").contains("| b |"));
    assert!(md.contains("negative = lower draft than CSS = a reduction"));
    assert!(md.contains("batch-means SE"));
    assert!(md.contains("Letters for d, q, w, Ad and Ae need replicate beds"));
    // Additive two-way ANOVA: 2 df each for design and speed, 4 for the residual.
    assert!(md.contains("| Residual (design × speed) |"), "{md}");
    assert!(
        md.lines()
            .any(|l| l.starts_with("| design |") && l.contains("| 2 |"))
    );

    let rows = csv_rows(&dir);
    assert_eq!(rows.len(), 9);
    let cbsh = rows
        .iter()
        .find(|r| &r[0] == "CBSH" && &r[1] == "3")
        .unwrap();
    let number = |i: usize| cbsh[i].parse::<f64>().unwrap();
    assert_eq!(number(8), -181.0);
    assert!(number(9) < number(8) && number(8) < number(10) && number(10) < 0.0);
    assert!((number(11) + 11.21).abs() < 0.01);
    assert_eq!(&cbsh[15], "b");
    assert!(cbsh[21].is_empty(), "no letters for d without replicates");
    let css = rows
        .iter()
        .find(|r| &r[0] == "CSS" && &r[1] == "3")
        .unwrap();
    assert!(css[8].is_empty() && &css[4] == "20.00");
    assert!(dir.join("draft.png").exists() && dir.join("disturbance.png").exists());
}

#[test]
fn replicate_beds_give_letters_for_every_metric() {
    let dir = temp_dir("replicates");
    let mut cases = Vec::new();
    for (name, draft, d) in [
        ("CSS", 1600.0, 0.60),
        ("CBSH", 1400.0, 0.50),
        ("CBSA", 1590.0, 0.59),
    ] {
        for speed in [3.0, 5.0] {
            for (seed, jitter) in [(1, -10.0), (2, 10.0)] {
                let mut c = example(name, speed, draft + jitter, 30.0);
                c.seed = seed;
                c.d = d + jitter * 1e-3;
                cases.push(c);
            }
        }
    }
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(!md.contains("need replicate beds"), "{md}");
    assert!(md.contains("Tukey's HSD on the passes"));
    let cbsh = md_row(&md, "CBSH", "3");
    // Passes 1390 and 1410: SE between them 10 N. d 0.49 / 0.51 → 0.500, CSS 0.600 and
    // CBSA 0.590 within the HSD (q(3, 3)/√2 · √(2 · 0.0002/2) ≈ 0.059) of each other.
    assert!(cbsh.contains("| 2 | 1400.0 ± 10.0 |"), "{cbsh}");
    assert!(cbsh.contains(" 0.500 b |"), "{cbsh}");
    assert!(md_row(&md, "CSS", "3").contains(" 0.600 a |"));
    assert!(md.contains("2 passes per cell: the model with the interaction"));
    assert!(md.contains("| design × speed |"));
    let rows = csv_rows(&dir);
    assert_eq!(rows.len(), 6);
    assert!(rows.iter().all(|r| &r[2] == "2" && !r[21].is_empty()));
}

#[test]
fn a_case_without_its_standard_error_still_gets_a_table() {
    let dir = temp_dir("missing-se");
    let mut cases = nine([[1000.0; 3], [900.0; 3], [950.0; 3]], 10.0);
    cases[4].draft_se_n = None; // CBSH at 5 km/h
    cases.retain(|c| !(c.design == "CBSA" && c.speed_kmh == 7.0));
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(md_row(&md, "CBSH", "5").contains("900.0 ± —"));
    assert!(md.contains("No draft letters at 5 km/h: a pass has no draft standard error."));
    assert!(md_row(&md, "CBSH", "3").contains("−100 N, −10.0 % ["));
    assert!(
        md.contains("Not formed: not every design was run at every speed."),
        "{md}"
    );
}

#[test]
fn the_draft_by_tool_part_is_tabled_where_the_passes_have_it() {
    let dir = temp_dir("parts");
    let mut cases = nine([[1000.0; 3], [900.0; 3], [950.0; 3]], 10.0);
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(
        !md.contains("Draft by tool part"),
        "no pass has a split: no section"
    );
    let part = |part, draft_n| PartForce {
        part,
        draft_n,
        draft_se_n: 5.0,
        vertical_n: 0.0,
        vertical_se_n: 1.0,
    };
    cases[1].parts = Some(vec![
        part(ToolPart::Edge, 620.0),
        part(ToolPart::Shank, 10.0),
        part(ToolPart::Tine, 370.0),
    ]);
    write_comparison(&dir, &QUICK, &cases, &[], &[]).unwrap();
    let md = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    let section = &md[md.find("## Draft by tool part").expect("the section")..];
    let row = line(section, "| CSS | 5 |");
    assert_eq!(
        row,
        "| CSS | 5 | 1 | 1000 | 620 ± 5 (62 %) | 10 ± 5 (1 %) | 370 ± 5 (37 %) |"
    );
    assert!(
        !section.contains("| CSS | 3 |"),
        "a pass without the split is left out"
    );
}

/// The preset of these tests' comparisons (no note: the header stays as it was).
const QUICK: ComparisonPreset<'static> = ComparisonPreset {
    name: "quick",
    note: "",
};
