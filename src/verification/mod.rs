//! The verification suite (`docs/physics.md#verification`): single-impact benchmarks of Chung & Ooi
//! (2011), the JKR regression table, and conservation / statics checks. Each case returns expected
//! vs got; `subsoil verify` prints them and the tests assert them.

mod cohesion;
mod impacts;
mod statics;

use serde::Serialize;

/// One verified quantity.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Case and quantity, e.g. `C&O 1 glass: delta_max (m)`.
    pub name: String,
    /// Analytic or reference value.
    pub expected: f64,
    /// What the code produced.
    pub got: f64,
    /// |got − expected| / |expected| (absolute error when expected is 0).
    pub rel_error: f64,
    /// Allowed error.
    pub tolerance: f64,
    /// Whether `rel_error ≤ tolerance`.
    pub pass: bool,
}

impl CaseResult {
    /// Compares `got` to `expected` with a relative tolerance.
    pub fn new(name: impl Into<String>, expected: f64, got: f64, tolerance: f64) -> Self {
        let rel_error = if expected == 0.0 {
            got.abs()
        } else {
            ((got - expected) / expected).abs()
        };
        CaseResult {
            name: name.into(),
            expected,
            got,
            rel_error,
            tolerance,
            pass: rel_error <= tolerance,
        }
    }
}

/// Runs every case. Fast (seconds in a release build).
pub fn run_all() -> crate::Result<Vec<CaseResult>> {
    let mut out = Vec::new();
    out.extend(impacts::chung_ooi()?);
    out.extend(cohesion::jkr_cases()?);
    out.extend(statics::conservation_and_statics()?);
    Ok(out)
}
