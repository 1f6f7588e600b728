//! Seedable pseudo-random numbers, the same stream on every target.
//!
//! The bit generator is xoshiro128++ (32-bit native, fast on Cortex-M) from the
//! `rand_xoshiro` crate; seeding from a `u64` goes through its SplitMix64
//! expansion. Uniform and normal draws are built here from `next_u32` with integer
//! and [`crate::math`] operations only, so a seed gives bit-identical draws on
//! x86_64, ARMv7, ARMv5TE (soft-float) and Cortex-M.
//!
//! One run seed feeds many independent streams ([`stream_seed`]); [`stream`] names
//! the ones the host simulator and the flight missions share (each vehicle's agent
//! and its sensor's noise), so one seed flies the same mission on both.
//!
//! Invariants: [`Rng::uniform`] is in [0, 1), [`Rng::uniform_open`] in (0, 1],
//! [`Rng::normal`] is finite. No draw panics.

use crate::math;
use rand_core::{Rng as _, SeedableRng};
use rand_xoshiro::Xoshiro128PlusPlus;

/// The project's random number generator. Cloning forks an identical stream.
#[derive(Debug, Clone)]
pub struct Rng {
    bits: Xoshiro128PlusPlus,
}

/// 2^-24: spacing of the 24-bit uniform grid, exactly representable in f32.
const UNIT: f32 = 1.0 / 16_777_216.0;

impl Rng {
    /// A generator seeded from one 64-bit value.
    pub fn new(seed: u64) -> Self {
        Self {
            bits: Xoshiro128PlusPlus::seed_from_u64(seed),
        }
    }

    /// 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        self.bits.next_u32()
    }

    /// Uniform on the grid {0, 2^-24, ..., 1 - 2^-24}, so in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * UNIT
    }

    /// Uniform on (0, 1]; safe to take the logarithm of.
    #[inline]
    pub fn uniform_open(&mut self) -> f32 {
        ((self.next_u32() >> 8) + 1) as f32 * UNIT
    }

    /// Uniform on [lo, hi) for finite lo < hi (the caller checks; the result is
    /// clamped so rounding never reaches `hi`).
    #[inline]
    pub fn uniform_in(&mut self, lo: f32, hi: f32) -> f32 {
        let u = self.uniform();
        let w = hi - lo;
        if !w.is_finite() {
            // The width overflows f32 (e.g. [-MAX, MAX)): step by half-widths.
            let h = 0.5 * hi - 0.5 * lo;
            let x = lo + h * u + h * u;
            return if x < hi {
                x
            } else {
                lo.max(hi - h * (2.0 * f32::EPSILON))
            };
        }
        let x = lo + w * u;
        if x < hi {
            x
        } else {
            lo.max(hi - w * f32::EPSILON)
        }
    }

    /// Uniform integer in [0, n) without modulo bias (Lemire's method); 0 for n = 0.
    pub fn below(&mut self, n: u32) -> u32 {
        if n == 0 {
            return 0;
        }
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = u64::from(self.next_u32()) * u64::from(n);
            // Rejection happens with probability < n / 2^32; the loop ends almost surely
            // after one draw and can never spin on a fixed value since the stream moves.
            if (m as u32) >= threshold {
                return (m >> 32) as u32;
            }
        }
    }

    /// Standard normal draw by the Box-Muller transform (no rejection loop).
    /// Finite: the radius is at most sqrt(-2 ln 2^-24) ~ 5.77.
    pub fn normal(&mut self) -> f32 {
        let u1 = self.uniform_open();
        let u2 = self.uniform();
        math::sqrt(-2.0 * math::ln(u1)) * math::cos(math::TAU * u2)
    }
}

/// The seed of stream `stream` of a run seeded `seed`: the SplitMix64 finalizer of
/// their mix, so neighbouring seeds and streams give unrelated generators.
pub const fn stream_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ 0x9E37_79B9_7F4A_7C15u64.wrapping_mul(stream.wrapping_add(1));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The streams every driver of core draws the same way (see [`stream_seed`]).
pub mod stream {
    /// First sensor stream; vehicle ids stay far below it.
    const SENSORS: u64 = 0x5345_4E53_0000_0000;

    /// Vehicle `id`'s agent: its filter's prior draws and resampling.
    pub const fn agent(id: u8) -> u64 {
        id as u64
    }

    /// The noise of vehicle `id`'s (simulated) bearing sensor.
    pub const fn sensor(id: u8) -> u64 {
        SENSORS + id as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_different_seed_different_stream() {
        let (mut a, mut b, mut c) = (Rng::new(7), Rng::new(7), Rng::new(8));
        let xs: [u32; 8] = core::array::from_fn(|_| a.next_u32());
        let ys: [u32; 8] = core::array::from_fn(|_| b.next_u32());
        let zs: [u32; 8] = core::array::from_fn(|_| c.next_u32());
        assert_eq!(xs, ys);
        assert_ne!(xs, zs);
    }

    #[test]
    fn streams_of_one_seed_differ() {
        let seeds = [
            stream_seed(1, stream::agent(0)),
            stream_seed(1, stream::agent(1)),
            stream_seed(1, stream::sensor(0)),
            stream_seed(1, stream::sensor(1)),
            stream_seed(2, stream::agent(0)),
        ];
        for (i, a) in seeds.iter().enumerate() {
            assert!(seeds[i + 1..].iter().all(|b| a != b));
        }
    }

    #[test]
    fn draws_stay_in_their_ranges() {
        let mut r = Rng::new(1);
        for _ in 0..100_000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            let v = r.uniform_open();
            assert!(v > 0.0 && v <= 1.0);
            assert!(r.normal().is_finite());
            assert!(r.below(3) < 3);
            let w = r.uniform_in(-1.0, 1.0);
            assert!((-1.0..1.0).contains(&w));
        }
        assert_eq!(r.below(0), 0);
    }

    #[test]
    fn normal_has_unit_moments() {
        let mut r = Rng::new(3);
        let n = 200_000;
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let x = f64::from(r.normal());
            s += x;
            s2 += x * x;
        }
        let mean = s / f64::from(n);
        let var = s2 / f64::from(n) - mean * mean;
        // Standard errors: 1/sqrt(n) ~ 0.0022 for the mean, sqrt(2/n) ~ 0.0032 for the variance.
        assert!(mean.abs() < 0.011, "mean {mean}");
        assert!((var - 1.0).abs() < 0.016, "var {var}");
    }
}
