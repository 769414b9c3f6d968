//! The calibration pipeline (`docs/calibration.md`), generic over the scenario: a problem
//! "parameters → angle of repose" ([`AngleOfRepose`]) and the method around it (design, runs,
//! response surface, ANOVA, inverse solve, verification), as argmin separates a cost function from
//! its solver.
//!
//! Every run is looked up in, and written to, a [`RunCache`]; the runs of one design go in
//! parallel (rayon). A run that fails is recorded with its error and left out of the fit.

use crate::calibration::cache::{RunCache, RunKey};
use crate::calibration::inverse::{InverseOutcome, Reference, solve_inverse};
use crate::calibration::spec::{CalibrationSetup, DesignSpec, FactorSpec};
use crate::error::{Error, Result};
use crate::observe::Observer;
use crate::response_surface::anova::{Anova, DroppedTerm, anova, drop_insignificant};
use crate::response_surface::box_minimise::Bounds;
use crate::response_surface::doe::{
    Factor, box_behnken, central_composite, plackett_burman, randomised_order, run_to_coded,
    run_to_real, steepest_ascent_path, steepest_ascent_step,
};
use crate::response_surface::regression::{Fit, Term, fit, linear_terms, quadratic_terms};
use crate::soil::{SoilModel, SoilParameter};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

/// Verification seeds start this far above the design's seeds, so they are fresh runs.
const VERIFICATION_SEED_OFFSET: u64 = 1_000_000;
/// Significance level for choosing the steepest-ascent factors when the file gives none.
const DEFAULT_SCREENING_ALPHA: f64 = 0.05;

/// A scenario that measures an angle of repose: the problem the calibration solves.
pub trait AngleOfRepose {
    /// Angle of repose, degrees, of layer `layer` of `model` in a run with `seed`; what the run
    /// warns of (a few particles off the plate, say) goes to `warn` (a fresh run's only: the
    /// run cache keeps the value, not the warnings).
    fn angle_deg(
        &self,
        model: &SoilModel,
        layer: usize,
        seed: u64,
        warn: &dyn Fn(String),
    ) -> Result<f64>;
    /// Identifies the scenario's configuration (geometry, time limits, …) for the run cache: two
    /// scenarios with the same key must give the same angle for the same model and seed.
    fn key(&self) -> String;
    /// The scenario as a case file holds it, so a cluster task can run it alone
    /// ([`crate::calibration::case`]); `None` (the default): it runs on this machine only.
    fn case(&self) -> Option<crate::calibration::case::ScenarioCase> {
        None
    }
}

/// Which part of the calibration a progress report is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// The runs of the design.
    Design,
    /// One step of the steepest-ascent path.
    SteepestAscent,
    /// Runs at the solution.
    Verification,
}

/// Progress of a batch of runs: the calibration's event, to an [`Observer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Stage.
    pub stage: Stage,
    /// Runs finished in this batch (cached ones included).
    pub done: usize,
    /// Runs in this batch.
    pub total: usize,
    /// Of `done`, taken from the cache.
    pub cached: usize,
}

/// One funnel test of the design.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Observation {
    /// Run in standard order, from 1.
    pub run: usize,
    /// Position in the (possibly randomised) run order, from 1.
    pub order: usize,
    /// Repeat of the run, from 0 (`seeds_per_run` repeats).
    pub repeat: usize,
    /// Seed.
    pub seed: u64,
    /// Factor settings, coded units.
    pub coded: Vec<f64>,
    /// Factor settings, file units.
    pub real: Vec<f64>,
    /// Angle of repose, degrees; `None` when the run failed.
    pub angle_deg: Option<f64>,
    /// Taken from the cache.
    pub cached: bool,
    /// Why the run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// One step of the steepest-ascent path.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PathStep {
    /// Step number (0 = design centre).
    pub step: usize,
    /// Settings, coded units of the screening ranges (may pass ±1).
    pub coded: Vec<f64>,
    /// Settings, file units.
    pub real: Vec<f64>,
    /// Angles of the repeats, degrees (failed repeats left out).
    pub angles_deg: Vec<f64>,
    /// Their mean, degrees (NaN when all failed).
    pub mean_deg: f64,
}

/// The steepest-ascent path and its outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SteepestAscent {
    /// `ascent` (measured above the centre's angle) or `descent`.
    pub direction: String,
    /// Factors moved (significant main effects; all when none is).
    pub moved: Vec<String>,
    /// Step in file units per factor.
    pub step_real: Vec<f64>,
    /// The steps run.
    pub steps: Vec<PathStep>,
    /// Index in `steps` of the step whose mean angle is nearest the measured one.
    pub best_step: usize,
    /// Whether the path crossed the measured angle.
    pub bracketed: bool,
    /// Ranges for a follow-up response surface: the best step ± one step.
    pub suggested_factors: Vec<FactorSpec>,
}

/// The calibrated factor settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Solution {
    /// Values by factor name, file units.
    pub values: BTreeMap<String, f64>,
    /// Values in factor order, file units.
    pub real: Vec<f64>,
    /// Values in factor order, coded units.
    pub coded: Vec<f64>,
    /// The model's angle there, degrees (steepest ascent: the step's mean observed angle).
    pub predicted_deg: f64,
    /// Whether the measured angle is reached within the ranges.
    pub in_range: bool,
    /// What the solution is nearest to: `design centre`, `prior` or `best steepest-ascent step`.
    pub reference: String,
    /// Distance from the reference, coded units.
    pub coded_distance: Option<f64>,
    /// The model's range over the factor box, degrees.
    pub attainable_deg: Option<[f64; 2]>,
    /// How it was found.
    pub method: String,
    /// One-factor calibrations: the 95 % interval of the recovered value, file units (see
    /// [`one_factor_interval`]).
    pub interval_95: Option<[f64; 2]>,
}

/// The 95 % interval of a one-factor inverse solve `x̂` (coded units) by the delta method: the
/// model's prediction variance at `x̂` (residual variance × f(x̂)ᵀ(XᵀX)⁻¹f(x̂)) plus the variance of
/// the measured mean (sample variance of the repeats / their count; none without repeats), over
/// the model's slope there, squared; Student t with the model's residual degrees of freedom.
/// `None` when the slope vanishes or the model leaves no residual degrees of freedom.
pub fn one_factor_interval(fit: &Fit, x_coded: f64, repeats: &[f64]) -> Option<[f64; 2]> {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let n = fit.y.len();
    let p = fit.terms.len();
    if n <= p {
        return None;
    }
    let dof = (n - p) as f64;
    let s2 = fit.residuals.iter().map(|r| r * r).sum::<f64>() / dof;
    let x = [x_coded];
    let f: Vec<f64> = fit.terms.iter().map(|t| t.value(&x)).collect();
    let mut q = 0.0;
    for (i, fi) in f.iter().enumerate() {
        for (j, fj) in f.iter().enumerate() {
            q += fi * fit.unscaled_covariance[i][j] * fj;
        }
    }
    let var_measured = if repeats.len() > 1 {
        let m = repeats.iter().sum::<f64>() / repeats.len() as f64;
        repeats.iter().map(|a| (a - m).powi(2)).sum::<f64>()
            / (repeats.len() - 1) as f64
            / repeats.len() as f64
    } else {
        0.0
    };
    let slope = fit
        .terms
        .iter()
        .zip(&fit.coefficients)
        .map(|(t, c)| c * t.derivative(&x, 0))
        .sum::<f64>();
    if slope.is_nan() || slope.abs() <= 1e-12 {
        return None;
    }
    let se = (s2 * q + var_measured).sqrt() / slope.abs();
    let t = StudentsT::new(0.0, 1.0, dof).ok()?.inverse_cdf(0.975);
    Some([x_coded - t * se, x_coded + t * se])
}

/// Funnel tests at the solution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Angles, degrees (failed runs left out).
    pub angles_deg: Vec<f64>,
    /// Mean angle, degrees.
    pub mean_deg: f64,
    /// Sample standard deviation, degrees (0 for one run).
    pub std_deg: f64,
    /// Mean minus measured, degrees.
    pub error_deg: f64,
    /// |error| / measured, %.
    pub rel_error_percent: f64,
}

/// Everything a calibration produced.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    /// Calibrated layer.
    pub layer: String,
    /// The calibration file.
    pub source: String,
    /// The scenario's key.
    pub scenario: String,
    /// The angle calibrated to, degrees.
    pub measured_angle_deg: f64,
    /// The measured angle is a stand-in, not a measurement.
    pub measured_placeholder: bool,
    /// Design type.
    pub design: String,
    /// Factors and their ranges.
    pub factors: Vec<Factor>,
    /// Fixed parameters.
    pub fixed: BTreeMap<SoilParameter, f64>,
    /// Nominal particle radius simulated, mm.
    pub particle_radius_mm: f64,
    /// The design's funnel tests, in standard order.
    pub observations: Vec<Observation>,
    /// `linear` or `quadratic`.
    pub model_kind: String,
    /// ANOVA of the full model.
    pub full_anova: Anova,
    /// The model used for the inverse solve (reduced when terms were dropped).
    pub fit: Fit,
    /// Its ANOVA.
    pub anova: Anova,
    /// Terms removed as insignificant.
    pub dropped: Vec<DroppedTerm>,
    /// The steepest-ascent path, for that design.
    pub steepest_ascent: Option<SteepestAscent>,
    /// The calibrated settings.
    pub solution: Solution,
    /// Funnel tests at the solution.
    pub verification: Verification,
    /// The soil model with the calibrated layer (provenance set).
    pub calibrated: SoilModel,
    /// Funnel tests run (not from the cache).
    pub runs_evaluated: usize,
    /// Funnel tests taken from the cache.
    pub runs_cached: usize,
    /// Everything the user should know (corrupt cache entries, failed runs, no solution in range).
    pub warnings: Vec<String>,
}

/// A test chosen at run time (`calibration::study::VirtualTests::test`) is a test.
impl AngleOfRepose for Box<dyn AngleOfRepose + Sync> {
    fn angle_deg(
        &self,
        model: &SoilModel,
        layer: usize,
        seed: u64,
        warn: &dyn Fn(String),
    ) -> Result<f64> {
        (**self).angle_deg(model, layer, seed, warn)
    }
    fn key(&self) -> String {
        (**self).key()
    }
    fn case(&self) -> Option<crate::calibration::case::ScenarioCase> {
        (**self).case()
    }
}

/// Runs the calibration described by `setup` on `scenario`. `observer` receives a [`Progress`]
/// as each run of a batch finishes (one at a time, though the runs go in parallel).
///
/// The method in stages, each a function below: the design → its runs → the response surface
/// and its ANOVA → the solution (steepest ascent's best step, or the inverse solve) → the
/// verification runs at the solution → the report.
pub fn calibrate(
    setup: &CalibrationSetup,
    scenario: &(impl AngleOfRepose + Sync),
    cache: &RunCache,
    observer: impl Observer<Progress> + Send,
) -> Result<CalibrationReport> {
    let spec = &setup.spec;
    let factors = spec.design_factors();
    let names: Vec<String> = factors.iter().map(|f| f.name.clone()).collect();
    let target = setup.target_deg();
    let runner = Runner {
        setup,
        scenario,
        cache,
        scenario_key: scenario.key(),
        warnings: Mutex::new(Vec::new()),
        evaluated: AtomicUsize::new(0),
        cached: AtomicUsize::new(0),
        observer: Mutex::new(observer),
    };
    let design = design(&runner, &factors)?;
    let observations = run_design(&runner, &design)?;
    let surface = fit_surface(&runner, &observations, &names, design.linear)?;
    let (solution, steepest) = match &spec.design {
        DesignSpec::SteepestAscent {
            max_steps,
            coded_step,
        } => {
            let (solution, sa) = solve_by_steepest_ascent(
                &runner,
                &factors,
                &surface,
                design.coded.len(),
                *max_steps,
                *coded_step,
            )?;
            (solution, Some(sa))
        }
        _ => (solve_by_inverse(&runner, &factors, &surface)?, None),
    };
    let verification = verify(&runner, &solution, target)?;
    let calibrated = calibrated_model(&runner, &solution, &verification, observations.len())?;
    Ok(CalibrationReport {
        layer: spec.layer.clone(),
        source: setup.source.clone(),
        scenario: runner.scenario_key.clone(),
        measured_angle_deg: target,
        measured_placeholder: spec.measured.placeholder,
        design: spec.design.name().into(),
        factors,
        fixed: spec.fixed.clone(),
        particle_radius_mm: calibrated.layers[setup.layer].particle_radius_mm,
        observations,
        model_kind: if design.linear { "linear" } else { "quadratic" }.into(),
        full_anova: surface.full_anova,
        fit: surface.fit,
        anova: surface.anova,
        dropped: surface.dropped,
        steepest_ascent: steepest,
        solution,
        verification,
        calibrated,
        runs_evaluated: runner.evaluated.load(Ordering::Relaxed),
        runs_cached: runner.cached.load(Ordering::Relaxed),
        warnings: runner
            .warnings
            .into_inner()
            .unwrap_or_else(|p| p.into_inner()),
    })
}

/// A design of experiments in coded and real units, in its run order.
struct Design {
    /// Each run's coded point.
    coded: Vec<Vec<f64>>,
    /// Each run's real point.
    real: Vec<Vec<f64>>,
    /// A screening design (fitted by a linear model), else a response-surface design.
    linear: bool,
    /// The runs in the order they are made.
    order: Vec<usize>,
    /// Each run's place in that order (1-based).
    position: Vec<usize>,
}

/// The seed of repeat `repeat` of run `run` (a design run, or a steepest-ascent step after
/// the design's runs).
fn seed_of(spec: &crate::calibration::spec::CalibrationSpec, run: usize, repeat: usize) -> u64 {
    if spec.common_random_numbers {
        spec.seed + repeat as u64
    } else {
        spec.seed + run as u64 * spec.seeds_per_run as u64 + repeat as u64
    }
}

/// Stage 1: the design's points, refused as a whole before any run when one of them is not a
/// valid soil model (e.g. a rotatable central composite's axial point below zero friction).
fn design<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    factors: &[Factor],
) -> Result<Design> {
    let spec = &runner.setup.spec;
    let k = factors.len();
    let (coded, linear) = match &spec.design {
        DesignSpec::PlackettBurman | DesignSpec::SteepestAscent { .. } => {
            (plackett_burman(k)?.factor_runs(), true)
        }
        DesignSpec::BoxBehnken { center_points } => (box_behnken(k, *center_points)?.runs, false),
        DesignSpec::CentralComposite {
            alpha,
            center_points,
        } => (
            central_composite(k, alpha.to_ccd(), *center_points)?.runs,
            false,
        ),
        DesignSpec::Levels { levels } => (
            (0..*levels)
                .map(|i| vec![-1.0 + 2.0 * i as f64 / (*levels - 1) as f64])
                .collect(),
            false,
        ),
    };
    let n_runs = coded.len();
    let order = if spec.randomise_order {
        randomised_order(n_runs, spec.seed)
    } else {
        (0..n_runs).collect()
    };
    let mut position = vec![0; n_runs];
    for (pos, run) in order.iter().enumerate() {
        position[*run] = pos + 1;
    }
    let real: Vec<Vec<f64>> = coded
        .iter()
        .map(|c| run_to_real(factors, c))
        .collect::<Result<_>>()?;
    for (i, point) in real.iter().enumerate() {
        runner.model_at(point).map_err(|e| Error::Input {
            file: runner.setup.source.clone(),
            message: format!(
                "design run {} at coded {:?} = {:?} is not a valid soil model ({e}); narrow the \
                 factor ranges or use a face-centred design",
                i + 1,
                coded[i],
                point
            ),
        })?;
    }
    Ok(Design {
        coded,
        real,
        linear,
        order,
        position,
    })
}

/// Stage 2: every run of the design, `seeds_per_run` repeats each, in run order; a run that
/// fails is kept with its error (and a warning) and left out of the fit.
fn run_design<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    design: &Design,
) -> Result<Vec<Observation>> {
    let spec = &runner.setup.spec;
    let mut jobs = Vec::with_capacity(design.coded.len() * spec.seeds_per_run);
    for &run in &design.order {
        for repeat in 0..spec.seeds_per_run {
            jobs.push((run, repeat, seed_of(spec, run, repeat)));
        }
    }
    let batch: Vec<(Vec<f64>, u64)> = jobs
        .iter()
        .map(|(run, _, seed)| (design.real[*run].clone(), *seed))
        .collect();
    let outcomes = runner.run_batch(&batch, Stage::Design)?;
    let mut observations: Vec<Observation> = jobs
        .iter()
        .zip(outcomes)
        .map(|((run, repeat, seed), outcome)| {
            let (angle_deg, cached, error) = match outcome {
                Ok((a, c)) => (Some(a), c, None),
                Err(e) => (None, false, Some(e.to_string())),
            };
            Observation {
                run: run + 1,
                order: design.position[*run],
                repeat: *repeat,
                seed: *seed,
                coded: design.coded[*run].clone(),
                real: design.real[*run].clone(),
                angle_deg,
                cached,
                error,
            }
        })
        .collect();
    observations.sort_by_key(|o| (o.run, o.repeat));
    for o in observations.iter().filter(|o| o.error.is_some()) {
        runner.warn(format!(
            "run {} (seed {}) failed and is left out of the fit: {}",
            o.run,
            o.seed,
            o.error.as_deref().unwrap_or("")
        ));
    }
    Ok(observations)
}

/// The response surface and its ANOVA: the full model, and the model used (the full one, or
/// with insignificant terms dropped).
struct Surface {
    full_anova: Anova,
    fit: Fit,
    anova: Anova,
    dropped: Vec<DroppedTerm>,
}

/// Stage 3: the polynomial through the runs that succeeded (linear for a screening design,
/// quadratic otherwise) and its ANOVA, insignificant terms dropped where the file asks.
fn fit_surface<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    observations: &[Observation],
    names: &[String],
    linear: bool,
) -> Result<Surface> {
    let (x, y): (Vec<Vec<f64>>, Vec<f64>) = observations
        .iter()
        .filter_map(|o| o.angle_deg.map(|a| (o.coded.clone(), a)))
        .unzip();
    let k = names.len();
    let terms = if linear {
        linear_terms(k)
    } else {
        quadratic_terms(k)
    };
    let full = fit(&terms, &x, &y)
        .map_err(|e| Error::Input {
            file: runner.setup.source.clone(),
            message: format!("the {} runs that succeeded cannot be fitted: {e}", y.len()),
        })?
        .with_factor_names(names.to_vec())?;
    let full_anova = anova(&full)?;
    let (fit, anova, dropped) = match runner.setup.spec.drop_insignificant_alpha {
        Some(alpha) => match drop_insignificant(&full, alpha) {
            Ok(r) => (r.fit, r.anova, r.dropped),
            Err(e) => {
                runner.warn(format!(
                    "insignificant terms were not dropped: {e}; the full model is used"
                ));
                (full, full_anova.clone(), Vec::new())
            }
        },
        None => (full, full_anova.clone(), Vec::new()),
    };
    Ok(Surface {
        full_anova,
        fit,
        anova,
        dropped,
    })
}

/// Stage 4, a steepest-ascent design: the path's best step is the solution.
fn solve_by_steepest_ascent<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    factors: &[Factor],
    surface: &Surface,
    design_runs: usize,
    max_steps: usize,
    coded_step: f64,
) -> Result<(Solution, SteepestAscent)> {
    let spec = &runner.setup.spec;
    let target = runner.setup.target_deg();
    let names: Vec<String> = factors.iter().map(|f| f.name.clone()).collect();
    let sa = steepest_ascent(
        runner,
        factors,
        &surface.fit,
        &surface.anova,
        target,
        max_steps,
        coded_step,
        |step, repeat| seed_of(spec, design_runs + step, repeat),
    )?;
    let best = &sa.steps[sa.best_step];
    let solution = Solution {
        values: named(&names, &best.real),
        real: best.real.clone(),
        coded: best.coded.clone(),
        predicted_deg: best.mean_deg,
        in_range: sa.bracketed,
        reference: "best steepest-ascent step".into(),
        coded_distance: None,
        attainable_deg: None,
        method: format!(
            "steepest {} along the screening main effects; step {} of {} has the mean angle \
             nearest the measured one",
            sa.direction,
            best.step,
            sa.steps.len() - 1
        ),
        interval_95: None,
    };
    if !sa.bracketed {
        runner.warn(format!(
            "the steepest-{} path did not reach the measured angle {target:.2}° in {} steps; \
             the best step is reported (more steps or a larger coded_step)",
            sa.direction,
            sa.steps.len() - 1
        ));
    }
    Ok((solution, sa))
}

/// Stage 4, a response-surface design: the inverse solve of the fitted model in the factor
/// box (nearest the design centre or the prior), with a 95 % interval for one factor; where no
/// point of the box predicts the measured angle, the closest one (and a warning).
fn solve_by_inverse<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    factors: &[Factor],
    surface: &Surface,
) -> Result<Solution> {
    let setup = runner.setup;
    let spec = &setup.spec;
    let target = setup.target_deg();
    let names: Vec<String> = factors.iter().map(|f| f.name.clone()).collect();
    let bounds = Bounds::coded(factors.len())?;
    let prior = match &spec.prior {
        Some(p) => {
            let real = spec
                .factors
                .iter()
                .map(|f| {
                    p.get(&f.name).copied().ok_or_else(|| {
                        Error::field(&setup.source, format!("prior.{}", f.name), "is missing")
                    })
                })
                .collect::<Result<Vec<f64>>>()?;
            Some(run_to_coded(factors, &real)?)
        }
        None => None,
    };
    let mut solution = match solve_inverse(&surface.fit, &bounds, target, prior.as_deref())? {
        InverseOutcome::Solved(s) => {
            let real = run_to_real(factors, &s.x)?;
            Solution {
                values: named(&names, &real),
                real,
                coded: s.x,
                predicted_deg: s.predicted,
                in_range: true,
                reference: match s.reference_kind {
                    Reference::DesignCentre => "design centre".into(),
                    Reference::Prior => "prior".into(),
                },
                coded_distance: Some(s.coded_distance),
                attainable_deg: Some(s.attainable),
                method: s.method,
                interval_95: None,
            }
        }
        InverseOutcome::NoSolutionInRange(n) => {
            runner.warn(format!(
                "{n}; the closest point is verified and written instead"
            ));
            let real = run_to_real(factors, &n.closest_x)?;
            Solution {
                values: named(&names, &real),
                real,
                coded: n.closest_x,
                predicted_deg: n.closest_predicted,
                in_range: false,
                reference: "closest prediction (no solution in range)".into(),
                coded_distance: None,
                attainable_deg: Some(n.attainable),
                method: "point of the factor box whose prediction is closest".into(),
                interval_95: None,
            }
        }
    };
    if factors.len() == 1 && solution.in_range {
        solution.interval_95 =
            one_factor_interval(&surface.fit, solution.coded[0], &spec.measured.repeats_deg)
                .and_then(|[lo, hi]| {
                    let lo = run_to_real(factors, &[lo]).ok()?[0];
                    let hi = run_to_real(factors, &[hi]).ok()?[0];
                    Some([lo.min(hi), lo.max(hi)])
                });
    }
    Ok(solution)
}

/// Stage 5: `verification_seeds` fresh runs at the solution; an error only when every one
/// fails.
fn verify<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    solution: &Solution,
    target: f64,
) -> Result<Verification> {
    let spec = &runner.setup.spec;
    let seeds: Vec<u64> = (0..spec.verification_seeds as u64)
        .map(|i| {
            if spec.common_random_numbers {
                spec.seed + i
            } else {
                spec.seed + VERIFICATION_SEED_OFFSET + i
            }
        })
        .collect();
    let batch: Vec<(Vec<f64>, u64)> = seeds.iter().map(|s| (solution.real.clone(), *s)).collect();
    let mut angles = Vec::new();
    for (seed, outcome) in seeds
        .iter()
        .zip(runner.run_batch(&batch, Stage::Verification)?)
    {
        match outcome {
            Ok((a, _)) => angles.push(a),
            Err(e) => runner.warn(format!("verification run (seed {seed}) failed: {e}")),
        }
    }
    if angles.is_empty() {
        return Err(Error::Input {
            file: runner.setup.source.clone(),
            message: "every verification run at the solution failed (see the warnings)".into(),
        });
    }
    let (mean, std) = mean_std(&angles);
    Ok(Verification {
        seeds,
        angles_deg: angles,
        mean_deg: mean,
        std_deg: std,
        error_deg: mean - target,
        rel_error_percent: 100.0 * (mean - target).abs() / target,
    })
}

/// Stage 6: the soil model at the solution, its layer's provenance saying how it was found.
fn calibrated_model<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    solution: &Solution,
    verification: &Verification,
    runs: usize,
) -> Result<SoilModel> {
    let setup = runner.setup;
    let spec = &setup.spec;
    let target = setup.target_deg();
    let mut calibrated = runner.model_at(&solution.real)?;
    let radius_mm = calibrated.layers[setup.layer].particle_radius_mm;
    calibrated.layers[setup.layer].provenance = Some(format!(
        "calibrated by subsoil from {} ({} design, {runs} funnel tests at {radius_mm} mm particles; \
         measured angle {target:.2}°{}; verification {:.2}° ± {:.2}° over {} seeds, error {:+.2}°); \
         calibrated: {}",
        setup.source,
        spec.design.name(),
        if spec.measured.placeholder {
            " (PLACEHOLDER, not a measurement)"
        } else {
            ""
        },
        verification.mean_deg,
        verification.std_deg,
        verification.angles_deg.len(),
        verification.error_deg,
        solution
            .values
            .iter()
            .map(|(n, v)| format!("{n} = {v:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(calibrated)
}

fn named(names: &[String], values: &[f64]) -> BTreeMap<String, f64> {
    names.iter().cloned().zip(values.iter().copied()).collect()
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let mean = crate::stats::mean(v);
    let var = if v.len() > 1 {
        crate::stats::sample_variance(v, mean)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// `name = value, …` of a design point, for warnings: seeds alone do not say which point a
/// warning belongs to (under common random numbers every level runs the same seeds).
pub(crate) fn point_label<'a>(names: impl Iterator<Item = &'a str>, real: &[f64]) -> String {
    names
        .zip(real)
        .map(|(n, v)| format!("{n} = {v:.4}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Runs funnel tests through the cache and keeps the counts and warnings.
struct Runner<'a, S, P> {
    setup: &'a CalibrationSetup,
    scenario: &'a S,
    cache: &'a RunCache,
    scenario_key: String,
    warnings: Mutex<Vec<String>>,
    evaluated: AtomicUsize,
    cached: AtomicUsize,
    /// Behind a lock: the runs of a batch finish on rayon's threads.
    observer: Mutex<P>,
}

impl<S: AngleOfRepose + Sync, P: Observer<Progress> + Send> Runner<'_, S, P> {
    fn warn(&self, w: String) {
        self.warnings
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(w);
    }

    /// The base model with the factors at `real`, validated.
    fn model_at(&self, real: &[f64]) -> Result<SoilModel> {
        let mut m = self.setup.model.clone();
        for (f, v) in self.setup.spec.factors.iter().zip(real) {
            m.set_parameter(self.setup.layer, f.name, *v);
        }
        m.validate(&self.setup.source)?;
        Ok(m)
    }

    /// One run: from the cache, or evaluated and stored. Ok((angle, from cache)).
    fn run_one(&self, real: &[f64], seed: u64) -> Result<(f64, bool)> {
        let model = self.model_at(real)?;
        let key = RunKey::new(&model, self.setup.layer, self.scenario_key.clone(), seed)?;
        let evaluated = &self.evaluated;
        let at = point_label(
            self.setup.spec.factors.iter().map(|f| f.name.as_str()),
            real,
        );
        let warn = |w: String| self.warn(format!("seed {seed} at {at}: {w}"));
        let r = self.cache.get_or_run(
            &key,
            || {
                evaluated.fetch_add(1, Ordering::Relaxed);
                self.scenario
                    .angle_deg(&model, self.setup.layer, seed, &warn)
            },
            warn,
        )?;
        if r.1 {
            self.cached.fetch_add(1, Ordering::Relaxed);
        }
        Ok(r)
    }

    /// Runs `(settings, seed)` pairs in parallel, results in input order; a cluster executor
    /// first gets the batch's missing runs into the cache (its failure fails the batch).
    fn run_batch(
        &self,
        batch: &[(Vec<f64>, u64)],
        stage: Stage,
    ) -> Result<Vec<Result<(f64, bool)>>> {
        if !self.cache.executor().is_local() {
            // A point whose model is invalid fails below, as it does locally.
            let runs: Vec<_> = batch
                .iter()
                .filter_map(|(real, seed)| {
                    let m = self.model_at(real).ok()?;
                    Some((m, self.setup.layer, *seed))
                })
                .collect();
            crate::calibration::case::fill(self.cache, self.scenario, &runs, &|_| {})?;
        }
        let done = AtomicUsize::new(0);
        let from_cache = AtomicUsize::new(0);
        let total = batch.len();
        let lock = || self.observer.lock().unwrap_or_else(PoisonError::into_inner);
        lock().observe(Progress {
            stage,
            done: 0,
            total,
            cached: 0,
        });
        Ok(batch
            .par_iter()
            .map(|(real, seed)| {
                let r = self.run_one(real, *seed);
                // Counted under the lock, so the reports come in order.
                let mut observer = lock();
                if matches!(r, Ok((_, true))) {
                    from_cache.fetch_add(1, Ordering::Relaxed);
                }
                observer.observe(Progress {
                    stage,
                    done: done.fetch_add(1, Ordering::Relaxed) + 1,
                    total,
                    cached: from_cache.load(Ordering::Relaxed),
                });
                r
            })
            .collect())
    }
}

/// Steps from the design centre along the screening model's main effects (significant ones;
/// all when none is) until the mean angle crosses `target`.
#[allow(clippy::too_many_arguments)] // the path's natural inputs; a struct would only rename them
fn steepest_ascent<S: AngleOfRepose + Sync, P: Observer<Progress> + Send>(
    runner: &Runner<'_, S, P>,
    factors: &[Factor],
    screening: &Fit,
    screening_anova: &Anova,
    target: f64,
    max_steps: usize,
    coded_step: f64,
    seed_of: impl Fn(usize, usize) -> u64,
) -> Result<SteepestAscent> {
    let k = factors.len();
    let alpha = runner
        .setup
        .spec
        .drop_insignificant_alpha
        .unwrap_or(DEFAULT_SCREENING_ALPHA);
    let b: Vec<f64> = (0..k)
        .map(|i| screening.coefficient(Term::Linear(i)).unwrap_or(0.0))
        .collect();
    let significant: Vec<bool> = (0..k)
        .map(|i| {
            screening_anova
                .terms
                .iter()
                .find(|t| t.term == Term::Linear(i))
                .and_then(|t| t.p)
                .is_some_and(|p| p <= alpha)
        })
        .collect();
    let use_all = !significant.iter().any(|s| *s);
    if use_all {
        runner.warn(format!(
            "no main effect is significant at α = {alpha}; steepest ascent moves every factor"
        ));
    }
    let masked: Vec<f64> = b
        .iter()
        .zip(&significant)
        .map(|(b, s)| if use_all || *s { *b } else { 0.0 })
        .collect();
    let centre_angle = screening.predict(&vec![0.0; k])?;
    let ascend = target >= centre_angle;
    let signed = if ascend { coded_step } else { -coded_step };
    let step_real = steepest_ascent_step(&masked, factors, signed)?;
    let centre: Vec<f64> = factors.iter().map(Factor::centre).collect();
    let path = steepest_ascent_path(&centre, &step_real, max_steps)?;
    let spr = runner.setup.spec.seeds_per_run;
    let mut steps: Vec<PathStep> = Vec::new();
    let mut bracketed = false;
    for (i, real) in path.iter().enumerate() {
        if let Err(e) = runner.model_at(real) {
            runner.warn(format!(
                "steepest ascent stopped before step {i}: the settings {real:?} are not a valid \
                 soil model ({e})"
            ));
            break;
        }
        let batch: Vec<(Vec<f64>, u64)> = (0..spr).map(|s| (real.clone(), seed_of(i, s))).collect();
        let mut angles = Vec::new();
        for (s, r) in runner
            .run_batch(&batch, Stage::SteepestAscent)?
            .into_iter()
            .enumerate()
        {
            match r {
                Ok((a, _)) => angles.push(a),
                Err(e) => runner.warn(format!(
                    "steepest-ascent step {i} (seed {}) failed: {e}",
                    seed_of(i, s)
                )),
            }
        }
        let mean = if angles.is_empty() {
            f64::NAN
        } else {
            mean_std(&angles).0
        };
        steps.push(PathStep {
            step: i,
            coded: run_to_coded(factors, real)?,
            real: real.clone(),
            angles_deg: angles,
            mean_deg: mean,
        });
        if mean.is_finite()
            && (if ascend {
                mean >= target
            } else {
                mean <= target
            })
        {
            bracketed = true;
            break;
        }
    }
    let best_step = steps
        .iter()
        .enumerate()
        .filter(|(_, s)| s.mean_deg.is_finite())
        .min_by(|a, b| {
            (a.1.mean_deg - target)
                .abs()
                .total_cmp(&(b.1.mean_deg - target).abs())
        })
        .map(|(i, _)| i)
        .ok_or_else(|| Error::Input {
            file: runner.setup.source.clone(),
            message: "every steepest-ascent run failed (see the warnings)".into(),
        })?;
    let best = &steps[best_step];
    let suggested_factors = factors
        .iter()
        .zip(&best.real)
        .zip(&step_real)
        .map(|((f, v), s)| {
            let name = f.name.parse()?;
            Ok(if *s == 0.0 {
                FactorSpec {
                    name,
                    low: f.low,
                    high: f.high,
                }
            } else {
                FactorSpec {
                    name,
                    low: v - s.abs(),
                    high: v + s.abs(),
                }
            })
        })
        .collect::<Result<_>>()?;
    Ok(SteepestAscent {
        direction: if ascend { "ascent" } else { "descent" }.into(),
        moved: factors
            .iter()
            .zip(&step_real)
            .filter(|(_, s)| **s != 0.0)
            .map(|(f, _)| f.name.clone())
            .collect(),
        step_real,
        steps,
        best_step,
        bracketed,
        suggested_factors,
    })
}
