//! Adam and global-norm gradient clipping.

use serde::{Deserialize, Serialize};

use super::wide::wide_loop;
use super::Params;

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
                adam_update(p, g, m, v, [lr, b1, b2, eps, bias1, bias2]);
                offset += p.len();
            });
        }
        assert_eq!(offset, self.m.len(), "Adam: parameter count changed");
    }
}

// Per parameter: three divisions and a square root, 4 or 8 lanes at a time where the CPU
// has AVX2 or AVX-512 (the same operations at every level, so the same bits: tested).
wide_loop!(adam_update, adam_update_at(p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64], k: [f64; 6]) {
    let [lr, b1, b2, eps, bias1, bias2] = k;
    let n = p.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        m[i] = b1 * m[i] + (1.0 - b1) * g[i];
        v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
        let m_hat = m[i] / bias1;
        let v_hat = v[i] / bias2;
        p[i] -= lr * m_hat / (v_hat.sqrt() + eps);
    }
});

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
mod tests {
    use super::*;
    use crate::nn::{Init, Linear, Mat};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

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

    /// The update's build at every level gives the plain formula's bits, over a spread of
    /// gradients (tiny, large, zero) and a length that is not a multiple of 8.
    #[test]
    fn every_levels_update_gives_the_plain_bits() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 1003;
        let g: Vec<f64> = (0..n)
            .map(|i| match i % 3 {
                0 => rng.random_range(-1.0..1.0),
                1 => rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-200..200)),
                _ => 0.0,
            })
            .collect();
        // Half at 0, where the step itself is the result (on p ~ 1 its last bits are lost).
        let p0: Vec<f64> = (0..n)
            .map(|i| {
                if i % 2 == 0 {
                    0.0
                } else {
                    rng.random_range(-2.0..2.0)
                }
            })
            .collect();
        let m0: Vec<f64> = g.iter().map(|x| 0.3 * x).collect();
        let v0: Vec<f64> = g.iter().map(|x| 0.7 * x * x).collect();
        let k = [
            3e-3,
            0.9,
            0.999,
            1e-8,
            1.0 - 0.9f64.powi(7),
            1.0 - 0.999f64.powi(7),
        ];
        for level in crate::nn::simd::Level::supported_levels() {
            let (mut p, mut m, mut v) = (p0.clone(), m0.clone(), v0.clone());
            adam_update_at(level, &mut p, &g, &mut m, &mut v, k);
            let [lr, b1, b2, eps, bias1, bias2] = k;
            for i in 0..n {
                let mi = b1 * m0[i] + (1.0 - b1) * g[i];
                let vi = b2 * v0[i] + (1.0 - b2) * g[i] * g[i];
                let pi = p0[i] - lr * (mi / bias1) / ((vi / bias2).sqrt() + eps);
                assert_eq!(m[i].to_bits(), mi.to_bits(), "{level}: m[{i}]");
                assert_eq!(v[i].to_bits(), vi.to_bits(), "{level}: v[{i}]");
                assert_eq!(p[i].to_bits(), pi.to_bits(), "{level}: p[{i}]");
            }
        }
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
}
