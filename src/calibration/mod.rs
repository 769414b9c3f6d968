//! Calibration of a soil layer: designs of experiments, response surfaces, ANOVA and the inverse
//! solve from a measured angle back to contact parameters.

pub mod anova;
pub mod box_minimise;
pub mod cache;
pub mod case;
pub mod doe;
pub mod inverse;
pub mod joint;
pub mod layers;
pub mod pipeline;
pub mod regression;
pub mod report;
pub mod responses;
pub mod spec;
pub mod table1_check;
