//! Multistart bounded minimisation of a cheap smooth function (a fitted response surface) with
//! argmin's Nelder–Mead.
//!
//! Bounds are handled by working in coded variables u ∈ [−1, 1]: the function is evaluated at the
//! projection of u onto the box, plus a quadratic penalty on the distance outside, so the simplex
//! is pulled back and the reported point always lies in the box.

use crate::error::{Error, Result};
use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;

const SOURCE: &str = "bounded minimisation";

/// Nelder–Mead iterations per start and dimension.
const ITERS_PER_DIMENSION: u64 = 400;
/// Initial simplex edge, coded units.
const SIMPLEX_EDGE: f64 = 0.25;

/// Best point found and its function value.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxMinimum {
    /// Minimiser, inside the box.
    pub x: Vec<f64>,
    /// Function value there.
    pub value: f64,
}

/// A box `lower ≤ x ≤ upper`, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Bounds {
    /// A box; refuses mismatched lengths, non-finite values and `lower > upper`
    /// (`lower == upper` fixes that coordinate).
    pub fn new(lower: &[f64], upper: &[f64]) -> Result<Self> {
        if lower.len() != upper.len() || lower.is_empty() {
            return Err(Error::Input {
                file: SOURCE.into(),
                message: format!(
                    "bounds have {} lower and {} upper values; they must match and be non-empty",
                    lower.len(),
                    upper.len()
                ),
            });
        }
        for (i, (l, u)) in lower.iter().zip(upper).enumerate() {
            if !(l.is_finite() && u.is_finite()) || l > u {
                return Err(Error::field(
                    SOURCE,
                    format!("bounds[{i}]"),
                    format!("is [{l}, {u}]; lower must not exceed upper and both must be finite"),
                ));
            }
        }
        Ok(Bounds {
            lower: lower.to_vec(),
            upper: upper.to_vec(),
        })
    }

    /// The coded box −1 … +1 in `k` dimensions.
    pub fn coded(k: usize) -> Result<Self> {
        Bounds::new(&vec![-1.0; k], &vec![1.0; k])
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.lower.len()
    }

    /// Lower corner.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper corner.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Centre of the box.
    pub fn centre(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(l, u)| 0.5 * (l + u))
            .collect()
    }

    /// Real → coded (a fixed coordinate maps to 0).
    pub fn to_coded(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .map(|(v, (l, u))| {
                if u > l {
                    (2.0 * v - l - u) / (u - l)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Coded → real, projecting onto the box first.
    pub fn to_real_clamped(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .map(|(c, (l, h))| 0.5 * (l + h) + 0.5 * (h - l) * c.clamp(-1.0, 1.0))
            .collect()
    }

    /// Interior starting points: a grid of `levels` per axis at coded (2i + 1)/levels − 1, or,
    /// where that would exceed `max_points`, the centre and the points ±0.5 along each axis.
    pub fn start_grid(&self, levels: usize, max_points: usize) -> Vec<Vec<f64>> {
        let k = self.dim();
        let levels = levels.max(1);
        let coded: Vec<Vec<f64>> = match levels.checked_pow(k as u32).filter(|n| *n <= max_points) {
            Some(n) => (0..n)
                .map(|mut idx| {
                    (0..k)
                        .map(|_| {
                            let i = idx % levels;
                            idx /= levels;
                            (2 * i + 1) as f64 / levels as f64 - 1.0
                        })
                        .collect()
                })
                .collect(),
            None => {
                let mut pts = vec![vec![0.0; k]];
                for j in 0..k {
                    for s in [-0.5, 0.5] {
                        let mut p = vec![0.0; k];
                        p[j] = s;
                        pts.push(p);
                    }
                }
                pts
            }
        };
        coded.iter().map(|u| self.to_real_clamped(u)).collect()
    }
}

struct Penalised<'a, F> {
    f: &'a F,
    bounds: &'a Bounds,
}

impl<F: Fn(&[f64]) -> f64> CostFunction for Penalised<'_, F> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        let outside: f64 = u.iter().map(|c| (c - c.clamp(-1.0, 1.0)).powi(2)).sum();
        let value = (self.f)(&self.bounds.to_real_clamped(u));
        // A NaN would stall the simplex ordering; treat it as the worst possible value.
        Ok(if value.is_nan() {
            f64::INFINITY
        } else {
            value + outside
        })
    }
}

fn nelder_mead<F: Fn(&[f64]) -> f64>(f: &F, bounds: &Bounds, u0: Vec<f64>) -> Result<Vec<f64>> {
    let k = u0.len();
    let mut simplex = vec![u0.clone()];
    for j in 0..k {
        let mut v = u0.clone();
        v[j] += if v[j] + SIMPLEX_EDGE <= 1.0 {
            SIMPLEX_EDGE
        } else {
            -SIMPLEX_EDGE
        };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-15)
        .map_err(|e| Error::Input {
            file: SOURCE.into(),
            message: e.to_string(),
        })?;
    let result = Executor::new(Penalised { f, bounds }, solver)
        .configure(|s| s.max_iters(ITERS_PER_DIMENSION * (k as u64 + 1)))
        .run()
        .map_err(|e| Error::Input {
            file: SOURCE.into(),
            message: format!("Nelder–Mead failed: {e}"),
        })?;
    Ok(result.state().get_best_param().cloned().unwrap_or(u0))
}

/// Minimises `f` over `bounds` from each of `starts` (real units, projected into the box) and
/// returns the best point. Each start runs Nelder–Mead twice (the second restarted from the first
/// result) because a single run can collapse its simplex early.
pub fn minimise_in_box<F: Fn(&[f64]) -> f64>(
    f: F,
    bounds: &Bounds,
    starts: &[Vec<f64>],
) -> Result<BoxMinimum> {
    let k = bounds.dim();
    if starts.is_empty()
        || starts
            .iter()
            .any(|s| s.len() != k || s.iter().any(|v| !v.is_finite()))
    {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!("need at least one finite start point of {k} values"),
        });
    }
    let mut best: Option<BoxMinimum> = None;
    for start in starts {
        let mut u: Vec<f64> = bounds
            .to_coded(start)
            .iter()
            .map(|c| c.clamp(-1.0, 1.0))
            .collect();
        for _ in 0..2 {
            u = nelder_mead(&f, bounds, u)?;
        }
        let x = bounds.to_real_clamped(&u);
        let value = f(&x);
        if best.as_ref().is_none_or(|b| value < b.value) {
            best = Some(BoxMinimum { x, value });
        }
    }
    best.ok_or_else(|| Error::Input {
        file: SOURCE.into(),
        message: "no start point".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_interior_and_boundary_minima_of_quadratics() {
        let b = Bounds::new(&[0.0, 8.0], &[6.0, 25.0]).unwrap();
        let inside = |x: &[f64]| (x[0] - 2.0).powi(2) + 0.01 * (x[1] - 12.0).powi(2);
        let m = minimise_in_box(inside, &b, &b.start_grid(3, 27)).unwrap();
        assert!(
            (m.x[0] - 2.0).abs() < 1e-5 && (m.x[1] - 12.0).abs() < 1e-4,
            "{:?}",
            m.x
        );
        // Minimum outside the box: the answer is the nearest corner.
        let outside = |x: &[f64]| (x[0] + 3.0).powi(2) + (x[1] - 40.0).powi(2);
        let m = minimise_in_box(outside, &b, &[b.centre()]).unwrap();
        assert_eq!(m.x, vec![0.0, 25.0]);
        assert!(Bounds::new(&[1.0], &[0.0]).is_err());
        assert!(minimise_in_box(inside, &b, &[]).is_err());
    }

    #[test]
    fn multistart_picks_the_global_of_two_minima() {
        let b = Bounds::coded(1).unwrap();
        // Local minimum near −0.6 (value ≈ 0.2), global near +0.7 (value ≈ 0).
        let f = |x: &[f64]| {
            ((x[0] + 0.6).powi(2) + 0.2) * ((x[0] - 0.7).powi(2)) / ((x[0] - 0.7).powi(2) + 0.1)
        };
        let m = minimise_in_box(f, &b, &b.start_grid(5, 10)).unwrap();
        assert!((m.x[0] - 0.7).abs() < 1e-4, "{:?}", m.x);
        assert_eq!(b.start_grid(5, 10).len(), 5);
        assert_eq!(Bounds::coded(5).unwrap().start_grid(3, 100).len(), 11);
    }
}
