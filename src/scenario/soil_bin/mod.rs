//! Virtual soil-bin test (`docs/physics.md#soil-bin`): bed, tool pass, draft force and disturbance
//! metrics.

pub mod bed;
pub mod blade;
pub mod comparison;
pub mod controls;
pub mod cross_section;
pub mod disturbance;
pub mod motion;
pub mod outputs;
pub mod paired;
pub mod pass_case;
pub mod spec;
pub mod steady_rule;
pub mod steady_window;
pub mod study;
pub mod symmetry;
pub mod tool_pass;
