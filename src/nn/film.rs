//! FiLM (feature-wise linear modulation): an MLP *trunk* on `x` whose layers are modulated by a
//! conditioning input `c` through a linear *generator*, `g = gain · (c·W + b)`:
//! - [`FilmMode::Hidden`]: every hidden pre-activation `a_k` becomes `a_k ⊙ (1 + γ_k) + β_k`
//!   before the nonlinearity (residual: `g = 0` is the plain trunk);
//! - [`FilmMode::Output`]: the output `y` becomes `y ⊙ (1 + γ)` (a per-output gain, no shift).
//!
//! `gain` multiplies the generator's output; with Adam, whose steps ignore gradient scale, it
//! acts as a learning-rate multiplier for the generator alone.

use serde::{Deserialize, Serialize};

use super::{Linear, Mat, MatRef, Mlp};

/// Where the generator's coefficients act.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilmMode {
    /// Scale and shift of every hidden pre-activation.
    Hidden,
    /// Scale of every output.
    Output,
}

/// Width of the generator's output for `trunk`: `Σ_k 2·w_k` over hidden layers, or the output
/// width.
pub fn generator_width(trunk: &Mlp, mode: FilmMode) -> usize {
    match mode {
        FilmMode::Hidden => trunk.layers[..trunk.layers.len() - 1]
            .iter()
            .map(|l| 2 * l.outputs())
            .sum(),
        FilmMode::Output => trunk.outputs(),
    }
}

/// What a FiLM forward pass keeps for its backward pass.
#[derive(Debug, Clone, Default)]
pub struct FilmCache {
    /// The generator's coefficients `g`, `(n, generator_width)`.
    g: Mat,
    /// Per layer: the unmodulated pre-activation (hidden layers) or output (last layer).
    a: Vec<Mat>,
    /// Per layer: the layer's final value (after modulation and nonlinearity).
    h: Vec<Mat>,
    dg: Mat,
    dh: [Mat; 2],
    /// One row block's `dL/dc`.
    dc_block: Mat,
}

impl FilmCache {
    /// The last forward pass's output.
    pub fn output(&self) -> &Mat {
        self.h.last().expect("a FiLM trunk has at least one layer")
    }

    /// No rows (storage kept), for [`FilmCache::append_rows`].
    pub fn clear_rows(&mut self) {
        self.g.set_rows(0);
        self.a
            .iter_mut()
            .chain(&mut self.h)
            .for_each(|m| m.set_rows(0));
    }

    /// Append the activations of `other`'s forward pass after this cache's rows (see
    /// [`super::MlpCache::append_rows`]).
    pub fn append_rows(&mut self, other: &FilmCache) {
        self.g.append_rows(&other.g);
        for (mine, theirs) in [(&mut self.a, &other.a), (&mut self.h, &other.h)] {
            mine.resize_with(theirs.len(), Mat::default);
            for (m, o) in mine.iter_mut().zip(theirs) {
                m.append_rows(o);
            }
        }
    }
}

// x is (n, in), c is (n, c_dim); returns the trunk's output (n, out) with the modulation
// described in the module docs.
pub fn forward<'c>(
    trunk: &Mlp,
    generator: &Linear,
    mode: FilmMode,
    gain: f64,
    x: MatRef,
    c: MatRef,
    cache: &'c mut FilmCache,
) -> &'c Mat {
    forward_in_batch(trunk, generator, mode, gain, x, c, cache, x.nrows())
}

/// [`forward`] of `x`'s rows as part of a batch of `batch_rows` rows: the bits the whole
/// batch's pass gives them.
#[allow(clippy::too_many_arguments)] // forward's, plus the batch size
pub fn forward_in_batch<'c>(
    trunk: &Mlp,
    generator: &Linear,
    mode: FilmMode,
    gain: f64,
    x: MatRef,
    c: MatRef,
    cache: &'c mut FilmCache,
    batch_rows: usize,
) -> &'c Mat {
    let last = trunk.layers.len() - 1;
    cache.a.resize_with(last + 1, Mat::default);
    cache.h.resize_with(last + 1, Mat::default);
    generator.forward_in_batch(c, &mut cache.g, batch_rows);
    cache.g.as_mut_slice().iter_mut().for_each(|v| *v *= gain);
    let mut offset = 0;
    for (k, layer) in trunk.layers.iter().enumerate() {
        let (before, after) = cache.h.split_at_mut(k);
        let input = if k == 0 { x } else { before[k - 1].view() };
        layer.forward_in_batch(input, &mut cache.a[k], batch_rows);
        let out = &mut after[0];
        out.copy_from(&cache.a[k]);
        let w = out.cols();
        if k < last {
            if mode == FilmMode::Hidden {
                // h = a ⊙ (1 + γ) + β, then the nonlinearity.
                for r in 0..out.rows() {
                    let g = &cache.g.row(r)[offset..offset + 2 * w];
                    for (j, v) in out.row_mut(r).iter_mut().enumerate() {
                        *v = *v * (1.0 + g[j]) + g[w + j];
                    }
                }
                offset += 2 * w;
            }
            trunk.activation.forward(out.as_mut_slice());
        } else if mode == FilmMode::Output {
            // y' = y ⊙ (1 + γ).
            for r in 0..out.rows() {
                let g = cache.g.row(r);
                for (v, gj) in out.row_mut(r).iter_mut().zip(g) {
                    *v *= 1.0 + gj;
                }
            }
        }
    }
    cache.output()
}

// Backward from dL/d(output) (n, out): accumulates the trunk's and the generator's gradients and
// writes dL/dc (n, c_dim) into `dc`; `x` and `c` must be the forward pass's inputs.
#[allow(clippy::too_many_arguments)] // the forward's inputs, plus the two gradients out
pub fn backward(
    trunk: &mut Mlp,
    generator: &mut Linear,
    mode: FilmMode,
    gain: f64,
    x: MatRef,
    c: MatRef,
    cache: &mut FilmCache,
    dout: &Mat,
    dc: &mut Mat,
) {
    // In row blocks, as [`Mlp::backward`] (the same bits).
    let block = super::INNER_BLOCK;
    backward_in_blocks(trunk, generator, mode, gain, x, c, cache, dout, dc, block);
}

/// [`backward`], `block` rows at a time: one pass's bits when `block` is a multiple of
/// [`super::INNER_BLOCK`] (see [`Mlp::backward_in_blocks`]).
#[allow(clippy::too_many_arguments)] // backward's, plus the block
pub fn backward_in_blocks(
    trunk: &mut Mlp,
    generator: &mut Linear,
    mode: FilmMode,
    gain: f64,
    x: MatRef,
    c: MatRef,
    cache: &mut FilmCache,
    dout: &Mat,
    dc: &mut Mat,
    block: usize,
) {
    let n = dout.rows();
    assert_eq!((x.nrows(), c.nrows()), (n, n), "film::backward: batch size");
    let last = trunk.layers.len() - 1;
    let FilmCache {
        g,
        a,
        h,
        dg,
        dh,
        dc_block,
    } = cache;
    let [cur, next] = dh;
    dc.set_shape(n, generator.inputs());
    let mut r0 = 0;
    while r0 < n {
        let rows = block.max(1).min(n - r0);
        dg.set_shape(rows, g.cols());
        dg.fill(0.0);
        cur.copy_rows_from(dout, r0, rows);
        if mode == FilmMode::Output {
            // y' = y ⊙ (1 + γ): dγ = dy' ⊙ y, dy = dy' ⊙ (1 + γ).
            for r in 0..rows {
                for j in 0..cur.cols() {
                    let d = cur.row(r)[j];
                    dg.row_mut(r)[j] = d * a[last].get(r0 + r, j);
                    cur.row_mut(r)[j] = d * (1.0 + g.get(r0 + r, j));
                }
            }
        }
        let mut offset = dg.cols();
        for k in (0..=last).rev() {
            if k < last {
                // h = f(a ⊙ (1 + γ) + β): dã = dh ⊙ f'(h), dγ = dã ⊙ a, dβ = dã,
                // da = dã ⊙ (1 + γ).
                let w = cur.cols();
                let hk = &h[k].as_slice()[r0 * w..(r0 + rows) * w];
                trunk.activation.backward(hk, cur.as_mut_slice());
                if mode == FilmMode::Hidden {
                    offset -= 2 * w;
                    for r in 0..rows {
                        for j in 0..w {
                            let d = cur.row(r)[j];
                            dg.row_mut(r)[offset + j] = d * a[k].get(r0 + r, j);
                            dg.row_mut(r)[offset + w + j] = d;
                            cur.row_mut(r)[j] = d * (1.0 + g.get(r0 + r, offset + j));
                        }
                    }
                }
            }
            if k == 0 {
                trunk.layers[0].backward_in_batch(x.rows(r0, rows), cur, None, n);
                break;
            }
            trunk.layers[k].backward_in_batch(h[k - 1].rows_view(r0, rows), cur, Some(next), n);
            std::mem::swap(cur, next);
        }
        // g = gain · (c·W + b): the generator sees gain · dg.
        dg.as_mut_slice().iter_mut().for_each(|v| *v *= gain);
        generator.backward_block(c.rows(r0, rows), dg, Some(dc), dc_block, r0, n);
        r0 += rows;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, probe_loss, random_mat};
    use crate::nn::{Activation, Init, Params};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Trunk, generator and conditioning input against central differences, both modes, both
    /// nonlinearities, with a gain; in one pass and in row blocks of 3 (the last one short).
    #[test]
    fn film_gradcheck() {
        for (mode, block) in [
            (FilmMode::Hidden, None),
            (FilmMode::Output, None),
            (FilmMode::Hidden, Some(3)),
            (FilmMode::Output, Some(3)),
        ] {
            for act in [Activation::Tanh, Activation::Relu] {
                let mut rng = ChaCha8Rng::seed_from_u64(11);
                let mut trunk = Mlp::new(&[4, 6, 5, 2], act, 1.0, &mut rng);
                for l in &mut trunk.layers {
                    l.b.iter_mut()
                        .for_each(|b| *b = rng.random_range(-0.5..0.5));
                }
                let gw = generator_width(&trunk, mode);
                let mut generator = Linear::new(3, gw, Init::Xavier(1.0), &mut rng);
                let gain = 2.5;
                let x = random_mat(7, 4, &mut rng);
                let mut c = random_mat(7, 3, &mut rng);
                let probe = random_mat(7, 2, &mut rng);
                let mut cache = FilmCache::default();
                forward(
                    &trunk,
                    &generator,
                    mode,
                    gain,
                    x.view(),
                    c.view(),
                    &mut cache,
                );
                let mut dc = Mat::default();
                let (t, g) = (&mut trunk, &mut generator);
                let (xv, cv) = (x.view(), c.view());
                match block {
                    None => backward(t, g, mode, gain, xv, cv, &mut cache, &probe, &mut dc),
                    Some(b) => {
                        backward_in_blocks(t, g, mode, gain, xv, cv, &mut cache, &probe, &mut dc, b)
                    }
                }
                let loss = |t: &Mlp, g: &Linear, c: &Mat| {
                    let mut cache = FilmCache::default();
                    probe_loss(
                        forward(t, g, mode, gain, x.view(), c.view(), &mut cache),
                        &probe,
                    )
                };
                let what = format!("{mode:?} {act:?} blocks {block:?}");
                let mut p = trunk.flat_params();
                let mut t2 = trunk.clone();
                let num = numeric_grad(&mut p, 1e-5, |p| {
                    t2.set_flat_params(p).unwrap();
                    loss(&t2, &generator, &c)
                });
                assert_grad_close(&format!("{what} trunk"), &trunk.flat_grads(), &num, 1e-6);
                let mut p = generator.flat_params();
                let mut g2 = generator.clone();
                let num = numeric_grad(&mut p, 1e-5, |p| {
                    g2.set_flat_params(p).unwrap();
                    loss(&trunk, &g2, &c)
                });
                assert_grad_close(
                    &format!("{what} generator"),
                    &generator.flat_grads(),
                    &num,
                    1e-6,
                );
                let c0 = c.clone();
                let num = numeric_grad(c.as_mut_slice(), 1e-5, |v| {
                    loss(&trunk, &generator, &Mat::from_rows(7, 3, v.to_vec()))
                });
                assert_grad_close(&format!("{what} conditioning"), dc.as_slice(), &num, 1e-6);
                assert_eq!(c, c0);
            }
        }
    }

    /// A zero generator leaves the trunk as it is.
    #[test]
    fn zero_generator_is_the_plain_trunk() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let trunk = Mlp::new(&[4, 6, 2], Activation::Tanh, 1.0, &mut rng);
        let x = random_mat(5, 4, &mut rng);
        let c = random_mat(5, 3, &mut rng);
        for mode in [FilmMode::Hidden, FilmMode::Output] {
            let mut generator = Linear::new(
                3,
                generator_width(&trunk, mode),
                Init::Xavier(1.0),
                &mut rng,
            );
            generator.w.fill(0.0);
            let mut cache = FilmCache::default();
            let y = forward(
                &trunk,
                &generator,
                mode,
                7.0,
                x.view(),
                c.view(),
                &mut cache,
            );
            let mut mc = trunk.new_cache();
            assert_eq!(y, trunk.forward(x.view(), &mut mc), "{mode:?}");
        }
    }

    /// `backward` (in row blocks) gives one pass's bits, both modes, with
    /// a short last block, at the policy's sizes.
    #[test]
    fn backward_in_row_blocks_gives_one_pass_bits() {
        let kc = crate::nn::INNER_BLOCK;
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for (n, mode) in [(kc + 3, FilmMode::Output), (2 * kc + 40, FilmMode::Hidden)] {
            let trunk = Mlp::new(&[4, 64, 64, 2], Activation::Tanh, 1.0, &mut rng);
            let gw = generator_width(&trunk, mode);
            let generator = Linear::new(8, gw, Init::Xavier(0.3), &mut rng);
            // State and context as column views of one input matrix, as the policy passes them.
            let inputs = random_mat(n, 12, &mut rng);
            let (x, c) = (inputs.cols_view(0, 4), inputs.cols_view(4, 8));
            let dout = random_mat(n, 2, &mut rng);
            let mut cache = FilmCache::default();
            forward(&trunk, &generator, mode, 7.0, x, c, &mut cache);
            let run = |block: Option<usize>| {
                let (mut t, mut g, mut cache) = (trunk.clone(), generator.clone(), cache.clone());
                let mut dc = Mat::default();
                let (t2, g2) = (&mut t, &mut g);
                match block {
                    None => backward(t2, g2, mode, 7.0, x, c, &mut cache, &dout, &mut dc),
                    Some(b) => {
                        backward_in_blocks(t2, g2, mode, 7.0, x, c, &mut cache, &dout, &mut dc, b)
                    }
                }
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                (
                    bits(&t.flat_grads()),
                    bits(&g.flat_grads()),
                    bits(dc.as_slice()),
                )
            };
            assert!(
                run(None) == run(Some(n)),
                "{mode:?}, {n} rows: blocks differ"
            );
        }
    }

    /// A conditioning input of another batch size is refused, not read past or short.
    #[test]
    #[should_panic(expected = "film::backward: batch size")]
    fn backward_refuses_inputs_of_another_batch() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let mut trunk = Mlp::new(&[4, 6, 2], Activation::Tanh, 1.0, &mut rng);
        let gw = generator_width(&trunk, FilmMode::Output);
        let mut generator = Linear::new(3, gw, Init::Xavier(1.0), &mut rng);
        let (x, c) = (random_mat(5, 4, &mut rng), random_mat(5, 3, &mut rng));
        let mut cache = FilmCache::default();
        forward(
            &trunk,
            &generator,
            FilmMode::Output,
            1.0,
            x.view(),
            c.view(),
            &mut cache,
        );
        let (c9, dout, mut dc) = (
            random_mat(9, 3, &mut rng),
            random_mat(5, 2, &mut rng),
            Mat::default(),
        );
        let (t, g) = (&mut trunk, &mut generator);
        backward(
            t,
            g,
            FilmMode::Output,
            1.0,
            x.view(),
            c9.view(),
            &mut cache,
            &dout,
            &mut dc,
        );
    }
}
