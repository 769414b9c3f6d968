//! Statistics: mean and sample sd (`describe`, for every caller), and for ranking designs the
//! standard error of an autocorrelated series' mean, the studentized range distribution, Tukey-type multiple comparisons with a
//! compact letter display, the two-way analysis of variance, a trend test and replication planning.
//!
//! A leaf: it depends on nothing of ours but [`crate::error`]; statrs supplies the normal,
//! gamma and F functions. What the numbers mean for the soil-bin comparison: `docs/statistics.md`.

pub mod anova;
pub mod batch_means;
pub mod describe;
pub mod letters;
pub mod power;
pub mod studentized_range;
pub mod trend;
pub mod tukey;

pub use anova::{AnovaRow, TwoWayAnova, two_way_anova};
pub use batch_means::{MeanSe, batch_means, integrated_autocorrelation_time};
pub use describe::{mean, mean_sd, sample_variance};
pub use letters::compact_letters;
pub use power::{beds_for_paired_difference, detectable_difference, passes_for_difference};
pub use studentized_range::{ptukey, qtukey};
pub use trend::{Trend, linear_trend};
pub use tukey::{PairDifference, Pairwise, games_howell, tukey_hsd};

use crate::error::Error;

/// An input error of this module (`what` names the procedure).
fn input(what: &str, message: String) -> Error {
    Error::Input {
        file: what.into(),
        message,
    }
}
