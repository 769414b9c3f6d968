//! Several factors from as many responses (`docs/calibration.md`): a layer's measured responses
//! (say the funnel angle and the shear box's cohesion) calibrate as many factors (say γ and rolling
//! friction) jointly, each factor with its 95 % interval.
//!
//! Per layer: a full-factorial design (`levels`^k points over each factor's range), every response
//! run at every point (`seeds_per_point` repeats, through the run cache), a quadratic response
//! surface per response, then the point where all surfaces meet their measured means (weighted
//! least squares over the box; with as many responses as factors an exact root where one exists).
//! The interval comes from the delta method: with J the surfaces' Jacobian there and V the
//! variance of each surface's prediction plus that of its measured mean, Cov(x̂) = (Jᵀ V⁻¹ J)⁻¹.
//! A near-singular J (the responses move together) shows as wide intervals and a correlation
//! near ±1: the report says the factors are then not identified.

use crate::calibration::cache::{RunCache, RunKey};
use crate::calibration::pipeline::AngleOfRepose;
use crate::calibration::spec::Response;
use crate::error::{Error, Result};
use crate::observe::Observer;
use crate::response_surface::box_minimise::{Bounds, minimise_in_box};
use crate::response_surface::regression::{Fit, fit, quadratic_terms};
use crate::soil::{SoilModel, SoilParameter};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

/// One measured response of a layer: its repeats, or a mean with its standard error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Which virtual test gives it.
    pub response: Response,
    /// The individual repeats (degrees, or kPa for a cohesion).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub repeats: Vec<f64>,
    /// The mean, when no repeats are given (e.g. a Mohr–Coulomb intercept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean: Option<f64>,
    /// The standard error of `mean`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standard_error: Option<f64>,
    /// Virtual tests per design point (default 1).
    #[serde(default = "one")]
    pub seeds_per_point: usize,
    /// Where the measurement comes from.
    #[serde(default)]
    pub source: String,
}

fn one() -> usize {
    1
}
fn three() -> usize {
    3
}
fn two() -> usize {
    2
}
fn seed_one() -> u64 {
    1
}

impl Target {
    /// The measured mean and the variance of that mean.
    pub fn mean_and_variance(&self) -> (f64, f64) {
        if let (Some(m), Some(se)) = (self.mean, self.standard_error) {
            return (m, se * se);
        }
        let n = self.repeats.len() as f64;
        let m = crate::stats::mean(&self.repeats);
        (m, crate::stats::sample_variance(&self.repeats, m) / n)
    }
}

/// A factor: a parameter and its range as multiples of each layer's current value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointFactor {
    /// The parameter (any but the particle radius).
    pub name: SoilParameter,
    /// Range as multiples of the layer's value in the starting model.
    pub range_factor: [f64; 2],
}

/// One layer's measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLayer {
    /// The measured responses (at least as many as factors, each response once).
    pub targets: Vec<Target>,
}

/// A joint calibration file (`calibration/table1_quick_calibration.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// What this is.
    #[serde(default)]
    pub description: String,
    /// Free notes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
    /// Soil model the calibration starts from (relative to this file's folder).
    pub soil_model: PathBuf,
    /// Nominal particle radius of every layer in the calibrated model, mm (coarse graining);
    /// absent: each layer's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particle_radius_mm: Option<f64>,
    /// Factors calibrated in every layer.
    pub factors: Vec<JointFactor>,
    /// Levels per factor of the full-factorial design (≥ 3: the surfaces are quadratic).
    #[serde(default = "three")]
    pub levels: usize,
    /// Virtual tests of each response at the solution.
    #[serde(default = "two")]
    pub verification_seeds: usize,
    /// First seed.
    #[serde(default = "seed_one")]
    pub seed: u64,
    /// Measurements by layer name.
    pub layers: BTreeMap<String, JointLayer>,
}

impl JointSpec {
    /// Reads a joint file and its soil model (radius override applied); `None` when the file is
    /// not one (it has no top-level `factors` list beside `layers`).
    pub fn load(path: &Path) -> Result<Option<(Self, SoilModel)>> {
        let value: serde_json::Value = crate::io::json::read_json(path)?;
        if value.get("layers").is_none() || !value.get("factors").is_some_and(|f| f.is_array()) {
            return Ok(None);
        }
        let source = path.display().to_string();
        let spec: JointSpec = crate::io::json::from_value(value, &source)?;
        let mut model = SoilModel::load_named_in(path, &spec.soil_model)?;
        spec.validate(&source, &model)?;
        if let Some(r) = spec.particle_radius_mm {
            for l in &mut model.layers {
                l.particle_radius_mm = r;
            }
        }
        Ok(Some((spec, model)))
    }

    /// Checks names, ranges, measurements and identifiability; errors name the field.
    pub fn validate(&self, source: &str, model: &SoilModel) -> Result<()> {
        let field = |at: String, msg: String| Error::field(source, at, msg);
        if self.factors.is_empty() {
            return Err(field("factors".into(), "lists no factor".into()));
        }
        for (i, f) in self.factors.iter().enumerate() {
            if f.name == SoilParameter::ParticleRadius {
                return Err(field(
                    format!("factors[{i}].name"),
                    format!(
                        "is {}, which a joint calibration cannot vary; known: {}",
                        f.name,
                        SoilParameter::known()
                    ),
                ));
            }
            let [lo, hi] = f.range_factor;
            if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi) {
                return Err(field(
                    format!("factors[{i}].range_factor"),
                    format!("is [{lo}, {hi}]; need 0 < low < high"),
                ));
            }
            if self.factors[..i].iter().any(|o| o.name == f.name) {
                return Err(field(
                    format!("factors[{i}].name"),
                    "repeats a factor".into(),
                ));
            }
        }
        if self.levels < 3 {
            return Err(field(
                "levels".into(),
                format!("is {}; quadratic surfaces need at least 3", self.levels),
            ));
        }
        if self.verification_seeds == 0 {
            return Err(field(
                "verification_seeds".into(),
                "must be at least 1".into(),
            ));
        }
        if let Some(r) = self.particle_radius_mm
            && !(r.is_finite() && r > 0.0)
        {
            return Err(field(
                "particle_radius_mm".into(),
                format!("is {r}; must be > 0"),
            ));
        }
        if self.layers.is_empty() {
            return Err(field("layers".into(), "lists no layer".into()));
        }
        for (name, layer) in &self.layers {
            model.layer_index(name).map_err(|_| {
                field(
                    format!("layers.{name}"),
                    format!(
                        "is not a layer of the soil model (layers: {})",
                        model
                            .layers
                            .iter()
                            .map(|l| l.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
            if layer.targets.len() < self.factors.len() {
                return Err(field(
                    format!("layers.{name}.targets"),
                    format!(
                        "has {} response(s) for {} factors ({}): one response fixes one factor; \
                         measure another response or calibrate fewer factors",
                        layer.targets.len(),
                        self.factors.len(),
                        self.factors
                            .iter()
                            .map(|f| f.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
            for (i, t) in layer.targets.iter().enumerate() {
                let at = format!("layers.{name}.targets[{i}]");
                if layer.targets[..i].iter().any(|o| o.response == t.response) {
                    return Err(field(at, "repeats a response".into()));
                }
                let values: Vec<f64> = t.repeats.iter().copied().chain(t.mean).collect();
                let ok = |v: f64| {
                    v.is_finite()
                        && if t.response.is_angle() {
                            v > 0.0 && v < 90.0
                        } else {
                            v >= 0.0
                        }
                };
                if let Some(v) = values.iter().find(|v| !ok(**v)) {
                    return Err(field(
                        at,
                        format!(
                            "holds {v}: {} must lie in {}",
                            t.response.as_str(),
                            if t.response.is_angle() {
                                "(0°, 90°)"
                            } else {
                                "[0, ∞) kPa"
                            }
                        ),
                    ));
                }
                let has_se = t.mean.is_some() && t.standard_error.is_some_and(|s| s > 0.0);
                if !has_se && t.repeats.len() < 2 {
                    return Err(field(
                        at,
                        "needs at least 2 `repeats`, or `mean` with a positive `standard_error`, \
                         so the measurement's noise enters the interval"
                            .into(),
                    ));
                }
                if t.seeds_per_point == 0 {
                    return Err(field(
                        format!("{at}.seeds_per_point"),
                        "must be at least 1".into(),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// One virtual test of the design.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointRun {
    /// Response.
    pub response: Response,
    /// Design point, from 0.
    pub point: usize,
    /// Factor settings, coded units.
    pub coded: Vec<f64>,
    /// Factor settings, file units.
    pub real: Vec<f64>,
    /// Seed.
    pub seed: u64,
    /// The response; `None` when the run failed.
    pub value: Option<f64>,
    /// Why it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// One response's surface and target.
#[derive(Debug, Clone, Serialize)]
pub struct ResponseFit {
    /// Response.
    pub response: Response,
    /// Measured mean.
    pub measured: f64,
    /// Standard error of the measured mean.
    pub measured_se: f64,
    /// Quadratic surface in coded units.
    #[serde(skip)]
    pub fit: Fit,
    /// R² of the surface.
    pub r_squared: f64,
    /// Residual standard deviation.
    pub residual_sd: f64,
    /// Residual degrees of freedom.
    pub dof: usize,
    /// Range of the surface over the design's points (min, max of the fitted values).
    pub fitted_range: [f64; 2],
    /// The surface at the solution.
    pub predicted: f64,
}

/// A layer's result.
#[derive(Debug, Clone, Serialize)]
pub struct JointLayerResult {
    /// Layer name.
    pub layer: String,
    /// The factors.
    pub factors: Vec<SoilParameter>,
    /// Factor ranges, file units.
    pub ranges: Vec<[f64; 2]>,
    /// Every run.
    pub runs: Vec<JointRun>,
    /// One surface per response.
    pub fits: Vec<ResponseFit>,
    /// The calibrated values, file units.
    pub values: Vec<f64>,
    /// 95 % intervals, file units (`None` when J is singular).
    pub intervals_95: Vec<Option<[f64; 2]>>,
    /// Correlation of the first two factors' estimates (`None` for one factor).
    pub correlation: Option<f64>,
    /// Σ ((ŷ − measured)/se)² at the solution: near 0 when every target is met.
    pub misfit: f64,
    /// Whether every target is met inside the box (misfit below 1).
    pub in_range: bool,
    /// Virtual tests at the solution, per response: values.
    pub verification: Vec<(Response, Vec<f64>)>,
    /// Runs taken from the cache / evaluated.
    pub runs_cached: usize,
    /// Runs evaluated.
    pub runs_evaluated: usize,
    /// Non-fatal problems.
    pub warnings: Vec<String>,
}

/// Progress of a layer's batch of runs: the joint calibration's event, to an [`Observer`].
#[derive(Debug, Clone, Copy)]
pub struct JointProgress {
    /// Runs finished (cached included).
    pub done: usize,
    /// Runs in the batch.
    pub total: usize,
}

/// The full-factorial design in coded units: `levels`^k points, the first factor slowest.
pub fn full_factorial(k: usize, levels: usize) -> Vec<Vec<f64>> {
    let n = levels.pow(k as u32);
    (0..n)
        .map(|mut i| {
            let mut x = vec![0.0; k];
            for j in (0..k).rev() {
                x[j] = -1.0 + 2.0 * (i % levels) as f64 / (levels - 1) as f64;
                i /= levels;
            }
            x
        })
        .collect()
}

/// Calibrates `layer` of `model`: `scenario(response)` gives the virtual test of each response.
/// `observer` receives a [`JointProgress`] as each run finishes (one at a time, though the runs
/// go in parallel).
pub fn calibrate_layer(
    spec: &JointSpec,
    model: &SoilModel,
    layer_name: &str,
    scenario: &(dyn Fn(Response) -> Result<Box<dyn AngleOfRepose + Sync>> + Sync),
    cache: &RunCache,
    observer: impl Observer<JointProgress> + Send,
) -> Result<JointLayerResult> {
    let source = "joint calibration";
    let layer = model.layer_index(layer_name)?;
    let targets = &spec.layers[layer_name].targets;
    let k = spec.factors.len();
    let params: Vec<SoilParameter> = spec.factors.iter().map(|f| f.name).collect();
    let names: Vec<String> = params.iter().map(|p| p.to_string()).collect();
    let mut ranges = Vec::new();
    for f in &spec.factors {
        let v = model.parameter(layer, f.name);
        ranges.push([v * f.range_factor[0], v * f.range_factor[1]]);
    }
    let bounds = Bounds::new(
        &ranges.iter().map(|r| r[0]).collect::<Vec<_>>(),
        &ranges.iter().map(|r| r[1]).collect::<Vec<_>>(),
    )?;
    let scenarios: Vec<Box<dyn AngleOfRepose + Sync>> = targets
        .iter()
        .map(|t| scenario(t.response))
        .collect::<Result<_>>()?;
    let model_at = |real: &[f64]| -> Result<SoilModel> {
        let mut m = model.clone();
        for (p, v) in params.iter().zip(real) {
            m.set_parameter(layer, *p, *v);
        }
        m.validate(source)?;
        Ok(m)
    };
    let warnings = Mutex::new(Vec::new());
    let (cached, evaluated) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let run_one = |t: usize, real: &[f64], seed: u64| -> Result<f64> {
        let m = model_at(real)?;
        let key = RunKey::new(&m, layer, scenarios[t].key(), seed)?;
        let at = super::pipeline::point_label(names.iter().map(String::as_str), real);
        let warn = |w: String| {
            warnings
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .push(format!("seed {seed} at {at}: {w}"))
        };
        let (v, hit) = cache.get_or_run(
            &key,
            || {
                evaluated.fetch_add(1, Ordering::Relaxed);
                scenarios[t].angle_deg(&m, layer, seed, &warn)
            },
            warn,
        )?;
        if hit {
            cached.fetch_add(1, Ordering::Relaxed);
        }
        Ok(v)
    };

    // The design: every response at every point, each repeat its own seed.
    let points = full_factorial(k, spec.levels);
    let mut jobs = Vec::new();
    for (t, target) in targets.iter().enumerate() {
        for (p, coded) in points.iter().enumerate() {
            for s in 0..target.seeds_per_point {
                let seed = spec.seed + (p * target.seeds_per_point + s) as u64;
                jobs.push((t, p, coded.clone(), bounds.to_real_clamped(coded), seed));
            }
        }
    }
    if !cache.executor().is_local() {
        // Each response's missing runs to the cluster; a point whose model is invalid fails
        // below, as it does locally.
        for (t, s) in scenarios.iter().enumerate() {
            let runs: Vec<_> = jobs
                .iter()
                .filter(|j| j.0 == t)
                .filter_map(|(_, _, _, real, seed)| Some((model_at(real).ok()?, layer, *seed)))
                .collect();
            crate::calibration::case::fill(cache, s.as_ref(), &runs, &|_| {})?;
        }
    }
    let done = AtomicUsize::new(0);
    let total = jobs.len();
    let observer = Mutex::new(observer);
    let lock = || observer.lock().unwrap_or_else(PoisonError::into_inner);
    lock().observe(JointProgress { done: 0, total });
    let runs: Vec<JointRun> = jobs
        .par_iter()
        .map(|(t, p, coded, real, seed)| {
            let r = run_one(*t, real, *seed);
            // Counted under the lock, so the reports come in order.
            let mut observer = lock();
            observer.observe(JointProgress {
                done: done.fetch_add(1, Ordering::Relaxed) + 1,
                total,
            });
            drop(observer);
            JointRun {
                response: targets[*t].response,
                point: *p,
                coded: coded.clone(),
                real: real.clone(),
                seed: *seed,
                value: r.as_ref().ok().copied(),
                error: r.err().map(|e| e.to_string()),
            }
        })
        .collect();

    // One quadratic surface per response.
    let terms = quadratic_terms(k);
    let mut fits = Vec::new();
    for target in targets {
        let ok: Vec<&JointRun> = runs
            .iter()
            .filter(|r| r.response == target.response && r.value.is_some())
            .collect();
        let x: Vec<Vec<f64>> = ok.iter().map(|r| r.coded.clone()).collect();
        let y: Vec<f64> = ok.iter().filter_map(|r| r.value).collect();
        let f = fit(&terms, &x, &y).map_err(|e| Error::Input {
            file: source.into(),
            message: format!(
                "layer {layer_name}, {}: {} of its runs succeeded, too few for a quadratic \
                 surface ({e}); see the runs' errors",
                target.response.as_str(),
                y.len()
            ),
        })?;
        let dof = y.len().saturating_sub(terms.len());
        let sse: f64 = f.residuals.iter().map(|r| r * r).sum();
        let my = y.iter().sum::<f64>() / y.len() as f64;
        let sst: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
        let lo = f.fitted.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = f.fitted.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (m, var) = target.mean_and_variance();
        fits.push(ResponseFit {
            response: target.response,
            measured: m,
            measured_se: var.sqrt(),
            r_squared: if sst > 0.0 { 1.0 - sse / sst } else { f64::NAN },
            residual_sd: if dof > 0 {
                (sse / dof as f64).sqrt()
            } else {
                f64::NAN
            },
            dof,
            fitted_range: [lo, hi],
            predicted: f64::NAN,
            fit: f,
        });
    }

    // Where the surfaces meet the targets: weighted least squares over the coded box.
    let var_at = |rf: &ResponseFit, u: &[f64]| -> f64 {
        let f: Vec<f64> = rf.fit.terms.iter().map(|t| t.value(u)).collect();
        let mut q = 0.0;
        for (i, fi) in f.iter().enumerate() {
            for (j, fj) in f.iter().enumerate() {
                q += fi * rf.fit.unscaled_covariance[i][j] * fj;
            }
        }
        let s2 = if rf.dof > 0 {
            rf.residual_sd.powi(2)
        } else {
            0.0
        };
        s2 * q + rf.measured_se.powi(2)
    };
    let centre = vec![0.0; k];
    let scale: Vec<f64> = fits.iter().map(|rf| var_at(rf, &centre).sqrt()).collect();
    let misfit_at = |u: &[f64]| -> f64 {
        fits.iter()
            .zip(&scale)
            .map(|(rf, s)| ((rf.fit.eval(u) - rf.measured) / s).powi(2))
            .sum()
    };
    let coded_bounds = Bounds::coded(k)?;
    let starts = coded_bounds.start_grid(5, 50);
    let best = minimise_in_box(misfit_at, &coded_bounds, &starts)?;
    let u = best.x.clone();
    for rf in &mut fits {
        rf.predicted = rf.fit.eval(&u);
    }
    let misfit = best.value;
    let on_edge = u.iter().any(|c| c.abs() > 1.0 - 1e-6);
    let in_range = misfit < 1.0;

    // Delta method: Cov(u) = (Jᵀ V⁻¹ J)⁻¹.
    let mut info = vec![vec![0.0; k]; k];
    for rf in &fits {
        let g = rf.fit.gradient(&u)?;
        let v = var_at(rf, &u);
        for a in 0..k {
            for b in 0..k {
                info[a][b] += g[a] * g[b] / v;
            }
        }
    }
    let cov = invert(&info);
    let dof = fits.iter().map(|f| f.dof).min().unwrap_or(0).max(1) as f64;
    let t = {
        use statrs::distribution::{ContinuousCDF, StudentsT};
        StudentsT::new(0.0, 1.0, dof)
            .map(|d| d.inverse_cdf(0.975))
            .unwrap_or(f64::NAN)
    };
    let values = bounds.to_real_clamped(&u);
    let half: Vec<f64> = (0..k)
        .map(|j| (ranges[j][1] - ranges[j][0]) / 2.0)
        .collect();
    let intervals_95: Vec<Option<[f64; 2]>> = (0..k)
        .map(|j| {
            cov.as_ref().and_then(|c| {
                let se = c[j][j].sqrt();
                se.is_finite()
                    .then(|| [values[j] - t * se * half[j], values[j] + t * se * half[j]])
            })
        })
        .collect();
    let correlation = match (&cov, k >= 2) {
        (Some(c), true) => Some(c[0][1] / (c[0][0] * c[1][1]).sqrt()),
        _ => None,
    };

    // Verification at the solution: fresh seeds.
    let verification: Vec<(Response, Vec<f64>)> = targets
        .iter()
        .enumerate()
        .map(|(ti, target)| {
            let vals: Vec<f64> = (0..spec.verification_seeds)
                .into_par_iter()
                .filter_map(|s| run_one(ti, &values, spec.seed + 1_000_000 + s as u64).ok())
                .collect();
            (target.response, vals)
        })
        .collect();
    let mut warnings = warnings.into_inner().unwrap_or_else(|p| p.into_inner());
    for r in runs.iter().filter(|r| r.error.is_some()) {
        warnings.push(format!(
            "{} at point {} seed {} failed: {}",
            r.response.as_str(),
            r.point,
            r.seed,
            r.error.as_deref().unwrap_or("")
        ));
    }
    if let Some(c) = correlation
        && c.abs() > 0.95
    {
        warnings.push(format!(
            "the factors' estimates correlate at {c:+.3}: the responses barely tell them apart \
             (not identified); the intervals show how far each may move"
        ));
    }
    if cov.is_none() {
        warnings.push(
            "the responses' gradients at the solution are parallel (Jᵀ V⁻¹ J is singular): the \
             factors are not identified, and no interval can be given"
                .into(),
        );
    }
    if on_edge {
        warnings.push(format!(
            "the solution lies on the edge of the ranges (coded {u:?}): the targets may be met \
             better outside them; widen the ranges to see"
        ));
    }
    if !in_range {
        warnings.push(format!(
            "the targets are not all met inside the ranges (misfit {misfit:.2} in units of the \
             standard errors; point {:?} coded): widen the ranges",
            u
        ));
    }
    Ok(JointLayerResult {
        layer: layer_name.to_string(),
        factors: params,
        ranges,
        runs,
        fits,
        values,
        intervals_95,
        correlation,
        misfit,
        in_range,
        verification,
        runs_cached: cached.into_inner(),
        runs_evaluated: evaluated.into_inner(),
        warnings,
    })
}

/// Writes `report.md`, `runs.csv` and `result.json` of one layer into `dir` (each atomically).
pub fn write_layer_report(r: &JointLayerResult, dir: &Path) -> Result<()> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut csv = String::from("response,point,seed");
    for f in &r.factors {
        let _ = write!(csv, ",{f}_coded,{f}");
    }
    csv.push_str(",value,error\n");
    for run in &r.runs {
        let _ = write!(csv, "{},{},{}", run.response.as_str(), run.point, run.seed);
        for (c, v) in run.coded.iter().zip(&run.real) {
            let _ = write!(csv, ",{c},{v}");
        }
        let _ = writeln!(
            csv,
            ",{},{}",
            run.value.map_or(String::new(), |v| format!("{v:.4}")),
            run.error.as_deref().unwrap_or("").replace([',', '\n'], ";")
        );
    }
    crate::io::write_atomic(&dir.join("runs.csv"), csv.as_bytes())?;

    let mut md = format!("# Joint calibration of {}\n\n", r.layer);
    let _ = writeln!(
        md,
        "Full-factorial design, {} points; {} runs ({} evaluated, {} from the cache). Quadratic \
         surface per response in coded units; solution where every surface meets its measured \
         mean; 95 % intervals by the delta method, Cov = (Jᵀ V⁻¹ J)⁻¹ (`docs/calibration.md`).\n",
        r.runs.iter().map(|x| x.point).max().map_or(0, |p| p + 1),
        r.runs.len(),
        r.runs_evaluated,
        r.runs_cached
    );
    md.push_str("| factor | range | calibrated | 95 % interval |\n|---|---|---|---|\n");
    for (j, f) in r.factors.iter().enumerate() {
        let _ = writeln!(
            md,
            "| {f} | {:.4} – {:.4} | **{:.4}** | {} |",
            r.ranges[j][0],
            r.ranges[j][1],
            r.values[j],
            r.intervals_95[j].map_or("–".into(), |[lo, hi]| format!("[{lo:.4}, {hi:.4}]"))
        );
    }
    if let Some(c) = r.correlation {
        let _ = writeln!(md, "\nCorrelation of the two estimates: {c:+.3}.");
    }
    md.push_str(
        "\n| response | measured (mean ± se) | surface range over the design | R² | residual sd | \
         surface at the solution | verification runs | verification mean |\n|---|---|---|---|---|---|---|---|\n",
    );
    for (rf, (_, ver)) in r.fits.iter().zip(&r.verification) {
        let vm = ver.iter().sum::<f64>() / ver.len().max(1) as f64;
        let _ = writeln!(
            md,
            "| {} | {:.3} ± {:.3} | {:.3} – {:.3} | {:.3} | {:.3} | {:.3} | {} | {} |",
            rf.response.as_str(),
            rf.measured,
            rf.measured_se,
            rf.fitted_range[0],
            rf.fitted_range[1],
            rf.r_squared,
            rf.residual_sd,
            rf.predicted,
            ver.iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>()
                .join(", "),
            if ver.is_empty() {
                "–".into()
            } else {
                format!("{vm:.3}")
            }
        );
    }
    let _ = writeln!(
        md,
        "\nMisfit at the solution Σ((ŷ − measured)/se)² = {:.3}; all targets met inside the ranges: {}.",
        r.misfit,
        if r.in_range { "yes" } else { "**no**" }
    );
    if !r.warnings.is_empty() {
        md.push_str("\nWarnings:\n\n");
        for w in &r.warnings {
            let _ = writeln!(md, "- {w}");
        }
    }
    md.push_str("\nEvery run: `runs.csv`.\n");
    crate::io::write_atomic(&dir.join("report.md"), md.as_bytes())?;
    let json = serde_json::to_string_pretty(r).map_err(|e| Error::Parse {
        file: dir.join("result.json").display().to_string(),
        message: e.to_string(),
    })?;
    crate::io::write_atomic(&dir.join("result.json"), json.as_bytes())
}

/// Inverse of a small symmetric positive-definite matrix (Gauss–Jordan); `None` if singular.
fn invert(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut m: Vec<Vec<f64>> = a
        .iter()
        .enumerate()
        .map(|(i, row)| {
            let mut r = row.clone();
            r.extend((0..n).map(|j| if i == j { 1.0 } else { 0.0 }));
            r
        })
        .collect();
    let scale = a
        .iter()
        .flatten()
        .fold(0.0f64, |s, v| s.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[p][c].abs() <= 1e-12 * scale {
            return None;
        }
        m.swap(c, p);
        let d = m[c][c];
        for v in &mut m[c] {
            *v /= d;
        }
        let pivot = m[c].clone();
        for (r, row) in m.iter_mut().enumerate() {
            let f = row[c];
            if r != c && f != 0.0 {
                for (x, p) in row.iter_mut().zip(&pivot) {
                    *x -= f * p;
                }
            }
        }
    }
    Some(m.into_iter().map(|r| r[n..].to_vec()).collect())
}

#[cfg(test)]
mod tests;
