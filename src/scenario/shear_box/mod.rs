//! Virtual direct-shear box (`docs/shear_box.md`): the bulk strength of the DEM soil as
//! Mohr–Coulomb cohesion c and friction angle φ.
//!
//! Method (see also `docs/shear_box.md`):
//! 1. Geometry in nominal particle diameters d: a square box `plan_diameters` × `plan_diameters`,
//!    filled to `height_diameters` by rain: the particle count is that volume at the layer's
//!    bulk density, placed at random (`fill_random`) in a loose cloud above the floor inside
//!    four plane walls, settled under gravity.
//! 2. The side walls are replaced by the split box, steel meshes standing where they stood:
//!    a fixed lower box up to the shear plane (half the settled height) less half the gap, and
//!    an upper frame (four sides, open at top and bottom) from the plane plus half the gap. The
//!    gap is `gap_diameters` (< 1 d: no particle passes). A shelf on the lower box's leading side
//!    and a flange on the frame's trailing side keep the halves closed while they shift.
//! 3. Per normal stress, from its own copy of the settled sample: a steel lid (a plate moving with
//!    the frame) is servo-controlled to hold σ_n on the overlap area: every 20 steps its vertical
//!    speed is set to (σ_measured − σ_n)·h / (M τ), clamped to ±`servo_max_speed_mm_s`, with h the
//!    sample height, τ = `servo_time_constant_s` and M = E*^(2/3) σ_n^(1/3) a Hertzian estimate of
//!    the packing's modulus (so an elastic sample would close its error with time constant τ);
//!    until the lid first carries half its load it approaches at the full speed.
//! 4. Shear: the frame and the lid move in +x at `shear_speed_mm_s` to
//!    `max_shear_displacement_diameters`. Shear force T = the x-force of the sample on the lid and the
//!    frame's sides (the flange touches only the lower half); normal force N = lid load + weight of
//!    the particles above the plane at the start of shear. The box is smooth by default
//!    (`wall_friction` 0, the usual DEM choice): rough walls take part of the lid load and, on
//!    the frame's leading wall, a vertical friction force of up to μ·T that loads the plane
//!    beyond σ_n (measured: on an 8 d box at 1 kPa the plane saw 9 kPa with Table 1's 0.57).
//!    A = L (L − Δ), the current overlap area of the halves; τ = T/A, σ = N/A per record.
//! 5. Peak: the largest moving average of τ over `peak_smoothing_points` records (σ averaged
//!    alike); residual: the mean over the last `residual_window_fraction` of the displacement.
//!    τ_peak = c + σ tan φ by least squares over the stresses → c, φ with standard errors,
//!    95 % Student-t intervals and R² (and the residual line alike).
//!
//! The run is deterministic for a seed: the core's results do not depend on the thread count.

mod fit;
mod outputs;
mod run;
mod spec;

pub use fit::{MohrCoulombFit, mohr_coulomb_fit};
pub use outputs::{plot_mohr_coulomb, plot_shear_curves, write_curves_csv};
pub use run::{CurvePoint, ShearProgress, ShearResult, StressTest, shear_test};
pub use spec::ShearBoxSpec;
