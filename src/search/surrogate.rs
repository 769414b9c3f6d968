//! Sequential quadratic-surrogate minimisation of an expensive, noisy objective within bounds.
//!
//! The objective is evaluated in batches (the caller may run a batch in parallel). The method is
//! a trust-region method on a quadratic response surface, in coded units (bounds → −1 … +1):
//! 1. evaluate a space-filling initial design (seeded Latin hypercube, or Box–Behnken); the
//!    centre starts at its best run and the trust radius at 1 (the whole box);
//! 2. fit a full quadratic to the evaluations nearest the centre, choosing how many by
//!    leave-one-out cross-validation (wide fits average noise, local fits follow curvature);
//! 3. minimise it over the trust box (bounds ∩ centre ± radius) with multistart Nelder–Mead
//!    (argmin) and evaluate that point plus `batch_size − 1` more: seeded exploration points
//!    around it ([`BatchMethod::Exploration`]), or the minimisers of the surrogate refitted with
//!    the batch's earlier points as if they had returned the worst value seen so far
//!    ([`BatchMethod::ConstantLiar`], the "constant liar" of Ginsbourger et al. at its pessimistic
//!    level: each lie lifts the fit where a point is pending and so sends the next one elsewhere
//!    in the trust box);
//! 4. ratio test: the reduction observed at the new point against the reduction the fit
//!    promised, with the centre's value taken from the refit (not from its own observation, whose
//!    luck got it chosen). Accept the step if the ratio is ≥ 0.1 (widen the radius if ≥ 0.75 and
//!    the step reached the edge); otherwise halve the radius (down to `min_radius`) and move to an
//!    exploration point only if it was observed below the centre's value;
//! 5. repeat until the budget is spent or the search stalls (steps below `step_tolerance`, no new
//!    point, or a failed step at the smallest radius, `stall_iterations` times in a row).
//!
//! The answer (`surrogate_optimum`) is the final centre: the last surrogate optimum the
//! evaluations confirmed, which averages the noise; the best single observation is reported too.
//!
//! Every evaluation is cached by the bit pattern of its parameters (optionally snapped to a
//! resolution first), so a point is never evaluated twice. The trajectory depends only on the
//! configuration and the values returned, so feeding a previous history back (resume) reproduces
//! the same trajectory without re-evaluating any of its points — provided the objective returns
//! the same value for the same parameters (as a DEM run on a fixed bed and seed does).

use crate::error::{Error, Result};
use crate::response_surface::box_minimise::{Bounds, minimise_in_box};
use crate::response_surface::doe::{box_behnken, latin_hypercube};
use crate::response_surface::regression::{Fit, fit, quadratic_terms};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};

const SOURCE: &str = "surrogate search";

/// Accept the surrogate's step when the actual reduction is at least this fraction of the
/// predicted one.
const ACCEPT_RATIO: f64 = 0.1;
/// Widen the trust region when the reduction is at least this fraction and the step reached
/// the region's edge.
const EXPAND_RATIO: f64 = 0.75;
/// The smallest local fit uses this many halves of the number of quadratic terms (the nearest
/// evaluations); the same points score the candidate fits.
const MIN_FIT_FACTOR: usize = 3;
/// Candidate fit sizes grow by this ratio.
const FIT_GROWTH_NUM: usize = 3;
const FIT_GROWTH_DEN: usize = 2;
/// Exploration points spread over ± this many trust radii around the surrogate optimum.
const SPREAD: f64 = 1.0;
/// A constant-liar point closer than this many trust radii (max-norm) to an earlier point of
/// its batch is replaced by an exploration point.
const LIAR_MIN_SEPARATION: f64 = 0.1;

/// An expensive objective evaluated a batch at a time.
pub trait BatchObjective {
    /// One value per point, in order. Points are in real units.
    fn evaluate_batch(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>>;
}

impl<F: FnMut(&[Vec<f64>]) -> Result<Vec<f64>>> BatchObjective for F {
    fn evaluate_batch(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>> {
        self(points)
    }
}

/// The initial space-filling design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum InitialDesign {
    /// Seeded Latin hypercube of `runs` points.
    LatinHypercube {
        /// Number of runs (at least the number of quadratic terms).
        runs: usize,
    },
    /// Box–Behnken design (3 to 5 variables); replicated centre points are evaluated once.
    BoxBehnken {
        /// Centre points.
        center_points: usize,
    },
}

/// How a batch is filled after its first point, the surrogate's minimiser.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatchMethod {
    /// `batch_size − 1` seeded Latin-hypercube points within a trust radius of the minimiser.
    #[default]
    Exploration,
    /// Constant liar (pessimistic): each further point minimises the surrogate refitted with
    /// the batch's earlier points taken at the largest value observed; a point that lands on an
    /// earlier one of the batch is replaced by an exploration point.
    ConstantLiar,
}

/// Settings of a surrogate search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurrogateConfig {
    /// Lower bounds, real units.
    pub lower: Vec<f64>,
    /// Upper bounds, real units.
    pub upper: Vec<f64>,
    /// Total number of distinct evaluations, initial design included.
    pub budget: usize,
    /// Initial design.
    pub initial: InitialDesign,
    /// Points per batch after the initial design: the surrogate optimum plus
    /// `batch_size − 1` more, chosen by `batch_method`.
    pub batch_size: usize,
    /// How the rest of a batch is chosen.
    pub batch_method: BatchMethod,
    /// Seed of the initial design and of the exploration points.
    pub seed: u64,
    /// Smallest trust radius, coded units (the box is −1 … +1): about the smallest region over
    /// which the objective's variation still stands out of its noise.
    pub min_radius: f64,
    /// A step of the surrogate optimum below this (coded, max-norm) counts as stalled.
    pub step_tolerance: f64,
    /// Stop after this many stalled iterations in a row.
    pub stall_iterations: usize,
    /// Optional grid spacing per variable, real units: points are snapped to it before they are
    /// evaluated, so near-identical candidates share one cached evaluation.
    pub resolution: Option<Vec<f64>>,
}

impl SurrogateConfig {
    /// Defaults: Latin hypercube of 1.5× the quadratic's terms (rounded up), batches of 4,
    /// seed 0, minimum radius 0.1, stall after 5 stalled iterations, step tolerance 0.005.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>, budget: usize) -> Self {
        let k = lower.len();
        let p = (k + 1) * (k + 2) / 2;
        SurrogateConfig {
            lower,
            upper,
            budget,
            initial: InitialDesign::LatinHypercube {
                runs: (3 * p).div_ceil(2),
            },
            batch_size: 4,
            batch_method: BatchMethod::Exploration,
            seed: 0,
            min_radius: 0.1,
            step_tolerance: 0.005,
            stall_iterations: 5,
            resolution: None,
        }
    }
}

/// Why an evaluation was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Role {
    /// A run of the initial design.
    Initial,
    /// The minimiser of the surrogate.
    SurrogateOptimum,
    /// A point spread around the surrogate optimum to keep the local fit well posed.
    Exploration,
    /// A minimiser of the surrogate refitted with the batch's earlier points as lies
    /// ([`BatchMethod::ConstantLiar`]).
    LiarOptimum,
}

/// One evaluation of the objective.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Position in the history.
    pub index: usize,
    /// Iteration (0 = initial design).
    pub iteration: usize,
    /// Why it was made.
    pub role: Role,
    /// Parameters, real units.
    pub x: Vec<f64>,
    /// Objective value.
    pub value: f64,
}

/// Why the search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The budget of evaluations is used up.
    BudgetSpent,
    /// The surrogate optimum stopped moving (or no new point could be proposed).
    Stalled,
}

/// Outcome of a surrogate search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurrogateResult {
    /// The final trust-region centre (the last confirmed surrogate optimum), real units: the
    /// estimate to use for a noisy objective.
    pub surrogate_optimum: Vec<f64>,
    /// The final surrogate's prediction there.
    pub predicted_optimum: f64,
    /// Lowest observed evaluation.
    pub best_observed: Evaluation,
    /// Every evaluation in order (those fed back from a previous history included).
    pub history: Vec<Evaluation>,
    /// Why it stopped.
    pub stop: StopReason,
    /// Iterations after the initial design.
    pub iterations: usize,
    /// Evaluations the objective actually ran in this call (the rest came from the cache).
    pub new_evaluations: usize,
}

fn input(message: String) -> Error {
    Error::Input {
        file: SOURCE.into(),
        message,
    }
}

fn key(x: &[f64]) -> Vec<u64> {
    // +0.0 and −0.0 are the same parameter.
    x.iter()
        .map(|v| if *v == 0.0 { 0 } else { v.to_bits() })
        .collect()
}

/// The state of one search: configuration, cache and history.
struct Search<'a, O: BatchObjective> {
    config: &'a SurrogateConfig,
    bounds: Bounds,
    objective: &'a mut O,
    cache: HashMap<Vec<u64>, f64>,
    seen: HashSet<Vec<u64>>,
    history: Vec<Evaluation>,
    new_evaluations: usize,
}

impl<O: BatchObjective> Search<'_, O> {
    /// Coded point → the real point that is evaluated (projected, then snapped).
    fn real_point(&self, u: &[f64]) -> Vec<f64> {
        let mut x = self.bounds.to_real_clamped(u);
        if let Some(res) = &self.config.resolution {
            for ((v, r), (lo, hi)) in x
                .iter_mut()
                .zip(res)
                .zip(self.bounds.lower().iter().zip(self.bounds.upper()))
            {
                if *r > 0.0 {
                    *v = ((*v / r).round() * r).clamp(*lo, *hi);
                }
            }
        }
        x
    }

    /// The distinct points of `batch` not yet in the history, truncated to the budget left.
    fn new_points(&self, batch: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let mut keys = HashSet::new();
        let mut out = Vec::new();
        let left = self.config.budget.saturating_sub(self.history.len());
        for u in batch {
            let x = self.real_point(u);
            let k = key(&x);
            if out.len() < left && !self.seen.contains(&k) && keys.insert(k) {
                out.push(x);
            }
        }
        out
    }

    /// Evaluates the new points of a batch (cached ones are looked up) and appends them.
    fn evaluate(&mut self, batch: &[(Vec<f64>, Role)], iteration: usize) -> Result<usize> {
        let coded: Vec<Vec<f64>> = batch.iter().map(|(u, _)| u.clone()).collect();
        let points = self.new_points(&coded);
        let missing: Vec<Vec<f64>> = points
            .iter()
            .filter(|x| !self.cache.contains_key(&key(x)))
            .cloned()
            .collect();
        if !missing.is_empty() {
            let values = self.objective.evaluate_batch(&missing)?;
            if values.len() != missing.len() {
                return Err(input(format!(
                    "the objective returned {} values for {} points",
                    values.len(),
                    missing.len()
                )));
            }
            for (x, v) in missing.iter().zip(&values) {
                if !v.is_finite() {
                    return Err(input(format!(
                        "the objective returned {v} at {x:?}; it must be finite"
                    )));
                }
                self.cache.insert(key(x), *v);
            }
            self.new_evaluations += missing.len();
        }
        // Roles follow the batch order of the points that survived de-duplication.
        let roles: Vec<Role> = {
            let mut roles = Vec::new();
            let mut done = HashSet::new();
            for (u, role) in batch {
                let k = key(&self.real_point(u));
                if points.iter().any(|x| key(x) == k) && done.insert(k) {
                    roles.push(*role);
                }
            }
            roles
        };
        for (x, role) in points.iter().zip(roles) {
            let k = key(x);
            let value = self.cache[&k];
            self.seen.insert(k);
            self.history.push(Evaluation {
                index: self.history.len(),
                iteration,
                role,
                x: x.clone(),
                value,
            });
        }
        Ok(points.len())
    }

    /// Quadratic surrogate (coded units) fitted to the evaluations nearest `centre`.
    ///
    /// How many to use is chosen by cross-validation: fits to the nearest n points, n growing
    /// geometrically up to all of them, are scored by their leave-one-out prediction error
    /// (e_i/(1 − h_ii))² on the points nearest the centre, and the best is kept. A smooth, noisy
    /// objective so gets a wide fit that averages the noise; a strongly curved one a local fit.
    fn local_fit(&self, centre: &[f64]) -> Result<Fit> {
        self.local_fit_with(centre, &[])
    }

    /// [`Search::local_fit`] with `lies` (coded points and made-up values) added to the
    /// evaluations, after them in the order of ties.
    fn local_fit_with(&self, centre: &[f64], lies: &[(Vec<f64>, f64)]) -> Result<Fit> {
        let k = centre.len();
        let p = (k + 1) * (k + 2) / 2;
        let points: Vec<(Vec<f64>, f64)> = self
            .history
            .iter()
            .map(|e| (self.bounds.to_coded(&e.x), e.value))
            .chain(lies.iter().cloned())
            .collect();
        let mut by_distance: Vec<(f64, usize)> = points
            .iter()
            .enumerate()
            .map(|(i, (u, _))| (max_norm_distance(u, centre), i))
            .collect();
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let total = by_distance.len();
        let n_min = (MIN_FIT_FACTOR * p).div_ceil(2).min(total);
        let terms = quadratic_terms(k);
        let mut best: Option<(f64, Fit)> = None;
        let mut last_error = None;
        let mut n = n_min;
        loop {
            let chosen = &by_distance[..n];
            let x: Vec<Vec<f64>> = chosen.iter().map(|(_, i)| points[*i].0.clone()).collect();
            let y: Vec<f64> = chosen.iter().map(|(_, i)| points[*i].1).collect();
            match fit(&terms, &x, &y) {
                Ok(f) => {
                    // Rows are sorted by distance, so the first n_min are the points nearest the centre.
                    let score = (0..n_min)
                        .map(|r| {
                            let h = f.leverage[r];
                            if 1.0 - h > 1e-9 {
                                (f.residuals[r] / (1.0 - h)).powi(2)
                            } else {
                                f64::INFINITY
                            }
                        })
                        .sum::<f64>();
                    if best.as_ref().is_none_or(|(b, _)| score < *b) {
                        best = Some((score, f));
                    }
                }
                Err(e) => last_error = Some(e),
            }
            if n == total {
                break;
            }
            n = (n * FIT_GROWTH_NUM)
                .div_ceil(FIT_GROWTH_DEN)
                .clamp(n + 1, total);
        }
        match (best, last_error) {
            (Some((_, f)), _) => Ok(f),
            (None, e) => Err(input(format!(
                "the quadratic surrogate cannot be fitted to the evaluations: {}",
                e.map_or("no evaluations".to_string(), |e| e.to_string())
            ))),
        }
    }

    /// Minimiser of the surrogate over the trust box around `centre`, coded units.
    fn surrogate_minimum(
        &self,
        surrogate: &Fit,
        centre: &[f64],
        radius: f64,
    ) -> Result<(Vec<f64>, f64)> {
        let lower: Vec<f64> = centre.iter().map(|c| (c - radius).max(-1.0)).collect();
        let upper: Vec<f64> = centre.iter().map(|c| (c + radius).min(1.0)).collect();
        let trust = Bounds::new(&lower, &upper)?;
        let mut starts = trust.start_grid(3, 27);
        starts.push(centre.to_vec());
        let m = minimise_in_box(|u| surrogate.eval(u), &trust, &starts)?;
        Ok((m.x, m.value))
    }
}

/// Largest coordinate difference of two points (the trust region's norm).
fn max_norm_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

fn validate(config: &SurrogateConfig) -> Result<Bounds> {
    let bounds = Bounds::new(&config.lower, &config.upper)?;
    if let Some((i, _)) = config
        .lower
        .iter()
        .zip(&config.upper)
        .enumerate()
        .find(|(_, (l, u))| l >= u)
    {
        return Err(Error::field(
            SOURCE,
            format!("bounds[{i}]"),
            format!(
                "is [{}, {}]; lower must be below upper",
                config.lower[i], config.upper[i]
            ),
        ));
    }
    if config.batch_size == 0 {
        return Err(Error::field(
            SOURCE,
            "batch_size",
            "is 0; it must be at least 1",
        ));
    }
    if !(config.min_radius > 0.0 && config.min_radius <= 1.0) {
        return Err(Error::field(
            SOURCE,
            "min_radius",
            format!("is {}; it must lie in (0, 1]", config.min_radius),
        ));
    }
    if config.step_tolerance.is_nan() || config.step_tolerance < 0.0 {
        return Err(Error::field(
            SOURCE,
            "step_tolerance",
            "must be a non-negative number",
        ));
    }
    if let Some(res) = &config.resolution
        && (res.len() != bounds.dim() || res.iter().any(|r| !(r.is_finite() && *r >= 0.0)))
    {
        return Err(Error::field(
            SOURCE,
            "resolution",
            "needs one finite non-negative spacing per variable",
        ));
    }
    Ok(bounds)
}

/// Minimises `objective` within the configured bounds. `previous` is the history of an earlier
/// (interrupted) run of the same configuration, or empty: its values are reused, not re-evaluated.
pub fn minimise<O: BatchObjective>(
    config: &SurrogateConfig,
    objective: &mut O,
    previous: &[Evaluation],
) -> Result<SurrogateResult> {
    let bounds = validate(config)?;
    let k = bounds.dim();
    let p = (k + 1) * (k + 2) / 2;
    let mut cache = HashMap::new();
    for e in previous {
        if e.x.len() != k || !e.value.is_finite() || e.x.iter().any(|v| !v.is_finite()) {
            return Err(input(format!(
                "previous evaluation {} does not fit {k} variables or is not finite",
                e.index
            )));
        }
        cache.insert(key(&e.x), e.value);
    }
    let mut search = Search {
        config,
        bounds,
        objective,
        cache,
        seen: HashSet::new(),
        history: Vec::new(),
        new_evaluations: 0,
    };

    let initial: Vec<Vec<f64>> = match config.initial {
        InitialDesign::LatinHypercube { runs } => latin_hypercube(runs, k, config.seed)?,
        InitialDesign::BoxBehnken { center_points } => box_behnken(k, center_points)?.runs,
    };
    let distinct = {
        let mut keys = HashSet::new();
        initial
            .iter()
            .filter(|u| keys.insert(key(&search.real_point(u))))
            .count()
    };
    if config.budget < distinct {
        return Err(Error::field(
            SOURCE,
            "budget",
            format!(
                "is {}, below the {distinct} distinct runs of the initial design; raise it",
                config.budget
            ),
        ));
    }
    if distinct < p {
        return Err(Error::field(
            SOURCE,
            "initial",
            format!(
                "has {distinct} distinct runs; a quadratic surrogate in {k} variables needs at least {p}"
            ),
        ));
    }
    let batch: Vec<(Vec<f64>, Role)> = initial.into_iter().map(|u| (u, Role::Initial)).collect();
    search.evaluate(&batch, 0)?;

    let best_index = |h: &[Evaluation]| {
        h.iter()
            .min_by(|a, b| a.value.total_cmp(&b.value).then(a.index.cmp(&b.index)))
            .map(|e| e.index)
    };
    let start = best_index(&search.history)
        .ok_or_else(|| input("the initial design produced no evaluations".into()))?;
    let mut centre = search.bounds.to_coded(&search.history[start].x);
    let mut radius = 1.0f64;
    let mut stalled = 0;
    let mut iteration = 0;
    let stop = loop {
        if search.history.len() >= config.budget {
            break StopReason::BudgetSpent;
        }
        iteration += 1;
        let surrogate = search.local_fit(&centre)?;
        let (candidate, candidate_model) = search.surrogate_minimum(&surrogate, &centre, radius)?;
        let predicted_reduction = surrogate.eval(&centre) - candidate_model;
        let step = max_norm_distance(&candidate, &centre);
        let mut batch = vec![(candidate.clone(), Role::SurrogateOptimum)];
        if config.batch_size > 1 {
            let seed = config.seed ^ (iteration as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let spread: Vec<Vec<f64>> = latin_hypercube(config.batch_size - 1, k, seed)?
                .into_iter()
                .map(|s| {
                    s.iter()
                        .zip(&candidate)
                        .map(|(d, c)| (c + SPREAD * radius * d).clamp(-1.0, 1.0))
                        .collect()
                })
                .collect();
            match config.batch_method {
                BatchMethod::Exploration => {
                    batch.extend(spread.into_iter().map(|u| (u, Role::Exploration)));
                }
                BatchMethod::ConstantLiar => {
                    let lie = search
                        .history
                        .iter()
                        .map(|e| e.value)
                        .fold(f64::NEG_INFINITY, f64::max);
                    let mut lies = vec![(candidate.clone(), lie)];
                    for fallback in spread {
                        let fit = search.local_fit_with(&centre, &lies)?;
                        let (next, _) = search.surrogate_minimum(&fit, &centre, radius)?;
                        // A lie too weak to move the minimiser: explore instead of repeating.
                        let repeats = batch.iter().any(|(u, _)| {
                            max_norm_distance(u, &next) < LIAR_MIN_SEPARATION * radius
                        });
                        let (u, role) = if repeats {
                            (fallback, Role::Exploration)
                        } else {
                            (next, Role::LiarOptimum)
                        };
                        lies.push((u.clone(), lie));
                        batch.push((u, role));
                    }
                }
            }
        }
        let added = search.evaluate(&batch, iteration)?;
        // Trust-region ratio test: the reduction observed at the surrogate optimum against the
        // reduction the fit promised. The centre's value is taken from the refit (which includes
        // the new batch), not from an observation: the centre was often chosen because its
        // observation was low, so its noise would bias every later comparison.
        let refit = search.local_fit(&centre)?;
        let centre_value = refit.eval(&centre);
        let observed: Vec<(Vec<f64>, f64)> = batch
            .iter()
            .filter_map(|(u, _)| {
                let k = key(&search.real_point(u));
                search
                    .seen
                    .contains(&k)
                    .then(|| (u.clone(), search.cache[&k]))
            })
            .collect();
        let ratio = match observed.first() {
            Some((u, v)) if predicted_reduction > 0.0 && *u == candidate => {
                (centre_value - v) / predicted_reduction
            }
            _ => f64::NEG_INFINITY,
        };
        let improved = if ratio >= ACCEPT_RATIO {
            if ratio >= EXPAND_RATIO && step >= 0.5 * radius {
                radius = (2.0 * radius).min(1.0);
            }
            centre = candidate;
            true
        } else {
            radius = (0.5 * radius).max(config.min_radius);
            // The step failed, but an exploration point may still have done better.
            match observed.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
                Some((u, v)) if *v < centre_value => {
                    centre = u.clone();
                    true
                }
                _ => false,
            }
        };
        let at_floor = !improved && radius <= config.min_radius;
        stalled = if step < config.step_tolerance || added == 0 || at_floor {
            stalled + 1
        } else {
            0
        };
        if stalled >= config.stall_iterations.max(1) {
            break StopReason::Stalled;
        }
    };

    let surrogate = search.local_fit(&centre)?;
    let predicted = surrogate.eval(&centre);
    let best = best_index(&search.history).ok_or_else(|| input("no evaluations".into()))?;
    Ok(SurrogateResult {
        surrogate_optimum: search.bounds.to_real_clamped(&centre),
        predicted_optimum: predicted,
        best_observed: search.history[best].clone(),
        history: search.history,
        stop,
        iterations: iteration,
        new_evaluations: search.new_evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Noise that depends only on the point (like a DEM run on a fixed bed and seed).
    fn noise(x: &[f64], sigma: f64) -> f64 {
        let seed = x.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| {
            (h ^ v.to_bits()).wrapping_mul(0x100_0000_01b3)
        });
        Normal::new(0.0, sigma)
            .unwrap()
            .sample(&mut ChaCha8Rng::seed_from_u64(seed))
    }

    /// Bowl over the design-search space (angle step °, spacing mm, edge scale) with its minimum
    /// at (2.5, 15, 1.05), plus N(0, 0.05) noise.
    fn bowl(x: &[f64]) -> f64 {
        100.0
            + 4.0 * ((x[0] - 2.5) / 3.0).powi(2)
            + 6.0 * ((x[1] - 15.0) / 8.5).powi(2)
            + 5.0 * ((x[2] - 1.05) / 0.2).powi(2)
            + noise(x, 0.05)
    }

    fn batch_of(f: fn(&[f64]) -> f64) -> impl FnMut(&[Vec<f64>]) -> Result<Vec<f64>> {
        move |points: &[Vec<f64>]| Ok(points.iter().map(|x| f(x)).collect())
    }

    /// `x` within `tolerance` (coded units, per variable) of the bowl's minimum (2.5, 15, 1.05).
    fn assert_near_bowl_minimum(x: &[f64], tolerance: f64) {
        let truth = [2.5, 15.0, 1.05];
        let half = [3.0, 8.5, 0.2];
        for i in 0..3 {
            let coded_error = (x[i] - truth[i]).abs() / half[i];
            assert!(coded_error < tolerance, "variable {i}: {x:?}");
        }
    }

    fn bowl_config(budget: usize) -> SurrogateConfig {
        let mut c = SurrogateConfig::new(vec![0.0, 8.0, 0.8], vec![6.0, 25.0, 1.2], budget);
        c.seed = 11;
        c.stall_iterations = 100; // run the whole budget
        c
    }

    #[test]
    fn surrogate_finds_noisy_bowl_minimum_within_budget() {
        let r = minimise(&bowl_config(40), &mut batch_of(bowl), &[]).unwrap();
        assert_near_bowl_minimum(&r.surrogate_optimum, 0.03);
        assert_eq!(r.history.len(), 40);
        assert_eq!(r.new_evaluations, 40);
        assert_eq!(r.stop, StopReason::BudgetSpent);
        assert!(
            (r.predicted_optimum - 100.0).abs() < 0.1,
            "{}",
            r.predicted_optimum
        );
    }

    /// Rosenbrock-like curved valley (1 − x)² + 5(y − x²)² with minimum at (1, 1), plus
    /// N(0, 0.001) (along the valley floor f = (1 − x)², so the noise limits how well x can be
    /// resolved: Δx = 0.03 changes f by the noise's size).
    fn valley(x: &[f64]) -> f64 {
        (1.0 - x[0]).powi(2) + 5.0 * (x[1] - x[0] * x[0]).powi(2) + noise(x, 0.001)
    }

    #[test]
    fn surrogate_follows_a_curved_valley() {
        let mut c = SurrogateConfig::new(vec![-1.5, -1.0], vec![2.0, 3.0], 80);
        c.seed = 3;
        c.stall_iterations = 100;
        let r = minimise(&c, &mut batch_of(valley), &[]).unwrap();
        assert!(
            (r.surrogate_optimum[0] - 1.0).abs() < 0.1
                && (r.surrogate_optimum[1] - 1.0).abs() < 0.2,
            "{:?}",
            r.surrogate_optimum
        );
    }

    /// Bowl with a cosine ripple, ‖x − c‖² + 0.005 Σ(1 − cos(6π(x_i − c_i))), c = (−0.3, 0.4),
    /// plus N(0, 0.01): not a quadratic anywhere, but convex (curvature 2 ± 1.78).
    fn rippled(x: &[f64]) -> f64 {
        let c = [-0.3, 0.4];
        x.iter()
            .zip(c)
            .map(|(v, c)| {
                (v - c).powi(2) + 0.005 * (1.0 - (6.0 * std::f64::consts::PI * (v - c)).cos())
            })
            .sum::<f64>()
            + noise(x, 0.01)
    }

    #[test]
    fn surrogate_sees_through_a_cosine_ripple() {
        let mut c = SurrogateConfig::new(vec![-1.0, -1.0], vec![1.0, 1.0], 40);
        c.seed = 5;
        let r = minimise(&c, &mut batch_of(rippled), &[]).unwrap();
        assert!(
            (r.surrogate_optimum[0] + 0.3).abs() < 0.05
                && (r.surrogate_optimum[1] - 0.4).abs() < 0.05,
            "{:?}",
            r.surrogate_optimum
        );
    }

    #[test]
    fn resume_from_truncated_history_gives_identical_trajectory() {
        let full = minimise(&bowl_config(40), &mut batch_of(bowl), &[]).unwrap();
        // An interrupted run: same configuration, smaller budget.
        let interrupted = minimise(&bowl_config(23), &mut batch_of(bowl), &[]).unwrap();
        assert_eq!(interrupted.history[..], full.history[..23]);
        // Resume also from an arbitrary cut in the middle of a batch.
        for cut in [23, 17] {
            let mut calls = 0;
            let mut counting = |points: &[Vec<f64>]| {
                calls += points.len();
                Ok(points.iter().map(|x| bowl(x)).collect())
            };
            let resumed = minimise(&bowl_config(40), &mut counting, &full.history[..cut]).unwrap();
            assert_eq!(resumed.history, full.history);
            assert_eq!(resumed.surrogate_optimum, full.surrogate_optimum);
            assert_eq!(resumed.new_evaluations, 40 - cut);
            assert_eq!(calls, 40 - cut);
        }
    }

    /// The constant-liar batch: its extra points are surrogate minimisers, not random spread,
    /// so the search spends its batches nearer the optimum; it still finds it and resumes to
    /// the same trajectory.
    #[test]
    fn constant_liar_batches_exploit_and_still_find_the_bowl_minimum() {
        let liar_config = |budget| SurrogateConfig {
            batch_method: BatchMethod::ConstantLiar,
            ..bowl_config(budget)
        };
        let liar = minimise(&liar_config(40), &mut batch_of(bowl), &[]).unwrap();
        let spread = minimise(&bowl_config(40), &mut batch_of(bowl), &[]).unwrap();
        assert_near_bowl_minimum(&liar.surrogate_optimum, 0.05);
        let roles = |r: &SurrogateResult, role| r.history.iter().filter(|e| e.role == role).count();
        assert!(
            roles(&liar, Role::LiarOptimum) > roles(&liar, Role::Exploration),
            "{:?}",
            liar.history
        );
        assert_eq!(roles(&spread, Role::LiarOptimum), 0);
        // Mean value of the evaluations after the initial design: lower with the liar's batch.
        let later = |r: &SurrogateResult| {
            let v: Vec<f64> = r
                .history
                .iter()
                .filter(|e| e.role != Role::Initial)
                .map(|e| e.value)
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        assert!(
            later(&liar) < later(&spread),
            "{} vs {}",
            later(&liar),
            later(&spread)
        );
        // Points of one batch stay apart.
        let c = bowl_config(40);
        let bounds = Bounds::new(&c.lower, &c.upper).unwrap();
        for it in 1..=liar.iterations {
            let batch: Vec<Vec<f64>> = liar
                .history
                .iter()
                .filter(|e| e.iteration == it)
                .map(|e| bounds.to_coded(&e.x))
                .collect();
            for (a, u) in batch.iter().enumerate() {
                for v in &batch[a + 1..] {
                    assert!(
                        max_norm_distance(u, v) > 1e-3,
                        "iteration {it}: {u:?} {v:?}"
                    );
                }
            }
        }
        let resumed = minimise(&liar_config(40), &mut batch_of(bowl), &liar.history[..21]).unwrap();
        assert_eq!(resumed.history, liar.history);
        assert_eq!(resumed.new_evaluations, 19);
    }

    #[test]
    fn bad_configurations_are_refused() {
        let mut f = batch_of(bowl);
        let mut reversed = bowl_config(40);
        reversed.lower[1] = 30.0;
        let e = minimise(&reversed, &mut f, &[]).unwrap_err().to_string();
        assert!(e.contains("bounds[1]"), "{e}");
        let e = minimise(&bowl_config(10), &mut f, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("budget") && e.contains("15 distinct runs"),
            "{e}"
        );
        let mut small = bowl_config(40);
        small.initial = InitialDesign::LatinHypercube { runs: 6 };
        assert!(minimise(&small, &mut f, &[]).is_err());
        let mut wrong = |p: &[Vec<f64>]| Ok(vec![0.0; p.len() + 1]);
        assert!(minimise(&bowl_config(40), &mut wrong, &[]).is_err());
        let mut nan = |p: &[Vec<f64>]| Ok(vec![f64::NAN; p.len()]);
        assert!(minimise(&bowl_config(40), &mut nan, &[]).is_err());
    }

    #[test]
    fn box_behnken_start_and_snapping_share_cached_points() {
        let mut c = bowl_config(30);
        c.initial = InitialDesign::BoxBehnken { center_points: 3 };
        c.resolution = Some(vec![0.1, 0.5, 0.01]);
        let r = minimise(&c, &mut batch_of(bowl), &[]).unwrap();
        // 12 edge midpoints + one centre (replicates share a cache entry).
        assert_eq!(
            r.history.iter().filter(|e| e.role == Role::Initial).count(),
            13
        );
        for e in &r.history {
            let snapped = (e.x[1] / 0.5).round() * 0.5;
            assert!((e.x[1] - snapped).abs() < 1e-9, "{:?}", e.x);
        }
        assert!(
            (r.surrogate_optimum[0] - 2.5).abs() < 0.3,
            "{:?}",
            r.surrogate_optimum
        );
    }
}
