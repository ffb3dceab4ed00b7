//! Hidden-layer nonlinearities, forward above backward, the fast `tanh` and the faster, opt-in
//! `tanh_fma`.

use serde::{Deserialize, Serialize};

use super::wide::wide_loop;

/// Element-wise nonlinearity between hidden layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    #[default]
    Tanh,
    Relu,
    /// `tanh` by [`tanh_fma`]: about twice as fast as [`tanh`] and within 4 ulp of libm, but
    /// other bits than the default's, so training numbers change (hence opt-in).
    #[serde(rename = "tanh-fma")]
    TanhFma,
}

/// `e^x` for `x ≤ 0`, branch-free so loops over it vectorise: `x = n·ln2 + r` (Cody–Waite,
/// `|r| ≤ ln2/2` up to rounding), a degree-12 Taylor polynomial for `e^r`, and `2^n` put into the exponent
/// bits. Arguments below −700 are clamped (the result, ~1e-304, is 0 for every use here).
// fdlibm's split of ln 2: the high part has 20 trailing zero bits, so `n·LN2_HI` is exact.
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
// Round to nearest by adding and subtracting 1.5·2^52 (exact for |v| < 2^51): unlike
// `f64::round`, which is a libm call on baseline x86-64, this inlines and vectorises.
const SHIFT: f64 = 6_755_399_441_055_744.0;
/// `e^r`'s Taylor coefficients, 1/12! first (Horner's start), then 1/11! … 1/1!, 1/0!.
const EXP_TOP: f64 = 1.0 / 479_001_600.0;
const EXP_TAYLOR: [f64; 12] = [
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
];
/// `tanh`'s Taylor coefficients after `x`: of `x³, x⁵, x⁷, x⁹`.
const NEAR: [f64; 4] = [-1.0 / 3.0, 2.0 / 15.0, -17.0 / 315.0, 62.0 / 2835.0];

/// `e^x` for `x ≤ 0`, branch-free so loops over it vectorise: `x = n·ln2 + r` (Cody–Waite,
/// `|r| ≤ ln2/2` up to rounding), a degree-12 Taylor polynomial for `e^r`, and `2^n` put into the exponent
/// bits. Arguments below −700 are clamped (the result, ~1e-304, is 0 for every use here).
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    let x = x.max(-700.0);
    let shifted = x * std::f64::consts::LOG2_E + SHIFT;
    let n = shifted - SHIFT;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // Horner form of Σ_{k≤12} r^k / k!; the truncation error is below 1e-17 for |r| ≤ 0.35.
    let mut p = EXP_TOP;
    for c in EXP_TAYLOR {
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
    let near = a * (1.0 + a2 * (NEAR[0] + a2 * (NEAR[1] + a2 * (NEAR[2] + a2 * NEAR[3]))));
    let y = if a < 0.0625 { near } else { far };
    // NaN stays NaN (the divergence guard must see it).
    if x.is_nan() {
        x
    } else {
        y.copysign(x)
    }
}

/// `e^y − 1` for `0 ≤ y ≤ 40` (or NaN, which propagates), every product and sum fused
/// (`mul_add`, one rounding each, so every build gives the same bits): `y = n·ln2 + r`
/// (Cody–Waite, `|r| ≤ ln2/2`), `e^r − 1 = r + r²·(1/2 + r·q(r))` with `q` of degree 9 (a
/// Chebyshev fit, truncation below 3e-18 relative), and `2^n·(e^r − 1) + (2^n − 1)`, where
/// `2^n − 1` is exact for `n ≤ 53` (beyond, `y > 36.7`, its rounding, 1, is far below the
/// ulp of `u ≈ 2^n`). No cancellation near 0, so `tanh_fma` needs no near-0 branch.
#[inline(always)]
fn expm1_fma(y: f64) -> f64 {
    // q's coefficients, highest degree first (fitted with mpmath on |r| ≤ 1.0005·ln2/2).
    const Q: [f64; 10] = [
        2.091_126_423_919_608_3e-9,
        2.510_042_415_700_506_7e-8,
        2.755_728_291_148_268e-7,
        2.755_726_837_868_419_2e-6,
        2.480_158_731_718_188_6e-5,
        1.984_126_986_310_596_8e-4,
        1.388_888_888_888_654_5e-3,
        8.333_333_333_330_051e-3,
        4.166_666_666_666_666_4e-2,
        1.666_666_666_666_666_9e-1,
    ];
    // Round to nearest as in `exp_nonpositive`; with the product fused, `n` is the nearest
    // integer to `y·fl(log2 e)` (the fit's 1.0005 margin on |r| covers the difference).
    let shifted = y.mul_add(std::f64::consts::LOG2_E, SHIFT);
    let n = shifted - SHIFT;
    let r = (-n).mul_add(LN2_HI, y);
    let r = (-n).mul_add(LN2_LO, r);
    let mut q = Q[0];
    for c in &Q[1..] {
        q = q.mul_add(r, *c);
    }
    let p = (r * r).mul_add(q.mul_add(r, 0.5), r);
    // 2^n from the bits of `shifted` (see `exp_nonpositive`); wrapping, as a NaN's bits are
    // no integer (the result is NaN whatever they give).
    let n_int = (shifted.to_bits() as i64).wrapping_sub(SHIFT.to_bits() as i64);
    let two_n = f64::from_bits((n_int.wrapping_add(1023) as u64) << 52);
    two_n.mul_add(p, two_n - 1.0)
}

/// `tanh` in about half [`tanh`]'s operations: `u/(u + 2)` with `u = e^{2|x|} − 1`
/// ([`expm1_fma`]), the sign put back. Accurate near 0 without a branch (`u ≈ 2|x|`); exactly
/// ±1 from `|x| ≈ 19.1` on, as libm (`|x|` is clamped at 20, before `e^{2|x|}` overflows); NaN
/// stays NaN (the clamp passes it through). Within 4 ulp of libm (tested), but not [`tanh`]'s
/// bits: [`Activation::TanhFma`].
#[inline(always)]
pub fn tanh_fma(x: f64) -> f64 {
    let a = x.abs();
    // `min` that keeps a NaN (one `vminpd`); `f64::min` would turn it into 20.
    let a = if a > 20.0 { 20.0 } else { a };
    let u = expm1_fma(a + a);
    (u / (u + 2.0)).copysign(x)
}

// In blocks of 32: four vectors whose long dependency chains (the polynomial, the division)
// the core overlaps; one vector at a time leaves it waiting on each chain in turn. At AVX2 the
// compiler's loop left a Zen 3 waiting on the chain regardless; `avx2::tanh_slice` interleaves
// the vectors by hand (the same bits).
fn tanh_slice(a: &mut [f64]) {
    tanh_slice_at(super::simd::level(), a)
}

/// [`tanh`] over a slice at `level`, which the CPU must run.
fn tanh_slice_at(level: super::simd::Level, a: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if level == super::simd::Level::Avx2 {
        assert!(level.supported(), "this CPU does not run {level}");
        // SAFETY: the CPU runs AVX2 and FMA (asserted).
        return unsafe { avx2::tanh_slice(a) };
    }
    tanh_slice_compiled_at(level, a)
}

#[cfg(target_arch = "x86_64")]
mod avx2;

wide_loop!(@at tanh_slice_compiled_at(a: &mut [f64]) {
    let mut blocks = a.chunks_exact_mut(32);
    for block in &mut blocks {
        for v in block.iter_mut() {
            *v = tanh(*v);
        }
    }
    blocks.into_remainder().iter_mut().for_each(|v| *v = tanh(*v))
});

// [`tanh_fma`] over a slice, in blocks of 32 as `tanh_slice`. In the portable build `mul_add`
// is a call to libm's `fma` on baseline x86-64 (exact, slow); it is correctly rounded in every
// build, so all give the same bits (tested).
wide_loop!(tanh_fma_slice, tanh_fma_slice_at(a: &mut [f64]) {
    let mut blocks = a.chunks_exact_mut(32);
    for block in &mut blocks {
        for v in block.iter_mut() {
            *v = tanh_fma(*v);
        }
    }
    blocks
        .into_remainder()
        .iter_mut()
        .for_each(|v| *v = tanh_fma(*v))
});

wide_loop!(tanh_backward, tanh_backward_at(h: &[f64], dh: &mut [f64]) {
    for (d, &y) in dh.iter_mut().zip(h) {
        *d *= 1.0 - y * y;
    }
});

impl Activation {
    // h = f(a), applied in place.
    pub fn forward(self, a: &mut [f64]) {
        match self {
            Activation::Tanh => tanh_slice(a),
            Activation::TanhFma => tanh_fma_slice(a),
            Activation::Relu => a.iter_mut().for_each(|v| *v = v.max(0.0)),
        }
    }

    // From the forward output h: tanh' = 1 − h², relu' = [h > 0]; so dA = dH ⊙ f'(h), in place.
    pub fn backward(self, h: &[f64], dh: &mut [f64]) {
        match self {
            Activation::Tanh | Activation::TanhFma => tanh_backward(h, dh),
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
    use crate::nn::simd::Level;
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
        assert!(tanh(-f64::NAN).is_nan());
        let mut v = [f64::NAN; 40];
        Activation::Tanh.forward(&mut v);
        assert!(v.iter().all(|v| v.is_nan()));
        assert!(worst < 1e-14, "max relative error {worst:e}");
    }

    #[test]
    fn tanh_and_relu_gradcheck() {
        check_activation(Activation::Tanh);
        check_activation(Activation::TanhFma);
        check_activation(Activation::Relu);
    }

    /// Inputs through every branch of `tanh` and `tanh_fma` (near 0, far, clamped, ±0, ±∞,
    /// NaN, the reduction's edges).
    fn sweep() -> Vec<f64> {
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
        x.extend([20.0, -20.0, 20.0f64.next_up(), -f64::NAN]);
        x.extend(reduction_edges());
        x
    }

    /// Every level's build of the element-wise loops gives the scalar function's bits, on a
    /// sweep through every branch of `tanh`.
    #[test]
    fn every_levels_loops_give_the_scalar_bits() {
        let x = sweep();
        let scalar: Vec<f64> = x.iter().map(|&v| tanh(v)).collect();
        let d: Vec<f64> = x.iter().map(|v| v.sin()).collect();
        let levels = Level::supported_levels();
        eprintln!("levels compared with the scalar function: {levels:?}");
        for level in levels {
            // Every start offset, so each input goes through both the vector blocks and the
            // scalar remainder of a level that has them.
            for off in 0..16 {
                let mut fast = x[off..].to_vec();
                tanh_slice_at(level, &mut fast);
                for (i, y) in fast.iter().enumerate() {
                    let i = i + off;
                    assert_eq!(y.to_bits(), scalar[i].to_bits(), "{level}: tanh({})", x[i]);
                }
            }
            let mut fast = x.clone();
            tanh_slice_at(level, &mut fast);
            let mut wide_d = d.clone();
            tanh_backward_at(level, &scalar, &mut wide_d);
            for i in 0..x.len() {
                assert_eq!(
                    fast[i].to_bits(),
                    scalar[i].to_bits(),
                    "{level}: tanh({})",
                    x[i]
                );
                let want = d[i] * (1.0 - scalar[i] * scalar[i]);
                assert_eq!(
                    wide_d[i].to_bits(),
                    want.to_bits(),
                    "{level}: tanh' at {}",
                    x[i]
                );
            }
        }
    }

    /// Distance in units in the last place between two values of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a} vs {b}");
        a.to_bits().abs_diff(b.to_bits())
    }

    /// Where `tanh_fma`'s reduction changes `n`: `2|x|·log2 e = k + 1/2`, and both neighbours.
    fn reduction_edges() -> Vec<f64> {
        (0..58)
            .flat_map(|k| {
                let x = (k as f64 + 0.5) * std::f64::consts::LN_2 / 2.0;
                [x.next_down(), x, x.next_up()]
            })
            .collect()
    }

    /// `tanh_fma` against libm over a dense sweep of [−25, 25], 10⁶ magnitudes log-uniform in
    /// [1e-20, 10], the reduction's edges and the specials: within 4 ulp everywhere (libm's own
    /// `tanh` is up to ~2 ulp from the exact value), ±1 exactly once saturated, ±0 and tiny
    /// values kept, NaN kept.
    #[test]
    fn tanh_fma_is_within_4_ulp_of_libm() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut x: Vec<f64> = (0..=700_000)
            .map(|i| -25.0 + 50.0 * i as f64 / 700_000.0)
            .collect();
        x.extend((0..1_000_000).map(|_| {
            let m = 10f64.powf(rng.random_range(-20.0..1.0));
            if rng.random_bool(0.5) {
                -m
            } else {
                m
            }
        }));
        x.extend(reduction_edges());
        // 0.218…: the worst point found (4 ulp; by mpmath, 2.0 from the exact value, and libm
        // 2.0 off the other way).
        x.extend([
            0.0625,
            -0.0625,
            0.218_096_999_811_870_4,
            19.0,
            19.1,
            20.0,
            20.0f64.next_up(),
        ]);
        let mut y = x.clone();
        Activation::TanhFma.forward(&mut y);
        let (mut worst, mut worst_rel) = ((0, 0.0), 0.0f64);
        for (&x, &got) in x.iter().zip(&y) {
            let want = f64::tanh(x);
            let d = ulps(got, want);
            if d > worst.0 {
                worst = (d, x);
            }
            worst_rel = worst_rel.max(((got - want) / want).abs());
        }
        eprintln!(
            "tanh_fma vs libm: worst {} ulp (at {:e}), relative {worst_rel:.2e}",
            worst.0, worst.1
        );
        assert!(worst.0 <= 4, "{} ulp at {}", worst.0, worst.1);
        assert!(worst_rel <= 5.5e-16, "relative {worst_rel:e}");
        // Saturated: exactly ±1, as libm.
        for x in [19.1, 20.0, 20.5, 700.0, 1e300, f64::MAX, f64::INFINITY] {
            assert_eq!(tanh_fma(x), 1.0, "{x}");
            assert_eq!(tanh_fma(-x), -1.0, "{}", -x);
            assert_eq!(f64::tanh(x), 1.0, "{x}");
        }
        // ±0 keep their sign; tiny values come back unchanged.
        assert_eq!(tanh_fma(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh_fma(-0.0).to_bits(), (-0.0f64).to_bits());
        for x in [5e-324, f64::MIN_POSITIVE, 1e-300, 1e-100, 1e-20] {
            assert_eq!(tanh_fma(x), x, "{x}");
            assert_eq!(tanh_fma(-x), -x, "{}", -x);
        }
        // NaN stays NaN (the divergence guard must see it), whatever its sign.
        assert!(tanh_fma(f64::NAN).is_nan());
        assert!(tanh_fma(-f64::NAN).is_nan());
        let mut v = [f64::NAN; 40];
        Activation::TanhFma.forward(&mut v);
        assert!(v.iter().all(|v| v.is_nan()));
    }

    /// Configs name the variants `"tanh"`, `"relu"` (as before) and `"tanh-fma"`.
    #[test]
    fn names_in_configs() {
        for (name, act) in [
            ("tanh", Activation::Tanh),
            ("relu", Activation::Relu),
            ("tanh-fma", Activation::TanhFma),
        ] {
            let json = format!("\"{name}\"");
            assert_eq!(serde_json::to_string(&act).unwrap(), json);
            assert_eq!(serde_json::from_str::<Activation>(&json).unwrap(), act);
        }
        let err = serde_json::from_str::<Activation>("\"tanhfma\"").unwrap_err();
        assert!(err.to_string().contains("`tanh-fma`"), "{err}");
    }

    /// `tanh_fma`'s build at every level (vector FMA at AVX2 and AVX-512) gives the scalar
    /// function's bits (here `mul_add` is libm's `fma` on baseline x86-64): `mul_add` is
    /// correctly rounded in each. On the sweep and 10⁶ points of [−25, 25]: one unfused step
    /// high in the polynomial changes the result's last bit only for ~1 input in 25,000. The
    /// lengths include 32-element blocks and a remainder.
    #[test]
    fn every_levels_tanh_fma_gives_the_scalar_bits() {
        let mut x = sweep();
        x.extend((0..1_000_000).map(|i| -25.0 + 50.0 * i as f64 / 1e6));
        let scalar: Vec<f64> = x.iter().map(|&v| tanh_fma(v)).collect();
        let levels = Level::supported_levels();
        eprintln!("levels compared with the scalar function: {levels:?}");
        for level in levels {
            let mut y = x.clone();
            tanh_fma_slice_at(level, &mut y);
            for i in 0..x.len() {
                assert_eq!(
                    y[i].to_bits(),
                    scalar[i].to_bits(),
                    "{level}: tanh_fma({})",
                    x[i]
                );
            }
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
