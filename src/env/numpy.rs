//! The few places where NumPy's or CPython's float arithmetic is not the obvious Rust, for the
//! Gymnasium-exact simulators. Each function says what Gymnasium's code calls and why the
//! plain Rust would differ. Checked against recorded Gymnasium trajectories (tests/gym_fixtures.rs).

use std::hint::black_box;

/// `x ** 2` for a float64, as NumPy's scalar power and CPython's float power compute it: libm's
/// `pow(x, 2.0)`. glibc's `pow` is not correctly rounded: on uniform random inputs it differs
/// from `x * x` by one ulp about once in 1,300 (measured on glibc 2.36). `black_box` hides the
/// constant exponent, or LLVM would rewrite `pow(x, 2.0)` as `x * x`.
#[inline]
pub fn pow2(x: f64) -> f64 {
    x.powf(black_box(2.0))
}

/// `x ** 2` for a NumPy float32 scalar: libm's `powf(x, 2.0f)`, which (glibc 2.36) differs from
/// the correctly rounded `x * x` about once in 1,200.
#[inline]
pub fn pow2_f32(x: f32) -> f32 {
    x.powf(black_box(2.0))
}

/// `np.clip(x, lo, hi)`: `min(max(x, lo), hi)` with NumPy's comparisons, so a NaN stays NaN and
/// a value equal to a bound keeps its own sign of zero (`f64::clamp` agrees except for ±0).
#[inline]
pub fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    let r = if x.is_nan() || x > lo { x } else { lo };
    if r.is_nan() || r < hi {
        r
    } else {
        hi
    }
}

/// [`clip`] for float32.
#[inline]
pub fn clip_f32(x: f32, lo: f32, hi: f32) -> f32 {
    let r = if x.is_nan() || x > lo { x } else { lo };
    if r.is_nan() || r < hi {
        r
    } else {
        hi
    }
}

/// `a % b` for floats in NumPy and Python: C's `fmod` (Rust's `%`), moved into the divisor's
/// sign when it is not already there, and `+0.0` (for `b > 0`) instead of a signed zero.
#[inline]
pub fn remainder(a: f64, b: f64) -> f64 {
    let m = a % b;
    if b == 0.0 {
        m
    } else if m == 0.0 {
        0.0f64.copysign(b)
    } else if (b < 0.0) != (m < 0.0) {
        m + b
    } else {
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inputs where libm's pow and the correctly rounded square part, found with NumPy 2.4.6 on
    /// glibc 2.36 (`np.float64(x) ** 2`, `np.float32(x) ** 2`): if these fail, the platform's
    /// libm is not the one the fixtures were recorded with.
    #[test]
    fn squares_are_libm_pow_not_multiplication() {
        let x = 16.41023f32;
        assert_eq!(x * x, 269.29565);
        assert_eq!(pow2_f32(x), 269.2957);
        let mut differ = 0;
        let mut v = 0.1f64;
        for _ in 0..20_000 {
            v = (v * 3.7 + 0.123).fract() * 40.0 - 20.0;
            if pow2(v) != v * v {
                differ += 1;
            }
            assert!((pow2(v) - v * v).abs() <= f64::EPSILON * v * v);
        }
        assert!(differ > 0, "pow(x, 2) was x * x on 20,000 inputs");
    }

    #[test]
    fn remainder_follows_the_divisor() {
        let tau = 2.0 * std::f64::consts::PI;
        assert_eq!(remainder(7.0, tau), 7.0 - tau);
        assert_eq!(remainder(-1.0, tau), tau - 1.0);
        assert_eq!(remainder(-0.0, tau).to_bits(), 0.0f64.to_bits());
        assert_eq!(remainder(-tau, tau).to_bits(), 0.0f64.to_bits());
        assert_eq!(remainder(5.0, -3.0), -1.0);
    }

    #[test]
    fn clip_keeps_nan_and_bounds() {
        assert!(clip(f64::NAN, -1.0, 1.0).is_nan());
        assert_eq!(clip(3.0, -1.0, 1.0), 1.0);
        assert_eq!(clip(-3.0, -1.0, 1.0), -1.0);
        assert_eq!(clip_f32(0.5, -1.0, 1.0), 0.5);
        assert!(clip_f32(f32::NAN, -1.0, 1.0).is_nan());
    }
}
