//! Wall and mesh contacts of one particle (found, deduplicated per smooth surface, their
//! histories carried), and the boundaries' force records.

use super::Simulation;
use crate::dem::contact::{
    self, ContactGeometry, LawConstants,
    rolling::{rolling_limit, rolling_torque},
};
use crate::dem::kernel::{Motion, Sphere};
use crate::dem::mesh::Vec3;
use crate::dem::neighbor::NeighborList;
use crate::dem::particles::Particles;
use crate::dem::simulation::WALL_SLOTS;
use crate::dem::surface::{MovingMesh, PlaneWall, closest_point_on_triangle};
use crate::dem::wall_reach::WallReach;

/// One wall or triangle contact remembered by a particle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WallSlot {
    /// Which boundary: `PLANE | wall` or `(mesh << 32) | triangle`.
    pub key: u64,
    /// Tangential displacement, m.
    pub history: Vec3,
    /// Force on the boundary in the last step, N.
    pub force: Vec3,
    /// Contact point, m.
    pub point: Vec3,
}

pub(super) const PLANE: u64 = 1 << 63;
pub(super) const EMPTY: WallSlot = WallSlot {
    key: u64::MAX,
    history: Vec3::new(0.0, 0.0, 0.0),
    force: Vec3::new(0.0, 0.0, 0.0),
    point: Vec3::new(0.0, 0.0, 0.0),
};

/// What a particle's wall or triangle contact gave its boundary in the last step, as the
/// gather lists it for the boundary sums.
#[derive(Debug, Clone, Copy)]
pub(super) struct BoundaryForce {
    pub(super) key: u64,
    pub(super) force: Vec3,
    pub(super) point: Vec3,
}

impl Simulation {
    /// The force records of walls and meshes (total, torque, per triangle), summed in
    /// particle order (deterministic) from the gather's lists.
    pub(super) fn record_boundary_forces(&mut self) {
        // From the gather's lists: the particles' slot arrays are cold by now, and few have any.
        for w in &mut self.walls {
            w.force = Vec3::zeros();
        }
        for m in &mut self.meshes {
            m.force = Vec3::zeros();
            m.torque = Vec3::zeros();
            m.triangle_force.iter_mut().for_each(|f| *f = Vec3::zeros());
        }
        for s in self.scratch.boundary_forces.iter().flatten() {
            if s.key & PLANE != 0 {
                self.walls[(s.key & !PLANE) as usize].force += s.force;
            } else {
                let m = &mut self.meshes[(s.key >> 32) as usize];
                m.force += s.force;
                m.torque += (s.point - m.torque_reference).cross(&s.force);
                m.triangle_force[(s.key & 0xffff_ffff) as usize] += s.force;
            }
        }
    }
}

/// A candidate wall/triangle contact found for one particle.
#[derive(Clone, Copy)]
struct Touch {
    key: u64,
    point: Vec3,
    dist: f64,
    face: bool,
    velocity: Vec3,
    material: u16,
}

/// What wall and mesh contacts read besides the particle.
pub(super) struct Boundaries<'a> {
    /// Law constants per material pair, `laws[a * n_mat + b]` (the kernel's table): a wall
    /// contact would otherwise take three square roots per step to remake its factors.
    pub(super) laws: &'a [LawConstants],
    pub(super) n_mat: usize,
    /// Which particles may touch a wall.
    pub(super) reach: &'a WallReach,
    pub(super) walls: &'a [PlaneWall],
    pub(super) meshes: &'a [MovingMesh],
    pub(super) nl: &'a NeighborList,
    /// Increment of the tangential springs, s.
    pub(super) dt: f64,
    /// Largest JKR cut-off gap, m.
    pub(super) gap: f64,
}

impl Boundaries<'_> {
    /// True when particle `i` (its record `s`, `count` remembered wall contacts) is near no
    /// wall or mesh and remembers none: the common case inside a bed, decided inline so
    /// that [`Boundaries::contacts`] can stay out of line and the gather small.
    #[inline(always)]
    pub(super) fn nothing_near(&self, i: usize, s: &Sphere, count: u8) -> bool {
        // Attraction may act across a small gap: look a little beyond touching.
        let range = s.r + self.gap;
        count == 0
            && self.nl.triangles(i).is_empty()
            && (!self.reach.may_touch(i)
                || self
                    .walls
                    .iter()
                    .all(|wall| (s.x - wall.point).dot(&wall.normal) >= range))
    }

    /// Wall and mesh contacts of particle `i`: finds them (one per smooth surface), carries
    /// histories, adds forces, torques and (implicit rolling) rolling limits to `sums`,
    /// records the reaction in `slots`. Returns the worst overlap ratio.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn contacts(
        &self,
        i: usize,
        s: &Sphere,
        m: &Motion,
        p: &Particles,
        slots: &mut [WallSlot; WALL_SLOTS],
        count: &mut u8,
        (force, torque, rolling): (&mut Vec3, &mut Vec3, &mut f64),
    ) -> f64 {
        let (x, r, velocity, omega) = (s.x, s.r, m.v, m.w);
        let mat = p.material[i] as usize;
        let range = r + self.gap;
        let cands = self.nl.triangles(i);
        let mut touches: [Option<Touch>; 16] = [None; 16];
        let mut nt = 0usize;
        for (w, wall) in self.walls.iter().enumerate() {
            let dist = (x - wall.point).dot(&wall.normal);
            if dist < range && nt < touches.len() {
                touches[nt] = Some(Touch {
                    key: PLANE | w as u64,
                    point: x - wall.normal * dist,
                    dist,
                    face: true,
                    velocity: Vec3::zeros(),
                    material: wall.material,
                });
                nt += 1;
            }
        }
        let mut start = 0;
        while start < cands.len() {
            // One mesh at a time: a smooth surface gives one contact per local distance minimum.
            let mesh_id = cands[start].mesh;
            let mut end = start;
            while end < cands.len() && cands[end].mesh == mesh_id {
                end += 1;
            }
            let mesh = &self.meshes[mesh_id as usize];
            let first = nt;
            for c in &cands[start..end] {
                let [a, b, cc] = mesh.mesh.corners(c.triangle as usize);
                let (q, face) = closest_point_on_triangle(&x, &a, &b, &cc);
                let dist = (x - q).norm();
                if dist < range && nt < touches.len() {
                    touches[nt] = Some(Touch {
                        key: ((mesh_id as u64) << 32) | c.triangle as u64,
                        point: q,
                        dist,
                        face,
                        velocity: mesh.velocity(),
                        material: mesh.material,
                    });
                    nt += 1;
                }
            }
            dedupe_mesh_touches(&mut touches[first..nt], mesh, r);
            start = end;
        }

        // Carry histories: same key first, else inherit from a vanished contact on the same mesh
        // (a particle sliding across a shared edge keeps its spring).
        // Slots past `count` are empty: only the used ones are copied (the slot arrays are cold;
        // the gather prefetches them), one by one over the fixed slot count, so that the copy
        // stays inline instead of a call into the C library's memcpy.
        let old_n = *count as usize;
        let mut old = [EMPTY; WALL_SLOTS];
        for k in 0..WALL_SLOTS {
            if k < old_n {
                old[k] = slots[k];
            }
        }
        let mut used = [false; WALL_SLOTS];
        let mut new_n = 0usize;
        let mut worst: f64 = 0.0;
        for t in touches[..nt].iter().flatten() {
            let mut hist = Vec3::zeros();
            if let Some(k) = (0..old_n).find(|&k| !used[k] && old[k].key == t.key) {
                used[k] = true;
                hist = old[k].history;
            } else if t.key & PLANE == 0
                && let Some(k) = (0..old_n).find(|&k| {
                    !used[k]
                        && old[k].key & PLANE == 0
                        && old[k].key >> 32 == t.key >> 32
                        && !touches[..nt].iter().flatten().any(|u| u.key == old[k].key)
                })
            {
                used[k] = true;
                hist = old[k].history;
            }
            let n = (x - t.point) / t.dist.max(1e-300);
            let delta = r - t.dist;
            let arm = t.dist;
            let v_rel = velocity - (omega * arm).cross(&n) - t.velocity;
            let g = ContactGeometry {
                overlap: delta,
                normal: n,
                relative_velocity: v_rel,
                r_star: r,
                // The record's copy of the mass: the particle array is cold here.
                m_star: m.m,
            };
            let lc = &self.laws[mat * self.n_mat + t.material as usize];
            if let Some(c) = contact::law_force(lc, &g, &mut hist, self.dt) {
                *force += c.force;
                let mu_r = lc.pair.rolling_friction;
                if lc.rolling.is_implicit() {
                    *torque += -n.cross(&c.tangential) * arm;
                    *rolling += rolling_limit(mu_r, c.repulsive_normal, arm);
                } else {
                    *torque += -n.cross(&c.tangential) * arm
                        + rolling_torque(mu_r, c.repulsive_normal, arm, &omega);
                }
                worst = worst.max(delta / r);
                if new_n < WALL_SLOTS {
                    slots[new_n] = WallSlot {
                        key: t.key,
                        history: hist,
                        force: -c.force,
                        point: t.point,
                    };
                    new_n += 1;
                }
            }
        }
        for s in slots.iter_mut().take(old_n).skip(new_n) {
            *s = EMPTY;
        }
        *count = new_n as u8;
        worst
    }
}

/// Keeps one contact per local distance minimum of one mesh. An edge or vertex point q is
/// a true minimum only if every triangle containing q also finds q as its closest point; if
/// some triangle containing q has a closer point elsewhere, that triangle's own contact is
/// the minimum and q is dropped. Contacts at coinciding points are kept once. This is what
/// stops a sphere on a shared edge, a shared vertex or near a convex corner from being
/// pushed twice.
fn dedupe_mesh_touches(touches: &mut [Option<Touch>], mesh: &MovingMesh, radius: f64) {
    if touches.len() < 2 {
        return;
    }
    touches.sort_by(|a, b| {
        let (a, b) = (
            a.as_ref().map(|t| (!t.face, t.dist)),
            b.as_ref().map(|t| (!t.face, t.dist)),
        );
        a.partial_cmp(&b).unwrap_or(std::cmp::Ordering::Equal)
    });
    let eps = 1e-9 + 1e-7 * radius;
    // The touches as found (all present on entry), on the stack: this runs for most
    // particles near a mesh every step.
    let mut found = [None; 16];
    for (k, f) in found.iter_mut().enumerate() {
        // One by one, to stay inline (see `contacts`).
        if let Some(t) = touches.get(k) {
            *f = *t;
        }
    }
    let all = found[..touches.len()].iter().flatten();
    for k in 0..touches.len() {
        let Some(t) = touches[k] else { continue };
        let duplicate = touches[..k]
            .iter()
            .flatten()
            .any(|kept| (kept.point - t.point).norm() <= eps);
        let not_minimum = !t.face
            && all.clone().any(|u| {
                if (u.point - t.point).norm() <= eps {
                    return false;
                }
                let [a, b, c] = mesh.mesh.corners((u.key & 0xffff_ffff) as usize);
                let (q, _) = closest_point_on_triangle(&t.point, &a, &b, &c);
                (q - t.point).norm() <= eps
            });
        if duplicate || not_minimum {
            touches[k] = None;
        }
    }
}
