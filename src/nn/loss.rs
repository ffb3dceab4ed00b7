//! Log-softmax, the policy-gradient loss and PPO's clipped surrogate, each with its entropy
//! bonus and one backward for both.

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

/// What [`clipped_surrogate_loss`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurrogateLoss {
    /// `−Σ_t min(ρ_t w_t, clip(ρ_t, 1 − ε, 1 + ε) w_t) − β Σ_t H_t`.
    pub loss: f64,
    /// `Σ_t H_t`.
    pub entropy_sum: f64,
    /// Rows whose clipped term was the smaller one (no gradient from the surrogate).
    pub clipped: usize,
}

// PPO's clipped surrogate over the rows of `logits` (n, k), with ρ_t = π(a_t|x_t) / π_old(a_t|x_t)
// = exp(log π(a_t|x_t) − old_log_probs[t]):
//   loss = −Σ_t min(ρ_t w_t, clip(ρ_t, 1 − ε, 1 + ε) w_t) − β Σ_t H(π(·|x_t)).
// Where the unclipped term is the minimum, d(ρ w)/d log π(a) = ρ w and d log π(a)/dl_j =
// onehot_j − π_j, so dloss/dl_j = ρ w (π_j − onehot_j); where the clipped term is strictly
// smaller, ρ lies outside [1 − ε, 1 + ε] on the side the advantage's sign makes profitable and
// the term is constant: no gradient. The entropy term is `policy_gradient_loss`'s.
#[allow(clippy::too_many_arguments)] // the loss's inputs, each a column of the batch
pub fn clipped_surrogate_loss(
    logits: &Mat,
    actions: &[usize],
    old_log_probs: &[f64],
    weights: &[f64],
    clip: f64,
    entropy_coef: f64,
    log_probs: &mut Mat,
    dlogits: &mut Mat,
) -> SurrogateLoss {
    let n = logits.rows();
    assert_eq!(
        actions.len(),
        n,
        "clipped_surrogate_loss: one action per row"
    );
    assert_eq!(
        weights.len(),
        n,
        "clipped_surrogate_loss: one weight per row"
    );
    assert_eq!(
        old_log_probs.len(),
        n,
        "clipped_surrogate_loss: one log-prob per row"
    );
    log_softmax(logits, log_probs);
    dlogits.set_shape(n, logits.cols());
    let (mut loss, mut entropy_sum, mut clipped) = (0.0, 0.0, 0);
    for r in 0..n {
        let lp = log_probs.row(r);
        let entropy: f64 = -lp.iter().map(|&l| l.exp() * l).sum::<f64>();
        let ratio = (lp[actions[r]] - old_log_probs[r]).exp();
        let unclipped = ratio * weights[r];
        let clipped_term = ratio.clamp(1.0 - clip, 1.0 + clip) * weights[r];
        // g = d(objective)/d log π(a_t): ρ w on the unclipped side, 0 on the clipped one.
        let g = if unclipped <= clipped_term {
            unclipped
        } else {
            clipped += 1;
            0.0
        };
        loss -= unclipped.min(clipped_term) + entropy_coef * entropy;
        entropy_sum += entropy;
        let d = dlogits.row_mut(r);
        for (j, dj) in d.iter_mut().enumerate() {
            let p = lp[j].exp();
            let onehot = if j == actions[r] { 1.0 } else { 0.0 };
            *dj = g * (p - onehot) + entropy_coef * p * (lp[j] + entropy);
        }
    }
    SurrogateLoss {
        loss,
        entropy_sum,
        clipped,
    }
}

/// `ln √(2π)`.
const HALF_LN_TWO_PI: f64 = 0.918_938_533_204_672_8;

/// `log N(a; μ, σ²)` with `σ = exp(log_std)`: `−½((a − μ)/σ)² − log σ − ½ log 2π`.
pub fn gaussian_log_prob(mean: f64, log_std: f64, a: f64) -> f64 {
    let u = (a - mean) * (-log_std).exp();
    -0.5 * u * u - log_std - HALF_LN_TWO_PI
}

// The policy-gradient loss of a one-dimensional Gaussian head over the rows of `means` (n, 1)
// with one shared log-std, and its entropy bonus:
//   loss = −Σ_t w_t log N(a_t; μ_t, σ²) − β Σ_t H,   H = log σ + ½ log(2πe).
// With u_t = (a_t − μ_t)/σ: d log N/dμ_t = u_t/σ and d log N/d log σ = u_t² − 1, dH/d log σ = 1;
// so dloss/dμ_t = −w_t u_t/σ into `dmeans`, and dloss/d log σ = −Σ_t w_t (u_t² − 1) − β n
// is returned beside the loss (the caller adds it to the log-std's gradient).
pub fn gaussian_policy_gradient_loss(
    means: &Mat,
    log_std: f64,
    actions: &[f64],
    weights: &[f64],
    entropy_coef: f64,
    dmeans: &mut Mat,
) -> (PolicyLoss, f64) {
    let n = means.rows();
    assert_eq!(
        means.cols(),
        1,
        "gaussian_policy_gradient_loss: one action dimension"
    );
    assert_eq!(
        actions.len(),
        n,
        "gaussian_policy_gradient_loss: one action per row"
    );
    assert_eq!(
        weights.len(),
        n,
        "gaussian_policy_gradient_loss: one weight per row"
    );
    dmeans.set_shape(n, 1);
    let inv_std = (-log_std).exp();
    let entropy = log_std + 0.5 + HALF_LN_TWO_PI;
    let (mut loss, mut dlog_std) = (0.0, 0.0);
    for r in 0..n {
        let u = (actions[r] - means.row(r)[0]) * inv_std;
        let lp = -0.5 * u * u - log_std - HALF_LN_TWO_PI;
        loss -= weights[r] * lp + entropy_coef * entropy;
        dmeans.row_mut(r)[0] = -weights[r] * u * inv_std;
        dlog_std -= weights[r] * (u * u - 1.0) + entropy_coef;
    }
    let entropy_sum = entropy * n as f64;
    (PolicyLoss { loss, entropy_sum }, dlog_std)
}

// PPO's clipped surrogate for the one-dimensional Gaussian head (`means` (n, 1), one shared
// log-std), with ρ_t = exp(log N(a_t; μ_t, σ²) − old_log_probs[t]) and H = log σ + ½ log(2πe):
//   loss = −Σ_t min(ρ_t w_t, clip(ρ_t, 1 − ε, 1 + ε) w_t) − β Σ_t H.
// On the unclipped side d(ρ w)/d log π = ρ w (`g`), and, with u = (a − μ)/σ, d log π/dμ = u/σ
// and d log π/d log σ = u² − 1; the clipped side has no gradient. So dloss/dμ_t = −g u/σ into
// `dmeans`, and dloss/d log σ = −Σ_t g (u² − 1) − β n is returned beside the loss.
#[allow(clippy::too_many_arguments)] // the loss's inputs, each a column of the batch
pub fn gaussian_clipped_surrogate_loss(
    means: &Mat,
    log_std: f64,
    actions: &[f64],
    old_log_probs: &[f64],
    weights: &[f64],
    clip: f64,
    entropy_coef: f64,
    dmeans: &mut Mat,
) -> (SurrogateLoss, f64) {
    let n = means.rows();
    assert_eq!(
        means.cols(),
        1,
        "gaussian_clipped_surrogate_loss: one action dimension"
    );
    assert_eq!(
        actions.len(),
        n,
        "gaussian_clipped_surrogate_loss: one action per row"
    );
    assert_eq!(
        weights.len(),
        n,
        "gaussian_clipped_surrogate_loss: one weight per row"
    );
    assert_eq!(
        old_log_probs.len(),
        n,
        "gaussian_clipped_surrogate_loss: one log-prob per row"
    );
    dmeans.set_shape(n, 1);
    let inv_std = (-log_std).exp();
    let entropy = log_std + 0.5 + HALF_LN_TWO_PI;
    let (mut loss, mut dlog_std, mut clipped) = (0.0, 0.0, 0);
    for r in 0..n {
        let u = (actions[r] - means.row(r)[0]) * inv_std;
        let lp = -0.5 * u * u - log_std - HALF_LN_TWO_PI;
        let ratio = (lp - old_log_probs[r]).exp();
        let unclipped = ratio * weights[r];
        let clipped_term = ratio.clamp(1.0 - clip, 1.0 + clip) * weights[r];
        let g = if unclipped <= clipped_term {
            unclipped
        } else {
            clipped += 1;
            0.0
        };
        loss -= unclipped.min(clipped_term) + entropy_coef * entropy;
        dmeans.row_mut(r)[0] = -g * u * inv_std;
        dlog_std -= g * (u * u - 1.0) + entropy_coef;
    }
    let entropy_sum = entropy * n as f64;
    let s = SurrogateLoss {
        loss,
        entropy_sum,
        clipped,
    };
    (s, dlog_std)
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

    /// The surrogate's gradient against central differences, with old log-probs that put
    /// some rows' ratios inside the clip range and others well outside it on either side
    /// (away from the kinks at 1 ± ε, where the loss is not differentiable).
    #[test]
    fn clipped_surrogate_gradcheck_on_both_sides_of_the_clip() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let n = 40;
        let (clip, beta) = (0.2, 0.05);
        let mut logits = random_mat(n, 2, &mut rng);
        let actions: Vec<usize> = (0..n).map(|_| rng.random_range(0..2)).collect();
        let weights: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let (mut lp, mut dl) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
        log_softmax(&logits, &mut lp);
        // ρ = exp(offset): offsets in ±0.1 (inside), ±0.5 (outside, one side or the other).
        let offsets = [0.0, 0.1, -0.1, 0.5, -0.5];
        let old: Vec<f64> = (0..n)
            .map(|r| lp.get(r, actions[r]) - offsets[r % offsets.len()])
            .collect();
        let stats = clipped_surrogate_loss(
            &logits, &actions, &old, &weights, clip, beta, &mut lp, &mut dl,
        );
        assert!(stats.clipped > 5 && stats.clipped < n - 5, "{stats:?}");
        let num = numeric_grad(logits.as_mut_slice(), 1e-6, |l| {
            let lm = Mat::from_rows(n, 2, l.to_vec());
            let (mut a, mut b) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
            clipped_surrogate_loss(&lm, &actions, &old, &weights, clip, beta, &mut a, &mut b).loss
        });
        assert_grad_close("surrogate logits", dl.as_slice(), &num, 1e-6);
        // At ρ = 1 (the first epoch) the surrogate's gradient is the policy gradient's.
        let at_one: Vec<f64> = (0..n).map(|r| lp.get(r, actions[r])).collect();
        let (mut a, mut pg) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
        clipped_surrogate_loss(
            &logits, &actions, &at_one, &weights, clip, beta, &mut a, &mut dl,
        );
        policy_gradient_loss(&logits, &actions, &weights, beta, &mut a, &mut pg);
        assert_grad_close("ρ = 1", dl.as_slice(), pg.as_slice(), 1e-9);
    }

    /// Which side is clipped: a positive advantage stops pushing once ρ > 1 + ε, a negative
    /// one once ρ < 1 − ε; the other side keeps its gradient. (Flipping the side — `max` for
    /// `min` in loss and gradient alike — passes the gradient check but fails here: tried.)
    #[test]
    fn the_clip_stops_only_the_profitable_side() {
        let logits = Mat::from_rows(1, 2, vec![0.3, -0.2]);
        let mut lp = Mat::zeros(0, 2);
        log_softmax(&logits, &mut lp);
        let grad = |offset: f64, w: f64| {
            let old = [lp.get(0, 0) - offset];
            let (mut a, mut d) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
            clipped_surrogate_loss(&logits, &[0], &old, &[w], 0.2, 0.0, &mut a, &mut d);
            d.get(0, 0)
        };
        assert_eq!(grad(0.5, 1.0), 0.0, "A > 0, ρ > 1 + ε: clipped");
        assert!(grad(-0.5, 1.0) != 0.0, "A > 0, ρ < 1 − ε: not clipped");
        assert_eq!(grad(-0.5, -1.0), 0.0, "A < 0, ρ < 1 − ε: clipped");
        assert!(grad(0.5, -1.0) != 0.0, "A < 0, ρ > 1 + ε: not clipped");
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

    /// The Gaussian loss's gradients w.r.t. every mean and the log-std against central
    /// differences; its log-probability is the normal density's.
    #[test]
    fn gaussian_loss_gradients_match_finite_differences() {
        let means = Mat::from_rows(4, 1, vec![0.3, -1.2, 2.0, 0.0]);
        let actions = [0.1, -0.4, 3.5, -2.0];
        let weights = [0.7, -0.3, 1.1, -0.9];
        let (beta, log_std) = (0.05, -0.4);
        let loss = |m: &Mat, ls: f64| {
            let mut d = Mat::default();
            gaussian_policy_gradient_loss(m, ls, &actions, &weights, beta, &mut d)
                .0
                .loss
        };
        let mut dmeans = Mat::default();
        let (_, dls) =
            gaussian_policy_gradient_loss(&means, log_std, &actions, &weights, beta, &mut dmeans);
        let h = 1e-6;
        for r in 0..4 {
            let (mut up, mut down) = (means.clone(), means.clone());
            up.row_mut(r)[0] += h;
            down.row_mut(r)[0] -= h;
            let num = (loss(&up, log_std) - loss(&down, log_std)) / (2.0 * h);
            assert!(
                (num - dmeans.row(r)[0]).abs() < 1e-7,
                "row {r}: {num} vs {}",
                dmeans.row(r)[0]
            );
        }
        let num = (loss(&means, log_std + h) - loss(&means, log_std - h)) / (2.0 * h);
        assert!((num - dls).abs() < 1e-7, "log-std: {num} vs {dls}");
        let sigma: f64 = 0.8;
        let want = (-(0.5f64 - 0.2).powi(2) / (2.0 * sigma * sigma)).exp()
            / (sigma * (2.0 * std::f64::consts::PI).sqrt());
        assert!((gaussian_log_prob(0.2, sigma.ln(), 0.5).exp() - want).abs() < 1e-14);
    }

    /// The Gaussian surrogate's gradients against central differences, with rows on both
    /// sides of the clip.
    #[test]
    fn gaussian_surrogate_gradients_match_finite_differences() {
        let means = Mat::from_rows(5, 1, vec![0.3, -1.2, 2.0, 0.0, 0.5]);
        let actions = [0.1, -0.4, 3.5, -2.0, 0.45];
        let old = [-1.0, -1.5, -2.5, -3.5, -0.6];
        let weights = [0.7, -0.3, 1.1, -0.9, 0.4];
        let (beta, log_std, clip) = (0.05, -0.4, 0.2);
        let loss = |m: &Mat, ls: f64| {
            let mut d = Mat::default();
            gaussian_clipped_surrogate_loss(m, ls, &actions, &old, &weights, clip, beta, &mut d)
                .0
                .loss
        };
        let mut dmeans = Mat::default();
        let (s, dls) = gaussian_clipped_surrogate_loss(
            &means,
            log_std,
            &actions,
            &old,
            &weights,
            clip,
            beta,
            &mut dmeans,
        );
        assert!(s.clipped > 0 && s.clipped < 5, "both sides: {}", s.clipped);
        let h = 1e-6;
        for r in 0..5 {
            let (mut up, mut down) = (means.clone(), means.clone());
            up.row_mut(r)[0] += h;
            down.row_mut(r)[0] -= h;
            let num = (loss(&up, log_std) - loss(&down, log_std)) / (2.0 * h);
            let got = dmeans.row(r)[0];
            assert!((num - got).abs() < 1e-6, "row {r}: {num} vs {got}");
        }
        let num = (loss(&means, log_std + h) - loss(&means, log_std - h)) / (2.0 * h);
        assert!((num - dls).abs() < 1e-6, "log-std: {num} vs {dls}");
    }
}
