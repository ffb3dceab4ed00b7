//! A gated recurrent unit run over a batch of sequences, with backprop through time.
//!
//! For inputs `x_1 … x_T` (each `(B, in)`) and `h_0 = 0` (Cho et al. 2014):
//!
//! ```text
//! z_t = σ([x_t, h_{t−1}]·W_z + b_z)            update gate
//! r_t = σ([x_t, h_{t−1}]·W_r + b_r)            reset gate
//! n_t = tanh([x_t, r_t ⊙ h_{t−1}]·W_n + b_n)   candidate
//! h_t = (1 − z_t) ⊙ n_t + z_t ⊙ h_{t−1}
//! ```
//!
//! and the output is the last state `h_T` `(B, hidden)`. Each gate is one [`Linear`] on the
//! concatenation `[x, h]`, `(in + hidden, hidden)`, held in a one-layer [`Mlp`] so a
//! checkpoint stores it like every other network (a one-layer `Mlp` is its `Linear`: no
//! activation is applied).

use rand::Rng;

use super::{gemm, tanh, Activation, Mat, MatRef, Mlp, Params};

/// `σ(x) = 1 / (1 + e^−x) = (1 + tanh(x/2)) / 2` (the fast, branch-free `tanh`).
fn sigmoid_in_place(a: &mut [f64]) {
    a.iter_mut().for_each(|v| *v = 0.5 + 0.5 * tanh(0.5 * *v));
}

/// A GRU: three gates, each a one-layer [`Mlp`] on `[x, h]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Gru {
    /// `z`: `(in + hidden) → hidden`.
    pub update: Mlp,
    /// `r`: `(in + hidden) → hidden`.
    pub reset: Mlp,
    /// `n`: `(in + hidden) → hidden`, on `[x, r ⊙ h]`.
    pub candidate: Mlp,
}

/// What one time step's forward pass keeps for backprop through time.
#[derive(Debug, Clone, Default)]
struct Step {
    z: Mat,
    r: Mat,
    n: Mat,
    /// `h_t`.
    h: Mat,
}

/// A GRU forward pass's per-step values, plus backward scratch. Buffers only grow. The gates'
/// inputs and pre-activation gradients are stacked over time (step `t` in rows `t·B..(t+1)·B`)
/// so each gate's weight gradient is one product over every step.
#[derive(Debug, Clone, Default)]
pub struct GruCache {
    steps: Vec<Step>,
    /// Time steps of the last forward pass.
    len: usize,
    /// `[x_t, h_{t−1}]` of every step, `(T·B, in + hidden)`.
    xh: Mat,
    /// `[x_t, r_t ⊙ h_{t−1}]` of every step.
    xrh: Mat,
    /// `dL/dh_t` and `dL/dh_{t−1}` during backprop through time.
    dh: Mat,
    dh_prev: Mat,
    /// The gates' pre-activation gradients of every step, `(T·B, hidden)`: z, r, n.
    da: [Mat; 3],
    /// `dL/d(r_t ⊙ h_{t−1})`.
    drh: Mat,
    /// `dL/dx_t`.
    dx_t: Mat,
}

impl GruCache {
    /// The last forward pass's output, `h_T`.
    pub fn output(&self) -> &Mat {
        &self.steps[self.len - 1].h
    }

    /// The state after step `t` of the last forward pass (`t = 0` is `h_1`), `(B, hidden)`.
    pub fn state(&self, t: usize) -> &Mat {
        assert!(t < self.len, "GruCache::state: step {t} of {}", self.len);
        &self.steps[t].h
    }
}

/// Scratch of [`Gru::step`] (one step, no history kept: for rollouts). Buffers only grow.
#[derive(Debug, Clone, Default)]
pub struct GruStep {
    xh: Mat,
    xrh: Mat,
    z: Mat,
    r: Mat,
    n: Mat,
    /// The new state `h_t`.
    pub h: Mat,
}

impl Gru {
    /// Gates of `inputs → hidden`, Xavier-uniform weights, zero biases; drawn update, reset,
    /// candidate.
    pub fn new<R: Rng + ?Sized>(inputs: usize, hidden: usize, rng: &mut R) -> Gru {
        let mut gate = || Mlp::new(&[inputs + hidden, hidden], Activation::Tanh, 1.0, rng);
        let update = gate();
        let reset = gate();
        let candidate = gate();
        Gru {
            update,
            reset,
            candidate,
        }
    }

    pub fn inputs(&self) -> usize {
        self.update.inputs() - self.hidden()
    }

    pub fn hidden(&self) -> usize {
        self.update.outputs()
    }

    /// The three gates by role, in parameter order.
    pub fn gates(&self) -> [(&'static str, &Mlp); 3] {
        [
            ("z", &self.update),
            ("r", &self.reset),
            ("n", &self.candidate),
        ]
    }

    pub fn gates_mut(&mut self) -> [(&'static str, &mut Mlp); 3] {
        [
            ("z", &mut self.update),
            ("r", &mut self.reset),
            ("n", &mut self.candidate),
        ]
    }

    // x is (B, T·in): row b holds sequence b, x_t in columns t·in..(t+1)·in. Returns h_T
    // (B, hidden), caching every step (equations in the module docs).
    pub fn forward<'c>(&self, x: &Mat, steps: usize, cache: &'c mut GruCache) -> &'c Mat {
        let (b, inp, hid) = (x.rows(), self.inputs(), self.hidden());
        assert!(steps >= 1, "Gru::forward: at least one step");
        assert_eq!(x.cols(), steps * inp, "Gru::forward: input width");
        if cache.steps.len() < steps {
            cache.steps.resize_with(steps, Step::default);
        }
        cache.len = steps;
        let GruCache {
            steps: cached,
            xh,
            xrh,
            ..
        } = cache;
        xh.set_shape(steps * b, inp + hid);
        xrh.set_shape(steps * b, inp + hid);
        for t in 0..steps {
            let (before, after) = cached.split_at_mut(t);
            let prev = before.last().map(|s| &s.h);
            let s = &mut after[0];
            for r in 0..b {
                let row = xh.row_mut(t * b + r);
                row[..inp].copy_from_slice(&x.row(r)[t * inp..(t + 1) * inp]);
                match prev {
                    Some(h) => row[inp..].copy_from_slice(h.row(r)),
                    None => row[inp..].fill(0.0),
                }
            }
            let xh_t = xh.rows_view(t * b, b);
            self.update.layers[0].forward(xh_t, &mut s.z);
            sigmoid_in_place(s.z.as_mut_slice());
            self.reset.layers[0].forward(xh_t, &mut s.r);
            sigmoid_in_place(s.r.as_mut_slice());
            for r in 0..b {
                let (src, dst) = (xh.row(t * b + r), xrh.row_mut(t * b + r));
                dst[..inp].copy_from_slice(&src[..inp]);
                for ((d, h), g) in dst[inp..].iter_mut().zip(&src[inp..]).zip(s.r.row(r)) {
                    *d = g * h;
                }
            }
            self.candidate.layers[0].forward(xrh.rows_view(t * b, b), &mut s.n);
            Activation::Tanh.forward(s.n.as_mut_slice());
            s.h.set_shape(b, hid);
            for r in 0..b {
                let hp = &xh.row(t * b + r)[inp..];
                let (z, n) = (s.z.row(r), s.n.row(r));
                for (j, h) in s.h.row_mut(r).iter_mut().enumerate() {
                    *h = (1.0 - z[j]) * n[j] + z[j] * hp[j];
                }
            }
        }
        cache.output()
    }

    // One step from a given state, nothing cached: x (k, in), h_prev (k, hidden) → h_t in
    // `s.h` (k, hidden), the same equations as `forward` (for a rollout's lockstep steps).
    pub fn step<'s>(&self, x: MatRef, h_prev: MatRef, s: &'s mut GruStep) -> &'s Mat {
        let (k, inp, hid) = (x.nrows(), self.inputs(), self.hidden());
        assert_eq!(x.ncols(), inp, "Gru::step: input width");
        assert_eq!(
            (h_prev.nrows(), h_prev.ncols()),
            (k, hid),
            "Gru::step: state shape"
        );
        s.xh.set_shape(k, inp + hid);
        s.xrh.set_shape(k, inp + hid);
        for r in 0..k {
            let row = s.xh.row_mut(r);
            for (c, v) in row[..inp].iter_mut().enumerate() {
                *v = x.get(r, c);
            }
            for (c, v) in row[inp..].iter_mut().enumerate() {
                *v = h_prev.get(r, c);
            }
        }
        self.update.layers[0].forward(s.xh.view(), &mut s.z);
        sigmoid_in_place(s.z.as_mut_slice());
        self.reset.layers[0].forward(s.xh.view(), &mut s.r);
        sigmoid_in_place(s.r.as_mut_slice());
        for r in 0..k {
            let (src, dst) = (s.xh.row(r), s.xrh.row_mut(r));
            dst[..inp].copy_from_slice(&src[..inp]);
            for ((d, h), g) in dst[inp..].iter_mut().zip(&src[inp..]).zip(s.r.row(r)) {
                *d = g * h;
            }
        }
        self.candidate.layers[0].forward(s.xrh.view(), &mut s.n);
        Activation::Tanh.forward(s.n.as_mut_slice());
        s.h.set_shape(k, hid);
        for r in 0..k {
            let hp = &s.xh.row(r)[inp..];
            let (z, n) = (s.z.row(r), s.n.row(r));
            for (j, h) in s.h.row_mut(r).iter_mut().enumerate() {
                *h = (1.0 - z[j]) * n[j] + z[j] * hp[j];
            }
        }
        &s.h
    }

    // Backprop through time from dL/dh_T (B, hidden): accumulates every gate's gradients and,
    // if `dx` is given, writes dL/dx (B, T·in). Per step, from dh = dL/dh_t:
    //   dn = dh ⊙ (1 − z), dz = dh ⊙ (h_{t−1} − n), dh_{t−1} = dh ⊙ z + (through the gates);
    //   da_n = dn ⊙ (1 − n²); d[x, r⊙h] = da_n·W_nᵀ, so dr = d(r⊙h) ⊙ h_{t−1}, dh_{t−1} += d(r⊙h) ⊙ r;
    //   da_r = dr ⊙ r(1 − r), da_z = dz ⊙ z(1 − z); d[x, h_{t−1}] += da_r·W_rᵀ + da_z·W_zᵀ.
    // Then each gate over all steps at once: dW += [inputs]ᵀ·da, db += Σ da (Linear::backward).
    pub fn backward(&mut self, cache: &mut GruCache, dh_last: &Mat, dx: Option<&mut Mat>) {
        self.bptt(cache, dh_last.rows(), Some(dh_last), None, dx);
    }

    // Backprop through time when every state h_t feeds the loss: `dh_steps` (T·B, hidden) holds
    // the direct gradient dL/dh_t of step t in rows t·B..(t+1)·B (time-major, like the cache);
    // through time, dL/dh_t = dh_steps[t] + (what flows back from h_{t+1}).
    pub fn backward_steps(&mut self, cache: &mut GruCache, dh_steps: &Mat, dx: Option<&mut Mat>) {
        assert_eq!(
            dh_steps.rows() % cache.len,
            0,
            "Gru::backward_steps: T·B rows"
        );
        self.bptt(cache, dh_steps.rows() / cache.len, None, Some(dh_steps), dx);
    }

    fn bptt(
        &mut self,
        cache: &mut GruCache,
        b: usize,
        dh_last: Option<&Mat>,
        dh_steps: Option<&Mat>,
        mut dx: Option<&mut Mat>,
    ) {
        let (inp, hid, steps) = (self.inputs(), self.hidden(), cache.len);
        let GruCache {
            steps: cached,
            xh,
            xrh,
            dh,
            dh_prev,
            da,
            drh,
            dx_t,
            ..
        } = cache;
        let [da_z, da_r, da_n] = da;
        match dh_last {
            Some(d) => dh.copy_from(d),
            None => {
                dh.set_shape(b, hid);
                dh.fill(0.0);
            }
        }
        if let Some(dx) = dx.as_deref_mut() {
            dx.set_shape(b, steps * inp);
        }
        for m in [&mut *da_z, &mut *da_r, &mut *da_n] {
            m.set_shape(steps * b, hid);
        }
        dh_prev.set_shape(b, hid);
        drh.set_shape(b, hid);
        dx_t.set_shape(b, inp);
        let want_dx = dx.is_some();
        let (wz, wr, wn) = (
            &self.update.layers[0].w,
            &self.reset.layers[0].w,
            &self.candidate.layers[0].w,
        );
        for t in (0..steps).rev() {
            let s = &cached[t];
            if let Some(ds) = dh_steps {
                for r in 0..b {
                    let src = ds.row(t * b + r);
                    dh.row_mut(r).iter_mut().zip(src).for_each(|(d, g)| *d += g);
                }
            }
            // Candidate: da_n = dh ⊙ (1 − z) ⊙ (1 − n²); and the direct path dh_{t−1} = dh ⊙ z.
            for r in 0..b {
                let (d, z, n) = (dh.row(r), s.z.row(r), s.n.row(r));
                let dp = dh_prev.row_mut(r);
                for (j, a) in da_n.row_mut(t * b + r).iter_mut().enumerate() {
                    *a = d[j] * (1.0 - z[j]) * (1.0 - n[j] * n[j]);
                    dp[j] = d[j] * z[j];
                }
            }
            let dan = da_n.rows_view(t * b, b);
            gemm(drh, dan, wn.rows_view(inp, hid).t(), 0.0);
            if want_dx {
                gemm(dx_t, dan, wn.rows_view(0, inp).t(), 0.0);
            }
            // Reset gate: dr = d(r⊙h) ⊙ h_{t−1}, da_r = dr ⊙ r(1 − r); dh_{t−1} += d(r⊙h) ⊙ r.
            for r in 0..b {
                let (g, hp, drow) = (s.r.row(r), &xh.row(t * b + r)[inp..], drh.row(r));
                let dp = dh_prev.row_mut(r);
                for (j, a) in da_r.row_mut(t * b + r).iter_mut().enumerate() {
                    *a = drow[j] * hp[j] * g[j] * (1.0 - g[j]);
                    dp[j] += drow[j] * g[j];
                }
            }
            Self::into_inputs(wr, da_r, t * b, dh_prev, want_dx.then_some(&mut *dx_t));
            // Update gate: da_z = dh ⊙ (h_{t−1} − n) ⊙ z(1 − z).
            for r in 0..b {
                let (d, z, n) = (dh.row(r), s.z.row(r), s.n.row(r));
                let hp = &xh.row(t * b + r)[inp..];
                for (j, a) in da_z.row_mut(t * b + r).iter_mut().enumerate() {
                    *a = d[j] * (hp[j] - n[j]) * z[j] * (1.0 - z[j]);
                }
            }
            Self::into_inputs(wz, da_z, t * b, dh_prev, want_dx.then_some(&mut *dx_t));
            if let Some(dx) = dx.as_deref_mut() {
                for r in 0..b {
                    dx.row_mut(r)[t * inp..(t + 1) * inp].copy_from_slice(dx_t.row(r));
                }
            }
            std::mem::swap(dh, dh_prev);
        }
        self.update.layers[0].backward(xh.view(), da_z, None);
        self.reset.layers[0].backward(xh.view(), da_r, None);
        self.candidate.layers[0].backward(xrh.view(), da_n, None);
    }

    // A gate a = [x, h]·W + b read [x_t, h_{t−1}], so d[x, h] = da·Wᵀ split by rows of W:
    // dh_{t−1} += da·W_hᵀ, dx_t += da·W_xᵀ (if wanted); da is rows `row..row + B` of `da`.
    fn into_inputs(w: &Mat, da: &Mat, row: usize, dh: &mut Mat, dx: Option<&mut Mat>) {
        let (b, hid) = (dh.rows(), w.cols());
        let inp = w.rows() - hid;
        let da = da.rows_view(row, b);
        gemm(dh, da, w.rows_view(inp, hid).t(), 1.0);
        if let Some(dx) = dx {
            gemm(dx, da, w.rows_view(0, inp).t(), 1.0);
        }
    }
}

impl Params for Gru {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        for (_, g) in self.gates_mut() {
            g.visit_mut(f);
        }
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        for (_, g) in self.gates() {
            g.visit(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, probe_loss, random_mat};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A GRU with random non-zero biases.
    fn random_gru(inputs: usize, hidden: usize, rng: &mut ChaCha8Rng) -> Gru {
        let mut gru = Gru::new(inputs, hidden, rng);
        for (_, g) in gru.gates_mut() {
            g.layers[0]
                .b
                .iter_mut()
                .for_each(|b| *b = rng.random_range(-0.5..0.5));
        }
        gru
    }

    /// Parameters and inputs against central differences on random sequences, both below and
    /// above the size where `gemm` sums in fused blocks.
    fn check_gru(batch: usize, steps: usize, inputs: usize, hidden: usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let mut gru = random_gru(inputs, hidden, &mut rng);
        let mut x = random_mat(batch, steps * inputs, &mut rng);
        x.as_mut_slice().iter_mut().for_each(|v| *v *= 2.0);
        let c = random_mat(batch, hidden, &mut rng);
        let mut cache = GruCache::default();
        gru.forward(&x, steps, &mut cache);
        let mut dx = Mat::default();
        gru.backward(&mut cache, &c, Some(&mut dx));
        let what = format!("gru B{batch} T{steps} in{inputs} H{hidden}");
        let mut p = gru.flat_params();
        let mut g2 = gru.clone();
        let mut c2 = GruCache::default();
        let num = numeric_grad(&mut p, 1e-5, |p| {
            g2.set_flat_params(p).unwrap();
            probe_loss(g2.forward(&x, steps, &mut c2), &c)
        });
        assert_grad_close(&format!("{what} params"), &gru.flat_grads(), &num, 1e-6);
        let num = numeric_grad(x.as_mut_slice(), 1e-5, |v| {
            let xm = Mat::from_rows(batch, steps * inputs, v.to_vec());
            probe_loss(gru.forward(&xm, steps, &mut c2), &c)
        });
        assert_grad_close(&format!("{what} inputs"), dx.as_slice(), &num, 1e-6);
        // Accumulation: a second backward (after a fresh forward) doubles the gradients.
        let once = gru.flat_grads();
        gru.forward(&x, steps, &mut cache);
        gru.backward(&mut cache, &c, None);
        for (a, b) in once.iter().zip(gru.flat_grads()) {
            assert!((2.0 * a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn gru_gradcheck_small_and_gemm_sized() {
        check_gru(3, 4, 2, 4); // direct-loop products
        check_gru(7, 5, 9, 8); // through matrixmultiply
        check_gru(2, 1, 3, 2); // a single step
    }

    /// The equations, step by step, on scalars.
    #[test]
    fn gru_forward_matches_the_equations() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let gru = random_gru(2, 3, &mut rng);
        let x = random_mat(2, 3 * 2, &mut rng);
        let mut cache = GruCache::default();
        let out = gru.forward(&x, 3, &mut cache).clone();
        let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
        let affine = |g: &Mlp, input: &[f64], j: usize| {
            let l = &g.layers[0];
            l.b[j]
                + (0..input.len())
                    .map(|k| input[k] * l.w.get(k, j))
                    .sum::<f64>()
        };
        for b in 0..2 {
            let mut h = vec![0.0; 3];
            for t in 0..3 {
                let xt = &x.row(b)[t * 2..t * 2 + 2];
                let xh: Vec<f64> = xt.iter().chain(&h).copied().collect();
                let z: Vec<f64> = (0..3).map(|j| sig(affine(&gru.update, &xh, j))).collect();
                let r: Vec<f64> = (0..3).map(|j| sig(affine(&gru.reset, &xh, j))).collect();
                let rh: Vec<f64> = (0..3).map(|j| r[j] * h[j]).collect();
                let xrh: Vec<f64> = xt.iter().chain(&rh).copied().collect();
                let n: Vec<f64> = (0..3)
                    .map(|j| affine(&gru.candidate, &xrh, j).tanh())
                    .collect();
                h = (0..3).map(|j| (1.0 - z[j]) * n[j] + z[j] * h[j]).collect();
            }
            for (j, want) in h.iter().enumerate() {
                assert!((out.get(b, j) - want).abs() < 1e-12, "row {b} unit {j}");
            }
        }
    }
}
