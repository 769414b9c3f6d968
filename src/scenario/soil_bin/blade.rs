//! The 2-D blade check (`docs/validation.md#2-d-blade`): a flat blade spanning a slab of soil
//! between two walls that carry no shear fails the soil in plane strain; its DEM force per
//! metre of width is set against McKyes' two-dimensional wedge with the soil's own shear-box
//! strength. It separates "the DEM soil is weaker than its measured strength" from "a narrow
//! tine makes the soil flow otherwise than the model assumes".

use super::tool_pass::TillResult;
use crate::error::Result;
use crate::soil::strength::{SoilStrength, Spread};
use crate::soil::tool_force::{Element, ElementForce, Failure, LayeredSoil, element_force};
use serde::Serialize;

/// Widest band of the DEM-to-model draft ratio the check accepts (±25 %).
pub const DRAFT_TOLERANCE: f64 = 0.25;
/// Largest factor between the DEM's and the model's vertical force the check accepts.
pub const VERTICAL_FACTOR: f64 = 2.0;

/// One blade: its rake (face against the horizontal, measured in the soil ahead), the depth of
/// its tip and how far its top stands above the soil surface.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Blade {
    /// Rake angle, degrees.
    pub rake_deg: f64,
    /// Depth of the tip below the surface, mm.
    pub depth_mm: f64,
    /// Height of the blade's top above the surface, mm: the soil it lifts heaps ahead of it
    /// at most this high before it spills over.
    pub top_above_mm: f64,
}

impl Blade {
    /// The blade as the analytic model's element: one metre wide, its steel face from the
    /// surface to the tip, no lateral failure.
    pub fn element(&self) -> Element {
        let depth = self.depth_mm * 1e-3;
        Element {
            width_m: 1.0,
            rake_rad: self.rake_deg.to_radians(),
            depth_m: depth,
            face_m: [0.0, depth],
            critical_depth_m: f64::MAX,
        }
    }

    /// The case folder's name under the check's result folder: `<rake>-<depth>`.
    pub fn case_name(&self) -> String {
        format!("{}-{}", self.rake_deg, self.depth_mm)
    }
}

/// The plane-strain wedge of one blade, per metre of width, with the c, φ errors propagated.
#[derive(Debug, Clone, Serialize)]
pub struct BladePrediction {
    /// The blade.
    pub blade: Blade,
    /// Travel speed, km/h.
    pub speed_kmh: f64,
    /// The wedge at the nominal strength (per metre: the element is 1 m wide), no surcharge.
    pub nominal: ElementForce,
    /// The same wedge under a heap as high as the blade's top: a surcharge ρ g h of the top
    /// layer's soil on the failed surface, the most the spilling soil can add.
    pub heaped: ElementForce,
    /// Draft per metre over the Monte Carlo draws, N/m.
    pub draft_n_per_m: Spread,
    /// Vertical force per metre (positive up), N/m.
    pub vertical_n_per_m: Spread,
}

/// The wedge of `blade` at `speed_kmh` in the soil of `strength`, with `samples` Monte Carlo
/// draws of c and φ (seed `seed`).
pub fn predict(
    strength: &SoilStrength,
    blade: Blade,
    speed_kmh: f64,
    samples: usize,
    seed: u64,
) -> Result<BladePrediction> {
    let e = blade.element();
    let speed = speed_kmh / 3.6;
    let force = |s: &LayeredSoil| element_force(s, &e, speed, Failure::TwoD);
    let nominal = force(&strength.nominal())?;
    let mut heap = strength.nominal();
    let rho = heap.layers.first().map_or(0.0, |l| l.bulk_density_kg_m3);
    heap.surcharge_pa += rho * crate::soil::tool_force::G * blade.top_above_mm * 1e-3;
    let heaped = force(&heap)?;
    let mc = strength.monte_carlo(samples, seed, |s| {
        force(s).map(|f| vec![f.draft_n(), f.vertical_n()])
    })?;
    Ok(BladePrediction {
        blade,
        speed_kmh,
        nominal,
        heaped,
        draft_n_per_m: mc[0],
        vertical_n_per_m: mc[1],
    })
}

/// A DEM pass of a blade, per metre of its width.
#[derive(Debug, Clone, Serialize)]
pub struct DemBlade {
    /// Width of the blade the forces are for, m (the slab mirrored on the symmetry plane).
    pub width_m: f64,
    /// Draft per metre, N/m.
    pub draft_n_per_m: f64,
    /// Its standard error (batch means), N/m.
    pub draft_se_n_per_m: f64,
    /// Vertical force per metre (positive up), N/m.
    pub vertical_n_per_m: f64,
    /// Its standard error, N/m (0 where the summary has none).
    pub vertical_se_n_per_m: f64,
    /// Whether the pass was steady by the rule of `docs/convergence.md`.
    pub steady: bool,
}

impl DemBlade {
    /// A finished pass's forces per metre of a blade `width_m` wide.
    pub fn of(result: &TillResult, width_m: f64) -> Self {
        Self {
            width_m,
            draft_n_per_m: result.draft_n / width_m,
            draft_se_n_per_m: result.draft_se_n.unwrap_or(result.draft_sd_n) / width_m,
            vertical_n_per_m: result.vertical_n / width_m,
            vertical_se_n_per_m: result.vertical_se_n.unwrap_or(0.0) / width_m,
            steady: result.steadiness.as_ref().is_some_and(|s| s.steady),
        }
    }
}

/// The model's vertical force is judged only where it is at least this fraction of its draft:
/// near α + δ = 90° it passes through zero and neither its sign nor a factor means anything.
pub const VERTICAL_JUDGED_FRACTION: f64 = 0.1;

/// What the check says of one blade.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BladeVerdict {
    /// The DEM pass is not steady: its ratio is reported, not judged.
    NotSteady,
    /// Draft within ±25 % of the model, and the vertical force of its sign within a factor 2
    /// (or the model's vertical force too small to judge).
    Agrees,
    /// Draft within ±25 %, the vertical force not.
    DraftOnly,
    /// The draft outside ±25 %.
    Disagrees,
}

/// One blade's DEM force against the model.
#[derive(Debug, Clone, Serialize)]
pub struct BladeCheck {
    /// The model.
    pub prediction: BladePrediction,
    /// The DEM pass.
    pub dem: DemBlade,
    /// DEM draft over the model's nominal draft.
    pub draft_ratio: f64,
    /// Its standard error from the DEM's SE and the model's Monte Carlo spread.
    pub draft_ratio_se: f64,
    /// DEM vertical force over the model's nominal one.
    pub vertical_ratio: f64,
    /// Whether the model's vertical force is large enough to judge
    /// ([`VERTICAL_JUDGED_FRACTION`] of its draft).
    pub vertical_judged: bool,
    /// The verdict on the goals (draft ±25 %, vertical of the same sign within a factor 2).
    pub verdict: BladeVerdict,
}

/// Sets a DEM pass against the model.
pub fn check(prediction: BladePrediction, dem: DemBlade) -> BladeCheck {
    let model = prediction.nominal.draft_n();
    let r = dem.draft_n_per_m / model;
    let rel = |se: f64, v: f64| if v != 0.0 { se / v } else { 0.0 };
    let r_se = r.abs()
        * (rel(dem.draft_se_n_per_m, dem.draft_n_per_m).powi(2)
            + rel(prediction.draft_n_per_m.sd, model).powi(2))
        .sqrt();
    let model_v = prediction.nominal.vertical_n();
    let v = dem.vertical_n_per_m / model_v;
    let vertical_judged = model_v.abs() >= VERTICAL_JUDGED_FRACTION * model.abs();
    let draft_ok = (r - 1.0).abs() <= DRAFT_TOLERANCE;
    let vertical_ok =
        !vertical_judged || (v > 0.0 && (1.0 / VERTICAL_FACTOR..=VERTICAL_FACTOR).contains(&v));
    let verdict = match (dem.steady, draft_ok, vertical_ok) {
        (false, ..) => BladeVerdict::NotSteady,
        (true, true, true) => BladeVerdict::Agrees,
        (true, true, false) => BladeVerdict::DraftOnly,
        (true, false, _) => BladeVerdict::Disagrees,
    };
    BladeCheck {
        prediction,
        dem,
        draft_ratio: r,
        draft_ratio_se: r_se,
        vertical_ratio: v,
        vertical_judged,
        verdict,
    }
}

/// One blade of the check: the model, and the DEM pass where its case folder holds one.
#[derive(Debug, Clone, Serialize)]
pub struct BladeRow {
    /// The model.
    pub prediction: BladePrediction,
    /// The DEM against it; absent: no finished pass in the case folder.
    pub check: Option<BladeCheck>,
}

/// The 2-D blade check over a set of blades.
#[derive(Debug, Clone, Serialize)]
pub struct BladeReport {
    /// The soil-strength file the model read.
    pub strength_file: String,
    /// Width of the blade the DEM forces are for, m.
    pub dem_width_m: f64,
    /// One row per blade.
    pub rows: Vec<BladeRow>,
}

/// The check for `blades` at `speed_kmh`: each blade's model, and its DEM pass where
/// `results/<rake>-<depth>/` holds a finished one (forces for a blade `width_m` wide).
#[allow(clippy::too_many_arguments)]
pub fn assess(
    strength: &SoilStrength,
    strength_file: &str,
    blades: &[Blade],
    speed_kmh: f64,
    results: &std::path::Path,
    width_m: f64,
    samples: usize,
    seed: u64,
) -> Result<BladeReport> {
    let mut rows = Vec::new();
    for &b in blades {
        let prediction = predict(strength, b, speed_kmh, samples, seed)?;
        let dir = results.join(b.case_name());
        let check = if dir.join("summary.json").exists() {
            let (result, _) = super::outputs::read_case(&dir)?;
            Some(check(prediction.clone(), DemBlade::of(&result, width_m)))
        } else {
            None
        };
        rows.push(BladeRow { prediction, check });
    }
    Ok(BladeReport {
        strength_file: strength_file.into(),
        dem_width_m: width_m,
        rows,
    })
}

/// The report as a Markdown table.
pub fn markdown(r: &BladeReport) -> String {
    let mut s = String::from(
        "| rake | depth | model draft (N/m) [95 %] | under the heap | model vertical (N/m) | β | DEM draft (N/m) | DEM vertical (N/m) | steady? | draft ratio DEM / model | vertical ratio | verdict |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for row in &r.rows {
        let p = &row.prediction;
        let model = format!(
            "{:.0} [{:.0}, {:.0}]",
            p.nominal.draft_n(),
            p.draft_n_per_m.lo95,
            p.draft_n_per_m.hi95
        );
        let head = format!(
            "| {}° | {} mm | {model} | {:.0} | {:+.0} | {:.1}° |",
            p.blade.rake_deg,
            p.blade.depth_mm,
            p.heaped.draft_n(),
            p.nominal.vertical_n(),
            p.nominal.failure_angle_deg
        );
        match &row.check {
            Some(c) => s.push_str(&format!(
                "{head} {:.0} ± {:.0} | {:+.0} ± {:.0} | {} | {:.2} ± {:.2} | {} | {} |\n",
                c.dem.draft_n_per_m,
                c.dem.draft_se_n_per_m,
                c.dem.vertical_n_per_m,
                c.dem.vertical_se_n_per_m,
                if c.dem.steady { "yes" } else { "**no**" },
                c.draft_ratio,
                c.draft_ratio_se,
                if c.vertical_judged {
                    format!("{:.2}", c.vertical_ratio)
                } else {
                    "model ≈ 0".into()
                },
                match c.verdict {
                    BladeVerdict::NotSteady => "not steady: no verdict",
                    BladeVerdict::Agrees => "agrees",
                    BladeVerdict::DraftOnly => "draft agrees, vertical not",
                    BladeVerdict::Disagrees => "**draft outside ±25 %**",
                }
            )),
            None => s.push_str(&format!("{head} not run | | | | | |\n")),
        }
    }
    s.push_str(&format!(
        "\nModel: McKyes' two-dimensional wedge per metre of width with the soil of `{}` \
         (the 95 % interval from its c, φ errors by Monte Carlo), no surcharge; under the heap: \
         with the surcharge of soil heaped to the blade's top, the most the soil it lifts can add \
         before it spills over. Ratios are against the wedge without surcharge. DEM: forces for a \
         blade {:.0} mm wide divided by its width. Goals: draft within ±{:.0} %, vertical force of \
         the model's sign within a factor {}.\n",
        r.strength_file,
        r.dem_width_m * 1e3,
        DRAFT_TOLERANCE * 100.0,
        VERTICAL_FACTOR
    ));
    s
}

/// Writes `blade.md` and `blade.json` into `dir`, each through a temporary file.
pub fn write_report(dir: &std::path::Path, r: &BladeReport) -> Result<()> {
    use crate::error::Error;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let json = serde_json::to_string_pretty(r).map_err(|e| Error::Parse {
        file: "blade.json".into(),
        message: e.to_string(),
    })?;
    for (name, text) in [("blade.md", markdown(r)), ("blade.json", json)] {
        let path = dir.join(name);
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, text).map_err(|e| Error::io(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::soil::tool_force::{G, Layer};

    fn homogeneous(c: f64, phi_deg: f64, rho: f64, mu: f64) -> LayeredSoil {
        LayeredSoil {
            layers: vec![Layer {
                bottom_m: 1.0,
                cohesion_pa: c,
                friction_angle_rad: phi_deg.to_radians(),
                bulk_density_kg_m3: rho,
                steel_friction: mu,
            }],
            adhesion_pa: 0.0,
            surcharge_pa: 0.0,
        }
    }

    #[test]
    fn smooth_vertical_blade_is_rankine_passive_per_metre() {
        // A smooth vertical wall at rest speed: ½ γ d² Kp + 2 c d √Kp per metre, no vertical force.
        let (c, phi, rho, d) = (960.0, 33.6_f64, 1290.0, 0.2);
        let blade = Blade {
            rake_deg: 90.0,
            depth_mm: d * 1e3,
            top_above_mm: 50.0,
        };
        let f = element_force(
            &homogeneous(c, phi, rho, 0.0),
            &blade.element(),
            0.0,
            Failure::TwoD,
        )
        .unwrap();
        let kp = (45.0 + 0.5 * phi).to_radians().tan().powi(2);
        let rankine = 0.5 * rho * G * d * d * kp + 2.0 * c * d * kp.sqrt();
        assert!(
            (f.draft_n() - rankine).abs() < 1e-6 * rankine,
            "{} vs {rankine}",
            f.draft_n()
        );
        assert!(f.vertical_n().abs() < 1e-6 * rankine);
    }

    #[test]
    fn rough_vertical_blade_is_pushed_up() {
        // With soil–steel friction the wedge rides up the face: the soil pushes the blade up
        // by P sin δ, and the draft exceeds the smooth wall's.
        let blade = Blade {
            rake_deg: 90.0,
            depth_mm: 200.0,
            top_above_mm: 50.0,
        };
        let smooth = element_force(
            &homogeneous(960.0, 33.6, 1290.0, 0.0),
            &blade.element(),
            0.0,
            Failure::TwoD,
        )
        .unwrap();
        let rough = element_force(
            &homogeneous(960.0, 33.6, 1290.0, 0.57),
            &blade.element(),
            0.0,
            Failure::TwoD,
        )
        .unwrap();
        assert!(rough.draft_n() > 1.2 * smooth.draft_n());
        let delta = 0.57_f64.atan();
        let p = rough.draft_n() / delta.cos();
        assert!((rough.vertical_n() - p * delta.sin()).abs() < 1e-6 * p);
    }

    fn prediction(draft: f64, vertical: f64, sd: f64) -> BladePrediction {
        let strength = SoilStrength::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("calibration/soil_strength_table1_4mm.json"),
        )
        .unwrap();
        let mut p = predict(
            &strength,
            Blade {
                rake_deg: 90.0,
                depth_mm: 200.0,
                top_above_mm: 50.0,
            },
            5.0,
            50,
            1,
        )
        .unwrap();
        // Scale the nominal wedge to the wanted forces (the verdict reads only these).
        let k = draft / p.nominal.draft_n();
        p.nominal.crescent_draft_n *= k;
        p.nominal.inertia_draft_n *= k;
        p.nominal.lateral_draft_n *= k;
        let kv = vertical / p.nominal.vertical_n();
        p.nominal.crescent_vertical_n *= kv;
        p.nominal.inertia_vertical_n *= kv;
        p.draft_n_per_m.sd = sd;
        p
    }

    fn dem(draft: f64, se: f64, vertical: f64) -> DemBlade {
        DemBlade {
            width_m: 0.2,
            draft_n_per_m: draft,
            draft_se_n_per_m: se,
            vertical_n_per_m: vertical,
            vertical_se_n_per_m: 0.0,
            steady: true,
        }
    }

    #[test]
    fn verdicts_follow_the_goals() {
        let c = check(prediction(1000.0, 300.0, 50.0), dem(1200.0, 60.0, 400.0));
        assert_eq!(c.verdict, BladeVerdict::Agrees);
        assert!((c.draft_ratio - 1.2).abs() < 1e-12);
        // SE of the ratio: 1.2 · √(0.05² + 0.05²).
        assert!((c.draft_ratio_se - 1.2 * (2.0_f64 * 0.05 * 0.05).sqrt()).abs() < 1e-12);
        let c = check(prediction(1000.0, 300.0, 50.0), dem(1300.0, 60.0, 400.0));
        assert_eq!(c.verdict, BladeVerdict::Disagrees);
        // The vertical force of the wrong sign, or beyond a factor 2.
        let c = check(prediction(1000.0, 300.0, 50.0), dem(900.0, 60.0, -100.0));
        assert_eq!(c.verdict, BladeVerdict::DraftOnly);
        let c = check(prediction(1000.0, 300.0, 50.0), dem(900.0, 60.0, 700.0));
        assert_eq!(c.verdict, BladeVerdict::DraftOnly);
        // A model vertical force near zero is not judged; a pass not steady gets no verdict.
        let c = check(prediction(1000.0, -20.0, 50.0), dem(900.0, 60.0, 400.0));
        assert!(!c.vertical_judged);
        assert_eq!(c.verdict, BladeVerdict::Agrees);
        let mut unsteady = dem(1000.0, 60.0, 300.0);
        unsteady.steady = false;
        let c = check(prediction(1000.0, 300.0, 50.0), unsteady);
        assert_eq!(c.verdict, BladeVerdict::NotSteady);
        assert!((c.draft_ratio - 1.0).abs() < 1e-12);
    }

    #[test]
    fn prediction_spreads_around_the_nominal_wedge() {
        let p = prediction(1000.0, 300.0, 50.0);
        assert!(p.draft_n_per_m.lo95 < p.draft_n_per_m.hi95);
        let blade = Blade {
            rake_deg: 60.0,
            depth_mm: 100.0,
            top_above_mm: 50.0,
        };
        assert_eq!(blade.case_name(), "60-100");
        // A heap adds draft: its surcharge bears on the whole failed surface.
        assert!(p.heaped.draft_n() > p.nominal.draft_n());
    }
}
