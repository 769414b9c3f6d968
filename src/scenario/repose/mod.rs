//! Virtual angle-of-repose tests for cohesive soil (`docs/repose.md`): a metered pour through a
//! funnel (`test: funnel`, the study's method) or into a tube that is then lifted
//! (`test: cylinder`), the angle read from the heap's silhouette over its height, and the
//! outcome classified.
//!
//! - `spec`: the settings file (lengths in particle diameters).
//! - `geometry`: funnel, tube and plate in SI units.
//! - `run`: the run itself (feed, lift, rest, measurement).
//! - `at_once`: the funnel filled at `t = 0` instead of fed (`fill: "at_once"`, cross-code checks).
//! - `silhouette`: the heap's silhouettes and the flank fits.
//! - `outcome`: cone / mesa / clogged / spread, and the reading of a final state.
//! - `foreign`: heaps poured by other codes (CSV, LAMMPS dump), measured the same way.
//! - `seeds`: repeats over seeds → mean, sd, 95 % interval.

pub mod at_once;
pub mod foreign;
pub mod geometry;
pub mod outcome;
pub mod run;
pub mod seeds;
pub mod silhouette;
pub mod spec;

pub use outcome::Outcome;
pub use run::{HeapTest, HeapTestResult, Phase, Progress};
pub use seeds::{SeedSummary, summarise};
pub use spec::{FillMode, HeapTestSpec, TestKind};
