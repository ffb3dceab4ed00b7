//! [`Isa`] for AVX-512F: 8 lanes, 32 registers.

use std::arch::x86_64::*;

use super::{Isa, Tile};

#[derive(Clone, Copy)]
pub(super) struct Avx512;

impl Isa for Avx512 {
    type V = __m512d;
    type M = __mmask8;
    const LANES: usize = 8;
    const FREE_MASKS: bool = true;
    const MAX_NV: usize = 4;

    /// At most 24 accumulators beside 4 vectors of `b` and a broadcast.
    fn rows(nv: usize) -> usize {
        if nv == 4 {
            6
        } else {
            8
        }
    }

    #[inline(always)]
    unsafe fn mask(n: usize) -> __mmask8 {
        (((1u16 << n) - 1) & 0xff) as __mmask8
    }
    #[inline(always)]
    unsafe fn zero() -> __m512d {
        _mm512_setzero_pd()
    }
    #[inline(always)]
    unsafe fn splat(x: f64) -> __m512d {
        _mm512_set1_pd(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> __m512d {
        _mm512_loadu_pd(p)
    }
    #[inline(always)]
    unsafe fn load_masked(m: __mmask8, p: *const f64) -> __m512d {
        _mm512_maskz_loadu_pd(m, p)
    }
    #[inline(always)]
    unsafe fn store(p: *mut f64, v: __m512d) {
        _mm512_storeu_pd(p, v)
    }
    #[inline(always)]
    unsafe fn store_masked(m: __mmask8, p: *mut f64, v: __m512d) {
        _mm512_mask_storeu_pd(p, m, v)
    }
    #[inline(always)]
    unsafe fn fma(a: __m512d, b: __m512d, c: __m512d) -> __m512d {
        _mm512_fmadd_pd(a, b, c)
    }
    #[inline(always)]
    unsafe fn add(a: __m512d, b: __m512d) -> __m512d {
        _mm512_add_pd(a, b)
    }
    #[inline(always)]
    unsafe fn mul(a: __m512d, b: __m512d) -> __m512d {
        _mm512_mul_pd(a, b)
    }

    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn tile<const MR: usize, const NV: usize, const FUSED: bool>(t: &Tile<Self>) {
        t.compute::<MR, NV, FUSED>()
    }
}
