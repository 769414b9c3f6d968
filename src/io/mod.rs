//! File formats and pictures, used from the edges (scenarios, CLI), never from contact laws.

pub mod font;
pub mod json;
pub mod plot;
pub mod stl;
pub mod vtk;
