//! Particle state as a structure of arrays (one `Vec` per field, indexed by particle).

use crate::dem::material::MaterialSet;
use crate::dem::mesh::Vec3;
use crate::error::{Error, Result};

/// Mass of a sphere of `radius`, m, and `density`, kg/m³.
pub(crate) fn sphere_mass(density: f64, radius: f64) -> f64 {
    density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3)
}

/// Every sphere in the simulation. Index order may change between neighbour-list builds;
/// `id` is permanent. Read through the accessors; only the simulation writes (its typed
/// edits keep mass, materials and what depends on them consistent).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Particles {
    /// Centre positions, m.
    pub(crate) position: Vec<Vec3>,
    /// Velocities, m/s.
    pub(crate) velocity: Vec<Vec3>,
    /// Angular velocities, rad/s.
    pub(crate) omega: Vec<Vec3>,
    /// Forces of the last evaluation, N.
    pub(crate) force: Vec<Vec3>,
    /// Torques of the last evaluation, N·m (under implicit rolling without the rolling
    /// friction, which `rolling_limit` bounds).
    pub(crate) torque: Vec<Vec3>,
    /// Rolling limits `Σ μ_r F_n R` of the last evaluation, N·m, under implicit rolling
    /// (`crate::dem::contact::rolling::dry_spin`); zero under the explicit models. Stored by
    /// the checkpoint's own record, not with the particles.
    #[serde(skip)]
    pub(crate) rolling_limit: Vec<f64>,
    /// Radii, m.
    pub(crate) radius: Vec<f64>,
    /// Masses, kg.
    pub(crate) mass: Vec<f64>,
    /// Material index into the simulation's `MaterialSet`.
    pub(crate) material: Vec<u16>,
    /// Free user tag (a scenario may store a layer, a marker flag, a group...).
    pub(crate) tag: Vec<u32>,
    /// Permanent particle identifier (creation order).
    pub(crate) id: Vec<u32>,
    /// Identifier the next pushed particle gets.
    pub(crate) next_id: u32,
}

impl Particles {
    /// Centre positions, m.
    pub fn position(&self) -> &[Vec3] {
        &self.position
    }

    /// Velocities, m/s.
    pub fn velocity(&self) -> &[Vec3] {
        &self.velocity
    }

    /// Angular velocities, rad/s.
    pub fn omega(&self) -> &[Vec3] {
        &self.omega
    }

    /// Forces of the last evaluation, N.
    pub fn force(&self) -> &[Vec3] {
        &self.force
    }

    /// Torques of the last evaluation, N·m.
    pub fn torque(&self) -> &[Vec3] {
        &self.torque
    }

    /// Radii, m.
    pub fn radius(&self) -> &[f64] {
        &self.radius
    }

    /// Masses, kg.
    pub fn mass(&self) -> &[f64] {
        &self.mass
    }

    /// Material indices.
    pub fn material(&self) -> &[u16] {
        &self.material
    }

    /// Tags.
    pub fn tag(&self) -> &[u32] {
        &self.tag
    }

    /// Permanent identifiers.
    pub fn id(&self) -> &[u32] {
        &self.id
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Appends a sphere at rest; its mass comes from its material's density.
    pub fn push(
        &mut self,
        materials: &MaterialSet,
        position: Vec3,
        radius: f64,
        material: usize,
        tag: u32,
    ) -> Result<usize> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::field(
                "particle",
                "radius",
                format!("must be > 0 m, got {radius}"),
            ));
        }
        if material >= materials.len() {
            return Err(Error::field(
                "particle",
                "material",
                format!(
                    "index {material} but only {} materials are defined",
                    materials.len()
                ),
            ));
        }
        if !(position.x.is_finite() && position.y.is_finite() && position.z.is_finite()) {
            return Err(Error::field("particle", "position", "must be finite"));
        }
        let density = materials.material(material).density;
        let mass = sphere_mass(density, radius);
        self.position.push(position);
        self.velocity.push(Vec3::zeros());
        self.omega.push(Vec3::zeros());
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
        self.rolling_limit.push(0.0);
        self.radius.push(radius);
        self.mass.push(mass);
        self.material.push(material as u16);
        self.tag.push(tag);
        self.id.push(self.next_id);
        self.next_id += 1;
        Ok(self.len() - 1)
    }

    /// Moment of inertia of particle i, `2/5 m r²`.
    #[inline]
    pub fn inertia(&self, i: usize) -> f64 {
        0.4 * self.mass[i] * self.radius[i] * self.radius[i]
    }

    /// Keeps only the particles for which `keep(i)` is true (order preserved).
    pub fn retain(&mut self, keep: &[bool]) {
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            v.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        filter(&mut self.position, keep);
        filter(&mut self.velocity, keep);
        filter(&mut self.omega, keep);
        filter(&mut self.force, keep);
        filter(&mut self.torque, keep);
        filter(&mut self.rolling_limit, keep);
        filter(&mut self.radius, keep);
        filter(&mut self.mass, keep);
        filter(&mut self.material, keep);
        filter(&mut self.tag, keep);
        filter(&mut self.id, keep);
    }

    /// Reorders the particles: the new particle `k` is the old `order[k]` (a permutation).
    pub fn permute(&mut self, order: &[usize]) {
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
            *v = order.iter().map(|&k| v[k]).collect();
        }
        apply(&mut self.position, order);
        apply(&mut self.velocity, order);
        apply(&mut self.omega, order);
        apply(&mut self.force, order);
        apply(&mut self.torque, order);
        apply(&mut self.rolling_limit, order);
        apply(&mut self.radius, order);
        apply(&mut self.mass, order);
        apply(&mut self.material, order);
        apply(&mut self.tag, order);
        apply(&mut self.id, order);
    }

    /// Total translational + rotational kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.len())
            .map(|i| {
                0.5 * self.mass[i] * self.velocity[i].norm_squared()
                    + 0.5 * self.inertia(i) * self.omega[i].norm_squared()
            })
            .sum()
    }

    /// Smallest and largest radius (zeros when empty).
    pub fn radius_range(&self) -> (f64, f64) {
        let lo = self.radius.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self.radius.iter().copied().fold(0.0, f64::max);
        if self.is_empty() {
            (0.0, 0.0)
        } else {
            (lo, hi)
        }
    }
}
