//! The DEM core: particles, materials, contact laws, boundaries, neighbour search and the
//! stepping pipeline. It knows nothing of soil, funnels or tools.

pub mod checkpoint;
pub mod contact;
mod kernel;
pub mod material;
pub mod mesh;
pub mod neighbor;
pub mod particles;
pub mod simulation;
pub mod surface;
pub mod vector_units;
mod wall_reach;

pub use material::{Material, MaterialSet, PairCoefficients};
pub use mesh::{TriMesh, Vec3};
pub use simulation::{SimConfig, Simulation};
pub use surface::{Motion, MovingMesh, PlaneWall};
pub use vector_units::VectorUnits;

/// FNV-1a over bytes: the fingerprints of states and inputs ([`Simulation::state_hash`],
/// a tool pass's inputs), where equal means bit for bit equal.
#[derive(Debug, Clone, Copy)]
pub struct Fingerprint(u64);

impl Default for Fingerprint {
    fn default() -> Self {
        Fingerprint(0xcbf2_9ce4_8422_2325)
    }
}

impl Fingerprint {
    /// Adds bytes.
    pub fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// Adds the bits of a number.
    pub fn f64(&mut self, x: f64) {
        self.bytes(&x.to_bits().to_le_bytes());
    }

    /// Adds the bits of a vector's components.
    pub fn vec3(&mut self, v: &Vec3) {
        v.iter().for_each(|&x| self.f64(x));
    }

    /// The hash so far.
    pub fn value(&self) -> u64 {
        self.0
    }
}

/// Asks the CPU to fetch the cache line at `p` (a hint: nothing is read, any address is
/// allowed; a no-op off x86-64).
#[inline(always)]
pub(crate) fn prefetch(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and reads nothing into the program.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p as *const i8)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// For each 4-bit mask, the lanes it selects, lowest first (the lanes after them repeat
/// lane 0): the permutation that packs the selected lanes of a 4-lane vector to its front.
pub(crate) const PACK4: [[i32; 4]; 16] = {
    let mut t = [[0; 4]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut l, mut n) = (0, 0);
        while l < 4 {
            if m & (1 << l) != 0 {
                t[m][n] = l;
                n += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

#[cfg(test)]
mod tests {
    use super::Fingerprint;

    #[test]
    fn the_fingerprint_is_64_bit_fnv_1a() {
        // Published FNV-1a test vectors: cache file names and pass keys on disk depend on them.
        let of = |s: &str| {
            let mut h = Fingerprint::default();
            h.bytes(s.as_bytes());
            h.value()
        };
        assert_eq!(of(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(of("a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(of("foobar"), 0x8594_4171_f739_67e8);
    }
}
