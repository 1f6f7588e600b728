//! The single door to transcendental functions.
//!
//! Every `exp`, `ln`, `sqrt`, trigonometric call in core goes through here, so the
//! backend (pure-Rust `libm`, bit-identical on every target because it never uses
//! the platform's C library or fused multiply-add) can be changed in one place.
//! Also holds the numerically careful reductions used by the filter and the MI
//! engine: log-sum-exp and angle wrapping; and [`atan2_fast`], the polynomial
//! arctangent the MI places its predictions with (within 2.5e-7 rad of [`atan2`]).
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

/// Near-minimax (Chebyshev) coefficients `a_0..=a_8` of
/// `p(s) = (atan(t) / t - 1) / s`, `s = t^2`, on `t` in [0, 1]: `t + t s p(s)` is
/// within 1.3e-8 rad of `atan(t)` in exact arithmetic with these f32 coefficients.
const ATAN_POLY: [f32; 9] = [
    -0.333_333_3,
    0.199_997_4,
    -0.142_785_69,
    0.110_337_64,
    -0.086_568_8,
    0.062_501_69,
    -0.035_871_54,
    0.013_507_771,
    -0.002_386_997_3,
];

/// `pi / 2` as the nearest f32 ...
const FRAC_PI_2_HI: f32 = core::f32::consts::FRAC_PI_2;
/// ... plus this remainder.
const FRAC_PI_2_LO: f32 = -4.371_139e-8;
/// `pi` minus the f32 nearest it.
const PI_LO: f32 = 2.0 * FRAC_PI_2_LO;

/// [`atan2`] by one division and a degree-19 odd polynomial instead of libm's
/// range reduction: within 2.5e-7 rad of the exact arctangent (about an f32 ulp
/// of pi, 2.4e-7; a unit test sweeps the circle), and bit-equal to [`atan2`] on
/// the axes, at the origin and for every non-finite input (those go to [`atan2`]).
///
/// The MI engine places predictions on its grid with it; the filter's likelihood
/// keeps [`atan2`].
#[inline]
pub fn atan2_fast(y: f32, x: f32) -> f32 {
    let a = atan2_fast_or_nan(y, x);
    if a.is_nan() {
        atan2(y, x)
    } else {
        a
    }
}

/// [`atan2_fast`] without its special cases: NaN where it defers to [`atan2`] (an
/// input zero on both axes, infinite or NaN), and free of branches, so that a
/// loop of it vectorizes.
#[inline(always)]
pub fn atan2_fast_or_nan(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let steep = ay > ax;
    let (lo, hi) = if steep { (ax, ay) } else { (ay, ax) };
    // 0 / 0, inf / inf and NaN give NaN; an infinite hi is made NaN too.
    let t = if hi <= f32::MAX { lo / hi } else { f32::NAN };
    let s = t * t;
    // Estrin's scheme: a shallower dependency chain than Horner's.
    let [a0, a1, a2, a3, a4, a5, a6, a7, a8] = ATAN_POLY;
    let s2 = s * s;
    let s4 = s2 * s2;
    let low = (a0 + a1 * s) + (a2 + a3 * s) * s2;
    let high = (a4 + a5 * s) + (a6 + a7 * s) * s2;
    let p = (low + high * s4) + a8 * (s4 * s4);
    // Leading term exact, so the rounding is that of the correction (<= 0.215 t).
    let a = t + t * s * p;
    // The octant's offset minus or plus `a`, its remainder folded into `a` first
    // (where it is not lost) so the sum rounds once.
    let a = match (steep, x.is_sign_negative()) {
        (false, false) => a,
        (true, false) => FRAC_PI_2_HI - (a - FRAC_PI_2_LO),
        (true, true) => FRAC_PI_2_HI + (a + FRAC_PI_2_LO),
        (false, true) => PI - (a - PI_LO),
    };
    // a >= 0: y's sign bit gives the lower half plane.
    f32::from_bits(a.to_bits() | (y.to_bits() & 0x8000_0000))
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
    log_sum_exp_of(xs.iter().copied())
}

/// [`log_sum_exp`] of the terms an iterator yields (it runs twice, so it is `Clone`).
pub fn log_sum_exp_of(xs: impl Iterator<Item = f32> + Clone) -> LogSumExp {
    let mut max = f32::NEG_INFINITY;
    for (k, x) in xs.clone().enumerate() {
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
    let sum: f32 = xs.map(|x| exp(x - max)).sum();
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

    /// Largest `|atan2_fast(y, x) - atan2(y, x)|` (exact, in f64) over `points`, all
    /// finite; off the origin `atan2_fast_or_nan` must not defer.
    fn atan2_fast_error(points: impl Iterator<Item = (f32, f32)>) -> f64 {
        points
            .map(|(y, x)| {
                if y != 0.0 || x != 0.0 {
                    assert!(
                        !atan2_fast_or_nan(y, x).is_nan(),
                        "atan2({y}, {x}) deferred"
                    );
                }
                let e = (f64::from(atan2_fast(y, x)) - libm::atan2(y.into(), x.into())).abs();
                // +pi and -pi are the same direction.
                e.min((e - core::f64::consts::TAU).abs())
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn atan2_fast_is_within_2_5e_minus_7_rad_around_the_circle() {
        let n = 400_000;
        let mut worst = 0.0f64;
        // Subnormal, small, field-sized and huge radii.
        for r in [1e-40f32, 1e-30, 1e-3, 1.0, 37.5, 1e4, 1e30] {
            worst = worst.max(atan2_fast_error((0..n).map(|i| {
                let a =
                    -core::f64::consts::PI + core::f64::consts::TAU * (i as f64 + 0.5) / n as f64;
                (
                    (f64::from(r) * libm::sin(a)) as f32,
                    (f64::from(r) * libm::cos(a)) as f32,
                )
            })));
        }
        // Integer offsets, as particles a few metres from a vehicle give.
        let mut lcg = 12_345u32;
        let mut next = || {
            lcg = lcg.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (lcg >> 8) as f32 / 65_536.0 - 128.0
        };
        worst = worst.max(atan2_fast_error((0..n).map(|_| (next(), next()))));
        // Ratios that underflow or overflow, in all four quadrants.
        let extreme = [
            (1e30f32, 1e-30f32),
            (1e-30, 1e30),
            (f32::MAX, 1e-45),
            (1e-45, f32::MAX),
        ];
        for (y, x) in extreme {
            for (sy, sx) in [(1.0f32, 1.0f32), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
                worst = worst.max(atan2_fast_error(core::iter::once((sy * y, sx * x))));
            }
        }
        assert!(worst <= 2.5e-7, "worst error {worst:e} rad");
        assert!(worst > 0.0);
    }

    #[test]
    fn atan2_fast_is_atan2_on_the_axes_and_special_inputs() {
        let (inf, nan) = (f32::INFINITY, f32::NAN);
        let values = [
            0.0,
            -0.0,
            1e-45,
            -1e-45,
            1.0,
            -3.5,
            f32::MAX,
            -f32::MAX,
            inf,
            -inf,
            nan,
        ];
        for &y in &values {
            for &x in &values {
                if y != 0.0 && x != 0.0 && y.is_finite() && x.is_finite() {
                    continue;
                }
                let (fast, exact) = (atan2_fast(y, x), atan2(y, x));
                assert!(
                    fast.to_bits() == exact.to_bits() || (fast.is_nan() && exact.is_nan()),
                    "atan2({y}, {x}): {fast} against {exact}"
                );
            }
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
