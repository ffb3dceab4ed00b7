//! Row-major matrices, strided views and the one matrix product, [`gemm`].

use nalgebra::{DMatrixView, DMatrixViewMut, Dyn};

use super::storage::Storage;

/// A read-only strided matrix view (nalgebra), as used by `gemm`.
pub type View<'a> = DMatrixView<'a, f64, Dyn, Dyn>;
/// A mutable strided matrix view.
pub type ViewMut<'a> = DMatrixViewMut<'a, f64, Dyn, Dyn>;

/// Row-major dynamic matrix. Shrinking the row count keeps the storage, so a buffer sized once
/// for the largest batch is reused without allocating.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mat {
    data: Storage,
    rows: usize,
    cols: usize,
}

/// A borrowed matrix with arbitrary strides: a [`Mat`], some of its rows, or its transpose.
#[derive(Debug, Clone, Copy)]
pub struct MatRef<'a> {
    data: &'a [f64],
    rows: usize,
    cols: usize,
    /// Distance between consecutive rows.
    rs: usize,
    /// Distance between consecutive columns.
    cs: usize,
}

impl<'a> MatRef<'a> {
    pub fn nrows(&self) -> usize {
        self.rows
    }

    pub fn ncols(&self) -> usize {
        self.cols
    }

    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.rs + c * self.cs]
    }

    /// Columns `start..start + n` (a strided view, no copy).
    pub fn cols(self, start: usize, n: usize) -> MatRef<'a> {
        assert!(start + n <= self.cols, "MatRef::cols: columns out of range");
        MatRef {
            data: &self.data[(start * self.cs).min(self.data.len())..],
            cols: n,
            ..self
        }
    }

    /// Rows `start..start + n` (a strided view, no copy).
    pub fn rows(self, start: usize, n: usize) -> MatRef<'a> {
        assert!(start + n <= self.rows, "MatRef::rows: rows out of range");
        MatRef {
            data: &self.data[(start * self.rs).min(self.data.len())..],
            rows: n,
            ..self
        }
    }

    /// The transpose (swapped strides, no copy).
    pub fn t(self) -> MatRef<'a> {
        MatRef {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
            ..self
        }
    }

    /// Panics unless every element the shape and strides address lies in `data` (what the
    /// hand-written kernel, reading through raw pointers, relies on).
    fn check_bounds(&self) {
        if self.rows > 0 && self.cols > 0 {
            let last = (self.rows - 1) * self.rs + (self.cols - 1) * self.cs;
            assert!(last < self.data.len(), "MatRef: view out of bounds");
        }
    }

    /// The same matrix as a nalgebra view.
    pub fn nalgebra(&self) -> View<'a> {
        View::from_slice_with_strides(self.data, self.rows, self.cols, self.rs, self.cs)
    }
}

impl Mat {
    pub fn zeros(rows: usize, cols: usize) -> Mat {
        Mat {
            data: Storage::zeros(rows * cols),
            rows,
            cols,
        }
    }

    /// A `rows × cols` matrix from row-major values.
    pub fn from_rows(rows: usize, cols: usize, data: Vec<f64>) -> Mat {
        assert_eq!(data.len(), rows * cols, "Mat::from_rows: wrong length");
        let mut storage = Storage::default();
        storage.extend_from_slice(&data);
        Mat {
            data: storage,
            rows,
            cols,
        }
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Use `rows` rows (new ones are zero); allocates only when growing past any earlier size.
    pub fn set_rows(&mut self, rows: usize) {
        self.data.resize(rows * self.cols, 0.0);
        self.rows = rows;
    }

    /// Reuse the storage for a `rows × cols` matrix (contents unspecified until written).
    pub fn set_shape(&mut self, rows: usize, cols: usize) {
        self.cols = cols;
        self.set_rows(rows);
    }

    /// Append `other`'s rows (the same width; an empty matrix takes `other`'s width).
    pub fn append_rows(&mut self, other: &Mat) {
        if self.rows == 0 {
            self.cols = other.cols;
        }
        assert_eq!(self.cols, other.cols, "Mat::append_rows: width");
        self.data.extend_from_slice(&other.data);
        self.rows += other.rows;
    }

    /// Become a copy of `other`'s rows `start..start + n`.
    pub fn copy_rows_from(&mut self, other: &Mat, start: usize, n: usize) {
        self.set_shape(n, other.cols);
        self.data
            .copy_from_slice(&other.data[start * other.cols..(start + n) * other.cols]);
    }

    /// Become a copy of `other` without allocating when the storage is large enough.
    pub fn copy_from(&mut self, other: &Mat) {
        self.set_shape(other.rows, other.cols);
        self.data.copy_from_slice(&other.data);
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.data
    }

    pub fn row(&self, r: usize) -> &[f64] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }

    pub fn row_mut(&mut self, r: usize) -> &mut [f64] {
        &mut self.data[r * self.cols..(r + 1) * self.cols]
    }

    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.cols + c]
    }

    pub fn fill(&mut self, value: f64) {
        self.data.fill(value);
    }

    /// The whole matrix.
    pub fn view(&self) -> MatRef<'_> {
        self.rows_view(0, self.rows)
    }

    /// Rows `start..start + n`.
    pub fn rows_view(&self, start: usize, n: usize) -> MatRef<'_> {
        MatRef {
            data: &self.data[start * self.cols..(start + n) * self.cols],
            rows: n,
            cols: self.cols,
            rs: self.cols,
            cs: 1,
        }
    }

    /// Columns `start..start + n` of every row (a strided view, no copy).
    pub fn cols_view(&self, start: usize, n: usize) -> MatRef<'_> {
        assert!(
            start + n <= self.cols,
            "Mat::cols_view: columns out of range"
        );
        MatRef {
            data: &self.data[start.min(self.data.len())..],
            rows: self.rows,
            cols: n,
            rs: self.cols,
            cs: 1,
        }
    }

    /// The same values as `rows × cols` (row-major reshape, no copy).
    pub fn reshaped(&self, rows: usize, cols: usize) -> MatRef<'_> {
        assert_eq!(rows * cols, self.rows * self.cols, "Mat::reshaped: size");
        MatRef {
            data: &self.data[..rows * cols],
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose (swapped strides, no copy).
    pub fn t(&self) -> MatRef<'_> {
        self.view().t()
    }
}

/// `c = a·b + beta·c` for a row-major `c`.
///
/// Products whose dimensions all exceed [`SMALL_DIM`] sum in fused multiply-adds, in blocks of
/// [`INNER_BLOCK`] (matrixmultiply's arithmetic, what nalgebra's `gemm` ran); smaller ones (the
/// 2-logit policy head) in a rounded product and sum per term (nalgebra's direct loop). Both
/// run in the hand-written kernel of [`super::kernel`] at the process's [`simd::level`], each
/// level with the same bits (tested against the definition), without allocating.
///
/// [`simd::level`]: super::simd::level
pub fn gemm(c: &mut Mat, a: MatRef, b: MatRef, beta: f64) {
    gemm_in_batch(c, a, b, beta, c.rows());
}

/// Products with a dimension at most this follow the direct loop's arithmetic in [`gemm`].
pub const SMALL_DIM: usize = 5;

/// The inner-dimension block length at whose multiples a product may be cut ([`gemm_part`]):
/// the kernel's sum block.
pub const INNER_BLOCK: usize = super::kernel::KC;

/// [`gemm`] for `a`'s rows as part of a batch of `batch_rows` rows (at least `a`'s): each
/// row gets the bits a product over the whole batch would give it (the arithmetic depends on
/// the row count only through whether it exceeds [`SMALL_DIM`]; rows do not interact).
pub fn gemm_in_batch(c: &mut Mat, a: MatRef, b: MatRef, beta: f64, batch_rows: usize) {
    gemm_part(c, a, b, beta, (batch_rows, a.ncols(), c.cols()));
}

/// [`gemm`] as one block of a larger product of dimensions `whole = (m, k, n)`, whose sizes
/// pick the arithmetic. A product computed in blocks of rows (of `a` and `c`) gets the whole
/// product's bits; so does one computed in blocks of its inner dimension — blocks of `a`'s
/// columns and `b`'s rows, each added into `c` with β = 1 — cut at multiples of
/// [`INNER_BLOCK`] (each element's sum then runs over the same terms in the same order).
pub fn gemm_part(c: &mut Mat, a: MatRef, b: MatRef, beta: f64, whole: (usize, usize, usize)) {
    gemm_at(super::simd::level(), c, a, b, beta, whole);
}

/// [`gemm_part`] at a given level (the CPU must run it).
pub(super) fn gemm_at(
    level: super::simd::Level,
    c: &mut Mat,
    a: MatRef,
    b: MatRef,
    beta: f64,
    whole: (usize, usize, usize),
) {
    let (m, n) = (c.rows(), c.cols());
    let k = a.ncols();
    assert_eq!(a.nrows(), m, "gemm: rows of a");
    assert_eq!((b.nrows(), b.ncols()), (k, n), "gemm: shape of b");
    assert!(
        whole.0 >= m && whole.1 >= k && whole.2 >= n,
        "gemm: a block of a product is no larger than the product"
    );
    assert!(level.supported(), "gemm: this CPU does not run {level}");
    let fused = whole.0 > SMALL_DIM && whole.1 > SMALL_DIM && whole.2 > SMALL_DIM;
    use super::kernel::{Strided, Sum};
    a.check_bounds();
    b.check_bounds();
    let sum = if fused { Sum::Fused } else { Sum::Plain };
    let strided = |v: &MatRef| Strided {
        ptr: v.data.as_ptr(),
        rs: v.rs as isize,
        cs: v.cs as isize,
    };
    // SAFETY: the CPU runs the level (asserted); the views' elements are in bounds (checked)
    // and c is a distinct, exclusively borrowed row-major buffer of m·n elements.
    unsafe {
        super::kernel::gemm(
            level,
            sum,
            (m, k, n),
            strided(&a),
            strided(&b),
            beta,
            c.data.as_mut_ptr(),
            n as isize,
            1,
        )
    };
}

/// The level the kernels run at, by its name in `METARL_SIMD` and `run.json`.
pub fn simd_level() -> &'static str {
    super::simd::level().name()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::random_mat;
    use crate::nn::simd::Level;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn mat_views_and_transpose() {
        let m = Mat::from_rows(2, 3, vec![1., 2., 3., 4., 5., 6.]);
        let c = m.cols_view(1, 2);
        assert_eq!(
            (c.get(0, 0), c.get(1, 1), c.nrows(), c.ncols()),
            (2.0, 6.0, 2, 2)
        );
        assert_eq!(c.t().get(1, 0), 3.0);
        assert_eq!(m.reshaped(3, 2).get(2, 0), 5.0);
        assert_eq!(m.view().get(1, 0), 4.0);
        assert_eq!(m.t().get(0, 1), 4.0);
        assert_eq!((m.t().nrows(), m.t().ncols()), (3, 2));
        assert_eq!(m.rows_view(1, 1).get(0, 2), 6.0);
        assert_eq!(m.t().nalgebra()[(2, 1)], 6.0);
        // Rows of a column view and of a transpose step by their own row stride.
        let w = Mat::from_rows(3, 4, (0..12).map(f64::from).collect());
        let r = w.cols_view(1, 2).rows(1, 2);
        assert_eq!(
            (r.get(0, 0), r.get(1, 1), r.nrows(), r.ncols()),
            (5.0, 10.0, 2, 2)
        );
        let r = w.t().rows(2, 2);
        assert_eq!(
            (r.get(0, 0), r.get(1, 2), r.nrows(), r.ncols()),
            (2.0, 11.0, 2, 3)
        );
    }

    /// Every level's product against the textbook sum, with transposes, row ranges and every
    /// beta case.
    #[test]
    fn gemm_matches_definition_at_every_level() {
        for level in Level::supported_levels() {
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            for &(m, k, n) in &[(3, 4, 2), (9, 2, 7), (8, 9, 10), (1, 1, 1), (17, 64, 2)] {
                for &(ta, tb) in &[(false, false), (true, false), (false, true), (true, true)] {
                    for &beta in &[0.0, 1.0, 0.5] {
                        let a = if ta {
                            random_mat(k, m, &mut rng)
                        } else {
                            random_mat(m + 2, k, &mut rng)
                        };
                        let b = if tb {
                            random_mat(n, k, &mut rng)
                        } else {
                            random_mat(k, n, &mut rng)
                        };
                        let av = if ta { a.t() } else { a.rows_view(1, m) };
                        let bv = if tb { b.t() } else { b.view() };
                        let c0 = random_mat(m, n, &mut rng);
                        let mut c = c0.clone();
                        gemm_at(level, &mut c, av, bv, beta, (m, k, n));
                        for i in 0..m {
                            for j in 0..n {
                                let dot: f64 = (0..k).map(|l| av.get(i, l) * bv.get(l, j)).sum();
                                let want = dot + beta * c0.get(i, j);
                                assert!(
                                    (c.get(i, j) - want).abs() < 1e-12,
                                    "{level}: {m}x{k}x{n} {ta} {tb} {beta}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// The arithmetic of the module docs, one element at a time: [`Sum::Fused`]'s blocks of
    /// fused chains from +0 (`fused`), or [`Sum::Plain`]'s rounded products and sums.
    ///
    /// [`Sum::Fused`]: super::super::kernel::Sum::Fused
    /// [`Sum::Plain`]: super::super::kernel::Sum::Plain
    fn definition(c: &mut Mat, a: MatRef, b: MatRef, beta: f64, fused: bool) {
        let (m, n, k) = (c.rows(), c.cols(), a.ncols());
        for i in 0..m {
            for j in 0..n {
                let c0 = c.get(i, j);
                let mut out = if fused {
                    f64::NAN
                } else if beta == 0.0 {
                    0.0
                } else {
                    beta * c0
                };
                for l0 in (0..k.max(1)).step_by(INNER_BLOCK) {
                    if !fused {
                        for l in l0..(l0 + INNER_BLOCK).min(k) {
                            out += a.get(i, l) * b.get(l, j);
                        }
                        continue;
                    }
                    let mut block = 0.0;
                    for l in l0..(l0 + INNER_BLOCK).min(k) {
                        block = a.get(i, l).mul_add(b.get(l, j), block);
                    }
                    out = if l0 > 0 {
                        out + block
                    } else if beta == 0.0 {
                        block
                    } else {
                        beta * c0 + block
                    };
                }
                c.row_mut(i)[j] = out;
            }
        }
    }

    /// Every level's kernel against [`definition`], bit for bit: shapes from 1 to past the
    /// tiles' sizes and the sum blocks (256), every stride pattern the layers use (rows,
    /// columns and transposes of row-major matrices), every beta.
    #[test]
    fn every_level_gives_the_definitions_bits() {
        let levels = Level::supported_levels();
        eprintln!("levels compared with the definition: {levels:?}");
        for level in levels {
            check_cases(|c, a, b, beta, fused| {
                let want = {
                    let mut w = c.clone();
                    definition(&mut w, a, b, beta, fused);
                    w
                };
                let whole = (c.rows(), a.ncols(), c.cols());
                gemm_at(level, c, a, b, beta, whole);
                (level.name(), want)
            });
        }
    }

    /// [`definition`]'s fused sums are matrixmultiply's (nalgebra's `gemm`, every dimension
    /// above 5), where matrixmultiply picks a kernel with fused multiply-adds (AVX-512 or
    /// FMA+AVX2): the arithmetic the pins were first recorded with. Elsewhere matrixmultiply
    /// rounds products and sums apart and is not compared.
    #[test]
    fn the_fused_definition_is_matrixmultiplys() {
        #[cfg(target_arch = "x86_64")]
        let fma = std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let fma = false;
        if !fma {
            eprintln!("matrixmultiply has no FMA kernel on this CPU: not compared");
            return;
        }
        check_cases(|c, a, b, beta, fused| {
            let mut want = c.clone();
            definition(&mut want, a, b, beta, fused);
            if fused {
                let (rows, cols) = (c.rows(), c.cols());
                ViewMut::from_slice_with_strides_mut(c.as_mut_slice(), rows, cols, cols, 1).gemm(
                    1.0,
                    &a.nalgebra(),
                    &b.nalgebra(),
                    beta,
                );
            } else {
                c.as_mut_slice().copy_from_slice(want.as_slice());
            }
            ("matrixmultiply", want)
        });
    }

    /// Runs `product(c, a, b, beta, fused)` (which computes into `c` and returns its name and
    /// the expected result) on 400 random shapes and the shapes training uses, each with its
    /// operands in every layout, and compares bits.
    fn check_cases(
        mut product: impl FnMut(&mut Mat, MatRef, MatRef, f64, bool) -> (&'static str, Mat),
    ) {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let dims: Vec<(usize, usize, usize)> = (0..400)
            .map(|_| {
                let mut d = || match rng.random_range(0..4) {
                    0 => rng.random_range(1..=6),
                    1 => rng.random_range(6..=17),
                    2 => rng.random_range(17..=70),
                    _ => [8, 12, 16, 24, 32, 33, 64, 65, 72][rng.random_range(0..9)],
                };
                (d(), d(), d())
            })
            .collect();
        // The shapes training uses, and ones whose sums run over several blocks of KC or whose
        // c the kernel writes transposed (n < lanes with a transposed a), each with every β
        // and layout.
        let fixed = [
            (64, 300, 64),
            (64, 1267, 2),
            (7, 513, 9),
            (2, 700, 64),
            (1267, 64, 2),
            (300, 64, 12),
            (6, 12, 64),
            (5, 64, 64),
            (64, 300, 7),
            (300, 64, 2),
            (3, 40, 3),
        ];
        let mut cases = 0;
        let mut check = |(m, k, n): (usize, usize, usize), ta: bool, tb: bool, beta: f64| {
            // a as rows 1.. of a taller matrix, its columns 2.. of a wider one, or a transpose.
            let a_big = if ta {
                awkward(k, m + 3, &mut rng)
            } else {
                awkward(m + 1, k + 2, &mut rng)
            };
            let a = if ta {
                a_big.cols_view(3, m).t()
            } else {
                a_big.rows_view(1, m).cols(2, k)
            };
            let b_big = if tb {
                awkward(n + 1, k, &mut rng)
            } else {
                awkward(k, n + 1, &mut rng)
            };
            let b = if tb {
                b_big.t().cols(1, n)
            } else {
                b_big.cols_view(1, n)
            };
            // With β = 0, c is never read: NaN there must not show.
            let c0 = if beta == 0.0 {
                Mat::from_rows(m, n, vec![f64::NAN; m * n])
            } else {
                awkward(m, n, &mut rng)
            };
            let fused = m > SMALL_DIM && n > SMALL_DIM && k > SMALL_DIM;
            let mut got = c0.clone();
            let (name, want) = product(&mut got, a, b, beta, fused);
            for (x, (g, w)) in got.as_slice().iter().zip(want.as_slice()).enumerate() {
                assert!(
                    g.to_bits() == w.to_bits() && !g.is_nan(),
                    "{name}: {m}x{k}x{n} ta {ta} tb {tb} beta {beta}: element {x}: {g} vs {w}"
                );
            }
            cases += 1;
        };
        let betas = [0.0, 1.0, 0.5, -0.0];
        let mut pick = ChaCha8Rng::seed_from_u64(16);
        for dims in dims {
            let (ta, tb) = (pick.random_bool(0.5), pick.random_bool(0.5));
            let beta = betas[pick.random_range(0..4)];
            check(dims, ta, tb, beta);
        }
        for dims in fixed {
            for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
                for beta in betas {
                    check(dims, ta, tb, beta);
                }
            }
        }
        assert_eq!(cases, 576);
    }

    /// A matrix of values that exercise rounding: mixed magnitudes and signs, some ±0.
    fn awkward(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Mat {
        use rand::Rng;
        let data = (0..rows * cols)
            .map(|_| match rng.random_range(0..10) {
                0 => 0.0,
                1 => -0.0,
                2 => rng.random_range(-1e-3..1e-3),
                3 => rng.random_range(-1e3..1e3),
                _ => rng.random_range(-1.0..1.0),
            })
            .collect();
        Mat::from_rows(rows, cols, data)
    }
}
