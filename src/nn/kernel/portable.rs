//! [`Isa`] without target features: 4-element arrays, one `f64` operation per element, fused
//! multiply-adds by `f64::mul_add` (correctly rounded everywhere: an instruction on aarch64,
//! libm's `fma` on baseline x86-64). The compiler vectorises the arrays where it can.

use super::{Isa, Tile};

#[derive(Clone, Copy)]
pub(super) struct Portable;

const N: usize = 4;

impl Isa for Portable {
    type V = [f64; N];
    /// The number of leading lanes.
    type M = usize;
    const LANES: usize = N;
    const FREE_MASKS: bool = false;
    const MAX_NV: usize = 2;

    fn rows(nv: usize) -> usize {
        if nv == 2 {
            4
        } else {
            8
        }
    }

    #[inline(always)]
    unsafe fn mask(n: usize) -> usize {
        n
    }
    #[inline(always)]
    unsafe fn zero() -> [f64; N] {
        [0.0; N]
    }
    #[inline(always)]
    unsafe fn splat(x: f64) -> [f64; N] {
        [x; N]
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> [f64; N] {
        std::ptr::read_unaligned(p as *const [f64; N])
    }
    #[inline(always)]
    unsafe fn load_masked(m: usize, p: *const f64) -> [f64; N] {
        let mut v = [0.0; N];
        std::ptr::copy_nonoverlapping(p, v.as_mut_ptr(), m);
        v
    }
    #[inline(always)]
    unsafe fn store(p: *mut f64, v: [f64; N]) {
        std::ptr::write_unaligned(p as *mut [f64; N], v)
    }
    #[inline(always)]
    unsafe fn store_masked(m: usize, p: *mut f64, v: [f64; N]) {
        std::ptr::copy_nonoverlapping(v.as_ptr(), p, m);
    }
    #[inline(always)]
    unsafe fn fma(a: [f64; N], b: [f64; N], c: [f64; N]) -> [f64; N] {
        std::array::from_fn(|j| a[j].mul_add(b[j], c[j]))
    }
    #[inline(always)]
    unsafe fn add(a: [f64; N], b: [f64; N]) -> [f64; N] {
        std::array::from_fn(|j| a[j] + b[j])
    }
    #[inline(always)]
    unsafe fn mul(a: [f64; N], b: [f64; N]) -> [f64; N] {
        std::array::from_fn(|j| a[j] * b[j])
    }

    unsafe fn tile<const MR: usize, const NV: usize, const FUSED: bool>(t: &Tile<Self>) {
        t.compute::<MR, NV, FUSED>()
    }
}
