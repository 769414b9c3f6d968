//! The row search of a build: the cell-ordered columns, scanned four candidates at a time
//! (AVX2) or one at a time, and the row finder of a block of particles.

use super::Grid;
use crate::dem::kernel::Sphere;
use crate::dem::mesh::Vec3;

/// Candidates found by a scan, kept without branches: each is written at the end, which
/// advances only for a pair (whether a candidate is one is a coin toss for the predictor).
pub(super) struct Kept {
    pub(super) j: [u32; Kept::CAP + 4],
    pub(super) n: usize,
}

impl Kept {
    /// Candidates held before they move to the row (four more fit: a scan writes four
    /// lanes at a time).
    pub(super) const CAP: usize = 64;

    pub(super) fn new() -> Self {
        Kept {
            j: [0; Kept::CAP + 4],
            n: 0,
        }
    }

    pub(super) fn drain_into(&mut self, js: &mut Vec<u32>) {
        js.extend_from_slice(&self.j[..self.n]);
        self.n = 0;
    }
}

/// What the row search of a build reads.
pub(super) struct Rows<'a> {
    pub(super) grid: &'a Grid,
    pub(super) cell_start: &'a [u32],
    pub(super) cells: &'a CellOrder,
    pub(super) spheres: &'a [Sphere],
    pub(super) skin: f64,
}

impl Rows<'_> {
    /// [`Rows::find`] compiled for AVX2.
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2")]
    pub(super) unsafe fn find_avx2(&self, i0: usize, i1: usize) -> (Vec<u32>, Vec<u32>) {
        self.find::<true>(i0, i1)
    }

    /// The rows of particles `i0..i1`: their pairs in order and each row's end. `AVX2`: scan
    /// four candidates at a time (only inside [`Rows::find_avx2`]).
    #[inline(always)]
    pub(super) fn find<const AVX2: bool>(&self, i0: usize, i1: usize) -> (Vec<u32>, Vec<u32>) {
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
pub(super) struct Probe {
    pub(super) i: u32,
    pub(super) x: Vec3,
    pub(super) r: f64,
    pub(super) skin: f64,
}

/// The spheres in cell order as columns (x, y, z, r) and their indices, each padded by
/// four entries so that a scan may read four candidates past a strip's end.
pub(super) struct CellOrder {
    pub(super) x: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) z: Vec<f64>,
    pub(super) r: Vec<f64>,
    pub(super) index: Vec<u32>,
}

impl CellOrder {
    pub(super) fn new(spheres: &[Sphere], cell_items: &[u32]) -> Self {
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
    pub(super) unsafe fn scan_avx2(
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
    pub(super) fn scan_scalar(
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
