//! Network layers with hand-written backprop on nalgebra, in `f64`.
//!
//! Conventions (llm.c style):
//! - Batches are row-major: row `i` of an `(n, d)` [`Mat`] is sample `i`.
//! - Every `forward` sits directly above its `backward`. Forward stores what backward needs
//!   (a layer's input or output); backward *accumulates* (`+=`) into gradient buffers and never
//!   touches the weights. [`Params::zero_grad`] clears them; the optimizer applies them.
//! - Matrix products go through nalgebra's `gemm` on strided views, so transposes are free and
//!   nothing is allocated once the buffers have reached their working size.

use nalgebra::{DMatrixView, DMatrixViewMut, Dyn};
use rand::Rng;
use rand_distr::{Distribution, Normal, Uniform};
use serde::{Deserialize, Serialize};

/// A read-only strided matrix view (nalgebra), as used by `gemm`.
pub type View<'a> = DMatrixView<'a, f64, Dyn, Dyn>;
/// A mutable strided matrix view.
pub type ViewMut<'a> = DMatrixViewMut<'a, f64, Dyn, Dyn>;

/// Row-major dynamic matrix. Shrinking the row count keeps the storage, so a buffer sized once
/// for the largest batch is reused without allocating.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mat {
    data: Vec<f64>,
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

    /// The same matrix as a nalgebra view.
    pub fn nalgebra(&self) -> View<'a> {
        View::from_slice_with_strides(self.data, self.rows, self.cols, self.rs, self.cs)
    }
}

impl Mat {
    pub fn zeros(rows: usize, cols: usize) -> Mat {
        Mat {
            data: vec![0.0; rows * cols],
            rows,
            cols,
        }
    }

    /// A `rows × cols` matrix from row-major values.
    pub fn from_rows(rows: usize, cols: usize, data: Vec<f64>) -> Mat {
        assert_eq!(data.len(), rows * cols, "Mat::from_rows: wrong length");
        Mat { data, rows, cols }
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

    /// The transpose (swapped strides, no copy).
    pub fn t(&self) -> MatRef<'_> {
        self.view().t()
    }

    fn view_mut(&mut self) -> ViewMut<'_> {
        let (rows, cols) = (self.rows, self.cols);
        ViewMut::from_slice_with_strides_mut(&mut self.data, rows, cols, cols, 1)
    }
}

/// `c = alpha·a·b + beta·c` for a row-major `c`.
///
/// Products whose dimensions all exceed nalgebra's `SMALL_DIM` (5) go to nalgebra's `gemm`, which
/// hands the strided views to matrixmultiply. Smaller ones (the 2-logit policy head) use a direct
/// loop: nalgebra 0.35's small-size fallback loops over the underlying slice's length, which is
/// wrong for views whose row stride is not 1 — and every row-major view here has one.
pub fn gemm(c: &mut Mat, alpha: f64, a: MatRef, b: MatRef, beta: f64) {
    let (m, n) = (c.rows(), c.cols());
    let k = a.ncols();
    assert_eq!(a.nrows(), m, "gemm: rows of a");
    assert_eq!((b.nrows(), b.ncols()), (k, n), "gemm: shape of b");
    if m > 5 && n > 5 && k > 5 {
        c.view_mut().gemm(alpha, &a.nalgebra(), &b.nalgebra(), beta);
        return;
    }
    if beta == 0.0 {
        c.fill(0.0);
    } else if beta != 1.0 {
        c.data.iter_mut().for_each(|v| *v *= beta);
    }
    for i in 0..m {
        let c_row = &mut c.data[i * n..(i + 1) * n];
        for l in 0..k {
            let a_il = alpha * a.data[i * a.rs + l * a.cs];
            if b.cs == 1 {
                // Contiguous rows of b: a plain axpy the compiler vectorises.
                let b_row = &b.data[l * b.rs..l * b.rs + n];
                for (cv, bv) in c_row.iter_mut().zip(b_row) {
                    *cv += a_il * bv;
                }
            } else {
                let b_row = &b.data[l * b.rs..];
                for (j, cv) in c_row.iter_mut().enumerate() {
                    *cv += a_il * b_row[j * b.cs];
                }
            }
        }
    }
}

/// The f64 matrix kernel matrixmultiply (behind nalgebra's `gemm`) selects on this CPU, by
/// the same feature tests in the same order: results are bit-reproducible per kernel.
pub fn simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512";
        }
        if std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2")
        {
            return "fma-avx2";
        }
        if std::arch::is_x86_feature_detected!("avx") {
            return "avx";
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        if std::arch::is_aarch64_feature_detected!("neon") {
            return "neon";
        }
    }
    "portable"
}

/// Element-wise nonlinearity between hidden layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    #[default]
    Tanh,
    Relu,
}

/// `e^x` for `x ≤ 0`, branch-free so loops over it vectorise: `x = n·ln2 + r` (Cody–Waite,
/// `|r| ≤ ln2/2` up to rounding), a degree-12 Taylor polynomial for `e^r`, and `2^n` put into the exponent
/// bits. Arguments below −700 are clamped (the result, ~1e-304, is 0 for every use here).
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    // fdlibm's split of ln 2: the high part has 20 trailing zero bits, so `n·LN2_HI` is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let x = x.max(-700.0);
    // Round to nearest by adding and subtracting 1.5·2^52 (exact for |v| < 2^51): unlike
    // `f64::round`, which is a libm call on baseline x86-64, this inlines and vectorises.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let n = (x * std::f64::consts::LOG2_E + SHIFT) - SHIFT;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // Horner form of Σ_{k≤12} r^k / k!; the truncation error is below 1e-17 for |r| ≤ 0.35.
    let mut p = 1.0 / 479_001_600.0;
    for c in [
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * r + c;
    }
    p * f64::from_bits(((n as i64 + 1023) as u64) << 52)
}

/// `tanh` without libm: `(1 − t)/(1 + t)` with `t = e^{−2|x|}`, and near 0, where `1 − t`
/// would cancel, a Taylor polynomial to `x^9`. Branch-free, so [`Activation::forward`]
/// vectorises; libm's `tanh` was the top entry of the training profile. Relative error against
/// libm below 1e-14 (tested).
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    let a = x.abs();
    let t = exp_nonpositive(-2.0 * a);
    let far = (1.0 - t) / (1.0 + t);
    let a2 = a * a;
    let near = a
        * (1.0
            + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0 + a2 * (62.0 / 2835.0)))));
    let y = if a < 0.0625 { near } else { far };
    // NaN stays NaN (the divergence guard must see it).
    if x.is_nan() {
        x
    } else {
        y.copysign(x)
    }
}

impl Activation {
    // h = f(a), applied in place.
    pub fn forward(self, a: &mut [f64]) {
        match self {
            Activation::Tanh => a.iter_mut().for_each(|v| *v = tanh(*v)),
            Activation::Relu => a.iter_mut().for_each(|v| *v = v.max(0.0)),
        }
    }

    // From the forward output h: tanh' = 1 − h², relu' = [h > 0]; so dA = dH ⊙ f'(h), in place.
    pub fn backward(self, h: &[f64], dh: &mut [f64]) {
        match self {
            Activation::Tanh => {
                for (d, &y) in dh.iter_mut().zip(h) {
                    *d *= 1.0 - y * y;
                }
            }
            Activation::Relu => {
                for (d, &y) in dh.iter_mut().zip(h) {
                    if y <= 0.0 {
                        *d = 0.0;
                    }
                }
            }
        }
    }
}

/// Anything with parameters and matching gradient buffers, visited in a fixed order.
pub trait Params {
    /// Visit every `(parameters, gradients)` tensor pair, mutably.
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64]));
    /// Visit every `(parameters, gradients)` tensor pair.
    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64]));

    fn zero_grad(&mut self) {
        self.visit_mut(&mut |_, g| g.fill(0.0));
    }

    fn num_params(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |p, _| n += p.len());
        n
    }

    /// All parameters, concatenated in visiting order.
    fn flat_params(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.num_params());
        self.visit(&mut |p, _| out.extend_from_slice(p));
        out
    }

    /// All gradients, concatenated in visiting order.
    fn flat_grads(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.num_params());
        self.visit(&mut |_, g| out.extend_from_slice(g));
        out
    }

    /// Restore parameters from [`Params::flat_params`]'s layout; `Err` names both lengths.
    fn set_flat_params(&mut self, values: &[f64]) -> Result<(), String> {
        let expected = self.num_params();
        if values.len() != expected {
            return Err(format!(
                "expected {expected} parameters, found {}",
                values.len()
            ));
        }
        let mut offset = 0;
        self.visit_mut(&mut |p, _| {
            p.copy_from_slice(&values[offset..offset + p.len()]);
            offset += p.len();
        });
        Ok(())
    }

    /// Sum of squared gradients (for the global norm).
    fn grad_sq_norm(&self) -> f64 {
        let mut s = 0.0;
        self.visit(&mut |_, g| s += g.iter().map(|v| v * v).sum::<f64>());
        s
    }

    /// Multiply every gradient by `factor`.
    fn scale_grads(&mut self, factor: f64) {
        self.visit_mut(&mut |_, g| g.iter_mut().for_each(|v| *v *= factor));
    }

    /// True when every parameter and gradient is finite.
    fn all_finite(&self) -> bool {
        let mut ok = true;
        self.visit(&mut |p, g| ok &= p.iter().chain(g).all(|v| v.is_finite()));
        ok
    }
}

/// Fully connected layer `y = x·W + b` with `W` stored `(in, out)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    /// `(in, out)`.
    pub w: Mat,
    /// `(out,)`.
    pub b: Vec<f64>,
    pub dw: Mat,
    pub db: Vec<f64>,
}

/// How a layer's weights are drawn; biases start at zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    /// Glorot/Xavier uniform, `U(±sqrt(6 / (in + out)))`, for tanh; times a scale.
    Xavier(f64),
    /// He/Kaiming normal, `N(0, 2 / in)`, for ReLU; times a scale.
    He(f64),
}

impl Linear {
    pub fn new<R: Rng + ?Sized>(inputs: usize, outputs: usize, init: Init, rng: &mut R) -> Linear {
        let mut w = Mat::zeros(inputs, outputs);
        match init {
            Init::Xavier(scale) => {
                let a = (6.0 / (inputs + outputs) as f64).sqrt();
                let dist = Uniform::new_inclusive(-a, a).expect("finite bound");
                w.as_mut_slice()
                    .iter_mut()
                    .for_each(|v| *v = scale * dist.sample(rng));
            }
            Init::He(scale) => {
                let dist = Normal::new(0.0, (2.0 / inputs as f64).sqrt()).expect("finite std");
                w.as_mut_slice()
                    .iter_mut()
                    .for_each(|v| *v = scale * dist.sample(rng));
            }
        }
        Linear {
            w,
            b: vec![0.0; outputs],
            dw: Mat::zeros(inputs, outputs),
            db: vec![0.0; outputs],
        }
    }

    pub fn inputs(&self) -> usize {
        self.w.rows()
    }

    pub fn outputs(&self) -> usize {
        self.w.cols()
    }

    // x is (n, in), y is (n, out): y = x·W + 1·bᵀ.
    pub fn forward(&self, x: MatRef, y: &mut Mat) {
        let n = x.nrows();
        assert_eq!(x.ncols(), self.inputs(), "Linear::forward: input width");
        y.set_shape(n, self.outputs());
        for r in 0..n {
            y.row_mut(r).copy_from_slice(&self.b);
        }
        gemm(y, 1.0, x, self.w.view(), 1.0);
    }

    // In the forward pass y = x·W + b, so dW += xᵀ·dy, db += Σ_rows dy, dx = dy·Wᵀ.
    pub fn backward(&mut self, x: &Mat, dy: &Mat, dx: Option<&mut Mat>) {
        assert_eq!(x.rows(), dy.rows(), "Linear::backward: batch size");
        gemm(&mut self.dw, 1.0, x.t(), dy.view(), 1.0);
        for r in 0..dy.rows() {
            for (db, &d) in self.db.iter_mut().zip(dy.row(r)) {
                *db += d;
            }
        }
        if let Some(dx) = dx {
            dx.set_shape(dy.rows(), self.inputs());
            gemm(dx, 1.0, dy.view(), self.w.t(), 0.0);
        }
    }
}

impl Params for Linear {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        f(self.w.as_mut_slice(), self.dw.as_mut_slice());
        f(&mut self.b, &mut self.db);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        f(self.w.as_slice(), self.dw.as_slice());
        f(&self.b, &self.db);
    }
}

/// Multi-layer perceptron: `Linear → act → … → Linear` (the last layer is linear).
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub activation: Activation,
}

/// Activations an [`Mlp`] forward pass keeps for its backward pass, plus gradient scratch.
/// One per concurrent use (training, evaluation), so evaluating never disturbs training.
#[derive(Debug, Clone, Default)]
pub struct MlpCache {
    /// `h[k]` is layer `k`'s output (after the activation for hidden layers).
    h: Vec<Mat>,
    /// Scratch for `dL/dh[k]`, two buffers used alternately.
    dh: [Mat; 2],
}

impl MlpCache {
    /// The last forward pass's output.
    pub fn output(&self) -> &Mat {
        self.h.last().expect("an Mlp has at least one layer")
    }

    pub fn output_mut(&mut self) -> &mut Mat {
        self.h.last_mut().expect("an Mlp has at least one layer")
    }
}

impl Mlp {
    /// Layers of `sizes[0] → sizes[1] → … → sizes[last]`. The final layer's initial weights are
    /// multiplied by `final_scale` (small for a policy head: start near uniform).
    pub fn new<R: Rng + ?Sized>(
        sizes: &[usize],
        activation: Activation,
        final_scale: f64,
        rng: &mut R,
    ) -> Mlp {
        assert!(sizes.len() >= 2, "an Mlp needs an input and an output size");
        let last = sizes.len() - 2;
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(k, io)| {
                let scale = if k == last { final_scale } else { 1.0 };
                let init = match activation {
                    Activation::Tanh => Init::Xavier(scale),
                    Activation::Relu => Init::He(scale),
                };
                Linear::new(io[0], io[1], init, rng)
            })
            .collect();
        Mlp { layers, activation }
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs()
    }

    /// Layer widths, input first.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![self.inputs()];
        s.extend(self.layers.iter().map(Linear::outputs));
        s
    }

    pub fn new_cache(&self) -> MlpCache {
        MlpCache {
            h: self
                .layers
                .iter()
                .map(|l| Mat::zeros(0, l.outputs()))
                .collect(),
            dh: [Mat::zeros(0, 1), Mat::zeros(0, 1)],
        }
    }

    // x is (n, in); returns the (n, out) output, cached with every hidden activation.
    pub fn forward<'c>(&self, x: MatRef, cache: &'c mut MlpCache) -> &'c Mat {
        let last = self.layers.len() - 1;
        if cache.h.len() != self.layers.len() {
            // A default or foreign cache: size it for this network (once).
            *cache = self.new_cache();
        }
        for (k, layer) in self.layers.iter().enumerate() {
            let (before, after) = cache.h.split_at_mut(k);
            let out = &mut after[0];
            if k == 0 {
                layer.forward(x, out);
            } else {
                layer.forward(before[k - 1].view(), out);
            }
            if k < last {
                self.activation.forward(out.as_mut_slice());
            }
        }
        cache.output()
    }

    // Backward through every layer from dL/d(output) (n, out); accumulates parameter gradients.
    // If `dx` is given it receives dL/dx (n, in). `x` must be the forward pass's input.
    pub fn backward(&mut self, x: &Mat, cache: &mut MlpCache, dout: &Mat, dx: Option<&mut Mat>) {
        let last = self.layers.len() - 1;
        let MlpCache { h, dh } = cache;
        let [cur, next] = dh;
        cur.copy_from(dout);
        for k in (0..=last).rev() {
            if k < last {
                // In the forward pass h[k] = f(a[k]), so dA = dH ⊙ f'(h[k]).
                self.activation
                    .backward(h[k].as_slice(), cur.as_mut_slice());
            }
            if k == 0 {
                self.layers[0].backward(x, cur, dx);
                break;
            }
            self.layers[k].backward(&h[k - 1], cur, Some(next));
            std::mem::swap(cur, next);
        }
    }
}

impl Params for Mlp {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        for l in &mut self.layers {
            l.visit_mut(f);
        }
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        for l in &self.layers {
            l.visit(f);
        }
    }
}

/// Row-wise `log softmax(logits)` into `out` (same shape), stable by subtracting the max.
pub fn log_softmax(logits: &Mat, out: &mut Mat) {
    out.set_shape(logits.rows(), logits.cols());
    for r in 0..logits.rows() {
        let row = logits.row(r);
        let max = row.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let lse = max + row.iter().map(|&l| (l - max).exp()).sum::<f64>().ln();
        for (o, &l) in out.row_mut(r).iter_mut().zip(row) {
            *o = l - lse;
        }
    }
}

/// Index of the largest value (first on ties): the greedy action.
pub fn argmax(values: &[f64]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

/// What [`policy_gradient_loss`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyLoss {
    /// `−Σ_t w_t log π(a_t|x_t) − β Σ_t H_t`.
    pub loss: f64,
    /// `Σ_t H_t`, the summed entropy of π over the rows.
    pub entropy_sum: f64,
}

// loss = −Σ_t w_t log π(a_t|x_t) − β Σ_t H(π(·|x_t)) over the rows of `logits` (n, k).
// Writes dloss/dlogits into `dlogits`: for the log-likelihood term w_t (π − onehot(a_t)), and
// for the entropy term, with dH/dl_j = −π_j (log π_j + H), β π_j (log π_j + H).
pub fn policy_gradient_loss(
    logits: &Mat,
    actions: &[usize],
    weights: &[f64],
    entropy_coef: f64,
    log_probs: &mut Mat,
    dlogits: &mut Mat,
) -> PolicyLoss {
    let n = logits.rows();
    assert_eq!(actions.len(), n, "policy_gradient_loss: one action per row");
    assert_eq!(weights.len(), n, "policy_gradient_loss: one weight per row");
    log_softmax(logits, log_probs);
    dlogits.set_shape(n, logits.cols());
    let mut loss = 0.0;
    let mut entropy_sum = 0.0;
    for r in 0..n {
        let lp = log_probs.row(r);
        let entropy: f64 = -lp.iter().map(|&l| l.exp() * l).sum::<f64>();
        loss -= weights[r] * lp[actions[r]] + entropy_coef * entropy;
        entropy_sum += entropy;
        let d = dlogits.row_mut(r);
        for (j, dj) in d.iter_mut().enumerate() {
            let p = lp[j].exp();
            let onehot = if j == actions[r] { 1.0 } else { 0.0 };
            *dj = weights[r] * (p - onehot) + entropy_coef * p * (lp[j] + entropy);
        }
    }
    PolicyLoss { loss, entropy_sum }
}

/// Adam with bias correction and per-parameter moment estimates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Steps taken so far.
    pub t: u64,
    pub m: Vec<f64>,
    pub v: Vec<f64>,
}

impl Adam {
    pub fn new(lr: f64, num_params: usize) -> Adam {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vec![0.0; num_params],
            v: vec![0.0; num_params],
        }
    }

    /// One update of every parameter of `nets` (visited in order) from its gradient.
    pub fn step(&mut self, nets: &mut [&mut dyn Params]) {
        self.t += 1;
        let t = self.t as i32;
        let bias1 = 1.0 - self.beta1.powi(t);
        let bias2 = 1.0 - self.beta2.powi(t);
        let (lr, b1, b2, eps) = (self.lr, self.beta1, self.beta2, self.eps);
        let (m, v) = (&mut self.m, &mut self.v);
        let mut offset = 0;
        for net in nets.iter_mut() {
            net.visit_mut(&mut |p, g| {
                let m = &mut m[offset..offset + p.len()];
                let v = &mut v[offset..offset + p.len()];
                for i in 0..p.len() {
                    m[i] = b1 * m[i] + (1.0 - b1) * g[i];
                    v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
                    let m_hat = m[i] / bias1;
                    let v_hat = v[i] / bias2;
                    p[i] -= lr * m_hat / (v_hat.sqrt() + eps);
                }
                offset += p.len();
            });
        }
        assert_eq!(offset, self.m.len(), "Adam: parameter count changed");
    }
}

/// Scale all gradients of `nets` so their global L2 norm is at most `max_norm`; returns the
/// norm before clipping.
pub fn clip_grad_norm(nets: &mut [&mut dyn Params], max_norm: f64) -> f64 {
    let norm = nets.iter().map(|n| n.grad_sq_norm()).sum::<f64>().sqrt();
    if norm > max_norm {
        let factor = max_norm / (norm + 1e-12);
        for net in nets.iter_mut() {
            net.scale_grads(factor);
        }
    }
    norm
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Max relative error `|a − b| / max(|a|, |b|, 1e-3)` with the worst index. The floor keeps
    /// central-difference round-off (~1e-10 absolute) on near-zero gradients from dominating;
    /// a wrong backward is off by O(1) relative, far above any tolerance used here.
    pub(crate) fn max_rel_error(analytic: &[f64], numeric: &[f64]) -> (f64, usize) {
        assert_eq!(analytic.len(), numeric.len());
        let mut worst = (0.0, 0);
        for (i, (&a, &n)) in analytic.iter().zip(numeric).enumerate() {
            let err = (a - n).abs() / a.abs().max(n.abs()).max(1e-3);
            if err > worst.0 {
                worst = (err, i);
            }
        }
        worst
    }

    /// Assert a gradient matches its finite-difference reference, printing the first values.
    pub(crate) fn assert_grad_close(what: &str, analytic: &[f64], numeric: &[f64], tol: f64) {
        let (err, at) = max_rel_error(analytic, numeric);
        assert!(
            err < tol,
            "{what}: max relative error {err:.3e} at index {at} (analytic {}, numeric {})\n\
             first analytic: {:?}\nfirst numeric:  {:?}",
            analytic[at],
            numeric[at],
            &analytic[..analytic.len().min(5)],
            &numeric[..numeric.len().min(5)],
        );
    }

    /// Central differences of `f` w.r.t. every entry of `x` (step `h`).
    pub(crate) fn numeric_grad(
        x: &mut [f64],
        h: f64,
        mut f: impl FnMut(&[f64]) -> f64,
    ) -> Vec<f64> {
        let mut g = vec![0.0; x.len()];
        for i in 0..x.len() {
            let orig = x[i];
            x[i] = orig + h;
            let plus = f(x);
            x[i] = orig - h;
            let minus = f(x);
            x[i] = orig;
            g[i] = (plus - minus) / (2.0 * h);
        }
        g
    }

    fn random_mat(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Mat {
        let data = (0..rows * cols)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        Mat::from_rows(rows, cols, data)
    }

    /// A fixed random linear functional of the output: L = Σ c ⊙ y, so dL/dy = c.
    fn probe_loss(y: &Mat, c: &Mat) -> f64 {
        y.as_slice()
            .iter()
            .zip(c.as_slice())
            .map(|(a, b)| a * b)
            .sum()
    }

    #[test]
    fn mat_views_and_transpose() {
        let m = Mat::from_rows(2, 3, vec![1., 2., 3., 4., 5., 6.]);
        assert_eq!(m.view().get(1, 0), 4.0);
        assert_eq!(m.t().get(0, 1), 4.0);
        assert_eq!((m.t().nrows(), m.t().ncols()), (3, 2));
        assert_eq!(m.rows_view(1, 1).get(0, 2), 6.0);
        assert_eq!(m.t().nalgebra()[(2, 1)], 6.0);
    }

    /// Both gemm paths (direct loop, matrixmultiply) against the definition, with transposes,
    /// row ranges and every beta case.
    #[test]
    fn gemm_matches_definition_on_both_paths() {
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
                    gemm(&mut c, 0.7, av, bv, beta);
                    for i in 0..m {
                        for j in 0..n {
                            let dot: f64 = (0..k).map(|l| av.get(i, l) * bv.get(l, j)).sum();
                            let want = 0.7 * dot + beta * c0.get(i, j);
                            assert!(
                                (c.get(i, j) - want).abs() < 1e-12,
                                "{m}x{k}x{n} {ta} {tb} {beta}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn linear_forward_matches_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut lin = Linear::new(3, 7, Init::Xavier(1.0), &mut rng);
        lin.b = (0..7).map(|i| i as f64).collect();
        let x = random_mat(9, 3, &mut rng);
        let mut y = Mat::zeros(0, 7);
        lin.forward(x.view(), &mut y);
        for r in 0..9 {
            for c in 0..7 {
                let expect: f64 =
                    lin.b[c] + (0..3).map(|k| x.get(r, k) * lin.w.get(k, c)).sum::<f64>();
                assert!((y.get(r, c) - expect).abs() < 1e-12);
            }
        }
    }

    fn check_linear(n: usize, inputs: usize, outputs: usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut lin = Linear::new(inputs, outputs, Init::Xavier(1.0), &mut rng);
        lin.b
            .iter_mut()
            .for_each(|b| *b = rng.random_range(-1.0..1.0));
        let mut x = random_mat(n, inputs, &mut rng);
        let c = random_mat(n, outputs, &mut rng);
        let mut y = Mat::zeros(0, outputs);
        lin.forward(x.view(), &mut y);
        let mut dx = Mat::zeros(0, inputs);
        lin.backward(&x, &c, Some(&mut dx));
        // Accumulation: a second backward doubles the parameter gradients.
        let once = lin.flat_grads();
        lin.backward(&x, &c, None);
        let twice = lin.flat_grads();
        for (a, b) in once.iter().zip(&twice) {
            assert!((2.0 * a - b).abs() < 1e-12);
        }
        let mut params = lin.flat_params();
        let mut probe = lin.clone();
        let num = numeric_grad(&mut params, 1e-5, |p| {
            probe.set_flat_params(p).unwrap();
            probe.forward(x.view(), &mut y);
            probe_loss(&y, &c)
        });
        assert_grad_close("linear params", &once, &num, 1e-6);
        let num_x = numeric_grad(x.as_mut_slice(), 1e-5, |xs| {
            let xm = Mat::from_rows(n, inputs, xs.to_vec());
            lin.forward(xm.view(), &mut y);
            probe_loss(&y, &c)
        });
        assert_grad_close("linear input", dx.as_slice(), &num_x, 1e-6);
    }

    #[test]
    fn linear_gradcheck_small_and_gemm_sized() {
        check_linear(3, 2, 4); // below nalgebra's matrixmultiply threshold
        check_linear(17, 9, 11); // through matrixmultiply with strided views
    }

    fn check_activation(act: Activation) {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // Keep ReLU inputs away from the kink where the derivative is undefined.
        let mut a: Vec<f64> = (0..40)
            .map(|_| {
                let v: f64 = rng.random_range(-2.0..2.0);
                if v.abs() < 0.05 {
                    v + 0.1
                } else {
                    v
                }
            })
            .collect();
        let c: Vec<f64> = (0..40).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut h = a.clone();
        act.forward(&mut h);
        let mut d = c.clone();
        act.backward(&h, &mut d);
        let num = numeric_grad(&mut a, 1e-5, |a| {
            let mut h = a.to_vec();
            act.forward(&mut h);
            h.iter().zip(&c).map(|(x, y)| x * y).sum()
        });
        assert_grad_close("activation", &d, &num, 1e-6);
    }

    #[test]
    fn fast_tanh_matches_libm() {
        let mut worst: f64 = 0.0;
        let mut x = -25.0;
        while x < 25.0 {
            let want = f64::tanh(x);
            let got = tanh(x);
            if want != 0.0 {
                worst = worst.max(((got - want) / want).abs());
            }
            x += 0.000_713;
        }
        for x in [
            0.0,
            -0.0,
            1e-300,
            0.0625,
            -0.0625,
            20.0,
            1e300,
            f64::INFINITY,
        ] {
            assert!(
                (tanh(x) - f64::tanh(x)).abs() <= 1e-14 * f64::tanh(x).abs(),
                "{x}"
            );
        }
        assert!(tanh(f64::NAN).is_nan());
        assert!(worst < 1e-14, "max relative error {worst:e}");
    }

    #[test]
    fn tanh_and_relu_gradcheck() {
        check_activation(Activation::Tanh);
        check_activation(Activation::Relu);
    }

    fn check_mlp(act: Activation) {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut mlp = Mlp::new(&[6, 10, 8, 3], act, 1.0, &mut rng);
        for l in &mut mlp.layers {
            l.b.iter_mut()
                .for_each(|b| *b = rng.random_range(-0.5..0.5));
        }
        let mut x = random_mat(7, 6, &mut rng);
        let c = random_mat(7, 3, &mut rng);
        let mut cache = mlp.new_cache();
        mlp.forward(x.view(), &mut cache);
        let mut dx = Mat::zeros(0, 6);
        mlp.backward(&x, &mut cache, &c, Some(&mut dx));
        let analytic = mlp.flat_grads();
        let mut params = mlp.flat_params();
        let mut probe = mlp.clone();
        let mut pc = probe.new_cache();
        let num = numeric_grad(&mut params, 1e-5, |p| {
            probe.set_flat_params(p).unwrap();
            probe_loss(probe.forward(x.view(), &mut pc), &c)
        });
        assert_grad_close("mlp params", &analytic, &num, 1e-6);
        let num_x = numeric_grad(x.as_mut_slice(), 1e-5, |xs| {
            let xm = Mat::from_rows(7, 6, xs.to_vec());
            probe_loss(mlp.forward(xm.view(), &mut pc), &c)
        });
        assert_grad_close("mlp input", dx.as_slice(), &num_x, 1e-6);
    }

    #[test]
    fn mlp_gradcheck_tanh() {
        check_mlp(Activation::Tanh);
    }

    #[test]
    fn mlp_gradcheck_relu() {
        check_mlp(Activation::Relu);
    }

    #[test]
    fn policy_gradient_loss_gradcheck() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for &(k, beta) in &[(2usize, 0.0), (2, 0.3), (4, 0.1)] {
            let mut logits = random_mat(6, k, &mut rng);
            let actions: Vec<usize> = (0..6).map(|_| rng.random_range(0..k)).collect();
            let weights: Vec<f64> = (0..6).map(|_| rng.random_range(-2.0..2.0)).collect();
            let (mut lp, mut dl) = (Mat::zeros(0, k), Mat::zeros(0, k));
            policy_gradient_loss(&logits, &actions, &weights, beta, &mut lp, &mut dl);
            let num = numeric_grad(logits.as_mut_slice(), 1e-5, |l| {
                let lm = Mat::from_rows(6, k, l.to_vec());
                let (mut a, mut b) = (Mat::zeros(0, k), Mat::zeros(0, k));
                policy_gradient_loss(&lm, &actions, &weights, beta, &mut a, &mut b).loss
            });
            assert_grad_close("policy loss logits", dl.as_slice(), &num, 1e-6);
        }
    }

    #[test]
    fn log_softmax_is_normalised_and_stable() {
        let logits = Mat::from_rows(2, 2, vec![1000.0, 1001.0, -3.0, 2.0]);
        let mut out = Mat::zeros(0, 2);
        log_softmax(&logits, &mut out);
        for r in 0..2 {
            let total: f64 = out.row(r).iter().map(|l| l.exp()).sum();
            assert!((total - 1.0).abs() < 1e-12);
        }
        assert!((out.get(0, 1) - out.get(0, 0) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn argmax_takes_the_first_of_ties() {
        assert_eq!(argmax(&[0.1, 0.5, 0.5]), 1);
    }

    #[test]
    fn adam_first_step_moves_by_lr_against_gradient() {
        let mut lin = Linear {
            w: Mat::from_rows(1, 2, vec![1.0, -1.0]),
            b: vec![0.0, 0.0],
            dw: Mat::from_rows(1, 2, vec![0.5, -3.0]),
            db: vec![0.0, 2.0],
        };
        let mut adam = Adam::new(0.1, lin.num_params());
        adam.step(&mut [&mut lin]);
        // Bias-corrected first step: Δ = −lr · g / (|g| + eps) = −lr · sign(g).
        assert!((lin.w.get(0, 0) - 0.9).abs() < 1e-6);
        assert!((lin.w.get(0, 1) + 0.9).abs() < 1e-6);
        assert_eq!(lin.b[0], 0.0);
        assert!((lin.b[1] + 0.1).abs() < 1e-6);
    }

    /// Five steps against a hand-computed reference (Python, the textbook update): from step 2
    /// on the moments' decay rates matter, so swapped β1/β2 or a missing bias correction fail.
    #[test]
    fn adam_matches_a_multi_step_reference() {
        let mut lin = Linear {
            w: Mat::from_rows(1, 1, vec![1.0]),
            b: vec![0.0],
            dw: Mat::zeros(1, 1),
            db: vec![0.0],
        };
        let mut adam = Adam::new(0.1, lin.num_params());
        let expect = [
            0.900000002,
            0.8808501989417752,
            0.846107430790882,
            0.8176482692772515,
            0.7580513184580117,
        ];
        for (g, want) in [0.5, -0.3, 0.2, 0.0, 1.5].iter().zip(expect) {
            lin.dw.as_mut_slice()[0] = *g;
            adam.step(&mut [&mut lin]);
            let got = lin.w.get(0, 0);
            assert!(
                (got - want).abs() < 1e-12,
                "step {}: {got} vs {want}",
                adam.t
            );
        }
        assert_eq!(lin.b[0], 0.0, "a zero gradient never moves a parameter");
    }

    #[test]
    fn clipping_bounds_the_global_norm() {
        let mut a = Linear::new(2, 2, Init::Xavier(1.0), &mut ChaCha8Rng::seed_from_u64(7));
        let mut b = a.clone();
        a.dw.fill(3.0);
        b.db.fill(4.0);
        let norm = clip_grad_norm(&mut [&mut a, &mut b], 1.0);
        assert!((norm - (4.0 * 9.0 + 2.0 * 16.0f64).sqrt()).abs() < 1e-12);
        let after = (a.grad_sq_norm() + b.grad_sq_norm()).sqrt();
        assert!((after - 1.0).abs() < 1e-9);
    }

    #[test]
    fn flat_params_round_trip_and_length_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut mlp = Mlp::new(&[3, 4, 2], Activation::Tanh, 0.1, &mut rng);
        let p = mlp.flat_params();
        assert_eq!(p.len(), 3 * 4 + 4 + 4 * 2 + 2);
        let shifted: Vec<f64> = p.iter().map(|v| v + 1.0).collect();
        mlp.set_flat_params(&shifted).unwrap();
        assert_eq!(mlp.flat_params(), shifted);
        assert!(mlp.set_flat_params(&p[1..]).is_err());
    }
}
