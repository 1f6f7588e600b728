//! The filter's typed errors. Every rejected call leaves the filter bit-identical.

use core::fmt;

/// Why a particle-filter call was rejected. The filter is unchanged after any `Err`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FilterError {
    /// The active particle count must be in 1..=capacity.
    InvalidCount {
        /// The count asked for.
        requested: usize,
        /// The compile-time capacity `N`.
        capacity: usize,
    },
    /// Domain bounds are non-finite, or some axis has `lo >= hi`.
    InvalidDomain,
    /// Prior parameters are non-finite, negative spreads, or lie outside the domain.
    InvalidPrior,
    /// Configuration value out of range (Neff fraction outside (0, 1], negative or
    /// non-finite roughening constant).
    InvalidConfig,
    /// A supplied particle state is non-finite or outside the domain.
    InvalidParticle {
        /// Index of the first offending particle.
        index: usize,
    },
    /// A supplied weight is negative or non-finite, or all weights are zero.
    InvalidWeight {
        /// Index of the first offending weight (`usize::MAX` when all are zero).
        index: usize,
    },
    /// A log-likelihood was NaN or +inf.
    NonFiniteLikelihood {
        /// Index of the first offending particle.
        index: usize,
    },
    /// Every particle has zero likelihood (all log-likelihoods -inf): the measurement
    /// is impossible under the current posterior, so it carries no usable update.
    ZeroLikelihood,
    /// A query argument (cell size, square side, centre) is non-finite or not positive,
    /// or the histogram grid it implies is too large to index.
    InvalidArgument,
    /// Two slices that must have equal length do not.
    LengthMismatch,
}

impl fmt::Display for FilterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::InvalidCount {
                requested,
                capacity,
            } => write!(
                f,
                "particle count {requested} is outside 1..={capacity} (the filter's capacity)"
            ),
            Self::InvalidDomain => f.write_str("domain bounds must be finite with lo < hi"),
            Self::InvalidPrior => f.write_str(
                "prior parameters must be finite, spreads non-negative, and inside the domain",
            ),
            Self::InvalidConfig => f.write_str(
                "filter configuration out of range (Neff fraction in (0, 1], roughening K >= 0)",
            ),
            Self::InvalidParticle { index } => {
                write!(f, "particle {index} is non-finite or outside the domain")
            }
            Self::InvalidWeight { index: usize::MAX } => f.write_str("all weights are zero"),
            Self::InvalidWeight { index } => {
                write!(f, "weight {index} is negative or non-finite")
            }
            Self::NonFiniteLikelihood { index } => {
                write!(f, "log-likelihood of particle {index} is NaN or +inf")
            }
            Self::ZeroLikelihood => {
                f.write_str("every particle has zero likelihood; update rejected")
            }
            Self::InvalidArgument => {
                f.write_str("argument must be finite and positive (and the grid indexable)")
            }
            Self::LengthMismatch => f.write_str("slice lengths differ"),
        }
    }
}

impl core::error::Error for FilterError {}
