//! Log-softmax and the policy-gradient loss with its entropy bonus, one backward for both.

use super::Mat;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, random_mat};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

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
}
