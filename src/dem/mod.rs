//! The DEM core: particles, materials, contact laws, boundaries, neighbour search and the
//! stepping pipeline. It knows nothing of soil, funnels or tools.

pub mod checkpoint;
pub mod contact;
mod kernel;
pub mod material;
pub mod mesh;
pub mod neighbor;
pub mod particles;
pub mod simulation;
pub mod surface;

pub use material::{Material, MaterialSet, PairCoefficients};
pub use mesh::{TriMesh, Vec3};
pub use simulation::{SimConfig, Simulation};
pub use surface::{Motion, MovingMesh, PlaneWall};
