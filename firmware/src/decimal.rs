//! Decimal text to f32 and back, without `core`'s tables: the number parser
//! of the line protocols ([`parse_f32`]) and their number writer ([`Shortest`]).
//!
//! `core`'s `str::parse::<f32>` carries about 15 KB of tables and slow paths
//! (Eisel-Lemire and a big-decimal fallback). A sensor reply needs far less: a
//! decimal with a few significant digits. [`parse_f32`] reads
//!
//! ```text
//! [+-] digits [. digits] [(e|E) [+-] digits]      or      [+-] (inf | infinity | nan)
//! ```
//!
//! (either digit run may be empty, not both; the words in any case) and returns
//! the f32 nearest to its value, ties to even, as `core` does. It computes the
//! value exactly as `M / 5^k * 2^(-k)` with M the significant digits (at most
//! [`MAX_DIGITS`]) and k the decimal places (at most [`MAX_PLACES`], exponent
//! included), by long division in u128: 5^k < 2^126 for k <= 54, and a
//! remainder below 5^k doubled stays below 2^127. Rounding looks at one bit past
//! the 24 of the mantissa (fewer for subnormals) and whether the division left a
//! remainder. A quotient `M / 5^k` of 2^24 or more (a value of 256 or more) is
//! rounded by the integer-to-float conversion, which is correctly rounded too,
//! with the remainder kept as a sticky bit below it.
//!
//! Outside what it can compute exactly (more digits or places) it returns `None`
//! rather than an approximation, as it does for anything that is not a number.
//! [`Shortest`] writes the shortest decimal that [`parse_f32`] reads back as the
//! same f32 (Ryu: shortest, then closest), as the `ryu` crate lays it out
//! (`d.ddd` or `d.ddde-x`), which takes well under a tenth of `core`'s float
//! formatting on the Cortex-M4F.
//!
//! Invariants: no panic, no allocation, a bounded loop (at most 200 steps of the
//! division); every finite f32 [`Shortest`] writes reads back bit for bit, in at
//! most 16 bytes (`-8169486000000.0`, `-1.2345678e-38`).

use core::num::NonZeroU128;

/// Most significant digits (leading zeros do not count).
pub const MAX_DIGITS: u32 = 19;
/// Most decimal places, after the exponent moved the point.
pub const MAX_PLACES: i32 = 54;

/// The f32 nearest to the decimal `text` (module docs), or `None`.
pub fn parse_f32(text: &[u8]) -> Option<f32> {
    let (negative, body) = match text.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, text),
    };
    let magnitude = word(body).or_else(|| number(body))?;
    Some(if negative { -magnitude } else { magnitude })
}

/// `inf`, `infinity` or `nan`, in any case.
fn word(body: &[u8]) -> Option<f32> {
    let is = |w: &[u8]| body.eq_ignore_ascii_case(w);
    if is(b"inf") || is(b"infinity") {
        Some(f32::INFINITY)
    } else if is(b"nan") {
        Some(f32::NAN)
    } else {
        None
    }
}

/// An unsigned decimal number.
fn number(body: &[u8]) -> Option<f32> {
    let (mantissa, exponent) = match body.iter().position(|&c| c == b'e' || c == b'E') {
        Some(at) => (&body[..at], Some(&body[at + 1..])),
        None => (body, None),
    };
    let (int, frac) = match mantissa.iter().position(|&c| c == b'.') {
        Some(at) => (&mantissa[..at], &mantissa[at + 1..]),
        None => (mantissa, &[][..]),
    };
    if int.is_empty() && frac.is_empty() {
        return None;
    }
    let mut m: u64 = 0;
    let mut digits = 0u32;
    for &c in int.iter().chain(frac) {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        if m > 0 || d > 0 {
            digits += 1;
            if digits > MAX_DIGITS {
                return None;
            }
        }
        m = m * 10 + u64::from(d);
    }
    let places = i32::try_from(frac.len()).ok()? - exponent.map_or(Some(0), parse_exponent)?;
    if m == 0 {
        return Some(0.0);
    }
    if places < 0 {
        // Moving the point right: the value is an integer, M * 10^-places.
        let value = 10u128
            .checked_pow(places.unsigned_abs())
            .and_then(|scale| u128::from(m).checked_mul(scale));
        return Some(value.map_or(f32::INFINITY, |v| v as f32));
    }
    if places > MAX_PLACES {
        return None;
    }
    Some(divide(m, places.unsigned_abs()))
}

/// A signed exponent of at most three digits.
fn parse_exponent(text: &[u8]) -> Option<i32> {
    let (negative, digits) = match text.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, text),
    };
    if digits.is_empty() || digits.len() > 3 {
        return None;
    }
    let mut e = 0i32;
    for &c in digits {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        e = e * 10 + i32::from(d);
    }
    Some(if negative { -e } else { e })
}

/// The f32 nearest to `m / 10^k` (m > 0, k <= [`MAX_PLACES`]).
fn divide(m: u64, k: u32) -> f32 {
    // m / 10^k = (m / 5^k) * 2^-k; the caller keeps k <= 54, so 5^k fits and a
    // non-zero divisor needs no check at run time.
    let Some(divisor) = 5u128.checked_pow(k).and_then(NonZeroU128::new) else {
        return 0.0;
    };
    let d = divisor.get();
    let q0 = u128::from(m) / divisor;
    let mut r = u128::from(m) % divisor;
    if q0 >= 1 << 24 {
        // Bit 0 says whether a fraction is left: it sits below the rounding bit
        // of the 26 or more bits, so the one rounding sees it.
        let sticky = u128::from(r != 0);
        return scale2(f64::from((q0 << 1 | sticky) as f32), -(k as i32) - 1) as f32;
    }
    // value = (mant + r / d) * 2^exp, developed bit by bit until mant holds the
    // 24 mantissa bits and one rounding bit, or its lowest bit is the one below
    // the smallest subnormal (2^-150).
    let mut mant = q0 as u64;
    let mut exp = -(k as i32);
    while mant < 1 << 24 && exp > -150 {
        r <<= 1;
        mant <<= 1;
        if r >= d {
            r -= d;
            mant |= 1;
        }
        exp -= 1;
    }
    let round = mant & 1 == 1;
    let sticky = r != 0;
    mant >>= 1;
    exp += 1;
    if round && (sticky || mant & 1 == 1) {
        mant += 1;
    }
    // mant * 2^exp is an f32 (at most 2^25 by 2^-149 or more), so both steps
    // are exact.
    scale2(mant as f64, exp) as f32
}

/// `x * 2^e` for e in the range of f64's normal exponents.
fn scale2(x: f64, e: i32) -> f64 {
    let e = e.clamp(-1022, 1023);
    x * f64::from_bits(((e + 1023) as u64) << 52)
}

/// A finite f32 written as the shortest decimal that reads back as itself
/// (module docs); NaN and infinities as `NaN`, `inf` and `-inf`.
#[derive(Debug, Clone, Copy)]
pub struct Shortest(pub f32);

impl core::fmt::Display for Shortest {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // Ryu's own layout (`-?d.ddd(e-?x)?`, `NaN`, `inf`, `-inf`), which
        // `parse_f32` reads: laying it out as `core` does cost 1.7 KB of flash.
        let mut buf = ryu::Buffer::new();
        f.write_str(buf.format(self.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cosearch_core::Rng;

    fn same(text: &str) {
        let want: Option<f32> = text.parse().ok();
        let got = parse_f32(text.as_bytes());
        let bits = |x: Option<f32>| x.map(|v| if v.is_nan() { u32::MAX } else { v.to_bits() });
        assert_eq!(bits(got), bits(want), "{text:?}: {got:?} against {want:?}");
    }

    /// What the line protocols wrote with `core`'s formatting.
    fn core_shortest(x: f32) -> String {
        if x == 0.0 || (1e-4..1e7).contains(&x.abs()) {
            format!("{x}")
        } else {
            format!("{x:e}")
        }
    }

    /// Its significant digits: those of the mantissa, leading zeros dropped.
    fn significant(text: &str) -> usize {
        let mantissa = text.split(['e', 'E']).next().unwrap_or("");
        let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
        digits
            .trim_start_matches('0')
            .trim_end_matches('0')
            .len()
            .max(1)
    }

    /// Every value reads back bit for bit, in at most 16 bytes, with no more
    /// significant digits than `core` writes (both are shortest; they may
    /// break a tie between two shortest decimals differently).
    #[test]
    fn shortest_reads_back_with_as_few_digits_as_core() {
        let mut rng = Rng::new(20);
        let check = |x: f32| {
            let (text, core) = (Shortest(x).to_string(), core_shortest(x));
            if !x.is_finite() {
                assert_eq!(text, core, "{:#010x}", x.to_bits());
                return;
            }
            assert!(text.len() <= 16, "{text}");
            let back = parse_f32(text.as_bytes()).map(f32::to_bits);
            assert_eq!(back, Some(x.to_bits()), "{text}");
            assert!(
                significant(&text) <= significant(&core),
                "{text} against {core}"
            );
        };
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            1e-4,
            9.999_999e-5,
            1e7,
            9_999_999.0,
            1e-30,
            1.5e-5,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            1e-45,
            f32::EPSILON,
            123.456,
            core::f32::consts::PI,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ] {
            check(x);
        }
        for _ in 0..200_000 {
            // Every bit pattern, and values of the sizes the protocols carry.
            check(f32::from_bits(rng.next_u32()));
            check((rng.uniform() - 0.5) * 200.0);
        }
    }

    #[test]
    fn shortest_decimals_of_bearings_and_tiny_values_parse_to_their_bits() {
        let mut rng = Rng::new(1);
        for i in 0..200_000u32 {
            let x = match i % 4 {
                0 => rng.uniform_in(-4.0, 4.0),
                1 => f32::from_bits(rng.next_u32() & 0x3fff_ffff),
                2 => f32::from_bits(rng.next_u32() % 0x0100_0000),
                _ => -f32::from_bits(rng.next_u32() & 0x407f_ffff),
            };
            let text = std::format!("{x}");
            assert_eq!(
                parse_f32(text.as_bytes()).map(f32::to_bits),
                Some(x.to_bits()),
                "{text}"
            );
        }
        for x in [
            0.0f32,
            -0.0,
            f32::MIN_POSITIVE,
            1.0e-45,
            core::f32::consts::PI,
        ] {
            let text = std::format!("{x}");
            assert_eq!(
                parse_f32(text.as_bytes()).map(f32::to_bits),
                Some(x.to_bits()),
                "{text}"
            );
        }
    }

    #[test]
    fn random_decimals_round_as_core_does() {
        let mut rng = Rng::new(2);
        for _ in 0..200_000 {
            let digits = 1 + rng.next_u32() % 19;
            let mut s = std::string::String::new();
            if rng.next_u32().is_multiple_of(2) {
                s.push('-');
            }
            let point = rng.next_u32() % (digits + 1);
            let zeros = rng.next_u32() % 40;
            for d in 0..digits {
                if d == point {
                    s.push('.');
                    if rng.next_u32().is_multiple_of(2) {
                        (0..zeros).for_each(|_| s.push('0'));
                    }
                }
                s.push(char::from(b'0' + (rng.next_u32() % 10) as u8));
            }
            if rng.next_u32().is_multiple_of(4) {
                s.push_str(&std::format!("e{}", (rng.next_u32() % 30) as i32 - 20));
            }
            same_if_exact(&s);
        }
        // Ties: halfway between two f32, and just either side of halfway.
        for text in [
            "16777217",
            "16777219",
            "0.500000029802322387695312500",
            "1.00000005960464477539062",
            "1.000000059604644775390626",
            "1.000000059604644775390624",
            "0.00000000000000000000000000000000000000000000070064923216",
            "0.00000000000000000000000000000000000000000000140129846432",
        ] {
            same_if_exact(text);
        }
    }

    /// `same`, for the texts inside what `parse_f32` computes exactly.
    fn same_if_exact(text: &str) {
        let (mantissa, exp) = text.split_once(['e', 'E']).unwrap_or((text, "0"));
        let frac = mantissa.split_once('.').map_or(0, |(_, f)| f.len() as i32);
        let digits = mantissa
            .trim_start_matches(['-', '+', '0', '.'])
            .replace('.', "");
        if frac - exp.parse::<i32>().unwrap() <= MAX_PLACES && digits.len() <= 19 {
            same(text);
        }
    }

    #[test]
    fn words_signs_and_odd_forms_parse_as_core_does_and_junk_does_not() {
        for text in [
            "inf", "-inf", "+inf", "Infinity", "NaN", "nan", "-nan", "5.", ".5", "-.5", "+1.25",
            "1e3", "1E-3", "2.5e+2", "0", "-0", "000.000", "0e5", "", ".", "-", "e5", "1e", "1e+",
            "1.2.3", "1,5", "0x10", "1 ", " 1", "--1", "+-1", "1e999", "infinit", "nana",
        ] {
            same(text);
        }
        // Beyond what it computes exactly: refused, not approximated.
        assert_eq!(parse_f32(b"12345678901234567890"), None);
        assert_eq!(parse_f32(&[b'1'; 25]), None);
        let mut long = std::vec![b'0', b'.'];
        long.extend([b'0'; 60]);
        long.push(b'1');
        assert_eq!(parse_f32(&long), None);
        assert_eq!(parse_f32(b"1e-60"), None);
        assert_eq!(parse_f32(b"1e1000"), None);
    }
}
