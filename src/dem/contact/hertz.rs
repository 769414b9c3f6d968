//! Hertz normal contact with EDEM's viscous damping
//! (`docs/physics.md#hertz-normal-force-and-damping`).

/// Contact radius `a = √(R* δ)` of a Hertz contact with overlap `delta` > 0.
#[inline]
pub fn contact_radius(r_star: f64, delta: f64) -> f64 {
    (r_star * delta).sqrt()
}

/// Elastic normal force `4/3 E* √R* δ^{3/2}`, written as `4 E* a³ / (3 R*)` so it is also
/// the repulsive part of the JKR force.
#[inline]
pub fn elastic_force(e_star: f64, r_star: f64, a: f64) -> f64 {
    4.0 * e_star * a * a * a / (3.0 * r_star)
}

/// Normal stiffness `S_n = 2 E* a`.
#[inline]
pub fn normal_stiffness(e_star: f64, a: f64) -> f64 {
    2.0 * e_star * a
}

/// Tangential stiffness `S_t = 8 G* a`.
#[inline]
pub fn tangential_stiffness(g_star: f64, a: f64) -> f64 {
    8.0 * g_star * a
}

/// Viscous damping coefficient `2 √(5/6) |β| √(S m*)`; `damping` is the precomputed
/// `2 √(5/6) |β|`. The damping force is `−coefficient × relative velocity`.
#[inline]
pub fn damping_coefficient(damping: f64, stiffness: f64, m_star: f64) -> f64 {
    damping * (stiffness * m_star).sqrt()
}

/// Analytic peak overlap of an elastic Hertz impact at approach speed `v` (Chung & Ooi).
pub fn max_overlap(m_star: f64, e_star: f64, r_star: f64, v: f64) -> f64 {
    (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4)
}

/// Analytic duration of an elastic Hertz impact, `2.868 (m*²/(R* E*² v))^{1/5}`.
pub fn contact_duration(m_star: f64, e_star: f64, r_star: f64, v: f64) -> f64 {
    2.868 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elastic_force_equals_the_overlap_form() {
        let (e, r, d) = (7e10, 0.05, 3e-5);
        let a = contact_radius(r, d);
        let f = elastic_force(e, r, a);
        let expected = 4.0 / 3.0 * e * r.sqrt() * d.powf(1.5);
        assert!((f - expected).abs() / expected < 1e-12);
        // S_n is dF/dδ.
        let h = 1e-10;
        let df = (elastic_force(e, r, contact_radius(r, d + h))
            - elastic_force(e, r, contact_radius(r, d - h)))
            / (2.0 * h);
        assert!((normal_stiffness(e, a) - df).abs() / df < 1e-5);
    }
}
