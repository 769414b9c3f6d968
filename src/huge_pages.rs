//! The binary's allocator: the system's, asking for transparent huge pages on large blocks
//! (Linux). A DEM step streams through tens of megabytes of packed records, neighbour pairs
//! and contact histories; with 4 KiB pages their address translations overflow the TLB
//! (measured on the 80k bench bed: 2 % at one thread, 6 % at two, results/BENCH.md). Small
//! blocks are the system allocator's, untouched.

use std::alloc::{GlobalAlloc, Layout, System};

/// The allocator (see the module).
pub struct HugePages;

/// A transparent huge page.
const HUGE: usize = 2 << 20;
/// Blocks from this size on take whole huge pages (start on a boundary, end on one) and
/// are advised: at most half of such a block is padding.
const LARGE: usize = 1 << 20;

/// The layout a block of `layout` is allocated with.
fn placed(layout: Layout) -> Layout {
    if layout.size() < LARGE {
        return layout;
    }
    let size = layout.size().next_multiple_of(HUGE);
    Layout::from_size_align(size, layout.align().max(HUGE)).unwrap_or(layout)
}

/// Asks the kernel to back `len` bytes from `p` with huge pages (before they are touched:
/// pages already faulted in stay small until the kernel's background pass).
fn advise(p: *mut u8, len: usize) {
    #[cfg(target_os = "linux")]
    // SAFETY: `p..p + len` is a block just allocated; advice does not change its contents.
    unsafe {
        libc::madvise(p.cast(), len, libc::MADV_HUGEPAGE);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (p, len);
}

/// Large blocks freed and kept for the next request of their size. A DEM run frees and
/// allocates the same large buffers again at every neighbour-list build; a block handed back
/// to the system has its pages faulted in and zeroed by the kernel when it is next used (8 %
/// of a plate-drag run on the 80k bench bed, results/BENCH.md).
struct Kept {
    /// Address, size and alignment of each kept block.
    blocks: [(usize, usize, usize); KEPT_BLOCKS],
    n: usize,
    bytes: usize,
}

/// At most this many blocks, and this many bytes, are kept.
const KEPT_BLOCKS: usize = 32;
const KEPT_BYTES: usize = 1 << 30;

static KEPT: std::sync::Mutex<Kept> = std::sync::Mutex::new(Kept {
    blocks: [(0, 0, 0); KEPT_BLOCKS],
    n: 0,
    bytes: 0,
});

/// The kept blocks (a panic elsewhere while they were locked leaves them consistent: every
/// change is a few stores after the checks).
fn kept() -> std::sync::MutexGuard<'static, Kept> {
    KEPT.lock().unwrap_or_else(|e| e.into_inner())
}

impl Kept {
    /// A kept block of exactly `placed`'s size and at least its alignment.
    fn take(&mut self, placed: Layout) -> Option<*mut u8> {
        let k = self.blocks[..self.n].iter().position(|&(p, size, align)| {
            size == placed.size() && align >= placed.align() && p % placed.align() == 0
        })?;
        let (p, size, _) = self.blocks[k];
        self.n -= 1;
        self.blocks[k] = self.blocks[self.n];
        self.bytes -= size;
        Some(p as *mut u8)
    }

    /// Keeps the block `p` of `placed`; false when full.
    fn keep(&mut self, p: *mut u8, placed: Layout) -> bool {
        if self.n == KEPT_BLOCKS || self.bytes + placed.size() > KEPT_BYTES {
            return false;
        }
        self.blocks[self.n] = (p as usize, placed.size(), placed.align());
        self.n += 1;
        self.bytes += placed.size();
        true
    }
}

// SAFETY: every block comes from `System` with the layout `placed` gives, and goes back to
// it with the same layout (a kept block is handed out again only for a request that
// `placed` maps to the same size and an alignment it satisfies).
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let placed = placed(layout);
        if placed == layout {
            // SAFETY: as `System`'s.
            return unsafe { System.alloc(layout) };
        }
        if let Some(p) = kept().take(placed) {
            return p;
        }
        // SAFETY: `placed` is at least as large and as aligned as `layout` (non-zero).
        let p = unsafe { System.alloc(placed) };
        if !p.is_null() {
            advise(p, placed.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() < LARGE {
            // SAFETY: as `System`'s.
            return unsafe { System.alloc_zeroed(layout) };
        }
        // Advised before the zeroing touches it.
        // SAFETY: as `alloc`; the block has `layout.size()` writable bytes.
        unsafe {
            let p = self.alloc(layout);
            if !p.is_null() {
                std::ptr::write_bytes(p, 0, layout.size());
            }
            p
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let placed = placed(layout);
        if placed != layout && kept().keep(ptr, placed) {
            return;
        }
        // SAFETY: `ptr` came from `alloc` with `layout`, so from `System` with `placed`.
        unsafe { System.dealloc(ptr, placed) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if layout.size() < LARGE && new_size < LARGE {
            // SAFETY: both layouts are `System`'s own.
            return unsafe { System.realloc(ptr, layout, new_size) };
        }
        // SAFETY: the caller guarantees a valid `new_size` for `layout.align()`; the old
        // block is copied and freed as `GlobalAlloc::realloc` specifies.
        unsafe {
            let new_layout = Layout::from_size_align_unchecked(new_size, layout.align());
            if layout.size() >= LARGE && placed(new_layout) == placed(layout) {
                // The block has room already (a vector growing within its last huge page).
                return ptr;
            }
            let new = self.alloc(new_layout);
            if !new.is_null() {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                self.dealloc(ptr, layout);
            }
            new
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_blocks_start_on_huge_pages_and_keep_their_contents() {
        let a = HugePages;
        // SAFETY: layouts are non-zero; every block is freed with the layout it has.
        unsafe {
            let small = Layout::from_size_align(1000, 8).unwrap();
            let big = Layout::from_size_align(3 << 20, 8).unwrap();
            let p = a.alloc(small);
            p.write_bytes(7, 1000);
            // Growing past the threshold moves the block onto a huge-page boundary.
            let q = a.realloc(p, small, big.size());
            assert_eq!(q as usize % HUGE, 0);
            assert!((0..1000).all(|k| *q.add(k) == 7));
            q.add(big.size() - 1).write(9);
            // And shrinking below it moves it back, contents kept.
            let r = a.realloc(q, big, 2000);
            assert!((0..1000).all(|k| *r.add(k) == 7));
            a.dealloc(r, Layout::from_size_align(2000, 8).unwrap());
            let z = a.alloc_zeroed(big);
            assert_eq!(z as usize % HUGE, 0);
            assert!((0..big.size()).step_by(4096).all(|k| *z.add(k) == 0));
            a.dealloc(z, big);
        }
    }

    #[test]
    fn a_freed_large_block_serves_the_next_request_of_its_size() {
        let a = HugePages;
        // SAFETY: as above.
        unsafe {
            // A size no other test thread asks for, so the kept block is this test's.
            let big = Layout::from_size_align((13 << 20) + 4321, 8).unwrap();
            let p = a.alloc(big);
            p.write_bytes(5, big.size());
            a.dealloc(p, big);
            let q = a.alloc(big);
            assert_eq!(q, p);
            // Growing within the block's last huge page keeps it in place, contents kept.
            let r = a.realloc(q, big, 14 << 20);
            assert_eq!(r, q);
            assert!((0..big.size()).step_by(4099).all(|k| *r.add(k) == 5));
            // Zeroed means zeroed, kept block or not.
            a.dealloc(r, Layout::from_size_align(14 << 20, 8).unwrap());
            let z = a.alloc_zeroed(big);
            assert_eq!(z, p);
            assert!((0..big.size()).step_by(4099).all(|k| *z.add(k) == 0));
            a.dealloc(z, big);
        }
    }
}
