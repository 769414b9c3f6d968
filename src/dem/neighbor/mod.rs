//! Cell grid + Verlet list with a skin. Pair rows are sorted, so tangential histories are
//! carried from one build to the next by lookup; triangles are binned in the same grid.

use crate::dem::kernel::Sphere;
use crate::dem::mesh::Vec3;
use crate::dem::surface::MovingMesh;
use rayon::prelude::*;

/// The pair kernel takes rows in blocks of this many particles. A pair whose second
/// particle lies in the first one's block is added to both particles there and then; only
/// pairs that cross a block boundary leave a share for the gather ([`NeighborList::cross_shares`]).
/// Blocks depend on the particle count only, so sums do not depend on the thread count.
pub const ROW_BLOCK: usize = 2048;

/// One past the last row of the block that holds row `i` (of `n`).
#[inline]
pub fn block_end(i: usize, n: usize) -> usize {
    ((i / ROW_BLOCK + 1) * ROW_BLOCK).min(n)
}

/// What the pair kernel reads of the list, and the histories it updates.
pub(crate) struct KernelView<'a> {
    pub row_start: &'a [u32],
    pub pair_i: &'a [u32],
    pub pair_j: &'a [u32],
    pub cross_slot: &'a [u32],
    pub block_slot_start: &'a [u32],
    pub history: &'a mut [Vec3],
}

/// A triangle of one mesh, as a neighbour-list candidate.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct TriangleRef {
    /// Mesh index.
    pub mesh: u32,
    /// Triangle index in that mesh.
    pub triangle: u32,
}

/// Verlet list of particle pairs (i < j) and particle–triangle candidates.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct NeighborList {
    /// Extra search distance beyond touching, m. Must exceed the JKR cut-off gap.
    pub skin: f64,
    row_start: Vec<u32>,
    /// First particle of each pair.
    pub pair_i: Vec<u32>,
    /// Second particle of each pair (j > i).
    pub pair_j: Vec<u32>,
    /// Tangential displacement of each pair, m.
    pub history: Vec<Vec3>,
    /// Unused since the kernel adds in-block pairs directly (kept empty so the checkpoint
    /// layout is unchanged).
    rev_start: Vec<u32>,
    rev_pair: Vec<u32>,
    /// The share slots each particle receives as the second of block-crossing pairs, in
    /// pair order (`cross_slot_of[cross_start[j]..cross_start[j + 1]]`). This and the next
    /// two are derived from the pairs, so not stored: rebuilt after a load or a build.
    #[serde(skip)]
    cross_start: Vec<u32>,
    #[serde(skip)]
    cross_slot_of: Vec<u32>,
    /// Share slot of each pair (`u32::MAX` for a pair within one block). Slots are grouped
    /// by the first particle's block, and within a block ordered by second particle, so a
    /// kernel task writes its own slice and the gather reads each block's slice in order.
    #[serde(skip)]
    cross_slot: Vec<u32>,
    /// First share slot of each row block (blocks + 1 entries).
    #[serde(skip)]
    block_slot_start: Vec<u32>,
    tri_start: Vec<u32>,
    tri_candidates: Vec<TriangleRef>,
    reference_position: Vec<Vec3>,
    reference_mesh_displacement: Vec<Vec3>,
    built: bool,
    /// Number of builds so far (a statistic).
    pub builds: u64,
    // Buffers of the previous build, reused by the next (not part of the state).
    #[serde(skip)]
    spare_row_start: Vec<u32>,
    #[serde(skip)]
    spare_pair_i: Vec<u32>,
    #[serde(skip)]
    spare_pair_j: Vec<u32>,
    #[serde(skip)]
    spare_history: Vec<Vec3>,
}

impl NeighborList {
    /// An empty list with the given skin.
    pub fn new(skin: f64) -> Self {
        NeighborList {
            skin,
            ..Default::default()
        }
    }

    /// Forces a rebuild at the next check (after particles were added or removed).
    pub fn invalidate(&mut self) {
        self.built = false;
    }

    /// Drops every stored history (after particles were removed and indices shifted).
    pub fn clear(&mut self) {
        let skin = self.skin;
        let builds = self.builds;
        *self = NeighborList::new(skin);
        self.builds = builds;
    }

    /// Pair indices whose first particle is `i`.
    #[inline]
    pub fn row(&self, i: usize) -> std::ops::Range<usize> {
        self.row_start[i] as usize..self.row_start[i + 1] as usize
    }

    /// Start of each particle's row in the pair arrays (length particles + 1 once built).
    #[inline]
    pub fn row_starts(&self) -> &[u32] {
        &self.row_start
    }

    /// The pair kernel's view: row starts, second particles, share slots of the pairs and
    /// first slots of the blocks (valid after [`NeighborList::ensure_cross`]), with the histories
    /// mutable alongside.
    pub(crate) fn kernel_view(&mut self) -> KernelView<'_> {
        KernelView {
            row_start: &self.row_start,
            pair_i: &self.pair_i,
            pair_j: &self.pair_j,
            cross_slot: &self.cross_slot,
            block_slot_start: &self.block_slot_start,
            history: &mut self.history,
        }
    }

    /// Share slots of the pairs whose second particle is `i` and whose first particle lies
    /// in another row block (see [`ROW_BLOCK`]), in pair order. Valid after
    /// [`NeighborList::ensure_cross`].
    #[inline]
    pub fn cross_shares(&self, i: usize) -> &[u32] {
        &self.cross_slot_of[self.cross_start[i] as usize..self.cross_start[i + 1] as usize]
    }

    /// Number of block-crossing pairs (share slots). Valid after [`NeighborList::ensure_cross`].
    pub(crate) fn cross_count(&self) -> usize {
        self.cross_slot_of.len()
    }

    /// Builds the block-crossing share slots if they are missing (after a load or a build).
    pub fn ensure_cross(&mut self, n: usize) {
        if self.cross_start.len() == n + 1 {
            return;
        }
        let (i, j) = (&self.pair_i, &self.pair_j);
        let crossing: Vec<u32> = (0..j.len() as u32)
            .filter(|&k| j[k as usize] as usize >= block_end(i[k as usize] as usize, n))
            .collect();
        // By second particle (pair order within one): the order the gather sums them in.
        let second: Vec<usize> = crossing.iter().map(|&k| j[k as usize] as usize).collect();
        let (start, order) = counting_sort(&second, n);
        let by_second: Vec<u32> = order.iter().map(|&c| crossing[c as usize]).collect();
        // Slots: that order, grouped (stably) by the block of the first particle.
        let writer: Vec<usize> = by_second
            .iter()
            .map(|&k| i[k as usize] as usize / ROW_BLOCK)
            .collect();
        let (block_slot_start, by_block) = counting_sort(&writer, n.div_ceil(ROW_BLOCK));
        let mut slot_of = vec![0u32; by_second.len()];
        let mut cross_slot = vec![u32::MAX; j.len()];
        for (slot, &r) in by_block.iter().enumerate() {
            slot_of[r as usize] = slot as u32;
            cross_slot[by_second[r as usize] as usize] = slot as u32;
        }
        self.cross_start = start;
        self.cross_slot_of = slot_of;
        self.cross_slot = cross_slot;
        self.block_slot_start = block_slot_start;
    }

    /// Triangle candidates of particle `i`, sorted by mesh then triangle.
    #[inline]
    pub fn triangles(&self, i: usize) -> &[TriangleRef] {
        &self.tri_candidates[self.tri_start[i] as usize..self.tri_start[i + 1] as usize]
    }

    /// Number of stored pairs.
    pub fn pair_count(&self) -> usize {
        self.pair_i.len()
    }

    /// Positions at the last build, when there is a valid build for `particles` particles.
    pub(crate) fn reference_positions(&self, particles: usize) -> Option<&[Vec3]> {
        (self.built && self.reference_position.len() == particles)
            .then_some(&self.reference_position[..])
    }

    /// Whether the list must be rebuilt: some pair or particle–triangle distance may have
    /// closed by more than `margin` (skin minus the largest cut-off gap) since the build.
    /// `moved` is the largest displacement of any of the `n` particles since the build
    /// (`None`: no valid build), computed by the caller in its own pass.
    pub(crate) fn needs_rebuild_after(
        &self,
        moved: Option<f64>,
        n: usize,
        meshes: &[MovingMesh],
        margin: f64,
    ) -> bool {
        let Some(max_p) = moved else { return true };
        if !self.built || self.reference_position.len() != n {
            return true;
        }
        let max_m = meshes
            .iter()
            .zip(&self.reference_mesh_displacement)
            .map(|(m, r)| (m.displacement - r).norm())
            .fold(0.0, f64::max);
        2.0 * max_p > margin || max_p + max_m > margin
    }

    /// Rebuilds pairs (carrying histories over) and triangle candidates for the particles
    /// `spheres` (the positions of the coming force evaluation).
    /// `avx2`: scan on the AVX2 path (only where the processor has AVX2).
    pub(crate) fn build(&mut self, spheres: &[Sphere], meshes: &[MovingMesh], avx2: bool) {
        let n = spheres.len();
        let r_max = spheres.iter().fold(0.0, |a: f64, s| a.max(s.r));
        let skin = self.skin;
        let grid = Grid::new(spheres, 2.0 * r_max + skin);
        let cell_of: Vec<usize> = spheres.iter().map(|s| grid.cell_index(&s.x)).collect();
        let (cell_start, cell_items) = counting_sort(&cell_of, grid.cell_count());

        // The spheres in cell order, one array per coordinate: a strip of cells is then a
        // contiguous run that the scan reads four candidates at a time.
        let cells = CellOrder::new(spheres, &cell_items);

        // Pairs within touching distance plus skin, j > i, each row sorted by j. Rows are
        // found in blocks (one buffer per block, not per row) and concatenated in order.
        const BLOCK: usize = 512;
        let blocks: Vec<(Vec<u32>, Vec<u32>)> = (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let rows = Rows {
                    grid: &grid,
                    cell_start: &cell_start,
                    cells: &cells,
                    spheres,
                    skin,
                };
                let (i0, i1) = (b * BLOCK, ((b + 1) * BLOCK).min(n));
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    // SAFETY: `avx2` is set only where the processor has AVX2.
                    return unsafe { rows.find_avx2(i0, i1) };
                }
                rows.find::<false>(i0, i1)
            })
            .collect();

        let total: usize = blocks.iter().map(|b| b.0.len()).sum();
        let mut row_start = std::mem::take(&mut self.spare_row_start);
        let mut pair_i = std::mem::take(&mut self.spare_pair_i);
        let mut pair_j = std::mem::take(&mut self.spare_pair_j);
        row_start.clear();
        pair_i.clear();
        pair_j.clear();
        row_start.reserve(n + 1);
        pair_i.reserve(total);
        pair_j.reserve(total);
        row_start.push(0u32);
        let mut i = 0u32;
        for (js, ends) in &blocks {
            let offset = pair_j.len() as u32;
            let mut prev = 0u32;
            for &e in ends {
                pair_i.extend(std::iter::repeat_n(i, (e - prev) as usize));
                row_start.push(offset + e);
                prev = e;
                i += 1;
            }
            pair_j.extend_from_slice(js);
        }

        // Carry tangential histories: indices are stable between builds (particles are only
        // appended; removal clears the list), and old rows are sorted by j.
        let old_rows = self.row_start.len().saturating_sub(1);
        let mut history = std::mem::take(&mut self.spare_history);
        history.clear();
        history.resize(pair_j.len(), Vec3::zeros());
        // A merge of each new row with its old one (both ascending in j), in chunks of pairs.
        const CARRY: usize = 4096;
        history
            .par_chunks_mut(CARRY)
            .enumerate()
            .for_each(|(c, h)| {
                let p0 = c * CARRY;
                let (pi, pj) = (&pair_i[p0..p0 + h.len()], &pair_j[p0..p0 + h.len()]);
                // The old row of the current new row: next candidate `k`, row end `end`.
                let (mut row, mut k, mut end) = (u32::MAX, 0, 0);
                for ((h, &i), &j) in h.iter_mut().zip(pi).zip(pj) {
                    if i != row {
                        row = i;
                        (k, end) = if (i as usize) < old_rows {
                            let i = i as usize;
                            (self.row_start[i] as usize, self.row_start[i + 1] as usize)
                        } else {
                            (0, 0)
                        };
                    }
                    while k < end && self.pair_j[k] < j {
                        k += 1;
                    }
                    if k < end && self.pair_j[k] == j {
                        *h = self.history[k];
                    }
                }
            });

        // Triangles binned into every cell their box (grown by the largest contact range)
        // touches; a particle then only looks in its own cell.
        let reach = r_max + skin;
        let mut tri_cells: Vec<(usize, TriangleRef)> = Vec::new();
        let mut boxes: Vec<Vec<(Vec3, Vec3)>> = Vec::with_capacity(meshes.len());
        for (m, mesh) in meshes.iter().enumerate() {
            let mut mb = Vec::with_capacity(mesh.mesh.len());
            for t in 0..mesh.mesh.len() {
                let [a, b, c] = mesh.mesh.corners(t);
                let lo = a.inf(&b).inf(&c);
                let hi = a.sup(&b).sup(&c);
                mb.push((lo, hi));
                let glo = lo.add_scalar(-reach);
                let ghi = hi.add_scalar(reach);
                if let Some((l, h)) = grid.cell_range(&glo, &ghi) {
                    for z in l[2]..=h[2] {
                        for y in l[1]..=h[1] {
                            for x in l[0]..=h[0] {
                                tri_cells.push((
                                    grid.flat(x, y, z),
                                    TriangleRef {
                                        mesh: m as u32,
                                        triangle: t as u32,
                                    },
                                ));
                            }
                        }
                    }
                }
            }
            boxes.push(mb);
        }
        tri_cells.sort_unstable();
        let cell_keys: Vec<usize> = tri_cells.iter().map(|c| c.0).collect();
        let tri_cell_start = cell_bounds(&cell_keys, grid.cell_count());
        let cand_rows: Vec<Vec<TriangleRef>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let c = cell_of[i];
                let range = tri_cell_start[c]..tri_cell_start[c + 1];
                if range.is_empty() {
                    return Vec::new();
                }
                let p = spheres[i].x;
                let reach_i = spheres[i].r + skin;
                tri_cells[range]
                    .iter()
                    .map(|&(_, t)| t)
                    .filter(|t| {
                        let (lo, hi) = boxes[t.mesh as usize][t.triangle as usize];
                        let d = (lo - p).sup(&(p - hi)).sup(&Vec3::zeros());
                        d.norm_squared() <= reach_i * reach_i
                    })
                    .collect()
            })
            .collect();
        let mut tri_start = Vec::with_capacity(n + 1);
        tri_start.push(0u32);
        let mut tri_candidates = Vec::new();
        for row in cand_rows {
            tri_candidates.extend(row);
            tri_start.push(tri_candidates.len() as u32);
        }

        // The old arrays become next build's buffers.
        self.spare_row_start = std::mem::replace(&mut self.row_start, row_start);
        self.spare_pair_i = std::mem::replace(&mut self.pair_i, pair_i);
        self.spare_pair_j = std::mem::replace(&mut self.pair_j, pair_j);
        self.spare_history = std::mem::replace(&mut self.history, history);
        self.rev_start = Vec::new();
        self.rev_pair = Vec::new();
        self.cross_start.clear();
        self.tri_start = tri_start;
        self.tri_candidates = tri_candidates;
        self.reference_position.clear();
        self.reference_position.extend(spheres.iter().map(|s| s.x));
        self.reference_mesh_displacement = meshes.iter().map(|m| m.displacement).collect();
        self.built = true;
        self.builds += 1;
    }
}

/// Start offsets of each key's run in a sorted key list (len = key_count + 1).
fn cell_bounds(sorted_keys: &[usize], key_count: usize) -> Vec<usize> {
    let mut start = vec![0usize; key_count + 1];
    for &k in sorted_keys {
        start[k + 1] += 1;
    }
    for c in 0..key_count {
        start[c + 1] += start[c];
    }
    start
}

/// Groups item indices by key: returns (start offsets, items), items ascending within a key.
fn counting_sort(keys: &[usize], key_count: usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; key_count + 1];
    for &k in keys {
        start[k + 1] += 1;
    }
    for c in 0..key_count {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut items = vec![0u32; keys.len()];
    for (i, &k) in keys.iter().enumerate() {
        items[fill[k] as usize] = i as u32;
        fill[k] += 1;
    }
    (start, items)
}

/// A uniform grid over the particles' bounding box.
struct Grid {
    origin: Vec3,
    inv_cell: f64,
    dims: [usize; 3],
}

impl Grid {
    fn new(points: &[Sphere], min_cell: f64) -> Self {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for p in points {
            lo = lo.inf(&p.x);
            hi = hi.sup(&p.x);
        }
        if points.is_empty() {
            lo = Vec3::zeros();
            hi = Vec3::zeros();
        }
        let mut cell = min_cell.max(1e-12);
        // Cap the cell count for sparse systems (particles spread over a large box).
        let cap = (8 * points.len()).max(4096) as f64;
        loop {
            let ext = (hi - lo) / cell;
            let count = (ext.x.floor() + 1.0) * (ext.y.floor() + 1.0) * (ext.z.floor() + 1.0);
            if count <= cap {
                break;
            }
            cell *= 1.26;
        }
        let ext = (hi - lo) / cell;
        let dims = [ext.x as usize + 1, ext.y as usize + 1, ext.z as usize + 1];
        Grid {
            origin: lo,
            inv_cell: 1.0 / cell,
            dims,
        }
    }

    fn cell_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    #[inline]
    fn coord(&self, v: f64, o: f64, d: usize) -> usize {
        (((v - o) * self.inv_cell).max(0.0) as usize).min(d - 1)
    }

    fn cell_coords(&self, p: &Vec3) -> (usize, usize, usize) {
        (
            self.coord(p.x, self.origin.x, self.dims[0]),
            self.coord(p.y, self.origin.y, self.dims[1]),
            self.coord(p.z, self.origin.z, self.dims[2]),
        )
    }

    #[inline]
    fn flat(&self, x: usize, y: usize, z: usize) -> usize {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    fn cell_index(&self, p: &Vec3) -> usize {
        let (x, y, z) = self.cell_coords(p);
        self.flat(x, y, z)
    }

    /// Cells overlapped by the box [lo, hi], or None if it misses the grid.
    fn cell_range(&self, lo: &Vec3, hi: &Vec3) -> Option<([usize; 3], [usize; 3])> {
        let mut l = [0usize; 3];
        let mut h = [0usize; 3];
        for k in 0..3 {
            let o = self.origin[k];
            let top = o + self.dims[k] as f64 / self.inv_cell;
            if hi[k] < o || lo[k] > top {
                return None;
            }
            l[k] = self.coord(lo[k], o, self.dims[k]);
            h[k] = self.coord(hi[k], o, self.dims[k]);
        }
        Some((l, h))
    }
}

mod scan;
#[cfg(test)]
mod tests;

use scan::{CellOrder, Rows};
