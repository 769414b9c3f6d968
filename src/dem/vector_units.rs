//! Which paths the pair kernel and the neighbour search take, chosen at run time: the 256-bit
//! paths where the processor has AVX2, the portable paths elsewhere or when asked. Both give
//! the same bits (each lane does the portable path's operations in its order): the choice is
//! one of speed, so a binary built for any x86-64 runs everywhere and fast where it can.

/// The vector paths a simulation may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VectorUnits {
    /// The AVX2 paths where the processor has AVX2 (asked once, then cached by `std`).
    #[default]
    Detect,
    /// The portable paths only: to test them against the AVX2 paths, or to time them.
    Portable,
}

impl VectorUnits {
    /// Whether the AVX2 paths run.
    pub fn avx2(self) -> bool {
        match self {
            VectorUnits::Portable => false,
            VectorUnits::Detect => detected_avx2(),
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn detected_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

#[cfg(not(target_arch = "x86_64"))]
fn detected_avx2() -> bool {
    false
}
