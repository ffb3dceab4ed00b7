//! Finite-difference gradient checking, shared by every backward pass's test.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Mat;

/// Max relative error `|a − b| / max(|a|, |b|, 1e-3)` with the worst index. The floor keeps
/// central-difference round-off (~1e-10 absolute) on near-zero gradients from dominating;
/// a wrong backward is off by O(1) relative, far above any tolerance used here.
pub(crate) fn max_rel_error(analytic: &[f64], numeric: &[f64]) -> (f64, usize) {
    assert_eq!(analytic.len(), numeric.len());
    let mut worst = (0.0, 0);
    for (i, (&a, &n)) in analytic.iter().zip(numeric).enumerate() {
        let err = (a - n).abs() / a.abs().max(n.abs()).max(1e-3);
        if err > worst.0 {
            worst = (err, i);
        }
    }
    worst
}

/// Assert a gradient matches its finite-difference reference, printing the first values.
pub(crate) fn assert_grad_close(what: &str, analytic: &[f64], numeric: &[f64], tol: f64) {
    let (err, at) = max_rel_error(analytic, numeric);
    assert!(
        err < tol,
        "{what}: max relative error {err:.3e} at index {at} (analytic {}, numeric {})\n\
         first analytic: {:?}\nfirst numeric:  {:?}",
        analytic[at],
        numeric[at],
        &analytic[..analytic.len().min(5)],
        &numeric[..numeric.len().min(5)],
    );
}

/// Central differences of `f` w.r.t. every entry of `x` (step `h`).
pub(crate) fn numeric_grad(x: &mut [f64], h: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let mut g = vec![0.0; x.len()];
    for i in 0..x.len() {
        let orig = x[i];
        x[i] = orig + h;
        let plus = f(x);
        x[i] = orig - h;
        let minus = f(x);
        x[i] = orig;
        g[i] = (plus - minus) / (2.0 * h);
    }
    g
}

pub(crate) fn random_mat(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Mat {
    let data = (0..rows * cols)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    Mat::from_rows(rows, cols, data)
}

/// A fixed random linear functional of the output: L = Σ c ⊙ y, so dL/dy = c.
pub(crate) fn probe_loss(y: &Mat, c: &Mat) -> f64 {
    y.as_slice()
        .iter()
        .zip(c.as_slice())
        .map(|(a, b)| a * b)
        .sum()
}
