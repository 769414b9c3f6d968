//! Which particles may reach a plane wall before the next neighbour build: the gather then
//! tests the walls only for those (a bed's interior is far from every wall, and testing each
//! wall for each particle every step was a sixth of the gather's instructions).

use crate::dem::kernel::Sphere;
use crate::dem::mesh::Vec3;
use crate::dem::surface::PlaneWall;
use rayon::prelude::*;

/// Flags per particle, valid for the walls, cut-off gap, skin and neighbour build they were
/// computed for.
#[derive(Debug, Clone, Default)]
pub(crate) struct WallReach {
    /// (point, normal) of each wall.
    walls: Vec<(Vec3, Vec3)>,
    gap: f64,
    skin: f64,
    builds: u64,
    near: Vec<bool>,
}

impl WallReach {
    /// Makes the flags valid for particles at `spheres` (the positions of the coming force
    /// evaluation), recomputing them if anything they depend on changed. Between neighbour
    /// builds a particle moves less than half the skin from where the list was built, so
    /// from any position in that time it moves less than a skin until the next build: a
    /// particle further than its radius, the gap and a skin from every wall cannot reach
    /// one before the flags are recomputed.
    pub fn refresh(
        &mut self,
        spheres: &[Sphere],
        walls: &[PlaneWall],
        gap: f64,
        skin: f64,
        builds: u64,
    ) {
        let same_walls = self.walls.len() == walls.len()
            && self
                .walls
                .iter()
                .zip(walls)
                .all(|(&(p, n), w)| p == w.point && n == w.normal);
        if same_walls
            && self.near.len() == spheres.len()
            && self.builds == builds
            && self.skin == skin
            && gap <= self.gap
        {
            return;
        }
        self.walls = walls.iter().map(|w| (w.point, w.normal)).collect();
        (self.gap, self.skin, self.builds) = (gap, skin, builds);
        self.near.clear();
        spheres
            .par_iter()
            .with_min_len(4096)
            .map(|s| {
                let reach = s.r + gap + skin;
                // Not "all far" rather than "any near": a NaN distance counts as near.
                !walls
                    .iter()
                    .all(|w| (s.x - w.point).dot(&w.normal) >= reach)
            })
            .collect_into_vec(&mut self.near);
    }

    /// Forgets the flags (after an edit of the particles: a radius may have changed).
    pub fn invalidate(&mut self) {
        self.near.clear();
    }

    /// Whether particle `i` may touch a wall (false: it certainly touches none).
    #[inline(always)]
    pub fn may_touch(&self, i: usize) -> bool {
        self.near[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(z: f64) -> Sphere {
        Sphere {
            x: Vec3::new(0.0, 0.0, z),
            r: 0.004,
        }
    }

    #[test]
    fn only_particles_within_radius_gap_and_skin_are_near() {
        let floor = [PlaneWall::new(Vec3::zeros(), Vec3::z(), 0)];
        let (gap, skin) = (1e-4, 1e-3);
        let reach = 0.004 + gap + skin;
        let spheres = [
            sphere(0.003),
            sphere(reach - 1e-9),
            sphere(reach + 1e-9),
            sphere(1.0),
        ];
        let mut w = WallReach::default();
        w.refresh(&spheres, &floor, gap, skin, 1);
        let near: Vec<bool> = (0..4).map(|i| w.may_touch(i)).collect();
        assert_eq!(near, [true, true, false, false]);

        // Any change of what the flags depend on recomputes them.
        let moved = [sphere(1.0), sphere(1.0), sphere(0.0), sphere(1.0)];
        w.refresh(&moved, &floor, gap, skin, 1);
        assert!(!w.may_touch(2), "same build, walls, gap and skin: kept");
        w.refresh(&moved, &floor, gap, skin, 2);
        assert!(w.may_touch(2), "a new build recomputes");
        let ceiling = [PlaneWall::new(Vec3::new(0.0, 0.0, 1.0), -Vec3::z(), 0)];
        w.refresh(&moved, &ceiling, gap, skin, 2);
        assert_eq!(
            (0..4).map(|i| w.may_touch(i)).collect::<Vec<_>>(),
            [true, true, false, true]
        );
        w.refresh(&spheres, &ceiling, 2.0, skin, 2);
        assert!((0..4).all(|i| w.may_touch(i)), "a larger gap recomputes");
        w.refresh(&spheres, &floor, gap, skin, 3);
        w.refresh(&moved, &floor, gap, skin, 3);
        assert!(!w.may_touch(2), "kept: nothing it depends on changed");
        w.invalidate();
        w.refresh(&moved, &floor, gap, skin, 3);
        assert!(
            w.may_touch(2) && !w.may_touch(0),
            "recomputed after invalidate"
        );
    }
}
