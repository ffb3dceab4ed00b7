//! The one place actions are drawn from logits.

use rand::Rng as _;

use crate::nn::argmax;
use crate::rng::Rng;

/// Greedy (argmax) or sampled actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionMode {
    Greedy,
    Sample,
}

/// An action index from one row of logits. NaN logits give action 0 (the divergence guard
/// then stops training on the NaN loss).
pub fn choose(logits: &[f64], mode: ActionMode, rng: &mut Rng) -> usize {
    match mode {
        ActionMode::Greedy => argmax(logits),
        ActionMode::Sample if logits.len() == 2 => {
            // Two actions: P(right) = sigmoid(l1 − l0).
            let p_right = 1.0 / (1.0 + (logits[0] - logits[1]).exp());
            usize::from(rng.random::<f64>() < p_right)
        }
        ActionMode::Sample => {
            // k actions: the first whose cumulative softmax mass exceeds u ~ U[0, 1), one draw
            // as for two; (the last action takes whatever rounding leaves).
            let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let total: f64 = logits.iter().map(|l| (l - max).exp()).sum();
            let u = rng.random::<f64>() * total;
            let mut acc = 0.0;
            for (i, l) in logits.iter().enumerate() {
                acc += (l - max).exp();
                if u < acc {
                    return i;
                }
            }
            if acc.is_nan() {
                0
            } else {
                logits.len() - 1
            }
        }
    }
}

/// `log π(a)` under softmax of the logits: for two, `−ln(1 + e^{l_other − l_a})`, stable
/// both ways; for more, `l_a − max − ln Σ exp(l − max)`.
pub fn log_prob(logits: &[f64], action: usize) -> f64 {
    if logits.len() != 2 {
        let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let total: f64 = logits.iter().map(|l| (l - max).exp()).sum();
        return logits[action] - max - total.ln();
    }
    let d = logits[1 - action] - logits[action];
    if d > 0.0 {
        -d - (-d).exp().ln_1p()
    } else {
        -d.exp().ln_1p()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Sampled actions follow softmax(logits): frequencies within 4.5 standard errors of
    /// P(right) = sigmoid(l1 − l0), extremes without overflow, NaN harmless.
    #[test]
    fn sampled_actions_follow_the_softmax() {
        let mut rng = Rng::seed_from_u64(6);
        let n = 40_000;
        for logits in [
            [0.0f64, 0.0],
            [0.0, 1.0],
            [2.0, -1.0],
            [-3.0, 0.5],
            [5.0, 5.0],
        ] {
            let p = 1.0 / (1.0 + (logits[0] - logits[1]).exp());
            let rights = (0..n)
                .filter(|_| choose(&logits, ActionMode::Sample, &mut rng) == 1)
                .count();
            let frac = rights as f64 / n as f64;
            let se = (p * (1.0 - p) / n as f64).sqrt();
            assert!(
                (frac - p).abs() < 4.5 * se + 1e-9,
                "{logits:?}: {frac} vs {p}"
            );
            assert!((log_prob(&logits, 1).exp() - p).abs() < 1e-12);
            assert!((log_prob(&logits, 0).exp() - (1.0 - p)).abs() < 1e-12);
        }
        for _ in 0..100 {
            assert_eq!(choose(&[1000.0, -1000.0], ActionMode::Sample, &mut rng), 0);
            assert_eq!(choose(&[-1000.0, 1000.0], ActionMode::Sample, &mut rng), 1);
            assert_eq!(choose(&[f64::NAN, 0.0], ActionMode::Sample, &mut rng), 0);
        }
        assert_eq!(log_prob(&[1000.0, -1000.0], 1), -2000.0);
        assert_eq!(choose(&[0.2, 0.1], ActionMode::Greedy, &mut rng), 0);
        assert_eq!(choose(&[0.1, 0.2], ActionMode::Greedy, &mut rng), 1);
    }

    /// With three actions (Acrobot's torques) each is drawn at its softmax probability
    /// (within 4.5 standard errors), `log_prob` is the log-softmax, NaN gives action 0.
    #[test]
    fn three_actions_follow_the_softmax() {
        let mut rng = Rng::seed_from_u64(8);
        let n = 60_000;
        for logits in [
            [0.0f64, 0.0, 0.0],
            [1.0, -0.5, 0.3],
            [-2.0, 3.0, 0.0],
            [700.0, 0.0, 699.0],
        ] {
            let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let total: f64 = logits.iter().map(|l| (l - max).exp()).sum();
            let mut counts = [0usize; 3];
            for _ in 0..n {
                counts[choose(&logits, ActionMode::Sample, &mut rng)] += 1;
            }
            for a in 0..3 {
                let p = (logits[a] - max).exp() / total;
                let frac = counts[a] as f64 / n as f64;
                let se = (p * (1.0 - p) / n as f64).sqrt();
                assert!(
                    (frac - p).abs() < 4.5 * se + 1e-9,
                    "{logits:?} {a}: {frac} vs {p}"
                );
                assert!(
                    (log_prob(&logits, a) - p.ln()).abs() < 1e-12,
                    "{logits:?} {a}"
                );
            }
        }
        assert_eq!(
            choose(&[f64::NAN, 0.0, 1.0], ActionMode::Sample, &mut rng),
            0
        );
        assert_eq!(choose(&[0.1, 0.3, 0.2], ActionMode::Greedy, &mut rng), 1);
    }
}
