//! A linear output layer whose weights are an input (a hypernetwork's output, FLAP's per-task
//! head): row `r`'s outputs are `y_rj = Σ_i w_r[j(H+1) + i] φ_ri + w_r[j(H+1) + H]`, output
//! `j`'s `H` weights then its bias, read from row `r` of `w`. Row by row (each row has its own
//! weights, so there is no matrix product to share); plain sums in index order, the same bits
//! at every SIMD level.

use super::{Mat, MatRef};

/// Numbers of `w` per row for `features` inputs and `outputs` outputs.
pub fn width(features: usize, outputs: usize) -> usize {
    (features + 1) * outputs
}

// φ (n, H), w (n, k(H+1)) → y (n, k).
pub fn forward(phi: &Mat, w: MatRef, outputs: usize, y: &mut Mat) {
    let (n, h) = (phi.rows(), phi.cols());
    assert_eq!(
        (w.nrows(), w.ncols()),
        (n, width(h, outputs)),
        "head weights"
    );
    y.set_shape(n, outputs);
    for r in 0..n {
        let f = phi.row(r);
        for j in 0..outputs {
            let base = j * (h + 1);
            let mut s = 0.0;
            for (i, &x) in f.iter().enumerate() {
                s += w.get(r, base + i) * x;
            }
            y.row_mut(r)[j] = s + w.get(r, base + h);
        }
    }
}

// From dL/dy (n, k): dL/dw_r[j(H+1)+i] = dy_rj φ_ri, dL/dw_r[j(H+1)+H] = dy_rj (written into
// `dw`, (n, k(H+1))); dL/dφ_ri = Σ_j dy_rj w_r[j(H+1)+i] (written into `dphi`).
pub fn backward(phi: &Mat, w: MatRef, dy: &Mat, dw: &mut Mat, dphi: &mut Mat) {
    let (n, h) = (phi.rows(), phi.cols());
    let outputs = dy.cols();
    dw.set_shape(n, width(h, outputs));
    dphi.set_shape(n, h);
    dphi.fill(0.0);
    for r in 0..n {
        let f = phi.row(r);
        for j in 0..outputs {
            let base = j * (h + 1);
            let g = dy.get(r, j);
            let dwr = dw.row_mut(r);
            for (i, &x) in f.iter().enumerate() {
                dwr[base + i] = g * x;
            }
            dwr[base + h] = g;
            for (i, d) in dphi.row_mut(r).iter_mut().enumerate() {
                *d += g * w.get(r, base + i);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Mat {
        Mat::from_rows(
            rows,
            cols,
            (0..rows * cols)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect(),
        )
    }

    /// `L = Σ c ⊙ y` against central differences in φ and in w; and y against the formula.
    #[test]
    fn head_gradcheck() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (n, h, k) = (3, 4, 2);
        let phi = random(n, h, &mut rng);
        let w = random(n, width(h, k), &mut rng);
        let c = random(n, k, &mut rng);
        let loss = |phi: &Mat, w: &Mat| {
            let mut y = Mat::default();
            forward(phi, w.view(), k, &mut y);
            y.as_slice()
                .iter()
                .zip(c.as_slice())
                .map(|(a, b)| a * b)
                .sum::<f64>()
        };
        let mut y = Mat::default();
        forward(&phi, w.view(), k, &mut y);
        let want = (0..h).map(|i| w.get(1, 5 + i) * phi.get(1, i)).sum::<f64>() + w.get(1, 9);
        assert!((y.get(1, 1) - want).abs() < 1e-12, "output 1 of row 1");
        let (mut dw, mut dphi) = (Mat::default(), Mat::default());
        backward(&phi, w.view(), &c, &mut dw, &mut dphi);
        let mut x = w.as_slice().to_vec();
        let num = numeric_grad(&mut x, 1e-6, |p| {
            loss(&phi, &Mat::from_rows(n, w.cols(), p.to_vec()))
        });
        assert_grad_close("head dw", dw.as_slice(), &num, 1e-6);
        let mut x = phi.as_slice().to_vec();
        let num = numeric_grad(&mut x, 1e-6, |p| {
            loss(&Mat::from_rows(n, h, p.to_vec()), &w)
        });
        assert_grad_close("head dphi", dphi.as_slice(), &num, 1e-6);
    }
}
