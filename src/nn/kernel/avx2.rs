//! [`Isa`] for AVX2 with FMA: 4 lanes, 16 registers.

use std::arch::x86_64::*;

use super::{Isa, Tile};

#[derive(Clone, Copy)]
pub(super) struct Avx2;

impl Isa for Avx2 {
    type V = __m256d;
    /// Lane `j` selected when its 64 bits have the top bit set (`vmaskmovpd`'s convention).
    type M = __m256i;
    const LANES: usize = 4;
    const FREE_MASKS: bool = false;
    const MAX_NV: usize = 2;

    /// At most 12 accumulators beside 2 vectors of `b` and a broadcast (of 16 registers).
    fn rows(nv: usize) -> usize {
        if nv == 2 {
            6
        } else {
            8
        }
    }

    #[inline(always)]
    unsafe fn mask(n: usize) -> __m256i {
        // Built from integers: `run`, which asks for it, is compiled without AVX2.
        let lanes: [i64; 4] = std::array::from_fn(|j| if j < n { -1 } else { 0 });
        std::mem::transmute(lanes)
    }
    #[inline(always)]
    unsafe fn zero() -> __m256d {
        _mm256_setzero_pd()
    }
    #[inline(always)]
    unsafe fn splat(x: f64) -> __m256d {
        _mm256_set1_pd(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> __m256d {
        _mm256_loadu_pd(p)
    }
    #[inline(always)]
    unsafe fn load_masked(m: __m256i, p: *const f64) -> __m256d {
        _mm256_maskload_pd(p, m)
    }
    #[inline(always)]
    unsafe fn store(p: *mut f64, v: __m256d) {
        _mm256_storeu_pd(p, v)
    }
    #[inline(always)]
    unsafe fn store_masked(m: __m256i, p: *mut f64, v: __m256d) {
        _mm256_maskstore_pd(p, m, v)
    }
    #[inline(always)]
    unsafe fn fma(a: __m256d, b: __m256d, c: __m256d) -> __m256d {
        _mm256_fmadd_pd(a, b, c)
    }
    #[inline(always)]
    unsafe fn add(a: __m256d, b: __m256d) -> __m256d {
        _mm256_add_pd(a, b)
    }
    #[inline(always)]
    unsafe fn mul(a: __m256d, b: __m256d) -> __m256d {
        _mm256_mul_pd(a, b)
    }

    #[target_feature(enable = "avx2,fma")]
    unsafe fn tile<const MR: usize, const NV: usize, const FUSED: bool>(t: &Tile<Self>) {
        t.compute::<MR, NV, FUSED>()
    }
}
