//! The hand-written AVX-512 matrix product behind [`super::gemm`] (x86-64 with `avx512f`), for
//! the small shapes of this crate (a few to a few thousand rows, `k` and `n` up to ~200).
//!
//! It reproduces, bit for bit, the two paths it replaces; per output element:
//! - [`Sum::Fused`], matrixmultiply's AVX-512 kernel (what nalgebra's `gemm` ran when every
//!   dimension is above 5): the sum over `l` runs in blocks of [`KC`] consecutive `l`, each
//!   block accumulated from +0 by one FMA per `l` in increasing order, then added to `c` (the
//!   first block to `β·c`, or stored as it is when β = 0).
//! - [`Sum::Plain`], the direct loop (some dimension ≤ 5): `c ← β·c`, then `c ← c + a_il·b_lj`
//!   for `l` in increasing order, product and sum each rounded.
//!
//! Each element's operations and their order are fixed; which elements share a vector register
//! is not, and that changes no bit. So a tile may put its 8 lanes along `c`'s columns or (the
//! product transposed, `cᵀ = bᵀ·aᵀ`) along its rows, whichever operand has contiguous rows, and
//! `a` is never packed: its entries are broadcast from wherever they are.
//! `alpha` must be 1 (the only value used here; [`super::gemm`] falls back otherwise).

use std::arch::x86_64::*;
use std::cell::RefCell;

use super::storage::Storage;

/// matrixmultiply's `D_KC`: the length of the blocks a [`Sum::Fused`] sum is split into.
pub const KC: usize = 256;

/// Which path's arithmetic an element follows (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sum {
    Fused,
    Plain,
}

/// A strided operand: element `(i, j)` at `ptr + i·rs + j·cs`.
#[derive(Debug, Clone, Copy)]
pub struct Strided {
    pub ptr: *const f64,
    pub rs: isize,
    pub cs: isize,
}

/// Whether this CPU runs the kernel (the same test matrixmultiply uses to pick its AVX-512
/// kernel).
pub fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

thread_local! {
    /// `b` copied row-contiguous when neither orientation finds contiguous rows; grows once.
    static PACK: RefCell<Storage> = RefCell::new(Storage::default());
}

/// `c ← β·c + a·b` for `a` `(m, k)`, `b` `(k, n)`, `c` `(m, n)` with element `(i, j)` at
/// `c + i·crs + j·ccs`.
///
/// # Safety
/// [`available`]; every element of `a`, `b` and `c` addressed by the shapes and strides is in
/// bounds; `c`'s elements are distinct and overlap neither `a` nor `b`.
#[allow(clippy::too_many_arguments)] // a BLAS signature
pub unsafe fn gemm(
    sum: Sum,
    (m, k, n): (usize, usize, usize),
    a: Strided,
    b: Strided,
    beta: f64,
    c: *mut f64,
    crs: isize,
    ccs: isize,
) {
    if m == 0 || n == 0 {
        return;
    }
    // Lanes along c's columns need b's rows contiguous; along its rows, a's columns. Prefer
    // the orientation that fills the lanes (n < 8 wastes them) and needs no copy.
    let transpose = if n >= 8 {
        b.cs != 1 && a.rs == 1 && m >= 8
    } else {
        a.rs == 1 && m > n
    };
    let (m, n, a, b, crs, ccs) = if transpose {
        let at = Strided {
            ptr: b.ptr,
            rs: b.cs,
            cs: b.rs,
        };
        let bt = Strided {
            ptr: a.ptr,
            rs: a.cs,
            cs: a.rs,
        };
        (n, m, at, bt, ccs, crs)
    } else {
        (m, n, a, b, crs, ccs)
    };
    if b.cs == 1 {
        return run(sum, m, n, k, a, b.ptr, b.rs, beta, c, crs, ccs);
    }
    PACK.with(|pack| {
        let mut pack = pack.borrow_mut();
        // Rows padded to whole vectors, so each starts on a cache line.
        let width = n.next_multiple_of(8);
        pack.resize(k * width, 0.0);
        for (l, row) in pack.chunks_exact_mut(width).enumerate() {
            let src = b.ptr.offset(l as isize * b.rs);
            for (j, v) in row[..n].iter_mut().enumerate() {
                *v = *src.offset(j as isize * b.cs);
            }
        }
        run(
            sum,
            m,
            n,
            k,
            a,
            pack.as_ptr(),
            width as isize,
            beta,
            c,
            crs,
            ccs,
        );
    })
}

/// Column blocks of up to 32 (4 vectors), row blocks of up to 6 (8 below 4 vectors): at most
/// 24 accumulators, 4 `b` vectors and a broadcast in the 32 vector registers.
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn run(
    sum: Sum,
    m: usize,
    n: usize,
    k: usize,
    a: Strided,
    b: *const f64,
    brs: isize,
    beta: f64,
    c: *mut f64,
    crs: isize,
    ccs: isize,
) {
    let mut j0 = 0;
    while j0 < n {
        let w = (n - j0).min(32);
        let nv = w.div_ceil(8);
        let mask: __mmask8 = if w.is_multiple_of(8) {
            0xff
        } else {
            (1u8 << (w % 8)) - 1
        };
        let rows = if nv == 4 { 6 } else { 8 };
        let mut i0 = 0;
        while i0 < m {
            let mr = (m - i0).min(rows);
            let t = Tile {
                k,
                a: a.ptr.offset(i0 as isize * a.rs),
                ars: a.rs,
                acs: a.cs,
                b: b.add(j0),
                brs,
                c: c.offset(i0 as isize * crs + j0 as isize * ccs),
                crs,
                ccs,
                mask,
                beta,
            };
            macro_rules! dispatch {
                ($($nv:literal: $($mr:literal)*;)*) => {
                    match (sum, nv, mr) {
                        $($(
                            (Sum::Fused, $nv, $mr) => t.fused::<$mr, $nv>(),
                            (Sum::Plain, $nv, $mr) => t.plain::<$mr, $nv>(),
                        )*)*
                        _ => unreachable!("tile shape"),
                    }
                };
            }
            dispatch! {
                1: 1 2 3 4 5 6 7 8;
                2: 1 2 3 4 5 6 7 8;
                3: 1 2 3 4 5 6 7 8;
                4: 1 2 3 4 5 6;
            }
            i0 += mr;
        }
        j0 += w;
    }
}

/// One `(MR, 8·NV)` block of `c`; the last vector of each row holds the lanes in `mask`.
#[derive(Clone, Copy)]
struct Tile {
    k: usize,
    a: *const f64,
    ars: isize,
    acs: isize,
    b: *const f64,
    brs: isize,
    c: *mut f64,
    crs: isize,
    ccs: isize,
    mask: __mmask8,
    beta: f64,
}

impl Tile {
    #[inline(always)]
    fn mask(&self, v: usize, nv: usize) -> __mmask8 {
        if v + 1 == nv {
            self.mask
        } else {
            0xff
        }
    }

    /// `c[i, 8v..8v + 8]` (masked lanes read as 0).
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn load_c(&self, i: usize, v: usize, mask: __mmask8) -> __m512d {
        let p = self
            .c
            .offset(i as isize * self.crs + (8 * v) as isize * self.ccs);
        if self.ccs == 1 {
            return _mm512_maskz_loadu_pd(mask, p);
        }
        let mut t = [0.0; 8];
        for (j, t) in t.iter_mut().enumerate() {
            if mask >> j & 1 == 1 {
                *t = *p.offset(j as isize * self.ccs);
            }
        }
        _mm512_loadu_pd(t.as_ptr())
    }

    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn store_c(&self, i: usize, v: usize, mask: __mmask8, x: __m512d) {
        let p = self
            .c
            .offset(i as isize * self.crs + (8 * v) as isize * self.ccs);
        if self.ccs == 1 {
            return _mm512_mask_storeu_pd(p, mask, x);
        }
        let mut t = [0.0; 8];
        _mm512_storeu_pd(t.as_mut_ptr(), x);
        for (j, t) in t.iter().enumerate() {
            if mask >> j & 1 == 1 {
                *p.offset(j as isize * self.ccs) = *t;
            }
        }
    }

    /// `acc[i][v] ← acc[i][v] + a[i, l]·b[l, 8v..8v + 8]` for `l` in `l0..l1`: one FMA each
    /// (`FMA`), or a rounded product then a rounded sum.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn sweep<const MR: usize, const NV: usize, const FMA: bool>(
        &self,
        acc: &mut [[__m512d; NV]; MR],
        l0: usize,
        l1: usize,
    ) {
        // Row offsets of a hoisted and both pointers stepped: no address arithmetic chains
        // through the loop body.
        let rows: [isize; MR] = std::array::from_fn(|i| i as isize * self.ars);
        let mut ap = self.a.offset(l0 as isize * self.acs);
        let mut bp = self.b.offset(l0 as isize * self.brs);
        for _ in l0..l1 {
            let mut bv = [_mm512_setzero_pd(); NV];
            for (v, x) in bv.iter_mut().enumerate() {
                *x = if v + 1 == NV {
                    _mm512_maskz_loadu_pd(self.mask, bp.add(8 * v))
                } else {
                    _mm512_loadu_pd(bp.add(8 * v))
                };
            }
            for (row, &off) in acc.iter_mut().zip(&rows) {
                let av = _mm512_set1_pd(*ap.offset(off));
                for (x, b) in row.iter_mut().zip(&bv) {
                    *x = if FMA {
                        _mm512_fmadd_pd(av, *b, *x)
                    } else {
                        _mm512_add_pd(*x, _mm512_mul_pd(av, *b))
                    };
                }
            }
            ap = ap.offset(self.acs);
            bp = bp.offset(self.brs);
        }
    }

    /// [`Sum::Fused`]: per block of `KC`, FMA chains from +0, then `c ← (β·)c + block`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn fused<const MR: usize, const NV: usize>(self) {
        let mut l0 = 0;
        loop {
            let kc = KC.min(self.k - l0);
            let mut acc = [[_mm512_setzero_pd(); NV]; MR];
            self.sweep::<MR, NV, true>(&mut acc, l0, l0 + kc);
            let first = l0 == 0;
            if self.ccs == 1 && (!first || self.beta == 1.0 || self.beta == 0.0) {
                // The common cases, decided once per tile (the general loop below re-tests β
                // and the layout per vector and keeps the accumulators in memory).
                let store = first && self.beta == 0.0;
                for (i, row) in acc.iter().enumerate() {
                    let p = self.c.offset(i as isize * self.crs);
                    for (v, x) in row.iter().enumerate() {
                        let mask = self.mask(v, NV);
                        let out = if store {
                            *x
                        } else {
                            _mm512_add_pd(_mm512_maskz_loadu_pd(mask, p.add(8 * v)), *x)
                        };
                        _mm512_mask_storeu_pd(p.add(8 * v), mask, out);
                    }
                }
            } else {
                for (i, row) in acc.iter().enumerate() {
                    for (v, x) in row.iter().enumerate() {
                        let mask = self.mask(v, NV);
                        let out = if first && self.beta == 0.0 {
                            *x
                        } else {
                            let mut cv = self.load_c(i, v, mask);
                            if first && self.beta != 1.0 {
                                cv = _mm512_mul_pd(cv, _mm512_set1_pd(self.beta));
                            }
                            _mm512_add_pd(cv, *x)
                        };
                        self.store_c(i, v, mask, out);
                    }
                }
            }
            l0 += kc;
            if l0 >= self.k {
                break;
            }
        }
    }

    /// [`Sum::Plain`]: from `β·c`, one rounded product and one rounded sum per `l`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn plain<const MR: usize, const NV: usize>(self) {
        let mut acc = [[_mm512_setzero_pd(); NV]; MR];
        if self.ccs == 1 {
            // Contiguous rows of c (every product here but transposed ones): plain masked
            // loads and stores, β tested once.
            if self.beta != 0.0 {
                for (i, row) in acc.iter_mut().enumerate() {
                    let p = self.c.offset(i as isize * self.crs);
                    for (v, x) in row.iter_mut().enumerate() {
                        *x = _mm512_maskz_loadu_pd(self.mask(v, NV), p.add(8 * v));
                    }
                }
                if self.beta != 1.0 {
                    let beta = _mm512_set1_pd(self.beta);
                    acc.iter_mut()
                        .flatten()
                        .for_each(|x| *x = _mm512_mul_pd(*x, beta));
                }
            }
            self.sweep::<MR, NV, false>(&mut acc, 0, self.k);
            for (i, row) in acc.iter().enumerate() {
                let p = self.c.offset(i as isize * self.crs);
                for (v, x) in row.iter().enumerate() {
                    _mm512_mask_storeu_pd(p.add(8 * v), self.mask(v, NV), *x);
                }
            }
            return;
        }
        if self.beta != 0.0 {
            for (i, row) in acc.iter_mut().enumerate() {
                for (v, x) in row.iter_mut().enumerate() {
                    *x = self.load_c(i, v, self.mask(v, NV));
                    if self.beta != 1.0 {
                        *x = _mm512_mul_pd(*x, _mm512_set1_pd(self.beta));
                    }
                }
            }
        }
        self.sweep::<MR, NV, false>(&mut acc, 0, self.k);
        for (i, row) in acc.iter().enumerate() {
            for (v, x) in row.iter().enumerate() {
                self.store_c(i, v, self.mask(v, NV), *x);
            }
        }
    }
}
