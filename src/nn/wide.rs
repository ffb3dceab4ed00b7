//! Element-wise loops compiled once per [`Level`](super::simd::Level).

/// `wide_loop!(name, name_at(args) body)`: `body` compiled three times — for the baseline
/// target, for AVX2 (4 lanes) and for AVX-512 (8 lanes) — as `name_at(level, args)`, and
/// `name(args)` running it at the process's level. The operations are the same IEEE ones in
/// the same order in each build (Rust never fuses a product and a sum; `mul_add` is correctly
/// rounded everywhere), so the builds give the same bits (tested where used, by forcing each
/// level). Only for loops whose values are independent: a sum over them keeps its order either
/// way, so it gains nothing.
/// `wide_loop!(@at name_at(args) body)` makes `name_at` alone.
macro_rules! wide_loop {
    ($name:ident, $at:ident($($arg:ident: $ty:ty),*) $body:block) => {
        fn $name($($arg: $ty),*) {
            $at($crate::nn::simd::level(), $($arg),*)
        }

        $crate::nn::wide::wide_loop!(@at $at($($arg: $ty),*) $body);
    };
    (@at $at:ident($($arg:ident: $ty:ty),*) $body:block) => {
        /// The loop at `level`, which the CPU must run.
        #[allow(dead_code)] // outside tests, only at the process's level
        fn $at(level: $crate::nn::simd::Level, $($arg: $ty),*) {
            assert!(level.supported(), "this CPU does not run {level}");
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2,fma")]
                unsafe fn avx512_build($($arg: $ty),*) $body
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2_build($($arg: $ty),*) $body
                match level {
                    // SAFETY: the CPU runs the level (asserted).
                    $crate::nn::simd::Level::Avx512 => return unsafe { avx512_build($($arg),*) },
                    $crate::nn::simd::Level::Avx2 => return unsafe { avx2_build($($arg),*) },
                    $crate::nn::simd::Level::Portable => {}
                }
            }
            $body
        }
    };
}
pub(super) use wide_loop;
