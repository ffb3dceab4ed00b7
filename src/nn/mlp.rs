//! Multi-layer perceptrons with their forward-pass caches.

use rand::Rng;

use super::{Activation, Init, Linear, Mat, MatRef, Params};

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
    /// Scratch for one row block's `dL/dx`.
    dx_block: Mat,
}

impl MlpCache {
    /// The last forward pass's output.
    pub fn output(&self) -> &Mat {
        self.h.last().expect("an Mlp has at least one layer")
    }

    pub fn output_mut(&mut self) -> &mut Mat {
        self.h.last_mut().expect("an Mlp has at least one layer")
    }

    /// No rows (storage kept), for [`MlpCache::append_rows`].
    pub fn clear_rows(&mut self) {
        self.h.iter_mut().for_each(|h| h.set_rows(0));
    }

    /// Append the activations of `other`'s forward pass after this cache's rows: the cache of
    /// one pass over both passes' inputs, stacked.
    pub fn append_rows(&mut self, other: &MlpCache) {
        self.h.resize_with(other.h.len(), Mat::default);
        for (h, o) in self.h.iter_mut().zip(&other.h) {
            h.append_rows(o);
        }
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
                    Activation::Tanh | Activation::TanhFma => Init::Xavier(scale),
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
            dx_block: Mat::zeros(0, 1),
        }
    }

    // x is (n, in); returns the (n, out) output, cached with every hidden activation.
    pub fn forward<'c>(&self, x: MatRef, cache: &'c mut MlpCache) -> &'c Mat {
        self.forward_in_batch(x, cache, x.nrows())
    }

    /// [`Mlp::forward`] of `x`'s rows as part of a batch of `batch_rows` rows: the bits the
    /// whole batch's pass gives them.
    pub fn forward_in_batch<'c>(
        &self,
        x: MatRef,
        cache: &'c mut MlpCache,
        batch_rows: usize,
    ) -> &'c Mat {
        let last = self.layers.len() - 1;
        if cache.h.len() != self.layers.len() {
            // A default or foreign cache: size it for this network (once).
            *cache = self.new_cache();
        }
        for (k, layer) in self.layers.iter().enumerate() {
            let (before, after) = cache.h.split_at_mut(k);
            let out = &mut after[0];
            if k == 0 {
                layer.forward_in_batch(x, out, batch_rows);
            } else {
                layer.forward_in_batch(before[k - 1].view(), out, batch_rows);
            }
            if k < last {
                self.activation.forward(out.as_mut_slice());
            }
        }
        cache.output()
    }

    // Backward through every layer from dL/d(output) (n, out); accumulates parameter gradients.
    // If `dx` is given it receives dL/dx (n, in). `x` must be the forward pass's input.
    pub fn backward(&mut self, x: MatRef, cache: &mut MlpCache, dout: &Mat, dx: Option<&mut Mat>) {
        // Row blocks keep a large batch's scratch in cache (a whole update's did not fit in
        // L2: per step, the backward pass of 24 episodes per update cost 2.6 times that of 6);
        // cut at the kernel's sum blocks, so the sums stay the whole batch's.
        let block = super::INNER_BLOCK;
        self.backward_in_blocks(x, cache, dout, dx, block);
    }

    /// [`Mlp::backward`], `block` rows at a time (all layers for one block, then the next):
    /// the same bits as one pass over all rows when `block` is a multiple of
    /// [`super::INNER_BLOCK`] (each product is a block of the whole pass's, [`gemm_part`]).
    ///
    /// [`gemm_part`]: super::gemm_part
    pub fn backward_in_blocks(
        &mut self,
        x: MatRef,
        cache: &mut MlpCache,
        dout: &Mat,
        mut dx: Option<&mut Mat>,
        block: usize,
    ) {
        let n = dout.rows();
        assert_eq!(x.nrows(), n, "Mlp::backward: batch size");
        let last = self.layers.len() - 1;
        let MlpCache { h, dh, dx_block } = cache;
        let [cur, next] = dh;
        if let Some(dx) = dx.as_deref_mut() {
            dx.set_shape(n, self.layers[0].inputs());
        }
        let mut r0 = 0;
        while r0 < n {
            let rows = block.max(1).min(n - r0);
            cur.copy_rows_from(dout, r0, rows);
            for k in (0..=last).rev() {
                if k < last {
                    // In the forward pass h[k] = f(a[k]), so dA = dH ⊙ f'(h[k]).
                    let w = h[k].cols();
                    let hk = &h[k].as_slice()[r0 * w..(r0 + rows) * w];
                    self.activation.backward(hk, cur.as_mut_slice());
                }
                if k == 0 {
                    let xb = x.rows(r0, rows);
                    self.layers[0].backward_block(xb, cur, dx.as_deref_mut(), dx_block, r0, n);
                    break;
                }
                self.layers[k].backward_in_batch(h[k - 1].rows_view(r0, rows), cur, Some(next), n);
                std::mem::swap(cur, next);
            }
            r0 += rows;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, probe_loss, random_mat};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The gradient check of `backward` (`block` None) or of [`Mlp::backward_in_blocks`].
    fn check_mlp(act: Activation, block: Option<usize>) {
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
        match block {
            None => mlp.backward(x.view(), &mut cache, &c, Some(&mut dx)),
            Some(b) => mlp.backward_in_blocks(x.view(), &mut cache, &c, Some(&mut dx), b),
        }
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
        check_mlp(Activation::Tanh, None);
    }

    #[test]
    fn mlp_gradcheck_relu() {
        check_mlp(Activation::Relu, None);
    }

    /// Blocks of 3 of the 7 rows (the last one short): each block's dx lands in its rows and
    /// the gradients add up over the blocks.
    #[test]
    fn mlp_gradcheck_in_row_blocks() {
        check_mlp(Activation::Tanh, Some(3));
        check_mlp(Activation::Relu, Some(1));
    }

    /// `backward` (in row blocks) gives one pass's bits: parameter
    /// gradients (accumulated onto earlier ones) and dx, for batches whose last block is short
    /// — at most `SMALL_DIM` rows, where the whole batch's arithmetic must still be the one
    /// chosen — or full, through the 2-wide head's direct-loop sums too.
    #[test]
    fn backward_in_row_blocks_gives_one_pass_bits() {
        let kc = crate::nn::INNER_BLOCK;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (n, act) in [
            (kc + 3, Activation::Tanh),
            (2 * kc + 40, Activation::Relu),
            (3 * kc, Activation::Tanh),
        ] {
            let mut mlp = Mlp::new(&[12, 64, 64, 2], act, 1.0, &mut rng);
            let x = random_mat(n, 12, &mut rng);
            let c = random_mat(n, 2, &mut rng);
            let mut cache = mlp.new_cache();
            mlp.forward(x.view(), &mut cache);
            mlp.backward_in_blocks(x.view(), &mut cache, &c, None, n);
            let run = |block: Option<usize>| {
                let (mut m, mut cache, mut dx) = (mlp.clone(), cache.clone(), Mat::default());
                match block {
                    None => m.backward(x.view(), &mut cache, &c, Some(&mut dx)),
                    Some(b) => m.backward_in_blocks(x.view(), &mut cache, &c, Some(&mut dx), b),
                }
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                (bits(&m.flat_grads()), bits(dx.as_slice()))
            };
            let one_pass = run(Some(n));
            assert!(
                run(None) == one_pass,
                "{n} rows: blocks differ from one pass"
            );
            assert!(run(Some(2 * kc)) == one_pass, "{n} rows: blocks of 2·KC");
        }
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
