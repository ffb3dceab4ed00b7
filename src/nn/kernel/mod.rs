//! The matrix product behind [`super::gemm`], hand-written once over an instruction set
//! ([`Isa`]) and built for each [`Level`]: AVX-512 (8 lanes), AVX2 + FMA (4 lanes) and
//! portable code (4-element arrays and `f64::mul_add`). Sized for this crate's small shapes (a
//! few to a few thousand rows, `k` and `n` up to ~200); it allocates nothing per call.
//!
//! The arithmetic is fixed per output element, so every level gives the same bits:
//! - [`Sum::Fused`] (what matrixmultiply's FMA kernels compute, and what nalgebra's `gemm` ran
//!   when every dimension is above 5): the sum over `l` runs in blocks of [`KC`] consecutive
//!   `l`, each block accumulated from +0 by one fused multiply-add per `l` in increasing order,
//!   then added to `c` (the first block to `β·c`, or stored as it is when β = 0).
//! - [`Sum::Plain`] (nalgebra's direct loop, some dimension ≤ 5): `c ← β·c`, then
//!   `c ← c + a_il·b_lj` for `l` in increasing order, product and sum each rounded.
//!
//! Which elements share a vector register is free, and changes no bit: a tile may put its
//! lanes along `c`'s columns or (the product transposed, `cᵀ = bᵀ·aᵀ`) along its rows,
//! whichever operand has contiguous rows, and `a` is never packed: its entries are broadcast
//! from wherever they are.

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod portable;

use std::cell::RefCell;

use super::simd::Level;
use super::storage::Storage;

/// matrixmultiply's `D_KC`: the length of the blocks a [`Sum::Fused`] sum is split into.
pub const KC: usize = 256;

/// Which arithmetic an element follows (see the module docs).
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

/// One instruction set's vectors and the operations the kernel needs, each one IEEE
/// operation per lane. All methods are `unsafe`: the CPU must have the set's features, and
/// pointers must address `LANES` (or the mask's) valid elements.
pub(super) trait Isa: Copy {
    /// `LANES` values of `f64`.
    type V: Copy;
    /// Which lanes a partial load or store touches (the first `n`).
    type M: Copy;
    const LANES: usize;

    /// Tile rows for tiles `nv` vectors wide (at most 8; `nv` at most [`Isa::MAX_NV`]): as
    /// many accumulators as the registers hold beside `nv` vectors of `b` and a broadcast.
    fn rows(nv: usize) -> usize;
    /// Vectors per tile row.
    const MAX_NV: usize;
    /// Whether a masked load or store costs what a full one does (AVX-512's mask registers):
    /// then each row's last vector is always masked, which keeps the tile's loop free of a
    /// test; otherwise only a partial one is.
    const FREE_MASKS: bool;

    unsafe fn mask(n: usize) -> Self::M;
    unsafe fn zero() -> Self::V;
    unsafe fn splat(x: f64) -> Self::V;
    unsafe fn load(p: *const f64) -> Self::V;
    /// The masked lanes from `p`, the others 0 (nothing read there).
    unsafe fn load_masked(m: Self::M, p: *const f64) -> Self::V;
    unsafe fn store(p: *mut f64, v: Self::V);
    unsafe fn store_masked(m: Self::M, p: *mut f64, v: Self::V);
    /// `a·b + c`, rounded once.
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn mul(a: Self::V, b: Self::V) -> Self::V;

    /// One `(MR, LANES·NV)` block of `c` ([`Tile::fused`] or [`Tile::plain`]), compiled with
    /// the set's target features so every operation above inlines.
    unsafe fn tile<const MR: usize, const NV: usize, const FUSED: bool>(t: &Tile<Self>);
}

thread_local! {
    /// `b` copied row-contiguous when neither orientation finds contiguous rows; grows once.
    static PACK: RefCell<Storage> = RefCell::new(Storage::default());
}

/// `c ← β·c + a·b` for `a` `(m, k)`, `b` `(k, n)`, `c` `(m, n)` with element `(i, j)` at
/// `c + i·crs + j·ccs`, at `level`.
///
/// # Safety
/// The CPU runs `level`; every element of `a`, `b` and `c` addressed by the shapes and strides
/// is in bounds; `c`'s elements are distinct and overlap neither `a` nor `b`.
#[allow(clippy::too_many_arguments)] // a BLAS signature
pub unsafe fn gemm(
    level: Level,
    sum: Sum,
    dims: (usize, usize, usize),
    a: Strided,
    b: Strided,
    beta: f64,
    c: *mut f64,
    crs: isize,
    ccs: isize,
) {
    match level {
        #[cfg(target_arch = "x86_64")]
        Level::Avx512 => gemm_on::<avx512::Avx512>(sum, dims, a, b, beta, c, crs, ccs),
        #[cfg(target_arch = "x86_64")]
        Level::Avx2 => gemm_on::<avx2::Avx2>(sum, dims, a, b, beta, c, crs, ccs),
        _ => gemm_on::<portable::Portable>(sum, dims, a, b, beta, c, crs, ccs),
    }
}

#[allow(clippy::too_many_arguments)]
unsafe fn gemm_on<I: Isa>(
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
    // the orientation that fills the lanes (n < LANES wastes them) and needs no copy.
    let transpose = if n >= I::LANES {
        b.cs != 1 && a.rs == 1 && m >= I::LANES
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
        return run::<I>(sum, (m, k, n), a, b.ptr, b.rs, beta, c, crs, ccs);
    }
    PACK.with(|pack| {
        let mut pack = pack.borrow_mut();
        // Rows padded to whole cache lines, so each starts on one.
        let width = n.next_multiple_of(8);
        pack.resize(k * width, 0.0);
        for (l, row) in pack.chunks_exact_mut(width).enumerate() {
            let src = b.ptr.offset(l as isize * b.rs);
            for (j, v) in row[..n].iter_mut().enumerate() {
                *v = *src.offset(j as isize * b.cs);
            }
        }
        let packed = pack.as_ptr();
        run::<I>(sum, (m, k, n), a, packed, width as isize, beta, c, crs, ccs);
    })
}

/// Column blocks of up to `MAX_NV` vectors, row blocks of [`Isa::rows`].
#[allow(clippy::too_many_arguments)]
unsafe fn run<I: Isa>(
    sum: Sum,
    (m, k, n): (usize, usize, usize),
    a: Strided,
    b: *const f64,
    brs: isize,
    beta: f64,
    c: *mut f64,
    crs: isize,
    ccs: isize,
) {
    let block = I::LANES * I::MAX_NV;
    let mut j0 = 0;
    while j0 < n {
        let w = (n - j0).min(block);
        let nv = w.div_ceil(I::LANES);
        let tail = w - (nv - 1) * I::LANES;
        let rows = I::rows(nv);
        let mut i0 = 0;
        while i0 < m {
            let mr = (m - i0).min(rows);
            let t = Tile::<I> {
                k,
                a: a.ptr.offset(i0 as isize * a.rs),
                ars: a.rs,
                acs: a.cs,
                b: b.add(j0),
                brs,
                c: c.offset(i0 as isize * crs + j0 as isize * ccs),
                crs,
                ccs,
                mask: I::mask(tail),
                tail,
                partial: tail < I::LANES,
                beta,
            };
            macro_rules! dispatch {
                ($($nv:literal: $($mr:literal)*;)*) => {
                    match (sum, nv, mr) {
                        $($(
                            (Sum::Fused, $nv, $mr) => I::tile::<$mr, $nv, true>(&t),
                            (Sum::Plain, $nv, $mr) => I::tile::<$mr, $nv, false>(&t),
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

/// One `(MR, LANES·NV)` block of `c`; the last vector of each row holds the lanes in `mask`
/// (all of them unless `partial`).
#[derive(Clone, Copy)]
pub(super) struct Tile<I: Isa> {
    k: usize,
    a: *const f64,
    ars: isize,
    acs: isize,
    b: *const f64,
    brs: isize,
    c: *mut f64,
    crs: isize,
    ccs: isize,
    mask: I::M,
    /// Lanes in the last vector (`mask`'s).
    tail: usize,
    partial: bool,
    beta: f64,
}

impl<I: Isa> Tile<I> {
    /// Whether vector `v` of `nv` is the partial one.
    #[inline(always)]
    fn is_partial(&self, v: usize, nv: usize) -> bool {
        (I::FREE_MASKS || self.partial) && v + 1 == nv
    }

    /// `p[0..LANES]`, or the masked lanes of it for the partial vector.
    #[inline(always)]
    unsafe fn load_row(&self, p: *const f64, v: usize, nv: usize) -> I::V {
        if self.is_partial(v, nv) {
            I::load_masked(self.mask, p)
        } else {
            I::load(p)
        }
    }

    #[inline(always)]
    unsafe fn store_row(&self, p: *mut f64, v: usize, nv: usize, x: I::V) {
        if self.is_partial(v, nv) {
            I::store_masked(self.mask, p, x)
        } else {
            I::store(p, x)
        }
    }

    /// `c[i, LANES·v..]` (lanes past the mask read as 0), for any column stride.
    #[inline(always)]
    unsafe fn load_c(&self, i: usize, v: usize, nv: usize) -> I::V {
        let p = self
            .c
            .offset(i as isize * self.crs + (I::LANES * v) as isize * self.ccs);
        if self.ccs == 1 {
            return self.load_row(p, v, nv);
        }
        let lanes = self.lanes(v, nv);
        let mut t = [0.0; 8];
        for (j, t) in t[..lanes].iter_mut().enumerate() {
            *t = *p.offset(j as isize * self.ccs);
        }
        I::load(t.as_ptr())
    }

    #[inline(always)]
    unsafe fn store_c(&self, i: usize, v: usize, nv: usize, x: I::V) {
        let p = self
            .c
            .offset(i as isize * self.crs + (I::LANES * v) as isize * self.ccs);
        if self.ccs == 1 {
            return self.store_row(p, v, nv, x);
        }
        let mut t = [0.0; 8];
        I::store(t.as_mut_ptr(), x);
        for (j, t) in t[..self.lanes(v, nv)].iter().enumerate() {
            *p.offset(j as isize * self.ccs) = *t;
        }
    }

    /// How many of vector `v`'s lanes are columns of `c`.
    #[inline(always)]
    fn lanes(&self, v: usize, nv: usize) -> usize {
        if self.is_partial(v, nv) {
            self.tail
        } else {
            I::LANES
        }
    }

    /// `acc[i][v] ← acc[i][v] + a[i, l]·b[l, LANES·v..]` for `l` in `l0..l1`: one fused
    /// multiply-add each (`FMA`), or a rounded product then a rounded sum.
    #[inline(always)]
    unsafe fn sweep<const MR: usize, const NV: usize, const FMA: bool>(
        &self,
        acc: &mut [[I::V; NV]; MR],
        l0: usize,
        l1: usize,
    ) {
        // Row offsets of a hoisted and both pointers stepped: no address arithmetic chains
        // through the loop body.
        let rows: [isize; MR] = std::array::from_fn(|i| i as isize * self.ars);
        let mut ap = self.a.offset(l0 as isize * self.acs);
        let mut bp = self.b.offset(l0 as isize * self.brs);
        // A local copy: through the reference, the accumulators were stored back to memory
        // on every step.
        let mut local = *acc;
        for _ in l0..l1 {
            let mut bv = [I::zero(); NV];
            for (v, x) in bv.iter_mut().enumerate() {
                *x = self.load_row(bp.add(I::LANES * v), v, NV);
            }
            for (row, &off) in local.iter_mut().zip(&rows) {
                let av = I::splat(*ap.offset(off));
                for (x, b) in row.iter_mut().zip(&bv) {
                    *x = if FMA {
                        I::fma(av, *b, *x)
                    } else {
                        I::add(*x, I::mul(av, *b))
                    };
                }
            }
            ap = ap.offset(self.acs);
            bp = bp.offset(self.brs);
        }
        *acc = local;
    }

    /// [`Sum::Fused`]: per block of `KC`, fused chains from +0, then `c ← (β·)c + block`.
    #[inline(always)]
    pub(super) unsafe fn fused<const MR: usize, const NV: usize>(&self) {
        let mut l0 = 0;
        loop {
            let kc = KC.min(self.k - l0);
            let mut acc = [[I::zero(); NV]; MR];
            self.sweep::<MR, NV, true>(&mut acc, l0, l0 + kc);
            let first = l0 == 0;
            if self.ccs == 1 && (!first || self.beta == 1.0 || self.beta == 0.0) {
                // The common cases, decided once per tile (the general loop below re-tests β
                // and the layout per vector).
                let store = first && self.beta == 0.0;
                for (i, row) in acc.iter().enumerate() {
                    let p = self.c.offset(i as isize * self.crs);
                    for (v, x) in row.iter().enumerate() {
                        let q = p.add(I::LANES * v);
                        let out = if store {
                            *x
                        } else {
                            I::add(self.load_row(q, v, NV), *x)
                        };
                        self.store_row(q, v, NV, out);
                    }
                }
            } else {
                for (i, row) in acc.iter().enumerate() {
                    for (v, x) in row.iter().enumerate() {
                        let out = if first && self.beta == 0.0 {
                            *x
                        } else {
                            let mut cv = self.load_c(i, v, NV);
                            if first && self.beta != 1.0 {
                                cv = I::mul(cv, I::splat(self.beta));
                            }
                            I::add(cv, *x)
                        };
                        self.store_c(i, v, NV, out);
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
    #[inline(always)]
    pub(super) unsafe fn plain<const MR: usize, const NV: usize>(&self) {
        let mut acc = [[I::zero(); NV]; MR];
        if self.beta != 0.0 {
            for (i, row) in acc.iter_mut().enumerate() {
                for (v, x) in row.iter_mut().enumerate() {
                    *x = self.load_c(i, v, NV);
                }
            }
            if self.beta != 1.0 {
                let beta = I::splat(self.beta);
                acc.iter_mut().flatten().for_each(|x| *x = I::mul(*x, beta));
            }
        }
        self.sweep::<MR, NV, false>(&mut acc, 0, self.k);
        for (i, row) in acc.iter().enumerate() {
            for (v, x) in row.iter().enumerate() {
                self.store_c(i, v, NV, *x);
            }
        }
    }

    /// [`Tile::fused`] or [`Tile::plain`].
    #[inline(always)]
    pub(super) unsafe fn compute<const MR: usize, const NV: usize, const FUSED: bool>(&self) {
        if FUSED {
            self.fused::<MR, NV>()
        } else {
            self.plain::<MR, NV>()
        }
    }
}
