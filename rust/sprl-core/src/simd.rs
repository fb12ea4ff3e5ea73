//! The one SIMD-state helper the core needs (and its callers: the Python
//! bindings clear once more after every core call, whatever path it returned by).

/// Clears the upper halves of the vector registers (`vzeroupper`) after
/// calls into faer, whose AVX / AVX-512 kernels can return with them dirty.
/// Legacy-SSE code that runs while they are dirty pays a transition penalty
/// on every instruction on many x86 cores (see BLIS issue #149): measured
/// here, the n = 1 RK4 loop after a faer product ran 2-3x slower. A no-op
/// elsewhere.
#[inline]
pub fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX, which `vzeroupper` needs.
            unsafe { vzeroupper() }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn vzeroupper() {
    std::arch::x86_64::_mm256_zeroupper()
}
