//! Response-surface numerics shared by calibration and the design search: designs of experiments,
//! least-squares polynomial fits, their ANOVA, and bounded minimisation of a fitted surface. They
//! know nothing of soil, tools or DEM runs: a design is points in a box, a fit is numbers in, a
//! polynomial out.

pub mod anova;
pub mod box_minimise;
pub mod doe;
pub mod regression;
