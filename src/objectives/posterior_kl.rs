//! PEARL's information bottleneck: the KL divergence of a probabilistic encoder's posterior
//! `N(μ, diag σ²)` from the prior `N(0, I)`, per episode, averaged over the batch
//! (`train.kl_weight`). It keeps the posterior from collapsing to a point: `z` carries only
//! what the other losses pay for, and the posterior stays wide until transitions narrow it.
//! No head of its own; its gradient goes into `μ` and `σ`, not `z`.

use super::{ContextBatch, ContextGrad, ContextObjective};
use crate::agent::posterior::kl_to_standard_normal;
use crate::nn::{Mlp, Params};

#[derive(Debug, Clone)]
pub struct PosteriorKl {
    weight: f64,
}

impl PosteriorKl {
    pub fn new(weight: f64) -> PosteriorKl {
        PosteriorKl { weight }
    }
}

impl ContextObjective for PosteriorKl {
    fn name(&self) -> &'static str {
        "posterior-kl"
    }

    // L = w/B Σ_e Σ_j ½(μ² + σ² − 1) − ln σ, so dμ = w μ / B and dσ = w (σ − 1/σ) / B.
    // Without a posterior (a deterministic encoder) there is nothing to regularise: 0.
    fn loss_and_backward(&mut self, batch: &ContextBatch, grad: &mut ContextGrad) -> f64 {
        let Some(post) = batch.posterior else {
            return 0.0;
        };
        let scale = self.weight / post.mu.rows().max(1) as f64;
        kl_to_standard_normal(post.mu, post.sigma, scale, &mut grad.dmu, &mut grad.dsigma)
    }

    fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        Vec::new()
    }

    fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        Vec::new()
    }

    fn clone_box(&self) -> Box<dyn ContextObjective> {
        Box::new(self.clone())
    }
}

/// No parameters.
impl Params for PosteriorKl {
    fn visit_mut(&mut self, _: &mut dyn FnMut(&mut [f64], &mut [f64])) {}

    fn visit(&self, _: &mut dyn FnMut(&[f64], &[f64])) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::{Encoder, EncoderCache};
    use crate::config::{EncoderKind, Squash};
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, random_mat};
    use crate::nn::{Activation, Mat};
    use crate::objectives::Posterior;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn kl(mu: &Mat, sigma: &Mat, grad: &mut ContextGrad) -> f64 {
        let z = mu.clone();
        let (variant, hidden, probes) = (vec![0; mu.rows()], Mat::zeros(1, 1), Mat::zeros(0, 0));
        let batch = ContextBatch {
            z: &z,
            variant: &variant,
            hidden: &hidden,
            probes: &probes,
            posterior: Some(Posterior { mu, sigma }),
        };
        grad.clear_posterior(&batch);
        PosteriorKl::new(0.7).loss_and_backward(&batch, grad)
    }

    /// The KL's value at known points and its gradient w.r.t. μ and σ.
    #[test]
    fn kl_values_and_gradcheck() {
        let mut grad = ContextGrad::default();
        let zero = Mat::zeros(2, 3);
        let one = Mat::from_rows(2, 3, vec![1.0; 6]);
        assert_eq!(kl(&zero, &one, &mut grad), 0.0, "the prior itself");
        // N(1, 4) in one dimension: ½(1 + 4 − 1) − ln 2.
        let v = kl(
            &Mat::from_rows(1, 1, vec![1.0]),
            &Mat::from_rows(1, 1, vec![2.0]),
            &mut grad,
        );
        assert!((v - 0.7 * (2.0 - 2f64.ln())).abs() < 1e-12);
        let mut mu = random_mat(4, 3, &mut ChaCha8Rng::seed_from_u64(1));
        let mut sigma = random_mat(4, 3, &mut ChaCha8Rng::seed_from_u64(2));
        sigma
            .as_mut_slice()
            .iter_mut()
            .for_each(|s| *s = 0.2 + s.abs());
        kl(&mu, &sigma, &mut grad);
        let (dmu, dsigma) = (grad.dmu.clone(), grad.dsigma.clone());
        let s2 = sigma.clone();
        let num = numeric_grad(mu.as_mut_slice(), 1e-6, |m| {
            kl(
                &Mat::from_rows(4, 3, m.to_vec()),
                &s2,
                &mut ContextGrad::default(),
            )
        });
        assert_grad_close("KL dμ", dmu.as_slice(), &num, 1e-6);
        let m2 = mu.clone();
        let num = numeric_grad(sigma.as_mut_slice(), 1e-6, |s| {
            kl(
                &m2,
                &Mat::from_rows(4, 3, s.to_vec()),
                &mut ContextGrad::default(),
            )
        });
        assert_grad_close("KL dσ", dsigma.as_slice(), &num, 1e-6);
    }

    /// Averaged over the batch, not summed: a batch of rows is the mean of its rows' KLs, so
    /// a row repeated three times weighs what it weighs alone, and the gradient per row is the
    /// single row's divided by the batch size (a gradient check cannot see this scale).
    #[test]
    fn the_kl_is_a_mean_over_the_batch() {
        let (mut grad, mut one_grad) = (ContextGrad::default(), ContextGrad::default());
        let mu1 = Mat::from_rows(1, 2, vec![0.3, -1.2]);
        let s1 = Mat::from_rows(1, 2, vec![0.5, 1.7]);
        let one = kl(&mu1, &s1, &mut one_grad);
        let mu3 = Mat::from_rows(3, 2, [0.3, -1.2].repeat(3));
        let s3 = Mat::from_rows(3, 2, [0.5, 1.7].repeat(3));
        let three = kl(&mu3, &s3, &mut grad);
        assert!(one > 0.1, "{one}");
        assert!(
            (three - one).abs() < 1e-12,
            "3 equal rows {three} vs one {one}"
        );
        for r in 0..3 {
            for j in 0..2 {
                let want = one_grad.dmu.get(0, j) / 3.0;
                assert!((grad.dmu.get(r, j) - want).abs() < 1e-12, "dμ[{r}, {j}]");
                let want = one_grad.dsigma.get(0, j) / 3.0;
                assert!((grad.dsigma.get(r, j) - want).abs() < 1e-12, "dσ[{r}, {j}]");
            }
        }
    }

    /// PEARL encoder (fixed ε, tanh z) and KL together: a loss on z plus the KL of the
    /// posterior, against central differences w.r.t. the encoder's parameters.
    #[test]
    fn pearl_encoder_with_kl_gradcheck() {
        let mut rng = crate::rng::Rng::seed_from_u64(4);
        let mut enc = Encoder::new(
            EncoderKind::Pearl,
            12,
            3,
            &[5],
            3,
            Activation::Tanh,
            1.0,
            Squash::Tanh,
            &mut rng,
        );
        let x = random_mat(4, 12, &mut ChaCha8Rng::seed_from_u64(5));
        let eps = random_mat(4, 3, &mut ChaCha8Rng::seed_from_u64(6));
        let c = random_mat(4, 3, &mut ChaCha8Rng::seed_from_u64(7));
        let loss = |enc: &Encoder, cache: &mut EncoderCache, grad: &mut ContextGrad| {
            let z = enc.forward(&x, Some(&eps), cache).clone();
            let (mu, sigma) = enc.posterior(cache).unwrap();
            let on_z: f64 = z
                .as_slice()
                .iter()
                .zip(c.as_slice())
                .map(|(a, b)| a * b)
                .sum();
            on_z + kl(mu, sigma, grad)
        };
        let (mut cache, mut grad) = (EncoderCache::default(), ContextGrad::default());
        loss(&enc, &mut cache, &mut grad);
        enc.backward(&x, &mut cache, &c, grad.posterior());
        let mut p = enc.flat_params();
        let mut e2 = enc.clone();
        let num = numeric_grad(&mut p, 1e-5, |p| {
            e2.set_flat_params(p).unwrap();
            loss(
                &e2,
                &mut EncoderCache::default(),
                &mut ContextGrad::default(),
            )
        });
        assert_grad_close("PEARL encoder + KL", &enc.flat_grads(), &num, 1e-6);
    }
}
