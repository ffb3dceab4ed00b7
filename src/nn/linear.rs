//! The fully connected layer and weight initialisation.

use rand::Rng;
use rand_distr::{Distribution, Normal, Uniform};

use super::{gemm_in_batch, gemm_part, Mat, MatRef, Params};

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
        self.forward_in_batch(x, y, x.nrows());
    }

    /// [`Linear::forward`] of `x`'s rows as part of a batch of `batch_rows` rows: the bits the
    /// whole batch's pass gives them ([`gemm_in_batch`]).
    pub fn forward_in_batch(&self, x: MatRef, y: &mut Mat, batch_rows: usize) {
        let n = x.nrows();
        assert_eq!(x.ncols(), self.inputs(), "Linear::forward: input width");
        y.set_shape(n, self.outputs());
        for r in 0..n {
            y.row_mut(r).copy_from_slice(&self.b);
        }
        gemm_in_batch(y, x, self.w.view(), 1.0, batch_rows);
    }

    // In the forward pass y = x·W + b, so dW += xᵀ·dy, db += Σ_rows dy, dx = dy·Wᵀ.
    pub fn backward(&mut self, x: MatRef, dy: &Mat, dx: Option<&mut Mat>) {
        self.backward_in_batch(x, dy, dx, x.nrows());
    }

    /// [`Linear::backward`] of `x`'s rows as part of a batch of `batch_rows` rows: `dx` gets
    /// the bits the whole batch's pass gives these rows, and the gradients accumulated over the
    /// batch in row blocks (each starting at a multiple of [`super::INNER_BLOCK`]) are the
    /// whole batch's bits.
    pub fn backward_in_batch(
        &mut self,
        x: MatRef,
        dy: &Mat,
        dx: Option<&mut Mat>,
        batch_rows: usize,
    ) {
        assert_eq!(x.nrows(), dy.rows(), "Linear::backward: batch size");
        let (inputs, outputs) = (self.inputs(), self.outputs());
        gemm_part(
            &mut self.dw,
            x.t(),
            dy.view(),
            1.0,
            (inputs, batch_rows, outputs),
        );
        for r in 0..dy.rows() {
            for (db, &d) in self.db.iter_mut().zip(dy.row(r)) {
                *db += d;
            }
        }
        if let Some(dx) = dx {
            dx.set_shape(dy.rows(), inputs);
            gemm_in_batch(dx, dy.view(), self.w.t(), 0.0, batch_rows);
        }
    }

    /// [`Linear::backward_in_batch`] of one row block (rows `r0..` of a batch of `batch_rows`;
    /// `x` and `dy` hold only them): its dL/dx lands in those rows of `dx`, which is shaped for
    /// the whole batch — through `scratch`, unless the block is the whole batch.
    pub fn backward_block(
        &mut self,
        x: MatRef,
        dy: &Mat,
        dx: Option<&mut Mat>,
        scratch: &mut Mat,
        r0: usize,
        batch_rows: usize,
    ) {
        match dx {
            Some(dx) if dy.rows() == batch_rows => {
                self.backward_in_batch(x, dy, Some(dx), batch_rows)
            }
            Some(dx) => {
                self.backward_in_batch(x, dy, Some(scratch), batch_rows);
                let w = dx.cols();
                dx.as_mut_slice()[r0 * w..(r0 + dy.rows()) * w].copy_from_slice(scratch.as_slice());
            }
            None => self.backward_in_batch(x, dy, None, batch_rows),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, probe_loss, random_mat};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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
        lin.backward(x.view(), &c, Some(&mut dx));
        // Accumulation: a second backward doubles the parameter gradients.
        let once = lin.flat_grads();
        lin.backward(x.view(), &c, None);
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
}
