//! Calibration of a soil layer: virtual tests over a design of experiments, response surfaces
//! (`crate::response_surface`) and the inverse solve from a measured angle back to contact parameters.

pub mod cache;
pub mod case;
pub mod inverse;
pub mod joint;
pub mod layers;
pub mod pipeline;
pub mod report;
pub mod responses;
pub mod spec;
pub mod study;
pub mod table1_check;
