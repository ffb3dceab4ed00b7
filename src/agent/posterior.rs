//! The PEARL encoder's posterior (Rakelly et al. 2019): one Gaussian factor per probe
//! transition, combined by a product of Gaussians, and the reparameterised sample of `z`.
//!
//! Per transition `t` of episode `b` the factor network outputs `[m_t, s_t]` (`2·L` numbers);
//! `σ²_t = MIN_VARIANCE + softplus(s_t)`. The product of the `T` factors is the Gaussian
//! `σ² = 1 / Σ_t (1/σ²_t)`, `μ = σ² · Σ_t m_t / σ²_t` (per latent dimension): any number of
//! transitions, in any order. `z = μ + σ ⊙ ε` with a fixed `ε` (training: `ε ~ N(0, I)` drawn
//! in the rollout; evaluation: `ε = 0`, the posterior mean).

use crate::nn::Mat;

/// Floor of every factor's variance (`σ²_t = 1e-7 + softplus(s_t)`): the product stays finite.
pub const MIN_VARIANCE: f64 = 1e-7;

/// `ln(1 + eˢ)`, without overflow.
fn softplus(s: f64) -> f64 {
    s.max(0.0) + (-s.abs()).exp().ln_1p()
}

/// `1 / (1 + e⁻ˢ)`, the derivative of [`softplus`].
fn sigmoid(s: f64) -> f64 {
    if s >= 0.0 {
        1.0 / (1.0 + (-s).exp())
    } else {
        let e = s.exp();
        e / (1.0 + e)
    }
}

/// The posterior of a batch and what its backward pass needs.
#[derive(Debug, Clone, Default)]
pub struct GaussianPosterior {
    /// `(B, L)` posterior means.
    pub mu: Mat,
    /// `(B, L)` posterior standard deviations.
    pub sigma: Mat,
    /// `(B, L)` the noise `z` was sampled with (zeros for the mean).
    eps: Mat,
    /// `(B, L)` scratch: dL/dμ and dL/dσ in total.
    gmu: Mat,
    gsigma: Mat,
}

impl GaussianPosterior {
    // factors is (B·T, 2L), rows b·T..(b+1)·T belonging to episode b; z (B, L) = μ + σ ⊙ ε,
    // ε = noise or 0. Accumulates P = Σ_t 1/σ²_t in sigma and S = Σ_t m_t/σ²_t in mu first.
    pub fn forward(&mut self, factors: &Mat, t: usize, noise: Option<&Mat>, z: &mut Mat) {
        let l = factors.cols() / 2;
        let b = factors.rows() / t;
        assert_eq!(b * t, factors.rows(), "whole episodes of {t} transitions");
        self.mu.set_shape(b, l);
        self.mu.fill(0.0);
        self.sigma.set_shape(b, l);
        self.sigma.fill(0.0);
        for r in 0..b * t {
            let row = factors.row(r);
            let (m, s) = row.split_at(l);
            let e = r / t;
            for j in 0..l {
                let p = 1.0 / (MIN_VARIANCE + softplus(s[j]));
                self.sigma.row_mut(e)[j] += p;
                self.mu.row_mut(e)[j] += m[j] * p;
            }
        }
        for (mu, sigma) in self
            .mu
            .as_mut_slice()
            .iter_mut()
            .zip(self.sigma.as_mut_slice())
        {
            let var = 1.0 / *sigma;
            *mu *= var;
            *sigma = var.sqrt();
        }
        match noise {
            Some(n) => {
                assert_eq!(
                    (n.rows(), n.cols()),
                    (b, l),
                    "one ε per episode and dimension"
                );
                self.eps.copy_from(n);
            }
            None => {
                self.eps.set_shape(b, l);
                self.eps.fill(0.0);
            }
        }
        z.set_shape(b, l);
        let parts = self.mu.as_slice().iter().zip(self.sigma.as_slice());
        for ((z, (mu, sigma)), eps) in z
            .as_mut_slice()
            .iter_mut()
            .zip(parts)
            .zip(self.eps.as_slice())
        {
            *z = mu + sigma * eps;
        }
    }

    // From dL/dz and optional direct dL/dμ, dL/dσ (a loss on the posterior, e.g. its KL):
    // gμ = dz + dμ, gσ = dz ⊙ ε + dσ; then with p_t = 1/σ²_t, σ² = 1/P:
    // dm_t = gμ p_t σ², dp_t = gμ (m_t − μ) σ² − ½ gσ σ³, ds_t = −dp_t p_t² sigmoid(s_t).
    // Writes dL/dfactors (B·T, 2L); `factors` must be the forward pass's.
    pub fn backward(
        &mut self,
        factors: &Mat,
        t: usize,
        dz: &Mat,
        dposterior: Option<(&Mat, &Mat)>,
        dfactors: &mut Mat,
    ) {
        let l = factors.cols() / 2;
        self.gmu.copy_from(dz);
        self.gsigma.copy_from(dz);
        for (g, e) in self
            .gsigma
            .as_mut_slice()
            .iter_mut()
            .zip(self.eps.as_slice())
        {
            *g *= e;
        }
        if let Some((dmu, dsigma)) = dposterior {
            add_into(&mut self.gmu, dmu);
            add_into(&mut self.gsigma, dsigma);
        }
        dfactors.set_shape(factors.rows(), 2 * l);
        for r in 0..factors.rows() {
            let e = r / t;
            let (mu, sigma) = (self.mu.row(e), self.sigma.row(e));
            let (gmu, gsigma) = (self.gmu.row(e), self.gsigma.row(e));
            let (m, s) = factors.row(r).split_at(l);
            let (dm, ds) = dfactors.row_mut(r).split_at_mut(l);
            for j in 0..l {
                let p = 1.0 / (MIN_VARIANCE + softplus(s[j]));
                let var = sigma[j] * sigma[j];
                dm[j] = gmu[j] * p * var;
                let dp = gmu[j] * (m[j] - mu[j]) * var - 0.5 * gsigma[j] * sigma[j] * var;
                ds[j] = -dp * p * p * sigmoid(s[j]);
            }
        }
    }
}

/// `scale · Σ KL(N(μ, σ²) ‖ N(0, 1))` over every row and dimension (PEARL's information
/// bottleneck; `scale` = weight / rows averages it over a batch), its gradients added to
/// `dmu`, `dsigma`: L = s Σ ½(μ² + σ² − 1) − ln σ, so dμ = s μ and dσ = s (σ − 1/σ).
pub fn kl_to_standard_normal(
    mu: &Mat,
    sigma: &Mat,
    scale: f64,
    dmu: &mut Mat,
    dsigma: &mut Mat,
) -> f64 {
    let mut loss = 0.0;
    let values = mu.as_slice().iter().zip(sigma.as_slice());
    let grads = dmu.as_mut_slice().iter_mut().zip(dsigma.as_mut_slice());
    for ((mu, sigma), (dmu, dsigma)) in values.zip(grads) {
        loss += scale * (0.5 * (mu * mu + sigma * sigma - 1.0) - sigma.ln());
        *dmu += scale * mu;
        *dsigma += scale * (sigma - 1.0 / sigma);
    }
    loss
}

fn add_into(acc: &mut Mat, other: &Mat) {
    assert_eq!((acc.rows(), acc.cols()), (other.rows(), other.cols()));
    for (a, o) in acc.as_mut_slice().iter_mut().zip(other.as_slice()) {
        *a += o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, probe_loss, random_mat};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// z and a direct loss on (μ, σ) against central differences w.r.t. the factors, with a
    /// fixed ε and with ε = 0 (the mean).
    #[test]
    fn product_of_gaussians_and_sample_gradcheck() {
        let (b, t, l) = (3, 4, 2);
        let mut factors = random_mat(b * t, 2 * l, &mut ChaCha8Rng::seed_from_u64(1));
        factors.as_mut_slice().iter_mut().for_each(|v| *v *= 3.0);
        let eps = random_mat(b, l, &mut ChaCha8Rng::seed_from_u64(2));
        let c = random_mat(b, l, &mut ChaCha8Rng::seed_from_u64(3));
        let cmu = random_mat(b, l, &mut ChaCha8Rng::seed_from_u64(4));
        let csig = random_mat(b, l, &mut ChaCha8Rng::seed_from_u64(5));
        for noise in [Some(&eps), None] {
            let mut post = GaussianPosterior::default();
            let mut z = Mat::default();
            post.forward(&factors, t, noise, &mut z);
            let mut df = Mat::default();
            post.backward(&factors, t, &c, Some((&cmu, &csig)), &mut df);
            let cols = factors.cols();
            let num = numeric_grad(factors.as_mut_slice(), 1e-6, |f| {
                let f = Mat::from_rows(b * t, cols, f.to_vec());
                let mut post = GaussianPosterior::default();
                let mut z = Mat::default();
                post.forward(&f, t, noise, &mut z);
                probe_loss(&z, &c) + probe_loss(&post.mu, &cmu) + probe_loss(&post.sigma, &csig)
            });
            assert_grad_close("posterior factors", df.as_slice(), &num, 1e-6);
        }
    }

    /// One factor is itself; the product of two equal factors halves the variance; order does
    /// not matter; ε = 0 gives z = μ.
    #[test]
    fn product_of_gaussians_values() {
        let s = (0.5f64.exp() - 1.0).ln(); // softplus(s) = 0.5
        let one = Mat::from_rows(1, 2, vec![0.3, s]);
        let mut post = GaussianPosterior::default();
        let mut z = Mat::default();
        post.forward(&one, 1, None, &mut z);
        assert!((post.mu.get(0, 0) - 0.3).abs() < 1e-12);
        assert!((post.sigma.get(0, 0) - (0.5 + MIN_VARIANCE).sqrt()).abs() < 1e-12);
        assert_eq!(z, post.mu);
        let two = Mat::from_rows(2, 2, vec![0.3, s, -0.1, s]);
        post.forward(&two, 2, None, &mut z);
        assert!((post.mu.get(0, 0) - 0.1).abs() < 1e-12);
        let var = post.sigma.get(0, 0).powi(2);
        assert!((var - (0.5 + MIN_VARIANCE) / 2.0).abs() < 1e-12);
        let swapped = Mat::from_rows(2, 2, vec![-0.1, s, 0.3, s]);
        let mut z2 = Mat::default();
        post.forward(&swapped, 2, None, &mut z2);
        assert!((z.get(0, 0) - z2.get(0, 0)).abs() < 1e-15);
        // A huge s cannot overflow, a very negative one hits the variance floor.
        let extreme = Mat::from_rows(2, 2, vec![1.0, 800.0, 2.0, -800.0]);
        post.forward(&extreme, 2, None, &mut z);
        assert!(z.get(0, 0).is_finite() && (z.get(0, 0) - 2.0).abs() < 1e-6);
        assert!((post.sigma.get(0, 0) - MIN_VARIANCE.sqrt()).abs() < 1e-9);
    }
}
