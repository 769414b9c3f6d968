//! Scenarios built on the DEM core: each owns its setup and measurements and returns a plain result.

pub mod bench_bed;
pub mod funnel;
pub mod packing;
pub mod shear_box;
pub mod soil_bin;
