//! EDEM's non-hysteretic JKR cohesion (`docs/physics.md#jkr-cohesion`).
//!
//! `F = −4 √(π γ E*) a^{3/2} + 4 E* a³ / (3 R*)`, `δ = a²/R* − √(4 π γ a / E*)`, the same
//! curve on loading and unloading, attractive across a small gap down to the cut-off δ_c.

use std::f64::consts::PI;

/// Contact radius at the cut-off, `a_c = [9 π γ R*² / (2 E*) · (3/4 − 1/√2)]^{1/3}`.
#[inline]
pub fn cutoff_radius(e_star: f64, r_star: f64, gamma: f64) -> f64 {
    (9.0 * PI * gamma * r_star * r_star / (2.0 * e_star) * (0.75 - std::f64::consts::FRAC_1_SQRT_2))
        .cbrt()
}

/// Overlap `δ(a) = a²/R* − √(4 π γ a / E*)`.
#[inline]
pub fn overlap(a: f64, e_star: f64, r_star: f64, gamma: f64) -> f64 {
    a * a / r_star - (4.0 * PI * gamma * a / e_star).sqrt()
}

/// Cut-off overlap δ_c (≤ 0): below it the pair exerts no force.
#[inline]
pub fn cutoff_overlap(e_star: f64, r_star: f64, gamma: f64) -> f64 {
    overlap(cutoff_radius(e_star, r_star, gamma), e_star, r_star, gamma)
}

/// Net JKR force (positive = repulsive).
#[inline]
pub fn force(a: f64, e_star: f64, r_star: f64, gamma: f64) -> f64 {
    -4.0 * (PI * gamma * e_star).sqrt() * a * a.sqrt() + 4.0 * e_star * a * a * a / (3.0 * r_star)
}

/// Contact radius on the stable branch for overlap `delta`, or `None` below the cut-off.
///
/// With `x = √a` the relation is `x⁴ − c x − q = 0`, `c = R* √(4πγ/E*)`, `q = R* δ`; the
/// largest root comes in closed form from the resolvent cubic (see [`largest_root`]).
#[inline]
pub fn contact_radius(delta: f64, e_star: f64, r_star: f64, gamma: f64) -> Option<f64> {
    if delta < 0.0 && delta < cutoff_overlap(e_star, r_star, gamma) {
        return None;
    }
    let x = largest_root(r_star * (4.0 * PI * gamma / e_star).sqrt(), r_star * delta);
    Some(x * x)
}

/// Largest real root of `x⁴ − c x − q = 0` for `c > 0`, on the branch where it exists
/// (`q` above the fold, where the resolvent's discriminant is ≥ 0: true for every δ ≥ δ_c).
///
/// Ferrari: `(x² + m)² = 2m (x + c/(4m))²` with `m` the positive root of the resolvent
/// cubic `m³ + q m − c²/8 = 0`. Cardano's `m = u − q/(3u)` cancels when `q³ ≫ c⁴`, so `m`
/// is taken as `(c²/8) / (u² + q/3 + (q/(3u))²)` instead (all terms ≥ 0 for q ≥ 0). With
/// `r = √(u² + q/3 + (q/(3u))²)` the factor is `s = √(2m) = c/(2r)` and the root is
/// `x = (s + √(4r − s²))/2`. Relative error ~1e-14 (the cube root's); near the cut-off a Newton
/// correction removes the cancellation in `r`.
#[inline]
pub fn largest_root(c: f64, q: f64) -> f64 {
    match largest_root_fast(c, q) {
        (x, true) => x,
        _ => largest_root_with(c, q, f64::cbrt),
    }
}

/// [`largest_root`] without branches, for the batched force loop: the root and whether it
/// is valid (false when the cube root's argument is not a positive normal number, which
/// needs the slow cube root).
#[inline(always)]
pub fn largest_root_fast(c: f64, q: f64) -> (f64, bool) {
    let (x, arg) = largest_root_parts(c, q, cbrt_normal);
    (x, (f64::MIN_POSITIVE..f64::INFINITY).contains(&arg))
}

#[inline(always)]
fn largest_root_with(c: f64, q: f64, cbrt: impl Fn(f64) -> f64) -> f64 {
    largest_root_parts(c, q, cbrt).0
}

/// The closed form; returns the root and the cube root's argument.
#[inline(always)]
fn largest_root_parts(c: f64, q: f64, cbrt: impl Fn(f64) -> f64) -> (f64, f64) {
    let h = c * c * (1.0 / 16.0);
    let p3 = q * (1.0 / 3.0);
    let disc = (h * h + p3 * p3 * p3).max(0.0);
    let arg = h + disc.sqrt();
    let u = cbrt(arg);
    let v = p3 / u;
    let r = (u * u + p3 + v * v).sqrt();
    let s = 0.5 * c / r;
    let x = 0.5 * (s + (4.0 * r - s * s).max(0.0).sqrt());
    // In a gap the terms of r partly cancel: one Newton step restores full accuracy.
    let x3 = x * x * x;
    let newton = x - (x3 * x - c * x - q) / (4.0 * x3 - c);
    (if q < 0.0 { newton } else { x }, arg)
}

/// Cube root of a positive normal number to ~1e-14 relative: an exponent-thirding bit
/// estimate (~3 %) and two Halley steps. `f64::cbrt` is a software routine here and was the
/// single most expensive call of the force loop. The estimate uses the high word only, so
/// that it vectorises (32-bit division by 3).
#[cfg(test)]
fn cbrt_positive(x: f64) -> f64 {
    if !(f64::MIN_POSITIVE..f64::INFINITY).contains(&x) {
        return x.cbrt();
    }
    cbrt_normal(x)
}

/// [`cbrt_positive`] for an argument known to be a positive normal number.
#[inline(always)]
fn cbrt_normal(x: f64) -> f64 {
    let hi = (x.to_bits() >> 32) as u32;
    let mut y = f64::from_bits(u64::from(hi / 3 + 0x2a9f_7893) << 32);
    for _ in 0..2 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    }
    y
}

/// Regression values (δ, a, F) for E* = 1e7 Pa, R* = 2.5e-3 m, γ = 0.1 J/m²
/// (`docs/physics.md#jkr`).
pub const REGRESSION_TABLE: [(f64, f64, f64); 6] = [
    (1e-5, 1.93177e-4, 1.9412e-2),
    (1e-6, 1.08265e-4, -1.2187e-3),
    (0.0, 9.22635e-5, -2.0944e-3),
    (-5e-7, 8.24424e-5, -2.3187e-3),
    (-1e-6, 7.01686e-5, -2.3247e-3),
    (-1.5e-6, 5.04371e-5, -1.8553e-3),
];

#[cfg(test)]
mod tests {
    use super::*;

    const E: f64 = 1e7;
    const R: f64 = 2.5e-3;
    const G: f64 = 0.1;

    const TABLE: [(f64, f64, f64); 6] = REGRESSION_TABLE;

    #[test]
    fn regression_table_of_spec_2_4() {
        for (delta, a_ref, f_ref) in TABLE {
            let a = contact_radius(delta, E, R, G).expect("inside the cut-off");
            assert!(
                (a - a_ref).abs() / a_ref < 1e-4,
                "δ = {delta}: a = {a}, expected {a_ref}"
            );
            let f = force(a, E, R, G);
            assert!(
                (f - f_ref).abs() / f_ref.abs() < 1e-4,
                "δ = {delta}: F = {f}, expected {f_ref}"
            );
            // The root satisfies the overlap relation to round-off.
            assert!((overlap(a, E, R, G) - delta).abs() < 1e-15);
        }
    }

    #[test]
    fn cutoff_matches_table_and_pull_out_force() {
        let dc = cutoff_overlap(E, R, G);
        assert!((dc - (-1.6032e-6)).abs() / 1.6032e-6 < 1e-4, "δ_c = {dc}");
        // The table's row is the stable-branch root at δ_c: the force jumps from there to 0.
        let a = contact_radius(dc, E, R, G).unwrap();
        assert!((a - 3.96819e-5).abs() / 3.96819e-5 < 1e-4, "a(δ_c) = {a}");
        let f = force(a, E, R, G);
        assert!((f - (-1.4390e-3)).abs() / 1.4390e-3 < 1e-4, "F(δ_c) = {f}");
        // a_c itself lies on the unstable branch, where F is EDEM's quoted −1.5πγR*.
        let fc = force(cutoff_radius(E, R, G), E, R, G);
        assert!(
            (fc + 1.5 * PI * G * R).abs() / (1.5 * PI * G * R) < 1e-9,
            "F(a_c) = {fc}"
        );
        assert!(contact_radius(dc * 1.0001, E, R, G).is_none());
        assert!(contact_radius(dc * 0.9999, E, R, G).is_some());
    }

    #[test]
    fn force_minimum_is_minus_3_pi_gamma_r() {
        let ac = contact_radius(cutoff_overlap(E, R, G), E, R, G).unwrap();
        let amax = contact_radius(1e-6, E, R, G).unwrap();
        let fmin = (0..20000)
            .map(|k| ac + (amax - ac) * k as f64 / 20000.0)
            .map(|a| force(a, E, R, G))
            .fold(f64::INFINITY, f64::min);
        let expected = -3.0 * PI * G * R;
        assert!(
            (fmin - expected).abs() / expected.abs() < 1e-4,
            "{fmin} vs {expected}"
        );
        let f0 = force(contact_radius(0.0, E, R, G).unwrap(), E, R, G);
        assert!((f0 + 8.0 / 3.0 * PI * G * R).abs() / f0.abs() < 1e-6);
    }

    /// Reference: Newton from an upper bound, iterated to round-off (the former solver).
    fn newton_root(c: f64, q: f64) -> f64 {
        let mut x = (2.0 * c).cbrt().max((2.0 * q.max(0.0)).sqrt().sqrt());
        for _ in 0..100 {
            let x3 = x * x * x;
            let step = (x3 * x - c * x - q) / (4.0 * x3 - c);
            if step.is_nan() || step <= 1e-16 * x {
                break;
            }
            x -= step;
        }
        x
    }

    #[test]
    fn closed_form_root_matches_newton_from_contact_to_cut_off() {
        let mut worst: f64 = 0.0;
        for (e, r, g) in [
            (E, R, G),
            (1.43e8, 2e-3, 2.79),
            (1.43e8, 4.2e-3, 4.52),
            (2e11, 1e-3, 1e-3),
        ] {
            let c = r * (4.0 * PI * g / e).sqrt();
            let dc = cutoff_overlap(e, r, g);
            let deltas = (0..400)
                .map(|k| dc * (1.0 - k as f64 / 200.0))
                .chain((0..200).map(|k| 10f64.powf(-12.0 + 8.0 * k as f64 / 200.0)));
            for d in deltas {
                let (x, xr) = (largest_root(c, r * d), newton_root(c, r * d));
                worst = worst.max((x - xr).abs() / xr);
            }
        }
        assert!(
            worst < 1e-14,
            "closed form differs from Newton by {worst:e}"
        );
    }

    #[test]
    fn fast_cube_root_is_accurate() {
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let x = 10f64.powf(-40.0 + 60.0 * k as f64 / 2000.0) * 1.2345;
            let (y, r) = (cbrt_positive(x), x.cbrt());
            worst = worst.max((y - r).abs() / r);
        }
        assert!(worst < 2e-14, "{worst:e}");
        assert_eq!(cbrt_positive(0.0), 0.0);
    }

    #[test]
    fn vanishing_surface_energy_is_hertz() {
        for delta in [1e-7, 1e-6, 1e-5] {
            let a = contact_radius(delta, E, R, 1e-14).unwrap();
            let ah = (R * delta).sqrt();
            assert!((a - ah).abs() / ah < 1e-5);
        }
    }
}
