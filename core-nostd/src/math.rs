//! The single door to transcendental functions.
//!
//! Every `exp`, `ln`, `sqrt`, trigonometric call in core goes through here, so the
//! backend (pure-Rust `libm`, bit-identical on every target because it never uses
//! the platform's C library or fused multiply-add) can be changed in one place.
//! Also holds the numerically careful reductions used by the filter and the MI
//! engine: log-sum-exp and angle wrapping.
//!
//! Invariants: functions are total (no panics); they return NaN only where the
//! mathematical function does (e.g. `ln` of a negative number).

/// pi as f32.
pub const PI: f32 = core::f32::consts::PI;
/// 2 pi as f32.
pub const TAU: f32 = core::f32::consts::TAU;

/// `x.clamp(lo, hi)` without its panic on `lo > hi` or a NaN bound: exactly
/// `f32::clamp`'s body after its assertion, so the same bits whenever `clamp` would
/// not panic (below `lo` gives `lo`, then above `hi` gives `hi`, else `x`; NaN stays
/// NaN). With `lo > hi` it returns `hi` for `x < lo`.
#[inline]
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    let mut x = x;
    if x < lo {
        x = lo;
    }
    if x > hi {
        x = hi;
    }
    x
}

/// e^x.
#[inline]
pub fn exp(x: f32) -> f32 {
    libm::expf(x)
}

/// Catmull-Rom weights for a point a fraction `t` in [0, 1) of the way from
/// sample 1 to sample 2 of four equally spaced samples 0..=3: the cubic through
/// them, third-order accurate, used by every tabulated kernel in core.
#[inline]
pub fn catmull_rom(t: f32) -> [f32; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t + 2.0 * t2 - t3),
        0.5 * (2.0 - 5.0 * t2 + 3.0 * t3),
        0.5 * (t + 4.0 * t2 - 3.0 * t3),
        0.5 * (t3 - t2),
    ]
}

/// `x.max(0.0)` as libm's `fmaxf(x, 0.0)` gives it, bit for bit (NaN gives +0,
/// -0 stays -0), as one compare: `f32::max` is a call to `fmaxf` where the FPU has
/// no max instruction (Cortex-M4F), and those calls were 3% of the M4F mission's
/// instructions, most of them in the noise tables' lookups.
#[inline]
pub fn max0(x: f32) -> f32 {
    if x >= 0.0 {
        x
    } else {
        0.0
    }
}

/// Natural logarithm.
#[inline]
pub fn ln(x: f32) -> f32 {
    libm::logf(x)
}

/// Square root.
#[inline]
pub fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

/// Sine.
#[inline]
pub fn sin(x: f32) -> f32 {
    libm::sinf(x)
}

/// Cosine.
#[inline]
pub fn cos(x: f32) -> f32 {
    libm::cosf(x)
}

/// Four-quadrant arctangent of `y / x`, in [-pi, pi].
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    libm::atan2f(y, x)
}

/// x raised to the power y.
#[inline]
pub fn powf(x: f32, y: f32) -> f32 {
    libm::powf(x, y)
}

/// Complementary error function `1 - erf(x)`.
#[inline]
pub fn erfc(x: f32) -> f32 {
    libm::erfcf(x)
}

/// Smallest integer value not less than x.
#[inline]
pub fn ceil(x: f32) -> f32 {
    libm::ceilf(x)
}

/// `ceil(x)` as a count: saturating, 0 for NaN and negatives.
#[inline]
pub fn ceil_to_usize(x: f32) -> usize {
    ceil(x) as usize
}

/// Largest integer value not greater than x.
#[inline]
pub fn floor(x: f32) -> f32 {
    libm::floorf(x)
}

/// Wraps an angle into [-pi, pi). Non-finite input gives NaN.
#[inline]
pub fn wrap_angle(a: f32) -> f32 {
    if !a.is_finite() {
        return f32::NAN;
    }
    // `%` is the exact f32 remainder, so large inputs reduce without the rounding
    // of a quotient; the result is in (-2 pi, 2 pi), then shifted.
    let r = a % TAU;
    let w = if r >= PI {
        r - TAU
    } else if r < -PI {
        r + TAU
    } else {
        r
    };
    // Rounding can land exactly on +pi (or a hair outside) for inputs near odd multiples of pi.
    if w >= PI {
        w - TAU
    } else if w < -PI {
        w + TAU
    } else {
        w
    }
}

/// Result of [`log_sum_exp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LogSumExp {
    /// `ln(sum exp(x_k)) = max + ln_sum`, both finite. Kept apart so normalizing,
    /// `(x - max) - ln_sum`, does not suffer the rounding of `max + ln_sum` when the
    /// terms are large.
    Finite {
        /// Largest term.
        max: f32,
        /// `ln(sum exp(x_k - max))`, in [0, ln n].
        ln_sum: f32,
    },
    /// Every term was -inf (or the slice was empty): the sum is zero.
    AllNegInfinite,
    /// Some term was NaN or +inf; the index of the first one.
    NonFinite(usize),
}

/// `ln(sum_k exp(x_k))` computed stably by factoring out the maximum.
///
/// Terms equal to -inf contribute zero. The sum is taken in f32 after the shift,
/// so each term is in (0, 1] and the relative error is about `n * f32::EPSILON`.
pub fn log_sum_exp(xs: &[f32]) -> LogSumExp {
    let mut max = f32::NEG_INFINITY;
    for (k, &x) in xs.iter().enumerate() {
        if x.is_nan() || x == f32::INFINITY {
            return LogSumExp::NonFinite(k);
        }
        if x > max {
            max = x;
        }
    }
    if max == f32::NEG_INFINITY {
        return LogSumExp::AllNegInfinite;
    }
    let sum: f32 = xs.iter().map(|&x| exp(x - max)).sum();
    LogSumExp::Finite {
        max,
        ln_sum: ln(sum),
    }
}

impl LogSumExp {
    /// The value `max + ln_sum`, if finite.
    pub fn value(&self) -> Option<f32> {
        match *self {
            Self::Finite { max, ln_sum } => Some(max + ln_sum),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max0_is_libms_fmaxf_with_zero() {
        for x in [
            1.0,
            -1.0,
            1e-38,
            -1e-45,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            0.0,
            -0.0,
        ] {
            assert_eq!(max0(x).to_bits(), libm::fmaxf(x, 0.0).to_bits(), "{x}");
        }
    }

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        for &a in &[
            0.0,
            PI,
            -PI,
            3.0 * PI,
            -3.0 * PI,
            1e6,
            -1e6,
            7.0,
            -7.0,
            1e-30,
            1e9,
            1e12,
            -3e38,
            f32::MAX,
        ] {
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
        }
        assert_eq!(wrap_angle(PI), -PI);
        assert!(wrap_angle(f32::NAN).is_nan());
        assert!(wrap_angle(f32::INFINITY).is_nan());
    }

    #[test]
    fn log_sum_exp_handles_extremes() {
        assert_eq!(log_sum_exp(&[]), LogSumExp::AllNegInfinite);
        assert_eq!(
            log_sum_exp(&[f32::NEG_INFINITY, f32::NEG_INFINITY]),
            LogSumExp::AllNegInfinite
        );
        assert_eq!(log_sum_exp(&[0.0, f32::NAN]), LogSumExp::NonFinite(1));
        assert_eq!(log_sum_exp(&[f32::INFINITY]), LogSumExp::NonFinite(0));
        assert_eq!(
            log_sum_exp(&[-1e30, -1e30]),
            LogSumExp::Finite {
                max: -1e30,
                ln_sum: core::f32::consts::LN_2
            }
        );
        let v = log_sum_exp(&[0.0, f32::NEG_INFINITY, 0.0]).value().unwrap();
        assert!((v - core::f32::consts::LN_2).abs() < 1e-6);
    }
}
