//! subsoil: DEM toolkit for designing soil-engaging tools.
//!
//! Layers (dependencies point down only):
//! `(calibration | search) → scenario (repose, shear_box, soil_bin) → (soil, design) → dem`,
//! with `io` (files, VTK, plots) used from the edges, `stats` a leaf, `response_surface` (designs of
//! experiments, fits, their ANOVA, bounded minimisation) a leaf both methods share and `experiment`
//! (where a method's runs execute: here or on Slurm) a leaf the methods use. The command line
//! (`src/cli/`) belongs to the binary, not to this library.

pub mod calibration;
pub mod cases;
pub mod dem;
pub mod design;
pub mod error;
pub mod experiment;
pub mod io;
pub mod observe;
pub mod response_surface;
pub mod scenario;
pub mod search;
pub mod soil;
pub mod stats;
pub mod verification;

pub use error::{Error, Result};
