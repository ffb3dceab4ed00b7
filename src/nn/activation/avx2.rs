//! [`super::tanh`] over a slice with AVX2, several vectors at a time. The operations are the
//! scalar function's, one for one and in its order (products and sums unfused), so the bits
//! are its bits (tested at every level); what changes is only that `CHAINS` independent
//! vectors go through each step together. The scalar function is a chain of ~40 dependent
//! operations per element; a loop over vectors, one at a time, leaves the core waiting on
//! that chain (at 4 lanes it ran at ~6.5 ns per element on a Zen 3, the chain's latency),
//! while interleaved chains fill the pipelines.

use std::arch::x86_64::*;

use super::{EXP_TAYLOR, EXP_TOP, LN2_HI, LN2_LO, NEAR, SHIFT};

/// Vectors of 4 in flight at once (measured on a Zen 3: 2 chains 4.2 ns per element, 3 4.4–4.8,
/// 4 3.8–4.5, 8 5.3–5.6 as their values spill out of the 16 registers).
const CHAINS: usize = 4;

/// `tanh` of every element of `a`, in place.
///
/// # Safety
/// The CPU must have AVX2 and FMA (the level's check).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn tanh_slice(a: &mut [f64]) {
    let mut blocks = a.chunks_exact_mut(4 * CHAINS);
    for block in &mut blocks {
        let p = block.as_mut_ptr();
        let mut x = [_mm256_setzero_pd(); CHAINS];
        for (j, v) in x.iter_mut().enumerate() {
            // SAFETY: the block holds 4 · CHAINS elements.
            *v = unsafe { _mm256_loadu_pd(p.add(4 * j)) };
        }
        let y = tanh_vectors(x);
        for (j, v) in y.iter().enumerate() {
            // SAFETY: as above.
            unsafe { _mm256_storeu_pd(p.add(4 * j), *v) };
        }
    }
    for v in blocks.into_remainder() {
        *v = super::tanh(*v);
    }
}

/// `tanh` lane by lane, as the scalar function computes it (see it for the steps).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn tanh_vectors(x: [__m256d; CHAINS]) -> [__m256d; CHAINS] {
    let sign = _mm256_set1_pd(-0.0);
    let z = _mm256_setzero_pd();
    let (mut a, mut e, mut shifted, mut r) = ([z; CHAINS], [z; CHAINS], [z; CHAINS], [z; CHAINS]);
    for j in 0..CHAINS {
        a[j] = _mm256_andnot_pd(sign, x[j]);
        // exp_nonpositive(−2a): x' = max(−2a, −700) (a NaN gives −700, as `f64::max`).
        e[j] = _mm256_max_pd(
            _mm256_mul_pd(_mm256_set1_pd(-2.0), a[j]),
            _mm256_set1_pd(-700.0),
        );
        shifted[j] = _mm256_add_pd(
            _mm256_mul_pd(e[j], _mm256_set1_pd(std::f64::consts::LOG2_E)),
            _mm256_set1_pd(SHIFT),
        );
        let n = _mm256_sub_pd(shifted[j], _mm256_set1_pd(SHIFT));
        let hi = _mm256_sub_pd(e[j], _mm256_mul_pd(n, _mm256_set1_pd(LN2_HI)));
        r[j] = _mm256_sub_pd(hi, _mm256_mul_pd(n, _mm256_set1_pd(LN2_LO)));
    }
    let mut p = [_mm256_set1_pd(EXP_TOP); CHAINS];
    for c in EXP_TAYLOR {
        let c = _mm256_set1_pd(c);
        for j in 0..CHAINS {
            p[j] = _mm256_add_pd(_mm256_mul_pd(p[j], r[j]), c);
        }
    }
    let one = _mm256_set1_pd(1.0);
    let mut y = [z; CHAINS];
    for j in 0..CHAINS {
        // 2^n from the bits of `shifted`: (bits − SHIFT's bits + 1023) << 52.
        let bits = _mm256_sub_epi64(
            _mm256_castpd_si256(shifted[j]),
            _mm256_set1_epi64x(SHIFT.to_bits() as i64),
        );
        let two_n = _mm256_castsi256_pd(_mm256_slli_epi64::<52>(_mm256_add_epi64(
            bits,
            _mm256_set1_epi64x(1023),
        )));
        let t = _mm256_mul_pd(p[j], two_n);
        let far = _mm256_div_pd(_mm256_sub_pd(one, t), _mm256_add_pd(one, t));
        let a2 = _mm256_mul_pd(a[j], a[j]);
        // a · (1 + a2·(N0 + a2·(N1 + a2·(N2 + a2·N3)))), innermost first.
        let mut q = _mm256_mul_pd(a2, _mm256_set1_pd(NEAR[3]));
        for c in [NEAR[2], NEAR[1], NEAR[0]] {
            q = _mm256_mul_pd(a2, _mm256_add_pd(_mm256_set1_pd(c), q));
        }
        let near = _mm256_mul_pd(a[j], _mm256_add_pd(one, q));
        let small = _mm256_cmp_pd::<_CMP_LT_OQ>(a[j], _mm256_set1_pd(0.0625));
        let v = _mm256_blendv_pd(far, near, small);
        // copysign(v, x), then x itself where x is NaN.
        let signed = _mm256_or_pd(_mm256_andnot_pd(sign, v), _mm256_and_pd(sign, x[j]));
        let nan = _mm256_cmp_pd::<_CMP_UNORD_Q>(x[j], x[j]);
        y[j] = _mm256_blendv_pd(signed, x[j], nan);
    }
    y
}
