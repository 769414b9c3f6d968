//! The whole verification suite (`docs/physics.md#verification`) must pass: every case asserts a
//! number.

#[test]
fn every_verification_case_passes() {
    let cases = subsoil::verification::run_all().expect("suite runs");
    assert!(cases.len() >= 80, "only {} cases", cases.len());
    let failed: Vec<String> = cases
        .iter()
        .filter(|c| !c.pass)
        .map(|c| {
            format!(
                "{}: expected {:e}, got {:e} (error {:.2e} > {:.1e})",
                c.name, c.expected, c.got, c.rel_error, c.tolerance
            )
        })
        .collect();
    for c in &cases {
        eprintln!(
            "{:<60} {:>14.6e} {:>14.6e} {:>9.2e} {}",
            c.name,
            c.expected,
            c.got,
            c.rel_error,
            if c.pass { "ok" } else { "FAIL" }
        );
    }
    assert!(failed.is_empty(), "failed cases:\n{}", failed.join("\n"));
}
