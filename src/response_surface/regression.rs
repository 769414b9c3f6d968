//! Polynomial response-surface models fitted by least squares.
//!
//! The model is a list of [`Term`]s (so terms can be dropped); the full quadratic is
//! `y = b0 + Σ b_i x_i + Σ b_ij x_i x_j + Σ b_ii x_i²`. The fit uses the singular value
//! decomposition of the column-equilibrated model matrix, never the normal equations, so that
//! badly scaled factors (NIST Pontius: x up to 3·10⁶, x² up to 9·10¹²) keep their accuracy.

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

const SOURCE: &str = "response surface";

/// Singular values below this fraction of the largest mean the terms cannot be estimated apart.
const RANK_TOLERANCE: f64 = 1e-12;

/// One term of a polynomial model in factors indexed from 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Term {
    /// b0.
    Intercept,
    /// b_i x_i.
    Linear(usize),
    /// b_ij x_i x_j with i < j.
    Interaction(usize, usize),
    /// b_ii x_i².
    Square(usize),
}

impl Term {
    /// The term's value at `x`.
    pub fn value(&self, x: &[f64]) -> f64 {
        match *self {
            Term::Intercept => 1.0,
            Term::Linear(i) => x[i],
            Term::Interaction(i, j) => x[i] * x[j],
            Term::Square(i) => x[i] * x[i],
        }
    }

    /// ∂(term)/∂x_k at `x`.
    pub fn derivative(&self, x: &[f64], k: usize) -> f64 {
        match *self {
            Term::Intercept => 0.0,
            Term::Linear(i) => f64::from(u8::from(i == k)),
            Term::Interaction(i, j) => {
                (if i == k { x[j] } else { 0.0 }) + (if j == k { x[i] } else { 0.0 })
            }
            Term::Square(i) => {
                if i == k {
                    2.0 * x[i]
                } else {
                    0.0
                }
            }
        }
    }

    /// Factors the term contains.
    pub fn factors(&self) -> Vec<usize> {
        match *self {
            Term::Intercept => Vec::new(),
            Term::Linear(i) | Term::Square(i) => vec![i],
            Term::Interaction(i, j) => vec![i, j],
        }
    }

    /// Highest factor index plus one (0 for the intercept).
    fn width(&self) -> usize {
        self.factors().iter().max().map_or(0, |m| m + 1)
    }

    /// Name with factor names: `x1`, `x1*x2`, `x1^2` by default (1-based), or e.g. `A*B`.
    pub fn name(&self, factor_names: &[String]) -> String {
        let n = |i: usize| {
            factor_names
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("x{}", i + 1))
        };
        match *self {
            Term::Intercept => "intercept".into(),
            Term::Linear(i) => n(i),
            Term::Interaction(i, j) => format!("{}*{}", n(i), n(j)),
            Term::Square(i) => format!("{}^2", n(i)),
        }
    }
}

/// Intercept and the k main effects (screening model).
pub fn linear_terms(k: usize) -> Vec<Term> {
    std::iter::once(Term::Intercept)
        .chain((0..k).map(Term::Linear))
        .collect()
}

/// Full quadratic in `k` factors: intercept, main effects, two-factor interactions, squares.
pub fn quadratic_terms(k: usize) -> Vec<Term> {
    let mut terms = linear_terms(k);
    for i in 0..k {
        for j in i + 1..k {
            terms.push(Term::Interaction(i, j));
        }
    }
    terms.extend((0..k).map(Term::Square));
    terms
}

/// Default factor names `x1 … xk`.
pub fn default_factor_names(k: usize) -> Vec<String> {
    (1..=k).map(|i| format!("x{i}")).collect()
}

/// A fitted model with what the ANOVA needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Fit {
    /// Model terms, in the order of `coefficients`.
    pub terms: Vec<Term>,
    /// Least-squares coefficients.
    pub coefficients: Vec<f64>,
    /// Names of the factors (default `x1 … xk`).
    pub factor_names: Vec<String>,
    /// The runs the model was fitted to (one row per run).
    pub x: Vec<Vec<f64>>,
    /// The observed responses.
    pub y: Vec<f64>,
    /// Fitted values at the runs.
    pub fitted: Vec<f64>,
    /// Observed minus fitted.
    pub residuals: Vec<f64>,
    /// Leverages: the diagonal of the hat matrix.
    pub leverage: Vec<f64>,
    /// (X'X)⁻¹, the coefficient covariance divided by σ².
    pub unscaled_covariance: Vec<Vec<f64>>,
}

/// Least-squares fit of `terms` to runs `x` (one row per run) and responses `y`.
pub fn fit(terms: &[Term], x: &[Vec<f64>], y: &[f64]) -> Result<Fit> {
    let input = |message: String| Error::Input {
        file: SOURCE.into(),
        message,
    };
    let n = x.len();
    let p = terms.len();
    if n != y.len() {
        return Err(input(format!("{n} runs but {} responses", y.len())));
    }
    if p == 0 {
        return Err(input("the model has no terms".into()));
    }
    let k = x.first().map_or(0, Vec::len);
    if x.iter().any(|r| r.len() != k) {
        return Err(input("runs have different numbers of factors".into()));
    }
    if let Some(t) = terms
        .iter()
        .find(|t| t.width() > k || matches!(t, Term::Interaction(i, j) if i >= j))
    {
        return Err(input(format!(
            "term {t:?} does not fit runs with {k} factors"
        )));
    }
    for (a, t) in terms.iter().enumerate() {
        if terms[..a].contains(t) {
            return Err(input(format!("term {t:?} appears twice")));
        }
    }
    if x.iter().flatten().chain(y).any(|v| !v.is_finite()) {
        return Err(input("runs and responses must be finite numbers".into()));
    }
    if n < p {
        return Err(input(format!(
            "{n} runs cannot estimate {p} terms; add runs or drop terms"
        )));
    }

    let design = DMatrix::from_fn(n, p, |r, c| terms[c].value(&x[r]));
    // Equilibrate columns so the singular values measure real collinearity, not units.
    let scale: Vec<f64> = (0..p)
        .map(|c| {
            let norm = design.column(c).norm();
            if norm > 0.0 { 1.0 / norm } else { 1.0 }
        })
        .collect();
    let scaled = DMatrix::from_fn(n, p, |r, c| design[(r, c)] * scale[c]);
    let svd = scaled.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u.as_ref(), svd.v_t.as_ref()) else {
        return Err(input("singular value decomposition failed".into()));
    };
    let s = &svd.singular_values;
    let s_max = s.max();
    let rank = s.iter().filter(|v| **v > RANK_TOLERANCE * s_max).count();
    if rank < p || s_max == 0.0 {
        return Err(input(format!(
            "the {p} terms cannot be estimated from these {n} runs (rank {rank}); the design does \
             not separate them: drop terms or add runs"
        )));
    }
    let y_vec = DVector::from_column_slice(y);
    let uty = u.transpose() * &y_vec;
    let scaled_coef = v_t.transpose() * DVector::from_fn(p, |i, _| uty[i] / s[i]);
    let coefficients: Vec<f64> = (0..p).map(|c| scaled_coef[c] * scale[c]).collect();

    // (X'X)⁻¹ = D V Σ⁻² Vᵀ D for the equilibrated X·D.
    let v = v_t.transpose();
    let unscaled_covariance = (0..p)
        .map(|a| {
            (0..p)
                .map(|b| {
                    (0..p)
                        .map(|i| v[(a, i)] * v[(b, i)] / (s[i] * s[i]))
                        .sum::<f64>()
                        * scale[a]
                        * scale[b]
                })
                .collect()
        })
        .collect();
    let leverage = (0..n)
        .map(|r| (0..p).map(|i| u[(r, i)] * u[(r, i)]).sum())
        .collect();
    let coef = DVector::from_column_slice(&coefficients);
    let fitted_vec = &design * coef;
    let fitted: Vec<f64> = fitted_vec.iter().copied().collect();
    let residuals = y.iter().zip(&fitted).map(|(o, f)| o - f).collect();
    Ok(Fit {
        terms: terms.to_vec(),
        coefficients,
        factor_names: default_factor_names(k),
        x: x.to_vec(),
        y: y.to_vec(),
        fitted,
        residuals,
        leverage,
        unscaled_covariance,
    })
}

impl Fit {
    /// Number of factors.
    pub fn n_factors(&self) -> usize {
        self.factor_names.len()
    }

    /// The same fit with factor names for the term names.
    pub fn with_factor_names(mut self, names: Vec<String>) -> Result<Self> {
        if names.len() != self.n_factors() {
            return Err(Error::Input {
                file: SOURCE.into(),
                message: format!(
                    "{} factor names for {} factors",
                    names.len(),
                    self.n_factors()
                ),
            });
        }
        self.factor_names = names;
        Ok(self)
    }

    /// Term names in coefficient order (`intercept`, `x1`, `x1*x2`, `x1^2` or with factor names).
    pub fn term_names(&self) -> Vec<String> {
        self.terms
            .iter()
            .map(|t| t.name(&self.factor_names))
            .collect()
    }

    /// Coefficient of `term`, if the model has it.
    pub fn coefficient(&self, term: Term) -> Option<f64> {
        self.terms
            .iter()
            .position(|t| *t == term)
            .map(|i| self.coefficients[i])
    }

    fn check_point(&self, x: &[f64]) -> Result<()> {
        if x.len() != self.n_factors() || x.iter().any(|v| !v.is_finite()) {
            return Err(Error::Input {
                file: SOURCE.into(),
                message: format!(
                    "a point with {} values given to a model of {} factors (or not finite)",
                    x.len(),
                    self.n_factors()
                ),
            });
        }
        Ok(())
    }

    /// Predicted response at `x` (same units as the fitted runs).
    pub fn predict(&self, x: &[f64]) -> Result<f64> {
        self.check_point(x)?;
        Ok(self.eval(x))
    }

    /// Gradient of the predicted response at `x`.
    pub fn gradient(&self, x: &[f64]) -> Result<Vec<f64>> {
        self.check_point(x)?;
        Ok(self.eval_gradient(x))
    }

    /// Prediction without the width check, for optimisers that already checked it.
    pub(crate) fn eval(&self, x: &[f64]) -> f64 {
        self.terms
            .iter()
            .zip(&self.coefficients)
            .map(|(t, b)| b * t.value(x))
            .sum()
    }

    pub(crate) fn eval_gradient(&self, x: &[f64]) -> Vec<f64> {
        (0..self.n_factors())
            .map(|k| {
                self.terms
                    .iter()
                    .zip(&self.coefficients)
                    .map(|(t, b)| b * t.derivative(x, k))
                    .sum()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::response_surface::doe::box_behnken;

    fn known_quadratic(x: &[f64]) -> f64 {
        30.0 + 2.5 * x[0] - 1.25 * x[1] + 0.75 * x[2] + 0.5 * x[0] * x[1] - 0.3 * x[0] * x[2]
            + 0.2 * x[1] * x[2]
            - 1.5 * x[0] * x[0]
            + 0.8 * x[1] * x[1]
            - 0.4 * x[2] * x[2]
    }

    #[test]
    fn regression_recovers_known_quadratic_on_box_behnken() {
        let d = box_behnken(3, 5).unwrap();
        let y: Vec<f64> = d.runs.iter().map(|r| known_quadratic(r)).collect();
        let f = fit(&quadratic_terms(3), &d.runs, &y).unwrap();
        let expected = [30.0, 2.5, -1.25, 0.75, 0.5, -0.3, 0.2, -1.5, 0.8, -0.4];
        for (b, e) in f.coefficients.iter().zip(expected) {
            assert!((b - e).abs() < 1e-9, "{b} vs {e}");
        }
        assert_eq!(f.term_names()[4], "x1*x2");
        assert_eq!(f.term_names()[7], "x1^2");
        let x = [0.3, -0.7, 0.2];
        assert!((f.predict(&x).unwrap() - known_quadratic(&x)).abs() < 1e-9);
        // Analytic gradient against central differences of the true surface.
        let g = f.gradient(&x).unwrap();
        for k in 0..3 {
            let (mut a, mut b) = (x, x);
            a[k] += 1e-6;
            b[k] -= 1e-6;
            let fd = (known_quadratic(&a) - known_quadratic(&b)) / 2e-6;
            assert!((g[k] - fd).abs() < 1e-6, "d/dx{k}: {} vs {fd}", g[k]);
        }
        // Leverages of a full-rank fit sum to the number of terms.
        assert!((f.leverage.iter().sum::<f64>() - 10.0).abs() < 1e-9);
        assert!(f.predict(&[0.0, 0.0]).is_err());
    }

    #[test]
    fn fit_refuses_unestimable_models() {
        let d = box_behnken(3, 1).unwrap();
        let y = vec![1.0; d.n_runs()];
        // A Box–Behnken design has no runs with all three factors non-zero, so x1*x2*x3-like
        // aliasing does not arise; duplicate terms and too few runs must be refused.
        assert!(fit(&[Term::Intercept, Term::Intercept], &d.runs, &y).is_err());
        assert!(fit(&quadratic_terms(3), &d.runs[..5], &y[..5]).is_err());
        let collinear = vec![vec![1.0], vec![1.0], vec![1.0]];
        assert!(fit(&linear_terms(1), &collinear, &[1.0, 2.0, 3.0]).is_err());
        assert!(fit(&[Term::Linear(3)], &d.runs, &y).is_err());
    }
}
