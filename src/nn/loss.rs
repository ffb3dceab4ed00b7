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

/// The most action dimensions of a Gaussian head (the point robot's 2).
pub const MAX_GAUSSIAN_DIM: usize = 2;

/// The per-dimension log-std gradients a Gaussian loss returns beside the loss.
pub type LogStdGrad = [f64; MAX_GAUSSIAN_DIM];

/// `log N(a; μ, diag σ²)` of one row (`k` dimensions) and its `u_j = (a_j − μ_j)/σ_j`.
#[inline]
fn diagonal_log_prob(
    mean: &[f64],
    log_std: &[f64],
    inv_std: &LogStdGrad,
    a: &[f64],
    u: &mut LogStdGrad,
) -> f64 {
    let mut lp = 0.0;
    for j in 0..mean.len() {
        u[j] = (a[j] - mean[j]) * inv_std[j];
        lp += -0.5 * u[j] * u[j] - log_std[j] - HALF_LN_TWO_PI;
    }
    lp
}

/// `1/σ_j` and the entropy `Σ_j (log σ_j + ½ log(2πe))` of a diagonal Gaussian.
fn inverse_std_and_entropy(log_std: &[f64]) -> (LogStdGrad, f64) {
    assert!(
        (1..=MAX_GAUSSIAN_DIM).contains(&log_std.len()),
        "a Gaussian head of 1 to {MAX_GAUSSIAN_DIM} dimensions"
    );
    let mut inv_std = [0.0; MAX_GAUSSIAN_DIM];
    let mut entropy = 0.0;
    for (j, &ls) in log_std.iter().enumerate() {
        inv_std[j] = (-ls).exp();
        entropy += ls + 0.5 + HALF_LN_TWO_PI;
    }
    (inv_std, entropy)
}

// The policy-gradient loss of a diagonal Gaussian head over the rows of `means` (n, k) with
// one shared log-std per dimension, and its entropy bonus (actions `(n · k)`, row-major):
//   loss = −Σ_t w_t log N(a_t; μ_t, diag σ²) − β Σ_t H,   H = Σ_j log σ_j + ½ log(2πe).
// With u_tj = (a_tj − μ_tj)/σ_j: d log N/dμ_tj = u_tj/σ_j and d log N/d log σ_j = u_tj² − 1,
// dH/d log σ_j = 1; so dloss/dμ_tj = −w_t u_tj/σ_j into `dmeans`, and
// dloss/d log σ_j = −Σ_t w_t (u_tj² − 1) − β n is returned beside the loss (the caller adds it
// to the log-std's gradient).
pub fn gaussian_policy_gradient_loss(
    means: &Mat,
    log_std: &[f64],
    actions: &[f64],
    weights: &[f64],
    entropy_coef: f64,
    dmeans: &mut Mat,
) -> (PolicyLoss, LogStdGrad) {
    let (n, k) = (means.rows(), means.cols());
    assert_eq!(
        log_std.len(),
        k,
        "gaussian_policy_gradient_loss: one log-std per dimension"
    );
    assert_eq!(
        actions.len(),
        n * k,
        "gaussian_policy_gradient_loss: one action per row"
    );
    assert_eq!(
        weights.len(),
        n,
        "gaussian_policy_gradient_loss: one weight per row"
    );
    dmeans.set_shape(n, k);
    let (inv_std, entropy) = inverse_std_and_entropy(log_std);
    let (mut loss, mut dlog_std) = (0.0, [0.0; MAX_GAUSSIAN_DIM]);
    let mut u = [0.0; MAX_GAUSSIAN_DIM];
    for r in 0..n {
        let a = &actions[r * k..(r + 1) * k];
        let lp = diagonal_log_prob(means.row(r), log_std, &inv_std, a, &mut u);
        loss -= weights[r] * lp + entropy_coef * entropy;
        for j in 0..k {
            dmeans.row_mut(r)[j] = -weights[r] * u[j] * inv_std[j];
            dlog_std[j] -= weights[r] * (u[j] * u[j] - 1.0) + entropy_coef;
        }
    }
    let entropy_sum = entropy * n as f64;
    (PolicyLoss { loss, entropy_sum }, dlog_std)
}

// PPO's clipped surrogate for the diagonal Gaussian head (`means` (n, k), one shared log-std
// per dimension), with ρ_t = exp(log N(a_t; μ_t, diag σ²) − old_log_probs[t]) and H as above:
//   loss = −Σ_t min(ρ_t w_t, clip(ρ_t, 1 − ε, 1 + ε) w_t) − β Σ_t H.
// On the unclipped side d(ρ w)/d log π = ρ w (`g`), and, with u_j = (a_j − μ_j)/σ_j,
// d log π/dμ_j = u_j/σ_j and d log π/d log σ_j = u_j² − 1; the clipped side has no gradient.
// So dloss/dμ_tj = −g u_tj/σ_j into `dmeans`, and dloss/d log σ_j = −Σ_t g (u_tj² − 1) − β n
// is returned beside the loss.
#[allow(clippy::too_many_arguments)] // the loss's inputs, each a column of the batch
pub fn gaussian_clipped_surrogate_loss(
    means: &Mat,
    log_std: &[f64],
    actions: &[f64],
    old_log_probs: &[f64],
    weights: &[f64],
    clip: f64,
    entropy_coef: f64,
    dmeans: &mut Mat,
) -> (SurrogateLoss, LogStdGrad) {
    let (n, k) = (means.rows(), means.cols());
    assert_eq!(
        log_std.len(),
        k,
        "gaussian_clipped_surrogate_loss: one log-std per dimension"
    );
    assert_eq!(
        actions.len(),
        n * k,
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
    dmeans.set_shape(n, k);
    let (inv_std, entropy) = inverse_std_and_entropy(log_std);
    let (mut loss, mut dlog_std, mut clipped) = (0.0, [0.0; MAX_GAUSSIAN_DIM], 0);
    let mut u = [0.0; MAX_GAUSSIAN_DIM];
    for r in 0..n {
        let a = &actions[r * k..(r + 1) * k];
        let lp = diagonal_log_prob(means.row(r), log_std, &inv_std, a, &mut u);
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
        for j in 0..k {
            dmeans.row_mut(r)[j] = -g * u[j] * inv_std[j];
            dlog_std[j] -= g * (u[j] * u[j] - 1.0) + entropy_coef;
        }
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
        // One dimension (Pendulum's) and two (the point robot's), with log-stds that differ
        // by dimension so that a gradient sent to the wrong dimension shows.
        for k in [1, 2] {
            let n = 4;
            let means = Mat::from_rows(n, k, (0..n * k).map(|i| 0.3 * i as f64 - 1.2).collect());
            let actions: Vec<f64> = (0..n * k).map(|i| 0.5 - 0.7 * (i % 3) as f64).collect();
            let weights = [0.7, -0.3, 1.1, -0.9];
            let log_std = &[-0.4, 0.3][..k];
            let beta = 0.05;
            let loss = |m: &Mat, ls: &[f64]| {
                let mut d = Mat::default();
                gaussian_policy_gradient_loss(m, ls, &actions, &weights, beta, &mut d)
                    .0
                    .loss
            };
            let mut dmeans = Mat::default();
            let (_, dls) = gaussian_policy_gradient_loss(
                &means,
                log_std,
                &actions,
                &weights,
                beta,
                &mut dmeans,
            );
            check_gaussian_grads(&means, log_std, &dmeans, &dls, loss, 1e-7);
        }
        let sigma: f64 = 0.8;
        let want = (-(0.5f64 - 0.2).powi(2) / (2.0 * sigma * sigma)).exp()
            / (sigma * (2.0 * std::f64::consts::PI).sqrt());
        assert!((gaussian_log_prob(0.2, sigma.ln(), 0.5).exp() - want).abs() < 1e-14);
    }

    /// Central differences of `loss` in every mean and every log-std against the analytic
    /// `dmeans` and `dls`.
    fn check_gaussian_grads(
        means: &Mat,
        log_std: &[f64],
        dmeans: &Mat,
        dls: &LogStdGrad,
        loss: impl Fn(&Mat, &[f64]) -> f64,
        tol: f64,
    ) {
        let h = 1e-6;
        for r in 0..means.rows() {
            for j in 0..means.cols() {
                let (mut up, mut down) = (means.clone(), means.clone());
                up.row_mut(r)[j] += h;
                down.row_mut(r)[j] -= h;
                let num = (loss(&up, log_std) - loss(&down, log_std)) / (2.0 * h);
                let got = dmeans.row(r)[j];
                assert!((num - got).abs() < tol, "row {r} dim {j}: {num} vs {got}");
            }
        }
        for j in 0..log_std.len() {
            let (mut up, mut down) = (log_std.to_vec(), log_std.to_vec());
            up[j] += h;
            down[j] -= h;
            let num = (loss(means, &up) - loss(means, &down)) / (2.0 * h);
            assert!(
                (num - dls[j]).abs() < tol,
                "log-std {j}: {num} vs {}",
                dls[j]
            );
        }
    }

    /// The Gaussian surrogate's gradients against central differences, with rows on both
    /// sides of the clip, in one and two dimensions.
    #[test]
    fn gaussian_surrogate_gradients_match_finite_differences() {
        for k in [1, 2] {
            let n = 5;
            let means = Mat::from_rows(
                n,
                k,
                [0.3, -1.2, 2.0, 0.0, 0.5, 0.1, -0.2, 0.4, 0.8, -0.6][..n * k].to_vec(),
            );
            let actions = [0.1, -0.4, 3.5, -2.0, 0.45, 0.0, -0.3, 0.9, 0.7, -0.1][..n * k].to_vec();
            let old = [-1.0, -1.5, -2.5, -3.5, -0.6].map(|v| v * k as f64);
            let weights = [0.7, -0.3, 1.1, -0.9, 0.4];
            let log_std = &[-0.4, 0.2][..k];
            let (beta, clip) = (0.05, 0.2);
            let loss = |m: &Mat, ls: &[f64]| {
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
            assert!(
                s.clipped > 0 && s.clipped < 5,
                "k {k}, both sides: {}",
                s.clipped
            );
            check_gaussian_grads(&means, log_std, &dmeans, &dls, loss, 1e-6);
        }
    }
}
