//! Inverse solve of a fitted response surface: the factor settings whose predicted response equals
//! a target (the measured angle of repose), within bounds.
//!
//! With two or more factors the solutions form a surface, so we take the point of that surface
//! nearest a reference: the prior if one is given, otherwise the centre of the bounds. Distance is
//! measured in coded units of the bounds (each range scaled to −1 … +1), so factors with large
//! real ranges do not dominate.
//!
//! Method (k ≥ 2), in three stages:
//! 1. attainable range: minimise and maximise the model over the box (multistart Nelder–Mead);
//!    a target outside it has no solution in range and is reported as such;
//! 2. nearest point: from each start of a small grid and from the reference, minimise
//!    ‖u − u_ref‖² + μ·((f(u) − target)/s)² with μ raised 10² → 10⁸ (quadratic-penalty
//!    continuation, s = attainable range), so the minimiser slides onto the level set;
//! 3. polish: Newton projection u ← u − (f − target)·∇f/‖∇f‖² on the coordinates not held at a
//!    bound, which makes |f − target| reach rounding level while moving u only by the penalty's
//!    small bias (the step is along the level set's normal, where the optimality condition
//!    already points).
//!
//! With one factor the model is a quadratic in u, whose roots are computed in closed form and the
//! root nearest the reference is taken.

use crate::error::{Error, Result};
use crate::response_surface::box_minimise::{Bounds, minimise_in_box};
use crate::response_surface::regression::Fit;
use serde::{Deserialize, Serialize};
use std::fmt;

const SOURCE: &str = "inverse solve";

/// Penalty weights of stage 2.
const PENALTY_STEPS: [f64; 4] = [1e2, 1e4, 1e6, 1e8];
/// Newton projection iterations of stage 3.
const POLISH_ITERATIONS: usize = 50;

/// What the solution's distance was measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Reference {
    /// The centre of the bounds (the design centre for coded bounds −1 … +1).
    DesignCentre,
    /// A prior point given by the caller.
    Prior,
}

/// A point where the model predicts the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InverseSolution {
    /// Factor settings, in the units of the fit.
    pub x: Vec<f64>,
    /// Model prediction at `x`.
    pub predicted: f64,
    /// The target.
    pub target: f64,
    /// The point distances were measured from, in the units of the fit.
    pub reference: Vec<f64>,
    /// Whether `reference` is the design centre or a prior.
    pub reference_kind: Reference,
    /// Distance of `x` from `reference` in coded units of the bounds.
    pub coded_distance: f64,
    /// Range of the model over the bounds.
    pub attainable: [f64; 2],
    /// How the solution was found, for the report.
    pub method: String,
}

/// The target lies outside what the model predicts anywhere within the bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoSolution {
    /// The target.
    pub target: f64,
    /// Range of the model over the bounds.
    pub attainable: [f64; 2],
    /// The point of the box whose prediction is closest to the target.
    pub closest_x: Vec<f64>,
    /// The prediction there.
    pub closest_predicted: f64,
}

impl fmt::Display for NoSolution {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "no solution in range: the target {} lies outside the model's range [{}, {}] within the \
             bounds; the closest prediction is {} at x = {:?} (widen the factor ranges or check the \
             measurement)",
            self.target,
            self.attainable[0],
            self.attainable[1],
            self.closest_predicted,
            self.closest_x
        )
    }
}

/// Result of an inverse solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum InverseOutcome {
    /// A solution within the bounds.
    Solved(InverseSolution),
    /// No point in the bounds reaches the target.
    NoSolutionInRange(NoSolution),
}

impl InverseOutcome {
    /// The solution, or an error whose message says why there is none.
    pub fn into_result(self) -> Result<InverseSolution> {
        match self {
            InverseOutcome::Solved(s) => Ok(s),
            InverseOutcome::NoSolutionInRange(n) => Err(Error::Input {
                file: SOURCE.into(),
                message: n.to_string(),
            }),
        }
    }
}

/// The model as a function of coded u over the bounds.
struct Coded<'a> {
    fit: &'a Fit,
    bounds: &'a Bounds,
}

impl Coded<'_> {
    fn value(&self, u: &[f64]) -> f64 {
        self.fit.eval(&self.bounds.to_real_clamped(u))
    }

    fn gradient(&self, u: &[f64]) -> Vec<f64> {
        let half: Vec<f64> = self
            .bounds
            .lower()
            .iter()
            .zip(self.bounds.upper())
            .map(|(l, h)| 0.5 * (h - l))
            .collect();
        self.fit
            .eval_gradient(&self.bounds.to_real_clamped(u))
            .iter()
            .zip(half)
            .map(|(g, h)| g * h)
            .collect()
    }
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Finds `x` within `bounds` (units of the fit) with `fit.predict(x) == target`, nearest `prior`
/// or, without one, nearest the centre of the bounds.
pub fn solve_inverse(
    fit: &Fit,
    bounds: &Bounds,
    target: f64,
    prior: Option<&[f64]>,
) -> Result<InverseOutcome> {
    let k = fit.n_factors();
    if bounds.dim() != k {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: format!(
                "bounds have {} dimensions, the model {k} factors",
                bounds.dim()
            ),
        });
    }
    if !target.is_finite() {
        return Err(Error::field(
            SOURCE,
            "target",
            format!("is {target}; it must be a finite number"),
        ));
    }
    let (reference, reference_kind) = match prior {
        Some(p) if p.len() == k && p.iter().all(|v| v.is_finite()) => {
            (p.to_vec(), Reference::Prior)
        }
        Some(p) => {
            return Err(Error::field(
                SOURCE,
                "prior",
                format!("has {} values for {k} factors (or is not finite)", p.len()),
            ));
        }
        None => (bounds.centre(), Reference::DesignCentre),
    };
    let model = Coded { fit, bounds };
    let u_ref = bounds.to_coded(&reference);
    let tolerance = 1e-10 * (1.0 + target.abs());

    let (u, attainable, method) = if k == 1 {
        match solve_one_factor(&model, target, u_ref[0], tolerance) {
            Ok((u, range)) => (
                vec![u],
                range,
                "closed-form roots of the quadratic in one factor".to_string(),
            ),
            Err((range, u_closest)) => {
                return Ok(no_solution(&model, target, range, vec![u_closest]));
            }
        }
    } else {
        let starts = bounds.start_grid(3, 81);
        let low = minimise_in_box(|x| fit.eval(x), bounds, &starts)?;
        let high = minimise_in_box(|x| -fit.eval(x), bounds, &starts)?;
        let range = [low.value, -high.value];
        if target < range[0] - tolerance {
            return Ok(no_solution(&model, target, range, bounds.to_coded(&low.x)));
        }
        if target > range[1] + tolerance {
            return Ok(no_solution(&model, target, range, bounds.to_coded(&high.x)));
        }
        let u = nearest_on_level_set(&model, target, &u_ref, range, tolerance)?;
        (u, range, "nearest point of the level set: penalty continuation (Nelder–Mead, multistart) + Newton projection".to_string())
    };
    let x = bounds.to_real_clamped(&u);
    Ok(InverseOutcome::Solved(InverseSolution {
        predicted: fit.eval(&x),
        x,
        target,
        coded_distance: distance(&u, &u_ref),
        reference,
        reference_kind,
        attainable,
        method,
    }))
}

fn no_solution(
    model: &Coded,
    target: f64,
    attainable: [f64; 2],
    u_closest: Vec<f64>,
) -> InverseOutcome {
    let closest_x = model.bounds.to_real_clamped(&u_closest);
    InverseOutcome::NoSolutionInRange(NoSolution {
        target,
        attainable,
        closest_predicted: model.fit.eval(&closest_x),
        closest_x,
    })
}

/// One factor: g(u) = a + b·u + c·u² exactly (the model has at most a square term), so take
/// the real roots of g(u) = target in [−1, 1] and the one nearest `u_ref`.
/// Err carries the attainable range and the coded point closest to the target.
fn solve_one_factor(
    model: &Coded,
    target: f64,
    u_ref: f64,
    tolerance: f64,
) -> std::result::Result<(f64, [f64; 2]), ([f64; 2], f64)> {
    let g = |u: f64| model.value(&[u]);
    let (gm, g0, gp) = (g(-1.0), g(0.0), g(1.0));
    let (a, b, c) = (g0 - target, 0.5 * (gp - gm), 0.5 * (gp + gm) - g0);
    let mut candidates = vec![-1.0, 1.0];
    if c != 0.0 && (-b / (2.0 * c)).abs() < 1.0 {
        candidates.push(-b / (2.0 * c));
    }
    let values: Vec<f64> = candidates.iter().map(|u| g(*u)).collect();
    let range = [
        values.iter().copied().fold(f64::INFINITY, f64::min),
        values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ];
    let closest = candidates
        .iter()
        .zip(&values)
        .min_by(|p, q| (p.1 - target).abs().total_cmp(&(q.1 - target).abs()))
        .map_or(0.0, |(u, _)| *u);
    let scale = a.abs() + b.abs() + c.abs();
    let mut roots = Vec::new();
    if c.abs() <= 1e-14 * scale {
        if b != 0.0 {
            roots.push(-a / b);
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            // Stable form: no cancellation between −b and ±√disc.
            let q = -0.5 * (b + b.signum() * disc.sqrt());
            if q != 0.0 {
                roots.push(q / c);
                roots.push(a / q);
            } else {
                roots.push(0.0);
            }
        }
    }
    let slack = 1e-9;
    roots
        .into_iter()
        .filter(|u| u.abs() <= 1.0 + slack)
        .map(|u| u.clamp(-1.0, 1.0))
        .filter(|u| (g(*u) - target).abs() <= tolerance.max(1e-9 * scale))
        .min_by(|p, q| (p - u_ref).abs().total_cmp(&(q - u_ref).abs()))
        .map(|u| (u, range))
        .ok_or((range, closest))
}

fn nearest_on_level_set(
    model: &Coded,
    target: f64,
    u_ref: &[f64],
    range: [f64; 2],
    tolerance: f64,
) -> Result<Vec<f64>> {
    let k = u_ref.len();
    let coded = Bounds::coded(k)?;
    let s = (range[1] - range[0]).max(1e-300);
    let mut starts = coded.start_grid(3, 81);
    starts.push(u_ref.iter().map(|c| c.clamp(-1.0, 1.0)).collect());
    let mut best: Option<(f64, f64, Vec<f64>)> = None; // (residual, distance, u)
    for start in starts {
        let mut u = start;
        for mu in PENALTY_STEPS {
            let cost = |v: &[f64]| {
                distance(v, u_ref).powi(2) + mu * ((model.value(v) - target) / s).powi(2)
            };
            u = minimise_in_box(cost, &coded, &[u])?.x;
        }
        polish(model, target, &mut u, tolerance);
        let residual = (model.value(&u) - target).abs();
        let d = distance(&u, u_ref);
        let better = match &best {
            None => true,
            // Any point on the level set beats one off it; among those, the nearest wins.
            Some((r, bd, _)) => match (residual <= tolerance, *r <= tolerance) {
                (true, false) => true,
                (false, true) => false,
                (true, true) => d < *bd - 1e-9,
                (false, false) => residual < *r,
            },
        };
        if better {
            best = Some((residual, d, u));
        }
    }
    best.map(|(_, _, u)| u).ok_or_else(|| Error::Input {
        file: SOURCE.into(),
        message: "no start point".into(),
    })
}

/// Newton projection onto the level set, holding coordinates that sit at a bound and would be
/// pushed further out.
fn polish(model: &Coded, target: f64, u: &mut [f64], tolerance: f64) {
    for _ in 0..POLISH_ITERATIONS {
        let r = model.value(u) - target;
        if r.abs() <= 0.01 * tolerance {
            return;
        }
        let mut g = model.gradient(u);
        for (gi, ui) in g.iter_mut().zip(u.iter()) {
            let step_sign = -r * *gi;
            if (*ui >= 1.0 && step_sign > 0.0) || (*ui <= -1.0 && step_sign < 0.0) {
                *gi = 0.0;
            }
        }
        let g2: f64 = g.iter().map(|v| v * v).sum();
        if g2 == 0.0 {
            return;
        }
        for (ui, gi) in u.iter_mut().zip(&g) {
            *ui = (*ui - r * gi / g2).clamp(-1.0, 1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::response_surface::doe::box_behnken;
    use crate::response_surface::regression::{Term, fit, quadratic_terms};

    fn fitted(f: impl Fn(&[f64]) -> f64) -> Fit {
        let d = box_behnken(3, 3).unwrap();
        let y: Vec<f64> = d.runs.iter().map(|r| f(r)).collect();
        fit(&quadratic_terms(3), &d.runs, &y).unwrap()
    }

    fn solved(o: InverseOutcome) -> InverseSolution {
        match o {
            InverseOutcome::Solved(s) => s,
            InverseOutcome::NoSolutionInRange(n) => panic!("{n}"),
        }
    }

    #[test]
    fn inverse_reaches_target_nearest_the_centre_on_a_symmetric_surface() {
        let f = fitted(|x| x.iter().map(|v| v + 0.3 * v * v).sum());
        let s = solved(solve_inverse(&f, &Bounds::coded(3).unwrap(), 1.0, None).unwrap());
        assert!((s.predicted - 1.0).abs() < 1e-6, "{}", s.predicted);
        // Symmetry: nearest point has equal components a with 3a + 0.9a² = 1.
        let a = (-3.0 + (9.0f64 + 3.6).sqrt()) / 1.8;
        for v in &s.x {
            assert!((v - a).abs() < 1e-4, "{:?} vs {a}", s.x);
        }
        assert!((s.coded_distance - 3f64.sqrt() * a).abs() < 1e-4);
        assert_eq!(s.reference_kind, Reference::DesignCentre);
        assert!(
            (s.attainable[1] - 3.9).abs() < 1e-6 && (s.attainable[0] + 2.1).abs() < 1e-6,
            "{:?}",
            s.attainable
        );
    }

    #[test]
    fn inverse_projects_a_prior_onto_a_plane_in_real_units() {
        // Plane in real units over bounds [0, 2] × [10, 30] × [−1, 1]; in coded units u the model is
        // 1 + u1 + 2·u2 − u3, so the nearest point to the prior (coded (0.5, −0.5, 0.2)) is
        // the prior + 0.2·(1, 2, −1).
        let bounds = Bounds::new(&[0.0, 10.0, -1.0], &[2.0, 30.0, 1.0]).unwrap();
        let plane = |x: &[f64]| 1.0 + (x[0] - 1.0) + 2.0 * (x[1] - 20.0) / 10.0 - x[2];
        let d = box_behnken(3, 1).unwrap();
        let real: Vec<Vec<f64>> = d.runs.iter().map(|u| bounds.to_real_clamped(u)).collect();
        let y: Vec<f64> = real.iter().map(|r| plane(r)).collect();
        let f = fit(
            &[
                Term::Intercept,
                Term::Linear(0),
                Term::Linear(1),
                Term::Linear(2),
            ],
            &real,
            &y,
        )
        .unwrap();
        let prior = bounds.to_real_clamped(&[0.5, -0.5, 0.2]);
        let s = solved(solve_inverse(&f, &bounds, 1.5, Some(&prior)).unwrap());
        let expected = bounds.to_real_clamped(&[0.7, -0.1, 0.0]);
        for (v, e) in s.x.iter().zip(&expected) {
            assert!((v - e).abs() < 1e-4, "{:?} vs {expected:?}", s.x);
        }
        assert!((s.predicted - 1.5).abs() < 1e-6);
        assert_eq!(s.reference_kind, Reference::Prior);
    }

    #[test]
    fn inverse_reports_no_solution_in_range() {
        let f = fitted(|x| x.iter().map(|v| v + 0.3 * v * v).sum());
        match solve_inverse(&f, &Bounds::coded(3).unwrap(), 10.0, None).unwrap() {
            InverseOutcome::NoSolutionInRange(n) => {
                assert!((n.attainable[1] - 3.9).abs() < 1e-6);
                assert!(
                    n.closest_x.iter().all(|v| (v - 1.0).abs() < 1e-6),
                    "{:?}",
                    n.closest_x
                );
                assert!(n.to_string().starts_with("no solution in range"));
            }
            other => panic!("expected no solution, got {other:?}"),
        }
        let err = solve_inverse(&f, &Bounds::coded(3).unwrap(), -5.0, None)
            .unwrap()
            .into_result();
        assert!(
            err.unwrap_err()
                .to_string()
                .contains("no solution in range")
        );
        assert!(solve_inverse(&f, &Bounds::coded(2).unwrap(), 1.0, None).is_err());
        assert!(solve_inverse(&f, &Bounds::coded(3).unwrap(), 1.0, Some(&[0.0])).is_err());
    }

    #[test]
    fn one_factor_inverse_picks_the_root_nearest_the_prior() {
        let x: Vec<Vec<f64>> = [-1.0, -0.5, 0.0, 0.5, 1.0]
            .iter()
            .map(|v| vec![*v])
            .collect();
        let y: Vec<f64> = x
            .iter()
            .map(|r| 1.0 + 2.0 * r[0] - 3.0 * r[0] * r[0])
            .collect();
        let f = fit(&[Term::Intercept, Term::Linear(0), Term::Square(0)], &x, &y).unwrap();
        let b = Bounds::coded(1).unwrap();
        // 3x² − 2x − 0.5 = 0: x = (2 ± √10)/6.
        let near_centre = solved(solve_inverse(&f, &b, 0.5, None).unwrap());
        assert!((near_centre.x[0] - (2.0 - 10f64.sqrt()) / 6.0).abs() < 1e-12);
        let near_prior = solved(solve_inverse(&f, &b, 0.5, Some(&[0.8])).unwrap());
        assert!((near_prior.x[0] - (2.0 + 10f64.sqrt()) / 6.0).abs() < 1e-12);
        assert!((near_prior.predicted - 0.5).abs() < 1e-9);
        // Maximum 4/3 at x = 1/3: a target of 2 is out of range.
        match solve_inverse(&f, &b, 2.0, None).unwrap() {
            InverseOutcome::NoSolutionInRange(n) => {
                assert!((n.attainable[1] - 4.0 / 3.0).abs() < 1e-12);
                assert!((n.closest_x[0] - 1.0 / 3.0).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }
}
