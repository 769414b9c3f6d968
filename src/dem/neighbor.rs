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

/// Candidates found by a scan, kept without branches: each is written at the end, which
/// advances only for a pair (whether a candidate is one is a coin toss for the predictor).
struct Kept {
    j: [u32; Kept::CAP + 4],
    n: usize,
}

impl Kept {
    /// Candidates held before they move to the row (four more fit: a scan writes four
    /// lanes at a time).
    const CAP: usize = 64;

    fn new() -> Self {
        Kept {
            j: [0; Kept::CAP + 4],
            n: 0,
        }
    }

    fn drain_into(&mut self, js: &mut Vec<u32>) {
        js.extend_from_slice(&self.j[..self.n]);
        self.n = 0;
    }
}

/// What the row search of a build reads.
struct Rows<'a> {
    grid: &'a Grid,
    cell_start: &'a [u32],
    cells: &'a CellOrder,
    spheres: &'a [Sphere],
    skin: f64,
}

impl Rows<'_> {
    /// [`Rows::find`] compiled for AVX2.
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2")]
    unsafe fn find_avx2(&self, i0: usize, i1: usize) -> (Vec<u32>, Vec<u32>) {
        self.find::<true>(i0, i1)
    }

    /// The rows of particles `i0..i1`: their pairs in order and each row's end. `AVX2`: scan
    /// four candidates at a time (only inside [`Rows::find_avx2`]).
    #[inline(always)]
    fn find<const AVX2: bool>(&self, i0: usize, i1: usize) -> (Vec<u32>, Vec<u32>) {
        let (grid, cell_start) = (self.grid, self.cell_start);
        let mut js: Vec<u32> = Vec::with_capacity(8 * (i1 - i0));
        let mut ends: Vec<u32> = Vec::with_capacity(i1 - i0);
        let mut kept = Kept::new();
        for (i, s) in (i0..i1).zip(&self.spheres[i0..i1]) {
            let probe = Probe {
                i: i as u32,
                x: s.x,
                r: s.r,
                skin: self.skin,
            };
            let pi = s.x;
            let row0 = js.len();
            let (cx, cy, cz) = grid.cell_coords(&pi);
            for z in cz.saturating_sub(1)..=(cz + 1).min(grid.dims[2] - 1) {
                for y in cy.saturating_sub(1)..=(cy + 1).min(grid.dims[1] - 1) {
                    let x0 = cx.saturating_sub(1);
                    let x1 = (cx + 1).min(grid.dims[0] - 1);
                    // Cells x0..=x1 of one grid row are adjacent in the sorted items.
                    let (c0, c1) = (grid.flat(x0, y, z), grid.flat(x1, y, z));
                    let strip = cell_start[c0] as usize..cell_start[c1 + 1] as usize;
                    #[cfg(target_arch = "x86_64")]
                    if AVX2 {
                        // SAFETY: AVX2 (`AVX2` is set only in `find_avx2`).
                        unsafe { self.cells.scan_avx2(strip, &probe, &mut kept, &mut js) };
                        continue;
                    }
                    self.cells.scan_scalar(strip, &probe, &mut kept, &mut js);
                }
            }
            kept.drain_into(&mut js);
            js[row0..].sort_unstable();
            ends.push(js.len() as u32);
        }
        (js, ends)
    }
}

/// The particle whose row a scan finds: index, position, radius, and the list's skin.
struct Probe {
    i: u32,
    x: Vec3,
    r: f64,
    skin: f64,
}

/// The spheres in cell order as columns (x, y, z, r) and their indices, each padded by
/// four entries so that a scan may read four candidates past a strip's end.
struct CellOrder {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
    index: Vec<u32>,
}

impl CellOrder {
    fn new(spheres: &[Sphere], cell_items: &[u32]) -> Self {
        let n = cell_items.len() + 4;
        let column = |f: &dyn Fn(&Sphere) -> f64| -> Vec<f64> {
            let mut c = Vec::with_capacity(n);
            c.extend(cell_items.iter().map(|&j| f(&spheres[j as usize])));
            c.extend([0.0; 4]);
            c
        };
        let mut index = Vec::with_capacity(n);
        index.extend_from_slice(cell_items);
        index.extend([0; 4]);
        CellOrder {
            x: column(&|s| s.x.x),
            y: column(&|s| s.x.y),
            z: column(&|s| s.x.z),
            r: column(&|s| s.r),
            index,
        }
    }

    /// Appends to `kept` the candidates of `strip` (positions in cell order) that pair with
    /// the probe: index above its own, closer than the two radii plus the skin, four at a
    /// time. A full `kept` moves to `js`.
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn scan_avx2(
        &self,
        strip: std::ops::Range<usize>,
        probe: &Probe,
        kept: &mut Kept,
        js: &mut Vec<u32>,
    ) {
        // Every read below is within the columns: a strip ends at most at the item count,
        // and the columns hold four more entries.
        if strip.end + 4 <= self.index.len().min(self.x.len()).min(self.y.len())
            && strip.end + 4 <= self.z.len().min(self.r.len())
        {
            let mut k = strip.start;
            while k < strip.end {
                // SAFETY: `k + 4 <= strip.end + 4` entries are readable (checked above),
                // `kept` has room for four more (it is drained at `CAP`), and AVX2 by the
                // function's contract.
                let m = unsafe { avx_scan::pairs4(self, k, strip.end - k, probe, kept) };
                kept.n += m as usize;
                if kept.n >= Kept::CAP {
                    kept.drain_into(js);
                }
                k += 4;
            }
            return;
        }
        self.scan_scalar(strip, probe, kept, js);
    }

    /// [`CellOrder::scan_avx2`] one candidate at a time (the same test, in the same
    /// operations).
    fn scan_scalar(
        &self,
        strip: std::ops::Range<usize>,
        probe: &Probe,
        kept: &mut Kept,
        js: &mut Vec<u32>,
    ) {
        for k in strip {
            let j = self.index[k];
            let d = Vec3::new(self.x[k], self.y[k], self.z[k]) - probe.x;
            let cut = probe.r + self.r[k] + probe.skin;
            kept.j[kept.n] = j;
            kept.n += ((j > probe.i) & (d.norm_squared() < cut * cut)) as usize;
            if kept.n == Kept::CAP {
                kept.drain_into(js);
            }
        }
    }
}

/// The strip scan four candidates at a time, with 128- and 256-bit vectors.
#[cfg(target_arch = "x86_64")]
mod avx_scan {
    use super::{CellOrder, Kept, Probe};
    use std::arch::x86_64::*;

    /// Candidates `k..k + 4` (those of them below `k + left`): writes the indices of the
    /// pairs at the end of `kept` (lowest lane first) and returns how many there are.
    ///
    /// # Safety
    /// Entries `k..k + 4` of every column are readable; `kept.n + 4 <= kept.j.len()`; the
    /// processor has AVX2.
    #[inline(always)]
    pub(super) unsafe fn pairs4(
        c: &CellOrder,
        k: usize,
        left: usize,
        probe: &Probe,
        kept: &mut Kept,
    ) -> u32 {
        let (i, p) = (probe.i, &probe.x);
        // SAFETY: see the function's contract; the rest is lane-wise arithmetic.
        unsafe {
            let load = |v: &Vec<f64>| _mm256_loadu_pd(v.as_ptr().add(k));
            let (x, y, z, r) = (load(&c.x), load(&c.y), load(&c.z), load(&c.r));
            // The scalar scan's operations: (x_j − p), squared and summed x, y, z.
            let dx = _mm256_sub_pd(x, _mm256_set1_pd(p.x));
            let dy = _mm256_sub_pd(y, _mm256_set1_pd(p.y));
            let dz = _mm256_sub_pd(z, _mm256_set1_pd(p.z));
            let dist2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let cut = _mm256_add_pd(
                _mm256_add_pd(_mm256_set1_pd(probe.r), r),
                _mm256_set1_pd(probe.skin),
            );
            let near =
                _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(dist2, _mm256_mul_pd(cut, cut)))
                    as u32;
            let j = _mm_loadu_si128(c.index.as_ptr().add(k).cast());
            // Indices fit in 31 bits (the list's u32 offsets would overflow first).
            let above = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpgt_epi32(
                j,
                _mm_set1_epi32(i as i32),
            ))) as u32;
            let inside = (1u32 << left.min(4)) - 1;
            let m = near & above & inside;
            let lanes = _mm_loadu_si128(crate::dem::PACK4[m as usize].as_ptr().cast());
            let packed = _mm_permutevar_ps(_mm_castsi128_ps(j), lanes);
            _mm_storeu_ps(kept.j.as_mut_ptr().add(kept.n).cast(), packed);
            m.count_ones()
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Pairs (i, j > i) within touching distance plus skin, by testing every pair.
    fn brute_force(spheres: &[Sphere], skin: f64) -> Vec<(u32, u32)> {
        let mut pairs = Vec::new();
        for (i, a) in spheres.iter().enumerate() {
            for (j, b) in spheres.iter().enumerate().skip(i + 1) {
                let cut = a.r + b.r + skin;
                if (a.x - b.x).norm_squared() < cut * cut {
                    pairs.push((i as u32, j as u32));
                }
            }
        }
        pairs
    }

    /// `n` spheres of radius 4–6 mm at random in a cube of side `side`.
    fn cloud(rng: &mut impl Rng, n: usize, side: f64) -> Vec<Sphere> {
        (0..n)
            .map(|_| Sphere {
                x: Vec3::new(rng.random(), rng.random(), rng.random()) * side,
                r: rng.random_range(0.004..0.006),
            })
            .collect()
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_vector_scan_finds_what_the_scalar_scan_finds() {
        if !crate::dem::VectorUnits::Detect.avx2() {
            eprintln!("no AVX2 on this processor: only the portable scan runs here");
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let spheres = cloud(&mut rng, 400, 0.05);
        // Cell order: any permutation will do for the scan.
        let mut order: Vec<u32> = (0..400).collect();
        order.sort_by_key(|&j| ((spheres[j as usize].x.z * 1e4) as i64, j));
        let cells = CellOrder::new(&spheres, &order);
        let (mut found, mut tested) = (0, 0);
        for i in (0..400).step_by(7) {
            let s = &spheres[i];
            let probe = Probe {
                i: i as u32,
                x: s.x,
                r: s.r,
                skin: 0.002,
            };
            // Strips of every length from 0 to 13, at every alignment.
            for start in (0..380).step_by(11) {
                for len in 0..14 {
                    let strip = start..(start + len).min(400);
                    let (mut a, mut b) = (Kept::new(), Kept::new());
                    let (mut ja, mut jb) = (Vec::new(), Vec::new());
                    // SAFETY: AVX2, checked above.
                    unsafe { cells.scan_avx2(strip.clone(), &probe, &mut a, &mut ja) };
                    cells.scan_scalar(strip, &probe, &mut b, &mut jb);
                    a.drain_into(&mut ja);
                    b.drain_into(&mut jb);
                    assert_eq!(ja, jb, "probe {i}, strip from {start}, length {len}");
                    found += ja.len();
                    tested += len;
                }
            }
        }
        // Both outcomes occur often: the test can tell a wrong mask from a right one.
        assert!(found > 1000 && found < tested / 4, "{found} of {tested}");
    }

    #[test]
    fn the_list_holds_exactly_the_pairs_in_reach_in_row_order() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // A dense polydisperse cloud, and one large sphere among small ones: its row holds
        // far more pairs than the build's candidate buffer (64).
        let dense = cloud(&mut rng, 3000, 0.15);
        let mut big = vec![Sphere {
            x: Vec3::repeat(0.05),
            r: 0.03,
        }];
        big.extend((0..600).map(|_| Sphere {
            x: Vec3::new(rng.random(), rng.random(), rng.random()) * 0.1,
            r: 0.002,
        }));
        // `wide`: the case whose widest row must exceed the buffer.
        for (spheres, skin, wide) in [(dense, 0.001, false), (big, 0.0005, true)] {
            let mut nl = NeighborList::new(skin);
            nl.build(&spheres, &[], crate::dem::VectorUnits::Detect.avx2());
            let listed: Vec<(u32, u32)> =
                nl.pair_i.iter().copied().zip(nl.pair_j.clone()).collect();
            let expected = brute_force(&spheres, skin);
            assert!(expected.len() > 100, "{} pairs", expected.len());
            assert_eq!(listed, expected);
            let widest = (0..spheres.len())
                .map(|i| nl.row_start[i + 1] - nl.row_start[i])
                .max();
            assert!(!wide || widest > Some(64), "widest row {widest:?}");
        }
    }
}
