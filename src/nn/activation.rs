//! Hidden-layer nonlinearities, forward above backward, and the fast `tanh`.

use serde::{Deserialize, Serialize};

use super::wide::wide_loop;

/// Element-wise nonlinearity between hidden layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    #[default]
    Tanh,
    Relu,
}

/// `e^x` for `x ≤ 0`, branch-free so loops over it vectorise: `x = n·ln2 + r` (Cody–Waite,
/// `|r| ≤ ln2/2` up to rounding), a degree-12 Taylor polynomial for `e^r`, and `2^n` put into the exponent
/// bits. Arguments below −700 are clamped (the result, ~1e-304, is 0 for every use here).
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    // fdlibm's split of ln 2: the high part has 20 trailing zero bits, so `n·LN2_HI` is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let x = x.max(-700.0);
    // Round to nearest by adding and subtracting 1.5·2^52 (exact for |v| < 2^51): unlike
    // `f64::round`, which is a libm call on baseline x86-64, this inlines and vectorises.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let shifted = x * std::f64::consts::LOG2_E + SHIFT;
    let n = shifted - SHIFT;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // Horner form of Σ_{k≤12} r^k / k!; the truncation error is below 1e-17 for |r| ≤ 0.35.
    let mut p = 1.0 / 479_001_600.0;
    for c in [
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * r + c;
    }
    // `n` as an integer without a float-to-integer conversion (which does not vectorise before
    // AVX-512DQ): `shifted` lies in [2^52, 2^53), where consecutive integers are consecutive bit
    // patterns, so its bits minus SHIFT's are `n` exactly (`n as i64`, tested).
    let n_int = shifted.to_bits() as i64 - SHIFT.to_bits() as i64;
    p * f64::from_bits(((n_int + 1023) as u64) << 52)
}

/// `tanh` without libm: `(1 − t)/(1 + t)` with `t = e^{−2|x|}`, and near 0, where `1 − t`
/// would cancel, a Taylor polynomial to `x^9`. Branch-free, so [`Activation::forward`]
/// vectorises; libm's `tanh` was the top entry of the training profile. Relative error against
/// libm below 1e-14 (tested).
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    let a = x.abs();
    let t = exp_nonpositive(-2.0 * a);
    let far = (1.0 - t) / (1.0 + t);
    let a2 = a * a;
    let near = a
        * (1.0
            + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0 + a2 * (62.0 / 2835.0)))));
    let y = if a < 0.0625 { near } else { far };
    // NaN stays NaN (the divergence guard must see it).
    if x.is_nan() {
        x
    } else {
        y.copysign(x)
    }
}

// In blocks of 32: four vectors whose long dependency chains (the polynomial, the division)
// the core overlaps; one vector at a time leaves it waiting on each chain in turn.
wide_loop!(tanh_slice(a: &mut [f64]) {
    let mut blocks = a.chunks_exact_mut(32);
    for block in &mut blocks {
        for v in block.iter_mut() {
            *v = tanh(*v);
        }
    }
    blocks.into_remainder().iter_mut().for_each(|v| *v = tanh(*v))
});

wide_loop!(tanh_backward(h: &[f64], dh: &mut [f64]) {
    for (d, &y) in dh.iter_mut().zip(h) {
        *d *= 1.0 - y * y;
    }
});

impl Activation {
    // h = f(a), applied in place.
    pub fn forward(self, a: &mut [f64]) {
        match self {
            Activation::Tanh => tanh_slice(a),
            Activation::Relu => a.iter_mut().for_each(|v| *v = v.max(0.0)),
        }
    }

    // From the forward output h: tanh' = 1 − h², relu' = [h > 0]; so dA = dH ⊙ f'(h), in place.
    pub fn backward(self, h: &[f64], dh: &mut [f64]) {
        match self {
            Activation::Tanh => tanh_backward(h, dh),
            Activation::Relu => {
                for (d, &y) in dh.iter_mut().zip(h) {
                    if y <= 0.0 {
                        *d = 0.0;
                    }
                }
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

    fn check_activation(act: Activation) {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // Keep ReLU inputs away from the kink where the derivative is undefined.
        let mut a: Vec<f64> = (0..40)
            .map(|_| {
                let v: f64 = rng.random_range(-2.0..2.0);
                if v.abs() < 0.05 {
                    v + 0.1
                } else {
                    v
                }
            })
            .collect();
        let c: Vec<f64> = (0..40).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut h = a.clone();
        act.forward(&mut h);
        let mut d = c.clone();
        act.backward(&h, &mut d);
        let num = numeric_grad(&mut a, 1e-5, |a| {
            let mut h = a.to_vec();
            act.forward(&mut h);
            h.iter().zip(&c).map(|(x, y)| x * y).sum()
        });
        assert_grad_close("activation", &d, &num, 1e-6);
    }

    #[test]
    fn fast_tanh_matches_libm() {
        let mut worst: f64 = 0.0;
        let mut x = -25.0;
        while x < 25.0 {
            let want = f64::tanh(x);
            let got = tanh(x);
            if want != 0.0 {
                worst = worst.max(((got - want) / want).abs());
            }
            x += 0.000_713;
        }
        for x in [
            0.0,
            -0.0,
            1e-300,
            0.0625,
            -0.0625,
            20.0,
            1e300,
            f64::INFINITY,
        ] {
            assert!(
                (tanh(x) - f64::tanh(x)).abs() <= 1e-14 * f64::tanh(x).abs(),
                "{x}"
            );
        }
        assert!(tanh(f64::NAN).is_nan());
        assert!(worst < 1e-14, "max relative error {worst:e}");
    }

    #[test]
    fn tanh_and_relu_gradcheck() {
        check_activation(Activation::Tanh);
        check_activation(Activation::Relu);
    }

    /// The AVX-512 build of the element-wise loops gives the scalar build's bits, on a sweep
    /// through every branch of `tanh` (near 0, far, clamped, ±0, ±∞, NaN).
    #[test]
    fn wide_loops_give_the_scalar_bits() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut x: Vec<f64> = (0..20_000)
            .map(|i| match i % 4 {
                0 => rng.random_range(-0.1..0.1),
                1 => rng.random_range(-3.0..3.0),
                2 => rng.random_range(-400.0..400.0),
                _ => rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-300..300)),
            })
            .collect();
        x.extend([
            0.0,
            -0.0,
            0.0625,
            -0.0625,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ]);
        x.extend([f64::NAN, 710.0, -710.0, f64::MIN_POSITIVE, 5e-324]);
        let mut fast = x.clone();
        tanh_slice(&mut fast);
        let scalar: Vec<f64> = x.iter().map(|&v| tanh(v)).collect();
        let d: Vec<f64> = x.iter().map(|v| v.sin()).collect();
        let mut wide_d = d.clone();
        tanh_backward(&scalar, &mut wide_d);
        for i in 0..x.len() {
            assert_eq!(fast[i].to_bits(), scalar[i].to_bits(), "tanh({})", x[i]);
            let want = d[i] * (1.0 - scalar[i] * scalar[i]);
            assert_eq!(wide_d[i].to_bits(), want.to_bits(), "tanh' at {}", x[i]);
        }
    }

    /// `exp_nonpositive`'s exponent from the bits of the shifted value equals the plain
    /// conversion `n as i64`, over the whole clamped range and beyond it.
    #[test]
    fn exponent_from_bits_is_the_cast() {
        const SHIFT: f64 = 6_755_399_441_055_744.0;
        let mut x: f64 = -720.0;
        while x <= 0.0 {
            let shifted = x.max(-700.0) * std::f64::consts::LOG2_E + SHIFT;
            let n = shifted - SHIFT;
            assert_eq!(
                shifted.to_bits() as i64 - SHIFT.to_bits() as i64,
                n as i64,
                "{x}"
            );
            x += 0.013;
        }
    }
}
