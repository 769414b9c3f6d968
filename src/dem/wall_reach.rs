//! Which particles may reach a plane wall before the next neighbour build: the gather then
//! tests the walls only for those (a bed's interior is far from every wall, and testing each
//! wall for each particle every step was a sixth of the gather's instructions). With them,
//! which particles the gather must visit at all: one that may touch no wall, has no mesh
//! triangle near and receives no block-crossing share keeps the force the kernel left.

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
    /// Per particle: [`NEAR`] and/or [`BUSY`].
    flags: Vec<u8>,
}

/// May touch a wall.
const NEAR: u8 = 1;
/// Needs the gather: near a wall, or `elsewhere` said so.
const BUSY: u8 = 2;

impl WallReach {
    /// Makes the flags valid for particles at `spheres` (the positions of the coming force
    /// evaluation), recomputing them if anything they depend on changed. Between neighbour
    /// builds a particle moves less than half the skin from where the list was built, so
    /// from any position in that time it moves less than a skin until the next build: a
    /// particle further than its radius, the gap and a skin from every wall cannot reach
    /// one before the flags are recomputed. `elsewhere(i)`: particle `i` needs the gather
    /// for another reason that holds until the next build (mesh triangles near, shares).
    pub fn refresh(
        &mut self,
        spheres: &[Sphere],
        walls: &[PlaneWall],
        gap: f64,
        skin: f64,
        builds: u64,
        elsewhere: impl Fn(usize) -> bool + Sync,
    ) {
        let same_walls = self.walls.len() == walls.len()
            && self
                .walls
                .iter()
                .zip(walls)
                .all(|(&(p, n), w)| p == w.point && n == w.normal);
        if same_walls
            && self.flags.len() == spheres.len()
            && self.builds == builds
            && self.skin == skin
            && gap <= self.gap
        {
            return;
        }
        self.walls = walls.iter().map(|w| (w.point, w.normal)).collect();
        (self.gap, self.skin, self.builds) = (gap, skin, builds);
        self.flags.clear();
        spheres
            .par_iter()
            .enumerate()
            .with_min_len(4096)
            .map(|(i, s)| {
                let reach = s.r + gap + skin;
                // Not "all far" rather than "any near": a NaN distance counts as near.
                let near = !walls
                    .iter()
                    .all(|w| (s.x - w.point).dot(&w.normal) >= reach);
                match (near, near || elsewhere(i)) {
                    (true, _) => NEAR | BUSY,
                    (false, true) => BUSY,
                    (false, false) => 0,
                }
            })
            .collect_into_vec(&mut self.flags);
    }

    /// Forgets the flags (after an edit of the particles: a radius may have changed).
    pub fn invalidate(&mut self) {
        self.flags.clear();
    }

    /// Whether particle `i` may touch a wall (false: it certainly touches none).
    #[inline(always)]
    pub fn may_touch(&self, i: usize) -> bool {
        self.flags[i] & NEAR != 0
    }

    /// Whether the gather must visit particle `i` (false: it may touch no wall, and
    /// `elsewhere(i)` was false), besides particles that remember a wall contact.
    #[inline(always)]
    pub fn busy(&self, i: usize) -> bool {
        self.flags[i] & BUSY != 0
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
        w.refresh(&spheres, &floor, gap, skin, 1, |_| false);
        let near: Vec<bool> = (0..4).map(|i| w.may_touch(i)).collect();
        assert_eq!(near, [true, true, false, false]);

        // Any change of what the flags depend on recomputes them.
        let moved = [sphere(1.0), sphere(1.0), sphere(0.0), sphere(1.0)];
        w.refresh(&moved, &floor, gap, skin, 1, |_| false);
        assert!(!w.may_touch(2), "same build, walls, gap and skin: kept");
        w.refresh(&moved, &floor, gap, skin, 2, |_| false);
        assert!(w.may_touch(2), "a new build recomputes");
        let ceiling = [PlaneWall::new(Vec3::new(0.0, 0.0, 1.0), -Vec3::z(), 0)];
        w.refresh(&moved, &ceiling, gap, skin, 2, |_| false);
        assert_eq!(
            (0..4).map(|i| w.may_touch(i)).collect::<Vec<_>>(),
            [true, true, false, true]
        );
        w.refresh(&spheres, &ceiling, 2.0, skin, 2, |_| false);
        assert!((0..4).all(|i| w.may_touch(i)), "a larger gap recomputes");
        w.refresh(&spheres, &floor, gap, skin, 3, |_| false);
        w.refresh(&moved, &floor, gap, skin, 3, |_| false);
        assert!(!w.may_touch(2), "kept: nothing it depends on changed");
        w.invalidate();
        w.refresh(&moved, &floor, gap, skin, 3, |_| false);
        assert!(
            w.may_touch(2) && !w.may_touch(0),
            "recomputed after invalidate"
        );
    }

    #[test]
    fn busy_particles_are_the_near_ones_and_those_named_elsewhere() {
        let floor = [PlaneWall::new(Vec3::zeros(), Vec3::z(), 0)];
        let spheres = [sphere(0.003), sphere(1.0), sphere(1.0)];
        let mut w = WallReach::default();
        w.refresh(&spheres, &floor, 1e-4, 1e-3, 1, |i| i == 2);
        let busy: Vec<bool> = (0..3).map(|i| w.busy(i)).collect();
        assert_eq!(busy, [true, false, true]);
        assert!(!w.may_touch(2), "busy for its shares, not near a wall");
        // The reasons elsewhere hold until the next build: a new build asks again.
        w.refresh(&spheres, &floor, 1e-4, 1e-3, 2, |_| false);
        assert!(!w.busy(2));
    }
}
