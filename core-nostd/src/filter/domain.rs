//! The search domain Theta: an axis-aligned box in state space.
//!
//! Invariants: every bound is finite and `lo[a] < hi[a]` on every axis; particles
//! always lie in the closed box `[lo, hi]`. States pushed outside (by roughening or
//! a Gaussian prior) come back by [`Domain::fold`], a mirror reflection at the walls,
//! which keeps a uniform density uniform (clamping would pile mass on the walls).

use super::{FilterError, State};
use crate::math;

/// Axis-aligned box `[lo, hi]` in D dimensions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain<const D: usize> {
    lo: [f32; D],
    hi: [f32; D],
}

impl<const D: usize> Domain<D> {
    /// A box with the given corners. `Err(InvalidDomain)` unless all bounds are finite
    /// and `lo < hi` on every axis (and the width `hi - lo` is finite).
    pub fn new(lo: [f32; D], hi: [f32; D]) -> Result<Self, FilterError> {
        let ok = lo
            .iter()
            .zip(&hi)
            .all(|(&l, &h)| l.is_finite() && h.is_finite() && l < h && (h - l).is_finite());
        if ok {
            Ok(Self { lo, hi })
        } else {
            Err(FilterError::InvalidDomain)
        }
    }

    /// The degenerate box at the origin, held only by a filter not yet built
    /// ([`super::ParticleFilter::empty`]), which holds no particle.
    pub(crate) const fn unset() -> Self {
        Self {
            lo: [0.0; D],
            hi: [0.0; D],
        }
    }

    /// Lower corner.
    pub fn lo(&self) -> [f32; D] {
        self.lo
    }

    /// Upper corner.
    pub fn hi(&self) -> [f32; D] {
        self.hi
    }

    /// Width `hi - lo` of axis `a` (0 for an axis that does not exist).
    pub fn width(&self, a: usize) -> f32 {
        match (self.hi.get(a), self.lo.get(a)) {
            (Some(h), Some(l)) => h - l,
            _ => 0.0,
        }
    }

    /// Whether `s` is finite and inside the closed box.
    pub fn contains(&self, s: &State<D>) -> bool {
        (0..D).all(|a| s[a].is_finite() && s[a] >= self.lo[a] && s[a] <= self.hi[a])
    }

    /// Mirror-reflects each finite coordinate into `[lo, hi]` (any distance away: the
    /// reflection is periodic with period `2 (hi - lo)`). A non-finite coordinate
    /// (or one whose reflection overflows f32, on a box wider than half the f32
    /// range) becomes the axis midpoint, so the result is always inside.
    pub fn fold(&self, s: &mut State<D>) {
        for a in 0..D {
            let (lo, hi) = (self.lo[a], self.hi[a]);
            let x = s[a];
            if x >= lo && x <= hi {
                continue;
            }
            if !x.is_finite() {
                s[a] = lo + 0.5 * (hi - lo);
                continue;
            }
            let w = hi - lo;
            let mut y = (x - lo) % (2.0 * w);
            if y < 0.0 {
                y += 2.0 * w;
            }
            if y > w {
                y = 2.0 * w - y;
            }
            let r = lo + y;
            // On a box wider than half the f32 range, `x - lo` or `2 w` can overflow
            // and make the reflection NaN: fall back on the midpoint, as for non-finite x.
            s[a] = if r.is_nan() {
                lo + 0.5 * (hi - lo)
            } else {
                math::clamp(r, lo, hi)
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_bounds() {
        assert!(Domain::new([0.0, 0.0], [1.0, 1.0]).is_ok());
        for (lo, hi) in [
            ([0.0, 0.0], [0.0, 1.0]),
            ([0.0, 2.0], [1.0, 1.0]),
            ([f32::NAN, 0.0], [1.0, 1.0]),
            ([0.0, 0.0], [f32::INFINITY, 1.0]),
            ([-f32::MAX, 0.0], [f32::MAX, 1.0]),
        ] {
            assert_eq!(Domain::new(lo, hi), Err(FilterError::InvalidDomain));
        }
    }

    #[test]
    fn fold_reflects_into_the_box() {
        let d = Domain::new([0.0, 10.0], [40.0, 20.0]).unwrap();
        let cases = [
            ([-1.0, 21.0], [1.0, 19.0]),
            ([41.0, 9.5], [39.0, 10.5]),
            ([81.0, 30.5], [1.0, 10.5]),
            ([5.0, 15.0], [5.0, 15.0]),
        ];
        for (x, want) in cases {
            let mut s = State::<2>::from(x);
            d.fold(&mut s);
            assert!(
                (s[0] - want[0]).abs() < 1e-4 && (s[1] - want[1]).abs() < 1e-4,
                "{x:?} -> {s:?}"
            );
        }
        for x in [1e30, -1e30, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut s = State::<2>::new(x, x);
            d.fold(&mut s);
            assert!(d.contains(&s), "{x} -> {s:?}");
        }
    }
}
