//! Penalties of the distributed penalty method (paper Sec. IV.B).
//!
//! - Collision (Eqs. 24-25): `P = sum_k max(0, g_k)^gamma`, `g_k = d_min - d_k`,
//!   differentiable for gamma >= 2. The paper's separation `d_k` is the distance
//!   `|x_{t+1}^(i) - x_{t+1}^(k)|` of the next positions; the functions here take
//!   separations, so the planner can pass a stronger one (the stopping-path
//!   separation of [`crate::vehicle::Dynamics::stopping_separation`]).
//! - Consensus (Eq. 27): the pairwise mode gives each vehicle a copy of the whole
//!   team's control vector; agreement `u~^(i) = u~^(j)` is enforced by the penalty
//!   `sum_j |u~^(i) - u~^(j)|^gamma` over the copies known from the other vehicles.
//! - Schedule (Eq. 28): `beta <- alpha beta` before every round, alpha in (0, 1),
//!   so the weight `1 / beta` of the penalties grows geometrically.
//!
//! Invariants: penalties are finite and >= 0 for finite positions (the collision
//! penalty peaks at `d_min^gamma`, which [`CollisionPenalty::new`] checks is finite;
//! the consensus penalty saturates at `f32::MAX`).

use crate::math;
use core::fmt;
use nalgebra::Vector2;

/// Why penalty parameters were rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PenaltyError {
    /// gamma must be finite and >= 2 (the penalty is then differentiable).
    InvalidGamma,
    /// d_min must be finite and > 0.
    InvalidSeparation,
    /// beta_0 must be finite and > 0, alpha in (0, 1).
    InvalidSchedule,
    /// `d_min^gamma`, the penalty of two vehicles at one point, overflows f32: the
    /// penalty would be infinite (or flat at its cap) for every close pair.
    Overflow,
}

impl fmt::Display for PenaltyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidGamma => f.write_str("penalty exponent gamma must be finite and >= 2"),
            Self::InvalidSeparation => f.write_str("minimum separation must be finite and > 0"),
            Self::InvalidSchedule => f.write_str("beta_0 must be > 0 and alpha in (0, 1)"),
            Self::Overflow => {
                f.write_str("d_min^gamma overflows f32: use a smaller d_min or gamma")
            }
        }
    }
}

impl core::error::Error for PenaltyError {}

/// The collision-avoidance penalty with its separation and exponent.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CollisionPenalty {
    d_min: f32,
    gamma: f32,
}

impl CollisionPenalty {
    /// Zeros, held only by an agent not yet built (`Agent::empty`), which refuses
    /// every call that would read it.
    pub(crate) const fn unset() -> Self {
        Self {
            d_min: 0.0,
            gamma: 0.0,
        }
    }

    /// `d_min > 0`, `gamma >= 2`, both finite, and `d_min^gamma` finite
    /// ([`PenaltyError::Overflow`] otherwise).
    pub fn new(d_min: f32, gamma: f32) -> Result<Self, PenaltyError> {
        if !(gamma.is_finite() && gamma >= 2.0) {
            return Err(PenaltyError::InvalidGamma);
        }
        if !(d_min.is_finite() && d_min > 0.0) {
            return Err(PenaltyError::InvalidSeparation);
        }
        // The largest collision penalty, two vehicles at one point, before `power`
        // saturates it.
        let peak = if gamma == 2.0 {
            d_min * d_min
        } else {
            math::powf(d_min, gamma)
        };
        if !peak.is_finite() {
            return Err(PenaltyError::Overflow);
        }
        Ok(Self { d_min, gamma })
    }

    /// Minimum separation.
    pub fn d_min(&self) -> f32 {
        self.d_min
    }

    /// Exponent gamma.
    pub fn gamma(&self) -> f32 {
        self.gamma
    }

    /// `max(0, g)^gamma` for one pair at points `a` and `b`.
    pub fn pair(&self, a: &Vector2<f32>, b: &Vector2<f32>) -> f32 {
        self.of_separation((a - b).norm())
    }

    /// `max(0, d_min - d)^gamma` for one pair at separation `d`.
    pub fn of_separation(&self, d: f32) -> f32 {
        power((self.d_min - d).max(0.0), self.gamma)
    }

    /// How far separation `d` falls short of d_min (Eq. 25's `max(0, g)`), metres;
    /// infinite for a NaN separation, which is no separation at all.
    pub fn violation(&self, d: f32) -> f32 {
        if d >= self.d_min {
            0.0
        } else if d.is_nan() {
            f32::INFINITY
        } else {
            self.d_min - d
        }
    }

    /// Consensus penalty (Eq. 27) between a team copy and the copies of others.
    pub fn consensus<'a>(
        &self,
        own: &[Vector2<f32>],
        others: impl IntoIterator<Item = &'a [Vector2<f32>]>,
    ) -> f32 {
        others
            .into_iter()
            .map(|o| {
                let sq: f32 = own.iter().zip(o).map(|(a, b)| (a - b).norm_squared()).sum();
                power(math::sqrt(sq), self.gamma)
            })
            .sum()
    }
}

/// `x^gamma` for x >= 0, exact multiplication for the common gamma = 2; saturates
/// at `f32::MAX` (a consensus gap of 1e20 is not infinitely bad, and an infinite
/// penalty would make every candidate tie).
fn power(x: f32, gamma: f32) -> f32 {
    let p = if x == 0.0 {
        0.0
    } else if gamma == 2.0 {
        x * x
    } else {
        math::powf(x, gamma)
    };
    p.min(f32::MAX)
}

/// The penalty-weight schedule (Eq. 28): round r (from 1) uses `beta_0 alpha^r`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BetaSchedule {
    beta0: f32,
    alpha: f32,
}

impl BetaSchedule {
    /// Zeros, held only by an agent not yet built (`Agent::empty`), which refuses
    /// every call that would read it.
    pub(crate) const fn unset() -> Self {
        Self {
            beta0: 0.0,
            alpha: 0.0,
        }
    }

    /// `beta0 > 0`, `alpha` in (0, 1).
    pub fn new(beta0: f32, alpha: f32) -> Result<Self, PenaltyError> {
        if beta0.is_finite() && beta0 > 0.0 && alpha > 0.0 && alpha < 1.0 {
            Ok(Self { beta0, alpha })
        } else {
            Err(PenaltyError::InvalidSchedule)
        }
    }

    /// beta_0.
    pub fn beta0(&self) -> f32 {
        self.beta0
    }

    /// One update `beta <- alpha beta`; never reaches 0 (floored at the smallest
    /// normal f32, so 1/beta stays finite).
    pub fn next(&self, beta: f32) -> f32 {
        (self.alpha * beta).max(f32::MIN_POSITIVE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_parameters() {
        assert_eq!(
            CollisionPenalty::new(2.0, 1.9),
            Err(PenaltyError::InvalidGamma)
        );
        assert_eq!(
            CollisionPenalty::new(2.0, f32::NAN),
            Err(PenaltyError::InvalidGamma)
        );
        assert_eq!(
            CollisionPenalty::new(0.0, 2.0),
            Err(PenaltyError::InvalidSeparation)
        );
        assert_eq!(
            BetaSchedule::new(1.0, 1.0),
            Err(PenaltyError::InvalidSchedule)
        );
        assert_eq!(
            BetaSchedule::new(-1.0, 0.5),
            Err(PenaltyError::InvalidSchedule)
        );
        assert_eq!(
            BetaSchedule::new(1.0, f32::NAN),
            Err(PenaltyError::InvalidSchedule)
        );
    }

    #[test]
    fn penalty_is_zero_when_separated_and_grows_with_overlap() {
        let p = CollisionPenalty::new(2.0, 2.0).unwrap();
        let o = Vector2::new(0.0, 0.0);
        assert_eq!(p.pair(&o, &Vector2::new(2.0, 0.0)), 0.0);
        assert!((p.pair(&o, &Vector2::new(1.0, 0.0)) - 1.0).abs() < 1e-6);
        assert!((p.pair(&o, &o) - 4.0).abs() < 1e-6);
        assert!((p.of_separation(1.0) - 1.0).abs() < 1e-6);
        assert_eq!(p.of_separation(10.0), 0.0);
        assert!((p.violation(1.0) - 1.0).abs() < 1e-6);
        assert_eq!(p.violation(2.5), 0.0);
        assert_eq!(p.violation(f32::NAN), f32::INFINITY);
        let a = [o, o];
        let b = [Vector2::new(3.0, 4.0), o];
        assert!((p.consensus(&a, [&b[..]]) - 25.0).abs() < 1e-4);
    }

    #[test]
    fn schedule_shrinks_geometrically() {
        let s = BetaSchedule::new(1.0, 0.5).unwrap();
        assert_eq!(s.next(1.0), 0.5);
        let mut b = 1.0;
        for _ in 0..1000 {
            b = s.next(b);
        }
        assert!(b > 0.0 && (1.0 / b).is_finite());
    }
}
