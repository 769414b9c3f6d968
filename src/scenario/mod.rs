//! Scenarios built on the DEM core: each owns its setup and measurements and returns a plain result.

pub mod bench_bed;
pub mod feed;
pub mod packing;
pub mod repose;
pub mod shear_box;
pub mod soil_bin;
