//! Mindlin no-slip tangential spring with history and a Coulomb limit
//! (`docs/physics.md#mindlin-tangential-force`).

use crate::dem::mesh::Vec3;

/// Which rule bounds the tangential force (the tangential slot of the contact composition).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TangentialModel {
    /// EDEM's rule, our default: the spring carried into the tangent plane keeping its length,
    /// and the whole tangential force (spring + damping) bounded by `μ_s F_H`, `F_H` the
    /// repulsive Hertz part.
    #[default]
    Edem,
    /// LIGGGHTS-PUBLIC 3.8's `tangential history`, for cross-code checks: the spring projected
    /// onto the tangent plane (its length not kept), only the *spring* bounded, by `μ_s |F_n|`
    /// with `F_n` the whole normal force (elastic + damping), and the damping added on top
    /// while the contact sticks.
    LiggghtsHistory,
}

impl TangentialModel {
    /// True for the default, which settings files leave out.
    pub fn is_default(&self) -> bool {
        *self == TangentialModel::Edem
    }
}

/// The tangential displacement `xi` carried into the current tangent plane (normal `n`),
/// keeping its length, so a rotating contact does not lose or gain spring energy.
/// Written with selects, not branches, so a batch of contacts vectorises.
#[inline(always)]
pub fn rotated_into_plane(xi: Vec3, n: &Vec3) -> Vec3 {
    let len2 = xi.norm_squared();
    let projected = xi - n * xi.dot(n);
    let p2 = projected.norm_squared();
    let scaled = if p2 > 0.0 {
        projected * (len2 / p2).sqrt()
    } else {
        Vec3::zeros()
    };
    if len2 == 0.0 { xi } else { scaled }
}

/// [`rotated_into_plane`] in place.
#[inline]
pub fn rotate_into_plane(xi: &mut Vec3, n: &Vec3) {
    *xi = rotated_into_plane(*xi, n);
}

/// The sticking spring: returns the new displacement, the spring force and the total
/// (spring + damping) tangential force, before Coulomb's limit.
#[inline(always)]
pub fn stick(
    xi: Vec3,
    n: &Vec3,
    v_t: &Vec3,
    dt: f64,
    stiffness: f64,
    damping: f64,
) -> (Vec3, Vec3, Vec3) {
    with_forces(
        rotated_into_plane(xi, n) + v_t * dt,
        v_t,
        stiffness,
        damping,
    )
}

/// The new displacement `xi` with its spring force and the total (spring + damping) force.
#[inline(always)]
fn with_forces(xi: Vec3, v_t: &Vec3, stiffness: f64, damping: f64) -> (Vec3, Vec3, Vec3) {
    let spring = -stiffness * xi;
    (xi, spring, spring - damping * v_t)
}

/// [`stick`] as LIGGGHTS's `tangential history` does it: the increment added first, then the
/// normal component removed (the spring's length is not kept).
#[inline(always)]
pub fn stick_projected(
    xi: Vec3,
    n: &Vec3,
    v_t: &Vec3,
    dt: f64,
    stiffness: f64,
    damping: f64,
) -> (Vec3, Vec3, Vec3) {
    let added = xi + v_t * dt;
    with_forces(added - n * added.dot(n), v_t, stiffness, damping)
}

/// A sliding contact: the force sits on the bound `limit` along the spring's direction, the
/// spring (`xi`) is clipped to match, and there is no tangential damping.
#[inline]
pub fn slide(spring: &Vec3, v_t: &Vec3, stiffness: f64, limit: f64, xi: &mut Vec3) -> Vec3 {
    let s = spring.norm();
    let dir = if s > 0.0 {
        spring / s
    } else {
        -v_t.normalize()
    };
    let f = dir * limit;
    *xi = if stiffness > 0.0 {
        -f / stiffness
    } else {
        Vec3::zeros()
    };
    f
}

/// Tangential force on particle i.
///
/// `xi` is the pair's accumulated tangential displacement (updated here), `v_t` the relative
/// tangential velocity of i against j at the contact, `stiffness` `S_t = 8 G* a`,
/// `damping` the viscous coefficient, `limit` the Coulomb bound `μ_s F_n` (F_n the repulsive
/// part). While sliding see [`slide`].
#[inline]
pub fn tangential_force(
    xi: &mut Vec3,
    n: &Vec3,
    v_t: &Vec3,
    dt: f64,
    stiffness: f64,
    damping: f64,
    limit: f64,
) -> Vec3 {
    let (new, spring, total) = stick(*xi, n, v_t, dt, stiffness, damping);
    let limit = limit.max(0.0);
    if total.norm_squared() <= limit * limit {
        *xi = new;
        return total;
    }
    slide(&spring, v_t, stiffness, limit, xi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spring_then_coulomb_clip() {
        let n = Vec3::z();
        let mut xi = Vec3::zeros();
        let v = Vec3::new(1.0, 0.0, 0.0);
        // Elastic: F = −k v dt − c v.
        let f = tangential_force(&mut xi, &n, &v, 1e-3, 1000.0, 0.5, 100.0);
        assert!((f.x - (-1.0 - 0.5)).abs() < 1e-12 && f.y == 0.0);
        // Sliding: the force sits on the bound, the spring is clipped to it.
        let f = tangential_force(&mut xi, &n, &v, 1.0, 1000.0, 0.5, 2.0);
        assert!((f.norm() - 2.0).abs() < 1e-12 && f.x < 0.0);
        assert!((xi.x - 2.0 / 1000.0).abs() < 1e-15);
    }

    #[test]
    fn liggghts_projects_the_spring_after_the_increment() {
        // Tilted out of the plane: projected, the out-of-plane part is lost (length not kept).
        let n = Vec3::z();
        let (xi, spring, total) = stick_projected(
            Vec3::new(1.0, 0.0, 1.0),
            &n,
            &Vec3::new(0.0, 2.0, 0.0),
            0.5,
            10.0,
            3.0,
        );
        assert_eq!(xi, Vec3::new(1.0, 1.0, 0.0));
        assert_eq!(spring, Vec3::new(-10.0, -10.0, 0.0));
        assert_eq!(total, Vec3::new(-10.0, -16.0, 0.0));
        // EDEM's rotation keeps the length: (√2, 0, 0) + (0, 1, 0).
        let (xi, _, _) = stick(
            Vec3::new(1.0, 0.0, 1.0),
            &n,
            &Vec3::new(0.0, 2.0, 0.0),
            0.5,
            10.0,
            3.0,
        );
        assert!((xi - Vec3::new(2f64.sqrt(), 1.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn rotation_keeps_the_spring_length() {
        let mut xi = Vec3::new(1.0, 0.0, 1.0);
        rotate_into_plane(&mut xi, &Vec3::z());
        assert!((xi.norm() - 2f64.sqrt()).abs() < 1e-15 && xi.z == 0.0);
    }
}
