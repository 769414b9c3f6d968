//! Analytic soil–tool forces from the soil's own strength (c, φ, γ): the draft a subsoiler
//! should need in a Mohr–Coulomb soil, to hold the DEM soil bin's draft against
//! (`docs/draft_model.md`). Pure functions of plain SI inputs: no DEM, no files.
//!
//! # The wedge (McKyes 1985, *Soil Cutting and Tillage*, ch. 3)
//!
//! A tool face of rake angle α (face to the horizontal, measured in the soil ahead of it), width
//! w, working to depth d, with soil–tool friction angle δ and adhesion cₐ, fails a soil of
//! cohesion c, friction angle φ, unit weight γ, density ρ, under surcharge q, along a plane
//! from the tool's tip rising forward at β to the horizontal. Equilibrium of the wedge gives
//! the soil's resultant force P on the face (inclined at δ to its normal) as
//!
//! `P = (γ d² N_γ + c d N_c + q d N_q + cₐ d N_ca) w  +  ρ v² d N_a w`
//!
//! with, writing `D = cos(α+δ) + sin(α+δ) cot(β+φ)`,
//!
//! - `N_γ  = (cot α + cot β) / (2 D)`
//! - `N_c  = (1 + cot β cot(β+φ)) / D`
//! - `N_q  = (cot α + cot β) / D`
//! - `N_ca = (1 − cot α cot(β+φ)) / D`
//! - `N_a  = (tan β + cot(β+φ)) / (D (1 + tan β cot α))` (the soil accelerated to the tool's
//!   speed v through the failure plane),
//!
//! and the trial angle β is the one that minimises the force (the soil fails where it is
//! weakest). The forces on the tool are `H = P sin(α+δ) + cₐ d w cot α` (draft) and
//! `V = −P cos(α+δ) + cₐ d w` (vertical, positive up; negative means the soil pulls the tool
//! down). These closed forms are McKyes' (1985); the same expressions are in Wilkinson &
//! DeGennaro (2007, J. Terramechanics 44, 133–152) and, for N_a, in Godwin & O'Dogherty's
//! ISTVS 2003 presentation of their integrated models.
//!
//! Limits the tests check: for α = 90°, δ = 0 the minimum over β is at β = 45° − φ/2, where
//! `N_γ = K_p / 2`, `N_q = K_p` and `N_c = 2 √K_p`, `K_p = tan²(45° + φ/2)`: the wedge gives
//! Rankine's passive force `½ γ d² K_p w + 2 c d √K_p w`; with δ > 0 it gives Coulomb's
//! passive coefficient for a rough vertical wall.
//!
//! # Narrow tines: side crescents, critical depth, lateral failure
//!
//! Godwin & Spoor (1977, J. Agric. Eng. Res. 22, 213–228) add the soil that a tine fails
//! beside itself (the side crescents): as integrated by Godwin & O'Dogherty (2007,
//! J. Terramechanics 44, 3–14),
//!
//! `H = [(γ d² N_γ + c d N_c + q d N_q + cₐ d N_ca)(w + d (m − (m−1)/3)) + ρ v² d N_a (w + 0.6 d)] sin(α+δ)`
//!
//! and the same bracket times `−cos(α+δ)` for V, with m the rupture-distance ratio (forward
//! extent of the failed soil over the depth), here `m = cot α + cot β` (McKyes & Ali 1977's
//! rupture distance `r = d (cot α + cot β)`, measured from where the face meets the surface).
//! β minimises this H (m depends on β). [`Failure::TwoD`] is McKyes' wide blade (width w,
//! no crescents); [`Failure::Crescent`] is the Godwin–Spoor form.
//!
//! Below a critical depth d_c a narrow tine no longer lifts soil to the surface: the soil flows
//! round it in horizontal planes (lateral failure). The crescent formula then applies from the
//! surface to d_c (with its N factors, m and inertia for a tine of depth d_c), and the lateral
//! force is added from d_c to d. d_c is an input (Godwin's tine classification: lateral failure
//! for d/w beyond about 6; the ratio lives in the soil-strength file). For the lateral force
//! Godwin & Spoor used Meyerhof's (1951) deep-foundation factors, which we do not have in a form
//! we can reproduce; we use the exact plane-strain solution for the same horizontal-plane
//! problem (a weightless plane: gravity is normal to it): the Prandtl–Reissner bearing pressure
//! `p = c N_c + σ₀ N_q`, `N_q = e^{π tan φ} tan²(45° + φ/2)`, `N_c = (N_q − 1) cot φ`, with the
//! in-situ horizontal stress `σ₀ = K₀ σ_v`, `K₀ = 1 − sin φ` (Jáky), as the surcharge; the
//! force is `∫ w p dz` from d_c to d, horizontal only. Meyerhof's deep factors are larger, so
//! this term is on the low side.
//!
//! # Layered soil
//!
//! The wedge assumes one soil. For a mechanism reaching depth d through layers we use:
//! cohesion and tan φ averaged over depth (the failure plane crosses each layer over a length
//! proportional to the layer's thickness); the unit weight that gives the wedge its weight,
//! `γ_eq = (2/d²) ∫₀ᵈ ρ(z) g (d − z) dz` (the wedge's width at depth z is proportional to
//! d − z; exact for the weight term); the depth-averaged density for the inertia term; and the
//! soil–steel friction coefficient averaged over the depth range the steel face itself spans,
//! `δ = atan μ`, capped at φ (a rougher face shears the soil instead). The lateral force
//! integrates each layer's own c, φ and overburden.

use crate::error::{Error, Result};
use serde::Serialize;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Gravity, m/s² (as the DEM core's).
pub const G: f64 = 9.81;
/// Width factor of the inertia term's crescents in Godwin & O'Dogherty's narrow-tine equation
/// (the force of accelerating the soil acts over `w + 0.6 d`).
pub const INERTIA_CRESCENT_FACTOR: f64 = 0.6;

/// One homogeneous soil as a single mechanism sees it, SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Soil {
    /// Cohesion c, Pa.
    pub cohesion_pa: f64,
    /// Internal friction angle φ, rad.
    pub friction_angle_rad: f64,
    /// Unit weight γ for the wedge's weight, N/m³.
    pub unit_weight_n_m3: f64,
    /// Density for the inertia term, kg/m³.
    pub density_kg_m3: f64,
    /// Soil–tool friction angle δ, rad.
    pub interface_friction_rad: f64,
    /// Soil–tool adhesion cₐ, Pa.
    pub adhesion_pa: f64,
    /// Surcharge q on the soil surface, Pa.
    pub surcharge_pa: f64,
}

/// The dimensionless factors of the wedge at one trial angle β.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NFactors {
    /// N_γ (soil weight).
    pub n_gamma: f64,
    /// N_c (cohesion).
    pub n_c: f64,
    /// N_q (surcharge).
    pub n_q: f64,
    /// N_ca (adhesion).
    pub n_ca: f64,
    /// N_a (inertia).
    pub n_a: f64,
}

/// McKyes' N factors for rake α, soil–tool friction δ, soil friction φ and failure-plane angle
/// β (radians); closed forms in the module doc. Infinite or negative where the wedge has no
/// equilibrium (`α + δ + β + φ ≥ π`).
pub fn n_factors(rake: f64, delta: f64, phi: f64, beta: f64) -> NFactors {
    let cot = |x: f64| x.cos() / x.sin();
    let d = (rake + delta).cos() + (rake + delta).sin() * cot(beta + phi);
    let cot_a = cot(rake);
    let cot_b = cot(beta);
    NFactors {
        n_gamma: (cot_a + cot_b) / (2.0 * d),
        n_c: (1.0 + cot_b * cot(beta + phi)) / d,
        n_q: (cot_a + cot_b) / d,
        n_ca: (1.0 - cot_a * cot(beta + phi)) / d,
        n_a: (beta.tan() + cot(beta + phi)) / (d * (1.0 + beta.tan() * cot_a)),
    }
}

/// How the soil beside a tool fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Failure {
    /// McKyes' wide blade: a two-dimensional wedge as wide as the tool.
    TwoD,
    /// Godwin & Spoor's narrow tine: the wedge plus side crescents (Godwin & O'Dogherty 2007).
    Crescent,
}

/// A wedge at the trial angle that minimises its draft.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Wedge {
    /// Failure-plane angle β to the horizontal, rad.
    pub failure_angle_rad: f64,
    /// Rupture-distance ratio m = cot α + cot β.
    pub rupture_ratio: f64,
    /// The N factors at β.
    pub factors: NFactors,
    /// Width the weight, cohesion, surcharge and adhesion terms act over, m.
    pub effective_width_m: f64,
    /// Draft from weight, cohesion, surcharge and adhesion, N.
    pub static_draft_n: f64,
    /// Vertical force from the same terms, N (positive up).
    pub static_vertical_n: f64,
    /// Draft from accelerating the soil, N.
    pub inertia_draft_n: f64,
    /// Vertical force from accelerating the soil, N (positive up).
    pub inertia_vertical_n: f64,
}

impl Wedge {
    /// Total draft, N.
    pub fn draft_n(&self) -> f64 {
        self.static_draft_n + self.inertia_draft_n
    }
}

/// The wedge's forces at one trial angle β.
fn wedge_at(
    soil: &Soil,
    rake: f64,
    width: f64,
    depth: f64,
    speed: f64,
    failure: Failure,
    beta: f64,
) -> Wedge {
    let s = soil;
    let delta = s.interface_friction_rad;
    let f = n_factors(rake, delta, s.friction_angle_rad, beta);
    let m = 1.0 / rake.tan() + 1.0 / beta.tan();
    let (w_static, w_inertia) = match failure {
        Failure::TwoD => (width, width),
        Failure::Crescent => (
            width + depth * (m - (m - 1.0) / 3.0),
            width + INERTIA_CRESCENT_FACTOR * depth,
        ),
    };
    let p_static = (s.unit_weight_n_m3 * depth * depth * f.n_gamma
        + s.cohesion_pa * depth * f.n_c
        + s.surcharge_pa * depth * f.n_q
        + s.adhesion_pa * depth * f.n_ca)
        * w_static;
    let p_inertia = s.density_kg_m3 * speed * speed * depth * f.n_a * w_inertia;
    let (sin, cos) = (rake + delta).sin_cos();
    // Adhesion along the face itself (McKyes): cₐ · face area, along the face.
    let adhesion = s.adhesion_pa * depth * width;
    Wedge {
        failure_angle_rad: beta,
        rupture_ratio: m,
        factors: f,
        effective_width_m: w_static,
        static_draft_n: p_static * sin + adhesion / rake.tan(),
        static_vertical_n: -p_static * cos + adhesion,
        inertia_draft_n: p_inertia * sin,
        inertia_vertical_n: -p_inertia * cos,
    }
}

/// Checks the inputs every mechanism needs.
fn check_soil(soil: &Soil) -> Result<()> {
    let bad = |field: &str, v: f64, what: &str| {
        Err(Error::field(
            "tool-force model",
            field,
            format!("{what}, got {v}"),
        ))
    };
    let s = soil;
    for (field, v) in [
        ("cohesion_pa", s.cohesion_pa),
        ("unit_weight_n_m3", s.unit_weight_n_m3),
        ("density_kg_m3", s.density_kg_m3),
        ("adhesion_pa", s.adhesion_pa),
        ("surcharge_pa", s.surcharge_pa),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(field, v, "must be ≥ 0");
        }
    }
    for (field, v) in [
        ("friction_angle_rad", s.friction_angle_rad),
        ("interface_friction_rad", s.interface_friction_rad),
    ] {
        if !(0.0..FRAC_PI_2).contains(&v) {
            return bad(field, v, "must lie in [0, π/2)");
        }
    }
    Ok(())
}

/// Minimum of `f` on `(lo, hi)`: a scan on a fine grid, then golden-section search in the
/// bracket around the best grid point. `f` may be infinite near the ends.
fn minimise(lo: f64, hi: f64, f: impl Fn(f64) -> f64) -> (f64, f64) {
    const GRID: usize = 720;
    let x = |k: usize| lo + (hi - lo) * k as f64 / GRID as f64;
    let (mut best, mut best_f) = (x(1), f64::INFINITY);
    let mut best_k = 1;
    for k in 1..GRID {
        let v = f(x(k));
        if v < best_f {
            (best, best_f, best_k) = (x(k), v, k);
        }
    }
    let (mut a, mut b) = (x(best_k - 1), x(best_k + 1));
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..80 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - r * (b - a);
            fc = f(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + r * (b - a);
            fd = f(d);
        }
    }
    let (xm, fm) = if fc < fd { (c, fc) } else { (d, fd) };
    if fm < best_f {
        (xm, fm)
    } else {
        (best, best_f)
    }
}

/// The wedge of a tool of rake `rake` (rad), width `width` and depth `depth` (m) at speed
/// `speed` (m/s), at the failure angle that minimises its draft. β is searched where the wedge
/// has an equilibrium: `0 < β < min(π/2, π − α − δ − φ)`.
pub fn wedge(
    soil: &Soil,
    rake: f64,
    width: f64,
    depth: f64,
    speed: f64,
    failure: Failure,
) -> Result<Wedge> {
    check_soil(soil)?;
    let positive = |field: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Error::field(
                "tool-force model",
                field,
                format!("must be > 0, got {v}"),
            ))
        }
    };
    positive("width_m", width)?;
    positive("depth_m", depth)?;
    if !(speed.is_finite() && speed >= 0.0) {
        return Err(Error::field(
            "tool-force model",
            "speed_m_s",
            format!("must be ≥ 0, got {speed}"),
        ));
    }
    if !(rake > 0.0 && rake < PI) {
        return Err(Error::field(
            "tool-force model",
            "rake_rad",
            format!("must lie in (0, π), got {rake}"),
        ));
    }
    let hi = FRAC_PI_2.min(PI - rake - soil.interface_friction_rad - soil.friction_angle_rad);
    if hi <= 1e-6 {
        return Err(Error::Input {
            file: "tool-force model".into(),
            message: format!(
                "no failure wedge is in equilibrium: rake {:.1}° + soil–tool friction {:.1}° + soil friction {:.1}° \
                 reach 180°",
                rake.to_degrees(),
                soil.interface_friction_rad.to_degrees(),
                soil.friction_angle_rad.to_degrees()
            ),
        });
    }
    let draft = |beta: f64| {
        let w = wedge_at(soil, rake, width, depth, speed, failure, beta);
        let h = w.draft_n();
        // Outside equilibrium (D ≤ 0) the factors turn negative: not a mechanism.
        if w.factors.n_gamma.is_finite() && w.factors.n_gamma > 0.0 && h.is_finite() {
            h
        } else {
            f64::INFINITY
        }
    };
    let (beta, h) = minimise(0.0, hi, draft);
    if !h.is_finite() {
        return Err(Error::Input {
            file: "tool-force model".into(),
            message: "no admissible failure angle found".into(),
        });
    }
    Ok(wedge_at(soil, rake, width, depth, speed, failure, beta))
}

/// Prandtl–Reissner bearing factors `(N_c, N_q)` of a weightless soil of friction angle `phi`
/// (rad): `N_q = e^{π tan φ} tan²(π/4 + φ/2)`, `N_c = (N_q − 1) cot φ` (→ 2 + π as φ → 0).
pub fn prandtl_factors(phi: f64) -> (f64, f64) {
    let nq = (PI * phi.tan()).exp() * (FRAC_PI_4 + 0.5 * phi).tan().powi(2);
    let nc = if phi < 1e-7 {
        2.0 + PI
    } else {
        (nq - 1.0) / phi.tan()
    };
    (nc, nq)
}

/// One soil layer, SI units; layers are listed top down and each ends at `bottom_m` below the
/// surface.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Layer {
    /// Depth of the layer's bottom below the surface, m.
    pub bottom_m: f64,
    /// Cohesion, Pa.
    pub cohesion_pa: f64,
    /// Friction angle, rad.
    pub friction_angle_rad: f64,
    /// Bulk density, kg/m³.
    pub bulk_density_kg_m3: f64,
    /// Soil–steel (Coulomb) friction coefficient μ.
    pub steel_friction: f64,
}

/// A layered soil profile, plus what acts on all layers alike.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayeredSoil {
    /// Layers, top down.
    pub layers: Vec<Layer>,
    /// Soil–steel adhesion, Pa.
    pub adhesion_pa: f64,
    /// Surcharge on the surface, Pa.
    pub surcharge_pa: f64,
}

impl LayeredSoil {
    /// Checks the profile: layers in order, values in range.
    pub fn validate(&self) -> Result<()> {
        let err = |k: usize, field: &str, msg: String| {
            Err(Error::field(
                "tool-force model",
                format!("layers[{k}].{field}"),
                msg,
            ))
        };
        if self.layers.is_empty() {
            return Err(Error::field(
                "tool-force model",
                "layers",
                "must list at least one layer",
            ));
        }
        let mut top = 0.0;
        for (k, l) in self.layers.iter().enumerate() {
            if !(l.bottom_m.is_finite() && l.bottom_m > top) {
                return err(
                    k,
                    "bottom_m",
                    format!(
                        "must be below the layer above ({top} m), got {}",
                        l.bottom_m
                    ),
                );
            }
            top = l.bottom_m;
            if !(l.cohesion_pa.is_finite() && l.cohesion_pa >= 0.0) {
                return err(
                    k,
                    "cohesion_pa",
                    format!("must be ≥ 0, got {}", l.cohesion_pa),
                );
            }
            if !(l.friction_angle_rad >= 0.0 && l.friction_angle_rad < FRAC_PI_2) {
                return err(
                    k,
                    "friction_angle_rad",
                    format!("must lie in [0, π/2), got {}", l.friction_angle_rad),
                );
            }
            if !(l.bulk_density_kg_m3.is_finite() && l.bulk_density_kg_m3 > 0.0) {
                return err(
                    k,
                    "bulk_density_kg_m3",
                    format!("must be > 0, got {}", l.bulk_density_kg_m3),
                );
            }
            if !(l.steel_friction.is_finite() && l.steel_friction >= 0.0) {
                return err(
                    k,
                    "steel_friction",
                    format!("must be ≥ 0, got {}", l.steel_friction),
                );
            }
        }
        if !(self.adhesion_pa.is_finite() && self.adhesion_pa >= 0.0) {
            return Err(Error::field(
                "tool-force model",
                "adhesion_pa",
                "must be ≥ 0",
            ));
        }
        if !(self.surcharge_pa.is_finite() && self.surcharge_pa >= 0.0) {
            return Err(Error::field(
                "tool-force model",
                "surcharge_pa",
                "must be ≥ 0",
            ));
        }
        Ok(())
    }

    /// Depth where the profile ends, m.
    pub fn bottom_m(&self) -> f64 {
        self.layers.last().map_or(0.0, |l| l.bottom_m)
    }

    fn reaches(&self, depth: f64) -> Result<()> {
        if depth > self.bottom_m() * (1.0 + 1e-12) {
            return Err(Error::Input {
                file: "tool-force model".into(),
                message: format!(
                    "the soil profile ends {:.0} mm below the surface, above the {:.0} mm the tool reaches",
                    self.bottom_m() * 1e3,
                    depth * 1e3
                ),
            });
        }
        Ok(())
    }

    /// The layers' pieces within depths `[a, b]`: `(layer, top, bottom)`.
    fn pieces(&self, a: f64, b: f64) -> impl Iterator<Item = (&Layer, f64, f64)> {
        let mut top = 0.0_f64;
        self.layers.iter().filter_map(move |l| {
            let (lo, hi) = (top.max(a), l.bottom_m.min(b));
            top = l.bottom_m;
            (hi > lo).then_some((l, lo, hi))
        })
    }

    /// Thickness-weighted mean of `f` over `[a, b]`.
    fn mean(&self, a: f64, b: f64, f: impl Fn(&Layer) -> f64) -> f64 {
        let total: f64 = self.pieces(a, b).map(|(l, lo, hi)| f(l) * (hi - lo)).sum();
        total / (b - a)
    }

    /// Vertical stress at depth `z` (surcharge + overburden), Pa.
    pub fn overburden_pa(&self, z: f64) -> f64 {
        self.surcharge_pa
            + self
                .pieces(0.0, z)
                .map(|(l, lo, hi)| l.bulk_density_kg_m3 * G * (hi - lo))
                .sum::<f64>()
    }

    /// The homogeneous soil a mechanism from the surface to `depth` sees, with the steel face
    /// spanning depths `face` = `[top, bottom]` (averaging rules in the module doc).
    pub fn equivalent(&self, depth: f64, face: [f64; 2]) -> Result<Soil> {
        self.validate()?;
        self.reaches(depth.max(face[1]))?;
        if !(depth > 0.0 && face[0] >= 0.0 && face[1] > face[0]) {
            return Err(Error::Input {
                file: "tool-force model".into(),
                message: format!(
                    "a mechanism needs depth > 0 and a face [top, bottom] with top < bottom, got depth {depth} m, \
                     face {face:?} m"
                ),
            });
        }
        let cohesion = self.mean(0.0, depth, |l| l.cohesion_pa);
        let tan_phi = self.mean(0.0, depth, |l| l.friction_angle_rad.tan());
        // ∫ ρ g (d − z) dz, piece by piece (exact: linear in z within a layer).
        let moment: f64 = self
            .pieces(0.0, depth)
            .map(|(l, lo, hi)| {
                l.bulk_density_kg_m3 * G * (depth * (hi - lo) - 0.5 * (hi * hi - lo * lo))
            })
            .sum();
        let phi = tan_phi.atan();
        let mu = self.mean(face[0], face[1], |l| l.steel_friction);
        Ok(Soil {
            cohesion_pa: cohesion,
            friction_angle_rad: phi,
            unit_weight_n_m3: 2.0 * moment / (depth * depth),
            density_kg_m3: self.mean(0.0, depth, |l| l.bulk_density_kg_m3),
            interface_friction_rad: mu.atan().min(phi),
            adhesion_pa: self.adhesion_pa,
            surcharge_pa: self.surcharge_pa,
        })
    }

    /// Lateral-failure draft of a tine of width `width` between depths `a` and `b`:
    /// `∫ w (c N_c + K₀ σ_v N_q) dz` with each layer's Prandtl–Reissner factors (module doc), N.
    pub fn lateral_draft_n(&self, width: f64, a: f64, b: f64) -> Result<f64> {
        self.validate()?;
        if b <= a {
            return Ok(0.0);
        }
        self.reaches(b)?;
        Ok(self
            .pieces(a, b)
            .map(|(l, lo, hi)| {
                let (nc, nq) = prandtl_factors(l.friction_angle_rad);
                let k0 = 1.0 - l.friction_angle_rad.sin();
                // σ_v is linear within the piece: its mean is the mean of its ends.
                let sigma = 0.5 * (self.overburden_pa(lo) + self.overburden_pa(hi));
                width * (l.cohesion_pa * nc + k0 * sigma * nq) * (hi - lo)
            })
            .sum())
    }
}

/// One soil-engaging element: a face of given width and rake working from the surface down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Element {
    /// Width of the face across travel, m.
    pub width_m: f64,
    /// Rake angle of the face to the horizontal, rad.
    pub rake_rad: f64,
    /// Depth of the element's lowest point below the surface, m.
    pub depth_m: f64,
    /// Depths `[top, bottom]` the steel face spans (for the soil–steel friction), m.
    pub face_m: [f64; 2],
    /// Critical depth below which the soil fails laterally, m (≥ depth: none).
    pub critical_depth_m: f64,
}

/// Forces on one element by mechanism.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ElementForce {
    /// Depth the crescent (wedge) mechanism reaches, m: the smaller of depth and critical depth.
    pub crescent_depth_m: f64,
    /// Failure-plane angle of the wedge, degrees.
    pub failure_angle_deg: f64,
    /// Rupture-distance ratio m.
    pub rupture_ratio: f64,
    /// Forward reach of the failed soil ahead of the tip at the surface, `d_c cot β`, m.
    pub rupture_ahead_of_tip_m: f64,
    /// Half-width of the failed soil at the surface, m: `w/2 + m d_c` with crescents (their
    /// radius is McKyes & Ali's rupture distance `r = m d_c`, about where the face meets the
    /// surface), `w/2` for a 2-D wedge.
    pub half_width_at_surface_m: f64,
    /// The homogeneous soil the wedge saw.
    pub soil: Soil,
    /// The N factors at the failure angle.
    pub factors: NFactors,
    /// Draft of the wedge and crescents (weight, cohesion, surcharge, adhesion), N.
    pub crescent_draft_n: f64,
    /// Vertical force of the same, N (positive up).
    pub crescent_vertical_n: f64,
    /// Draft of the lateral failure below the critical depth, N.
    pub lateral_draft_n: f64,
    /// Draft of accelerating the soil, N.
    pub inertia_draft_n: f64,
    /// Vertical force of accelerating the soil, N (positive up).
    pub inertia_vertical_n: f64,
}

impl ElementForce {
    /// Total draft, N.
    pub fn draft_n(&self) -> f64 {
        self.crescent_draft_n + self.lateral_draft_n + self.inertia_draft_n
    }

    /// Total vertical force, N (positive up).
    pub fn vertical_n(&self) -> f64 {
        self.crescent_vertical_n + self.inertia_vertical_n
    }
}

/// Forces on an element at `speed` (m/s): wedge with side crescents (or a 2-D wedge) from the
/// surface to the critical depth, lateral failure below it.
pub fn element_force(
    soil: &LayeredSoil,
    element: &Element,
    speed: f64,
    failure: Failure,
) -> Result<ElementForce> {
    let e = element;
    if !(e.critical_depth_m.is_finite() && e.critical_depth_m > 0.0) {
        return Err(Error::field(
            "tool-force model",
            "critical_depth_m",
            format!("must be > 0, got {}", e.critical_depth_m),
        ));
    }
    let dc = e.depth_m.min(e.critical_depth_m);
    // The steel face within the crescent zone sets δ (all of it if the face lies deeper).
    let face = if e.face_m[0] < dc {
        [e.face_m[0], e.face_m[1].min(dc)]
    } else {
        e.face_m
    };
    let eq = soil.equivalent(dc, face)?;
    let w = wedge(&eq, e.rake_rad, e.width_m, dc, speed, failure)?;
    let lateral = soil.lateral_draft_n(e.width_m, dc, e.depth_m)?;
    let beta = w.failure_angle_rad;
    Ok(ElementForce {
        crescent_depth_m: dc,
        failure_angle_deg: beta.to_degrees(),
        rupture_ratio: w.rupture_ratio,
        rupture_ahead_of_tip_m: dc / beta.tan(),
        half_width_at_surface_m: 0.5 * e.width_m
            + match failure {
                Failure::TwoD => 0.0,
                Failure::Crescent => dc * w.rupture_ratio,
            },
        soil: eq,
        factors: w.factors,
        crescent_draft_n: w.static_draft_n,
        crescent_vertical_n: w.static_vertical_n,
        lateral_draft_n: lateral,
        inertia_draft_n: w.inertia_draft_n,
        inertia_vertical_n: w.inertia_vertical_n,
    })
}

/// A subsoiler as the analytic model sees it: a narrow shank and a wide foot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Subsoiler {
    /// The shank: as wide as its plate is thick, raked at the chord of its leading edge from
    /// the foot to the surface, down to the foot of the edge.
    pub shank: Element,
    /// The foot (sweep tine): as wide as the tine, raked at the lift angle, down to the tip; its
    /// face is taken to reach the surface (the soil it lifts rides on it).
    pub foot: Element,
}

impl Subsoiler {
    /// The two elements from the tool's outline, SI units.
    ///
    /// - `leading_edge`: the shank's leading-edge points `[x, z]` (x = travel, z up, surface at
    ///   z = 0), from its foot upward past the surface;
    /// - `shank_thickness`: the shank plate's thickness (its width across travel);
    /// - `tine_width`, `tine_length`, `lift_angle`: the sweep tine's rear width, its length
    ///   along the plate and its angle to the horizontal;
    /// - `working_depth`: depth of the tine's tip;
    /// - `critical_depth_ratio`: d_c / w for both elements.
    pub fn from_outline(
        leading_edge: &[[f64; 2]],
        shank_thickness: f64,
        tine_width: f64,
        tine_length: f64,
        lift_angle: f64,
        working_depth: f64,
        critical_depth_ratio: f64,
    ) -> Result<Self> {
        let bad = |msg: String| Error::Input {
            file: "tool outline".into(),
            message: msg,
        };
        let foot = *leading_edge
            .first()
            .ok_or_else(|| bad("the shank's leading edge has no points".into()))?;
        if foot[1] >= 0.0 {
            return Err(bad(format!(
                "the leading edge starts {:.0} mm above the surface: the shank does not reach into the soil",
                foot[1] * 1e3
            )));
        }
        let surface = leading_edge
            .windows(2)
            .find(|p| p[0][1] < 0.0 && p[1][1] >= 0.0)
            .map(|p| {
                let t = -p[0][1] / (p[1][1] - p[0][1]);
                p[0][0] + t * (p[1][0] - p[0][0])
            })
            .ok_or_else(|| bad("the shank's leading edge does not reach the surface".into()))?;
        let shank_depth = -foot[1];
        // Rake measured in the soil ahead: 90° for a vertical edge, less when the foot leads.
        let shank_rake = shank_depth.atan2(foot[0] - surface);
        let foot_top = working_depth - tine_length * lift_angle.sin();
        Ok(Self {
            shank: Element {
                width_m: shank_thickness,
                rake_rad: shank_rake,
                depth_m: shank_depth,
                face_m: [0.0, shank_depth],
                critical_depth_m: critical_depth_ratio * shank_thickness,
            },
            foot: Element {
                width_m: tine_width,
                rake_rad: lift_angle,
                depth_m: working_depth,
                face_m: [foot_top.max(0.0), working_depth],
                critical_depth_m: critical_depth_ratio * tine_width,
            },
        })
    }
}

/// The subsoiler's forces at one speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SubsoilerForce {
    /// Speed, m/s.
    pub speed_m_s: f64,
    /// The shank as a narrow tine of its own.
    pub shank: ElementForce,
    /// The foot as a tine of its own.
    pub foot: ElementForce,
    /// Lower estimate: the foot alone (the shank works inside the soil the foot fails), N.
    pub foot_only_draft_n: f64,
    /// Its vertical force, N (positive up).
    pub foot_only_vertical_n: f64,
    /// Upper estimate: shank and foot as independent tools (their failed soil overlaps), N.
    pub superposed_draft_n: f64,
    /// Its vertical force, N (positive up).
    pub superposed_vertical_n: f64,
}

/// Predicted forces on a subsoiler at `speed` (m/s), both elements with side crescents.
pub fn subsoiler_force(soil: &LayeredSoil, tool: &Subsoiler, speed: f64) -> Result<SubsoilerForce> {
    let shank = element_force(soil, &tool.shank, speed, Failure::Crescent)?;
    let foot = element_force(soil, &tool.foot, speed, Failure::Crescent)?;
    Ok(SubsoilerForce {
        speed_m_s: speed,
        shank,
        foot,
        foot_only_draft_n: foot.draft_n(),
        foot_only_vertical_n: foot.vertical_n(),
        superposed_draft_n: foot.draft_n() + shank.draft_n(),
        superposed_vertical_n: foot.vertical_n() + shank.vertical_n(),
    })
}

#[cfg(test)]
mod tests;
