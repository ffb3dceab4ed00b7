//! Element-wise loops compiled twice, for the baseline target and for AVX-512.

/// Whether the element-wise loops of [`wide_loop`] run their 8-lane AVX-512 build.
#[inline]
pub(super) fn wide() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// `body` compiled twice: for the baseline target and for AVX-512 (8 lanes), the latter used
/// when the CPU has it. The operations are the same IEEE ones in the same order either way
/// (Rust never fuses a product and a sum), so the two give the same bits (tested where used).
/// Only for loops whose values are independent: a sum over them keeps its order either way,
/// so it gains nothing.
macro_rules! wide_loop {
    ($name:ident($($arg:ident: $ty:ty),*) $body:block) => {
        fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn wide_build($($arg: $ty),*) $body
                if $crate::nn::wide::wide() {
                    // SAFETY: the CPU has the features the build assumes.
                    return unsafe { wide_build($($arg),*) };
                }
            }
            $body
        }
    };
}
pub(super) use wide_loop;
