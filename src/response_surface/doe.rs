//! Designs of experiments in coded units (−1 … +1) and the mapping between coded and real units.
//!
//! Every design is a list of runs, one row per run and one column per factor, in coded units.
//! Run order is the standard order; use [`randomised_order`] to run them in random order.

use crate::error::{Error, Result};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Where design errors say they came from (the caller knows the file; we only know the call).
const SOURCE: &str = "design of experiments";

/// Centre points of a Box–Behnken design unless the calibration file says otherwise
/// (3 factors: 12 edge midpoints + 5 centre points = 17 runs).
pub const BOX_BEHNKEN_DEFAULT_CENTER_POINTS: usize = 5;

/// Columns of the 12-run Plackett–Burman design.
pub const PLACKETT_BURMAN_COLUMNS: usize = 11;

/// Generator row of the 12-run Plackett–Burman design (Plackett & Burman 1946):
/// + + − + + + − − − + −; the other rows are its cyclic shifts and a last row of all −.
const PB12_GENERATOR: [f64; PLACKETT_BURMAN_COLUMNS] =
    [1.0, 1.0, -1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, 1.0, -1.0];

/// A design in coded units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// One row per run, one column per design column, coded units.
    pub runs: Vec<Vec<f64>>,
    /// Columns that carry no factor (Plackett–Burman dummies); they estimate the error.
    pub dummy_columns: Vec<usize>,
    /// Rows that are centre points (all zeros), whose replicates give the pure error.
    pub center_rows: Vec<usize>,
}

impl Design {
    /// Number of runs.
    pub fn n_runs(&self) -> usize {
        self.runs.len()
    }

    /// The runs restricted to the factor columns (dummy columns removed).
    pub fn factor_runs(&self) -> Vec<Vec<f64>> {
        self.runs
            .iter()
            .map(|row| {
                row.iter()
                    .enumerate()
                    .filter(|(j, _)| !self.dummy_columns.contains(j))
                    .map(|(_, v)| *v)
                    .collect()
            })
            .collect()
    }
}

fn with_center_points(mut runs: Vec<Vec<f64>>, k: usize, center_points: usize) -> Design {
    let first = runs.len();
    runs.extend((0..center_points).map(|_| vec![0.0; k]));
    Design {
        runs,
        dummy_columns: Vec::new(),
        center_rows: (first..first + center_points).collect(),
    }
}

/// The 12-run Plackett–Burman screening design for `n_factors` (1 ≤ n ≤ 11) factors.
///
/// All 11 columns are returned; factors take the first `n_factors` columns, the rest are listed in
/// `dummy_columns`.
pub fn plackett_burman(n_factors: usize) -> Result<Design> {
    if n_factors == 0 || n_factors > PLACKETT_BURMAN_COLUMNS {
        return Err(Error::field(
            SOURCE,
            "n_factors",
            format!(
                "is {n_factors}; the 12-run Plackett–Burman design takes 1 to {PLACKETT_BURMAN_COLUMNS} factors"
            ),
        ));
    }
    let n = PLACKETT_BURMAN_COLUMNS;
    let mut runs: Vec<Vec<f64>> = (0..n)
        .map(|shift| {
            (0..n)
                .map(|j| PB12_GENERATOR[(j + n - shift) % n])
                .collect()
        })
        .collect();
    runs.push(vec![-1.0; n]);
    Ok(Design {
        runs,
        dummy_columns: (n_factors..n).collect(),
        center_rows: Vec::new(),
    })
}

/// Box–Behnken design for `k` = 3…5 factors: for every pair of factors the four (±1, ±1)
/// combinations with the other factors at 0, then `center_points` centre runs
/// (k = 3: 12 + centre; k = 4: 24 + centre; k = 5: 40 + centre).
pub fn box_behnken(k: usize, center_points: usize) -> Result<Design> {
    if !(3..=5).contains(&k) {
        return Err(Error::field(
            SOURCE,
            "factors",
            format!(
                "Box–Behnken design has {k} factors; the pairwise construction supports 3 to 5"
            ),
        ));
    }
    let mut runs = Vec::with_capacity(2 * k * (k - 1) + center_points);
    for i in 0..k {
        for j in i + 1..k {
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                let mut row = vec![0.0; k];
                row[i] = a;
                row[j] = b;
                runs.push(row);
            }
        }
    }
    Ok(with_center_points(runs, k, center_points))
}

/// Axial distance of a central composite design.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum CcdAlpha {
    /// α = (2^k)^(1/4): prediction variance depends only on the distance from the centre.
    Rotatable,
    /// α = 1: axial points on the cube faces, so every run stays inside the factor ranges.
    FaceCentred,
    /// A given α > 0.
    Value(f64),
}

impl CcdAlpha {
    /// The axial distance for `k` factors.
    pub fn distance(self, k: usize) -> f64 {
        match self {
            CcdAlpha::Rotatable => (2f64.powi(k as i32)).powf(0.25),
            CcdAlpha::FaceCentred => 1.0,
            CcdAlpha::Value(a) => a,
        }
    }
}

/// Largest number of factors of a full-factorial central composite design.
const CCD_MAX_FACTORS: usize = 8;

/// Central composite design: the 2^k factorial corners, 2k axial points at ±α, then
/// `center_points` centre runs.
pub fn central_composite(k: usize, alpha: CcdAlpha, center_points: usize) -> Result<Design> {
    if !(2..=CCD_MAX_FACTORS).contains(&k) {
        return Err(Error::field(
            SOURCE,
            "factors",
            format!(
                "central composite design has {k} factors; supported are 2 to {CCD_MAX_FACTORS}"
            ),
        ));
    }
    let a = alpha.distance(k);
    if !(a.is_finite() && a > 0.0) {
        return Err(Error::field(
            SOURCE,
            "alpha",
            format!("is {a}; it must be a positive number"),
        ));
    }
    let mut runs = Vec::with_capacity((1 << k) + 2 * k + center_points);
    for corner in 0..1usize << k {
        runs.push(
            (0..k)
                .map(|j| if corner >> j & 1 == 1 { 1.0 } else { -1.0 })
                .collect(),
        );
    }
    for j in 0..k {
        for sign in [-1.0, 1.0] {
            let mut row = vec![0.0; k];
            row[j] = sign * a;
            runs.push(row);
        }
    }
    Ok(with_center_points(runs, k, center_points))
}

/// Latin hypercube of `n_runs` points in `k` dimensions, coded units, seeded: each factor's range
/// is cut into `n_runs` equal strata and every stratum holds exactly one point.
pub fn latin_hypercube(n_runs: usize, k: usize, seed: u64) -> Result<Vec<Vec<f64>>> {
    use rand::Rng;
    if n_runs == 0 || k == 0 {
        return Err(Error::field(
            SOURCE,
            "runs",
            format!("Latin hypercube of {n_runs} runs in {k} dimensions; both must be at least 1"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut runs = vec![vec![0.0; k]; n_runs];
    for j in 0..k {
        let mut strata: Vec<usize> = (0..n_runs).collect();
        strata.shuffle(&mut rng);
        for (row, stratum) in runs.iter_mut().zip(strata) {
            let u: f64 = rng.random();
            row[j] = -1.0 + 2.0 * (stratum as f64 + u) / n_runs as f64;
        }
    }
    Ok(runs)
}

/// A seeded random permutation of `0..n`: the order in which to run the `n` runs of a design.
pub fn randomised_order(n: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    order
}

/// A factor of a design and its range in real units: coded −1 is `low`, +1 is `high`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Factor {
    /// Name (the parameter it sets, e.g. `restitution_pp`).
    pub name: String,
    /// Real value at coded −1.
    pub low: f64,
    /// Real value at coded +1.
    pub high: f64,
}

impl Factor {
    /// A checked factor.
    pub fn new(name: impl Into<String>, low: f64, high: f64) -> Result<Self> {
        let factor = Factor {
            name: name.into(),
            low,
            high,
        };
        factor.validate()?;
        Ok(factor)
    }

    /// Refuses a range that is empty, reversed or not finite.
    pub fn validate(&self) -> Result<()> {
        if !(self.low.is_finite() && self.high.is_finite()) || self.low >= self.high {
            return Err(Error::field(
                SOURCE,
                format!("factors.{}", self.name),
                format!(
                    "has range low = {}, high = {}; low must be below high and both finite",
                    self.low, self.high
                ),
            ));
        }
        Ok(())
    }

    /// Real value at the centre of the range (coded 0).
    pub fn centre(&self) -> f64 {
        0.5 * (self.low + self.high)
    }

    /// Half the range: one coded unit in real units.
    pub fn half_range(&self) -> f64 {
        0.5 * (self.high - self.low)
    }

    /// Coded → real.
    pub fn to_real(&self, coded: f64) -> f64 {
        self.centre() + coded * self.half_range()
    }

    /// Real → coded.
    pub fn to_coded(&self, real: f64) -> f64 {
        (real - self.centre()) / self.half_range()
    }
}

fn check_width(row: &[f64], factors: &[Factor]) -> Result<()> {
    if row.len() != factors.len() {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "a run has {} values but there are {} factors",
                row.len(),
                factors.len()
            ),
        });
    }
    Ok(())
}

/// A coded run in real units (one value per factor).
pub fn run_to_real(factors: &[Factor], coded: &[f64]) -> Result<Vec<f64>> {
    check_width(coded, factors)?;
    factors.iter().try_for_each(Factor::validate)?;
    Ok(factors
        .iter()
        .zip(coded)
        .map(|(f, c)| f.to_real(*c))
        .collect())
}

/// A real run in coded units (one value per factor).
pub fn run_to_coded(factors: &[Factor], real: &[f64]) -> Result<Vec<f64>> {
    check_width(real, factors)?;
    factors.iter().try_for_each(Factor::validate)?;
    Ok(factors
        .iter()
        .zip(real)
        .map(|(f, r)| f.to_coded(*r))
        .collect())
}

/// Points of a path of steepest ascent (or descent, with a negative step) in real units:
/// `centre + i·step` for i = 0 … `n_steps` (row 0 is the centre itself).
pub fn steepest_ascent_path(centre: &[f64], step: &[f64], n_steps: usize) -> Result<Vec<Vec<f64>>> {
    if centre.len() != step.len() || centre.is_empty() {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "steepest ascent: centre has {} values and step {}; they must match and be non-empty",
                centre.len(),
                step.len()
            ),
        });
    }
    if centre.iter().chain(step).any(|v| !v.is_finite()) {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: "steepest ascent: centre and step must be finite".into(),
        });
    }
    Ok((0..=n_steps)
        .map(|i| {
            centre
                .iter()
                .zip(step)
                .map(|(c, s)| c + i as f64 * s)
                .collect()
        })
        .collect())
}

/// Real-unit step of a steepest-ascent path from first-order coefficients in coded units: the
/// coded step is proportional to the coefficients and moves the factor with the largest
/// |coefficient| by `coded_step` (negative to descend).
pub fn steepest_ascent_step(
    coefficients: &[f64],
    factors: &[Factor],
    coded_step: f64,
) -> Result<Vec<f64>> {
    check_width(coefficients, factors)?;
    factors.iter().try_for_each(Factor::validate)?;
    let largest = coefficients.iter().fold(0.0f64, |m, b| m.max(b.abs()));
    if !(largest > 0.0 && largest.is_finite() && coded_step.is_finite()) {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: "steepest ascent: all first-order coefficients are zero (or not finite), so \
                      there is no direction to move in"
                .into(),
        });
    }
    Ok(coefficients
        .iter()
        .zip(factors)
        .map(|(b, f)| coded_step * b / largest * f.half_range())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column(runs: &[Vec<f64>], j: usize) -> Vec<f64> {
        runs.iter().map(|r| r[j]).collect()
    }

    #[test]
    fn plackett_burman_columns_are_orthogonal_and_balanced() {
        let d = plackett_burman(7).unwrap();
        assert_eq!(d.n_runs(), 12);
        assert_eq!(d.dummy_columns, vec![7, 8, 9, 10]);
        assert_eq!(d.runs[0], PB12_GENERATOR.to_vec());
        assert_eq!(d.runs[1][0], -1.0); // cyclic shift: row 1 starts with the generator's last sign
        assert!(d.runs[11].iter().all(|v| *v == -1.0));
        for i in 0..11 {
            let ci = column(&d.runs, i);
            assert_eq!(ci.iter().sum::<f64>(), 0.0, "column {i} unbalanced");
            for j in 0..11 {
                let cj = column(&d.runs, j);
                let dot: f64 = ci.iter().zip(&cj).map(|(a, b)| a * b).sum();
                assert_eq!(dot, if i == j { 12.0 } else { 0.0 }, "X'X[{i}][{j}]");
            }
        }
        assert_eq!(d.factor_runs()[0].len(), 7);
        assert!(plackett_burman(12).is_err());
        assert!(plackett_burman(0).is_err());
    }

    #[test]
    fn box_behnken_three_factors_is_twelve_edge_midpoints_plus_centres() {
        let d = box_behnken(3, BOX_BEHNKEN_DEFAULT_CENTER_POINTS).unwrap();
        assert_eq!(d.n_runs(), 17);
        assert_eq!(d.center_rows, (12..17).collect::<Vec<_>>());
        for row in &d.runs[..12] {
            // An edge midpoint of the cube: exactly one zero, the others ±1.
            assert_eq!(row.iter().filter(|v| **v == 0.0).count(), 1);
            assert!(row.iter().all(|v| v.abs() == 1.0 || *v == 0.0));
        }
        let mut distinct = d.runs[..12].to_vec();
        distinct.sort_by(|a, b| a.partial_cmp(b).unwrap());
        distinct.dedup();
        assert_eq!(distinct.len(), 12);
        assert_eq!(box_behnken(4, 3).unwrap().n_runs(), 27);
        assert_eq!(box_behnken(5, 6).unwrap().n_runs(), 46);
        assert!(box_behnken(2, 1).is_err());
        assert!(box_behnken(6, 1).is_err());
    }

    #[test]
    fn central_composite_has_corners_axials_and_rotatable_alpha() {
        let d = central_composite(3, CcdAlpha::Rotatable, 6).unwrap();
        assert_eq!(d.n_runs(), 8 + 6 + 6);
        let alpha = 8f64.powf(0.25);
        assert!((alpha - 1.681_792_830_507_429).abs() < 1e-12);
        for row in &d.runs[8..14] {
            let nonzero: Vec<f64> = row.iter().copied().filter(|v| *v != 0.0).collect();
            assert_eq!(nonzero.len(), 1);
            assert!((nonzero[0].abs() - alpha).abs() < 1e-12);
        }
        assert!(d.runs[..8].iter().all(|r| r.iter().all(|v| v.abs() == 1.0)));
        let k2 = central_composite(2, CcdAlpha::Rotatable, 0).unwrap();
        assert!((k2.runs[4][0].abs() - 2f64.sqrt()).abs() < 1e-12);
        let face = central_composite(4, CcdAlpha::FaceCentred, 1).unwrap();
        assert_eq!(face.n_runs(), 16 + 8 + 1);
        assert!(face.runs.iter().all(|r| r.iter().all(|v| v.abs() <= 1.0)));
        assert!(central_composite(3, CcdAlpha::Value(-1.0), 1).is_err());
    }

    #[test]
    fn factor_maps_coded_to_real_and_back_and_refuses_reversed_range() {
        let f = Factor::new("spacing_mm", 8.0, 25.0).unwrap();
        assert_eq!(f.to_real(-1.0), 8.0);
        assert_eq!(f.to_real(1.0), 25.0);
        assert!((f.to_real(0.0) - 16.5).abs() < 1e-12);
        assert!((f.to_coded(12.25) + 0.5).abs() < 1e-12);
        let err = Factor::new("restitution", 0.6, 0.2)
            .unwrap_err()
            .to_string();
        assert!(err.contains("factors.restitution"), "{err}");
        assert!(Factor::new("x", 1.0, 1.0).is_err());
        let real = run_to_real(std::slice::from_ref(&f), &[0.5]).unwrap();
        assert!((real[0] - 20.75).abs() < 1e-12);
        assert!(run_to_coded(&[f], &[1.0, 2.0]).is_err());
    }

    #[test]
    fn steepest_ascent_moves_in_equal_real_steps() {
        let factors = [
            Factor::new("a", 0.0, 2.0).unwrap(),
            Factor::new("b", 10.0, 30.0).unwrap(),
        ];
        let step = steepest_ascent_step(&[2.0, -1.0], &factors, 1.0).unwrap();
        assert!((step[0] - 1.0).abs() < 1e-12 && (step[1] + 5.0).abs() < 1e-12);
        let path = steepest_ascent_path(&[1.0, 20.0], &step, 3).unwrap();
        assert_eq!(path.len(), 4);
        assert!((path[3][0] - 4.0).abs() < 1e-12 && (path[3][1] - 5.0).abs() < 1e-12);
        assert!(steepest_ascent_step(&[0.0, 0.0], &factors, 1.0).is_err());
        assert!(steepest_ascent_path(&[1.0], &[1.0, 2.0], 2).is_err());
    }

    #[test]
    fn randomised_order_is_a_seeded_permutation() {
        let a = randomised_order(17, 42);
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, (0..17).collect::<Vec<_>>());
        assert_eq!(a, randomised_order(17, 42));
        assert_ne!(a, randomised_order(17, 43));
    }

    #[test]
    fn latin_hypercube_puts_one_point_in_each_stratum() {
        let runs = latin_hypercube(10, 3, 7).unwrap();
        for j in 0..3 {
            let mut strata: Vec<usize> = runs
                .iter()
                .map(|r| ((r[j] + 1.0) / 2.0 * 10.0).floor() as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
        assert_eq!(runs, latin_hypercube(10, 3, 7).unwrap());
        assert!(latin_hypercube(0, 3, 7).is_err());
    }
}
