//! Mutual information between future measurements and the target, straight from
//! the particle set (paper Sec. III.C-D, Eqs. 14-21).
//!
//! For one vehicle at x, with particle predictions `psi_k = h(x, theta_k)`:
//!
//! - `H(z) = -int p(z) ln p(z) dz`, `p(z) = sum_k w_k p(z | psi_k)` (Eqs. 14-15),
//!   by the midpoint rule on the Q bins of a [`Quadrature`];
//! - `H(z | theta) = sum_k w_k c(psi_k)` (Eqs. 16-17), with `c` the noise model's
//!   conditional entropy (exact up to its table, not the Q-bin rule);
//! - `I = H(z) - H(z | theta)` (Eq. 18) in nats.
//!
//! Because the two entropies come from different rules, quadrature error can make
//! I slightly negative when the cloud carries no information (collapsed on a point):
//! `mi` is clamped at 0, while `h_z` and `h_z_given_theta` are reported as computed.
//!
//! Team objectives: single-vehicle `V_s = I(z_i; theta)` (Eq. 19); the pairwise
//! term `I(z_i, z_j; theta) = H(z_i, z_j) - H(z_i|theta) - H(z_j|theta)` on a Q x Q
//! grid (sensors are conditionally independent given theta); the pairwise objective
//! `V_p = -(n - 2) I(z_i; theta) + sum_{j != i} I(z_i, z_j; theta)` (Eq. 21); and the
//! full joint MI for up to 3 vehicles on the Q^n grid ([`Mi::joint`]).
//!
//! Two paths, selected by [`MiMethod`], both allocation-free:
//!
//! | path | single | pairwise | work floats (single; pair) |
//! | --- | --- | --- | --- |
//! | direct | O(N Q) kernel evaluations | O(N Q^2) | Q + 64; Q + 128 |
//! | fast | O(N + Q R) | O(N + Q^2 R) | 3 Q + 64; (min(2 R + 1, Q) + 8) Q |
//!
//! with R the kernel half-width in bins ([`Quadrature`]); the joint MI of three
//! needs 3 N + 3 Q. The fast path deposits predictions on the grid by linear
//! (cloud-in-cell) weights with a curvature correction and convolves with the
//! tabulated kernel (see [`quadrature`]). The convolution runs offset by offset
//! over all output bins: it vectorizes, and each bin still sums in one fixed order
//! on every target.
//!
//! Every path predicts with [`Sensor::predict_for_mi`], in batches of 64 as it goes
//! ([`Sensor::predict_all_for_mi`]). The bearing sensor's prediction is a
//! branch-free polynomial arctangent within 2.5e-7 rad of `atan2`, which
//! vectorizes. No path but the joint MI of three holds a prediction per particle.
//! The weights are the filter's own (it keeps them linear).
//!
//! The fast pairwise path is a 2-D cloud-in-cell deposit convolved with the
//! product kernel, the same on both axes, but it never holds the Q x Q grid:
//! - each particle's two grid coordinates are packed in 16 bits each
//!   (`Quadrature::pack`: within 1e-3 sigma of the prediction at the paper's
//!   sigma, 1.5e-7 nats of entropy);
//! - the particles are counting-sorted by their first bearing bin;
//! - a bin's deposit along the second axis takes the upper linear first-axis
//!   weight of the particles of the bin below, and the lower one of its own (on a
//!   periodic domain, the bins within reach of the seam are visited twice, once
//!   on each side);
//! - the bin's densities along the second axis are computed once and scattered
//!   into the at most 2 R + 1 pending rows within the kernel's reach (the ring);
//! - a row's entropy is summed as soon as its last bin is in.
//!
//! Its error budget is the 1-D one on each axis.
//! The first vehicle's half of that work (its bearings, their sort, its share of
//! `H(z | theta)`) depends on its position alone: an [`MiSession`], which keeps the
//! filter borrowed so the particles cannot change, computes a first-vehicle side
//! once per position, and gives the same bits as fresh calls (a unit test holds
//! this). A planner holds its own position while a teammate's moves, so most of its
//! pair evaluations reuse the side.
//! [`MiScratch`] holds all of it: 6 bytes a particle (the side) plus `W` floats of
//! work, 11 396 bytes for the flight mission (N = 1000, the 64-bin pair grid's
//! 1 344 floats; asserted by a unit test). A call that needs more work than `W`
//! ([`Mi::single_work_floats`], [`Mi::pair_work_floats`],
//! [`Mi::joint_work_floats`]) is an `Err`, never a truncation.
//!
//! A noise model with a "no return" outcome (the range sensor's,
//! [`NoiseModel::censor`]) is a mixed measurement: a density on the returned
//! bins and a point mass. Its entropies add the point mass's `-A ln A` (and, for
//! a pair, the two densities of one return and one "no return" and the mass of
//! two) to the grid's integral; `H(z | theta)` takes the model's own
//! conditional entropy, which counts the atom the same way, so their difference
//! is the MI of the mixed measurement. The joint MI of three refuses such a
//! model ([`MiError::Censored`]).
//!
//! Invariants: results are finite for finite inputs; `mi >= 0`; an `Err` is
//! returned for a non-finite vehicle position, a bad team size or index, or a
//! [`Quadrature`] built for a different noise model.
//!
//! The parts: the grid and its kernel tables (`quadrature`), the scratch
//! (`scratch`), the batched predictions (`predict`), the entropy sums
//! (`entropy`), the single, pairwise and joint terms (`single`, `pair`, `joint`),
//! sessions that reuse work on one particle set (`session`), and the memo of
//! values (`memo`).

mod entropy;
mod joint;
pub mod memo;
mod pair;
mod predict;
pub mod quadrature;
mod scratch;
mod session;
mod single;
mod tail;

pub use memo::MiMemo;
pub use quadrature::Quadrature;
pub use scratch::MiScratch;
pub use session::MiSession;
pub use tail::Surprise;

/// Default work capacity of [`MiScratch`] (floats, 8 KiB): the fast single MI on up
/// to 661 bins, the fast pairwise term on a 64-bin pair grid at sigma = 0.1 (1 344,
/// [`Mi::pair_work_floats`]), the joint MI of three vehicles on 256 bins over up to
/// 426 particles.
pub const DEFAULT_WORK: usize = 2048;

/// Predictions a path computes per batch ([`Sensor::predict_all_for_mi`]): enough
/// for the batch to vectorize, and no per-particle array.
const CHUNK: usize = 64;

use crate::filter::ParticleFilter;
use crate::math;
use crate::sensor::{NoiseModel, Sensor};
use core::fmt;
use nalgebra::Vector2;
use pair::ring_window;

/// Why an MI evaluation was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MiError {
    /// The bin count must be in `4..=capacity`.
    InvalidBins {
        /// Bins asked for.
        requested: usize,
        /// The compile-time capacity.
        capacity: usize,
    },
    /// The [`Quadrature`] was tabulated for another noise model.
    QuadratureMismatch,
    /// A vehicle position is NaN or infinite.
    NonFinitePosition,
    /// A reading is NaN or infinite.
    NonFiniteMeasurement,
    /// Team size outside what the call supports (1..=3 for the joint MI, >= 1 otherwise).
    TeamSize,
    /// Vehicle index not in the team, or a pair of one vehicle with itself.
    VehicleIndex,
    /// The noise kernel spans more bins than a [`Quadrature`] tabulates
    /// (its `TAPS`): a larger table, a coarser grid or a narrower noise is needed.
    KernelTooWide {
        /// Taps the kernel needs, `R + 1`.
        taps: usize,
        /// The table's capacity.
        capacity: usize,
    },
    /// A grid too coarse for a censored model ([`NoiseModel::censor`]): it must
    /// hold at least 2 bins of returns and, beyond the censor, more bins than the
    /// kernel reaches.
    CensorGrid {
        /// Bins asked for.
        requested: usize,
    },
    /// The call does not take a noise model's "no return" outcome
    /// ([`NoiseModel::censor`]): the joint MI of three vehicles, or the surprise
    /// of a "no return" reading (which has no density to rank).
    Censored,
    /// The [`MiScratch`] work is too small for the call ([`Mi::single_work_floats`],
    /// [`Mi::pair_work_floats`], [`Mi::joint_work_floats`]).
    ScratchTooSmall {
        /// Floats the call needs.
        needed: usize,
        /// The compile-time work capacity.
        capacity: usize,
    },
}

impl fmt::Display for MiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::InvalidBins {
                requested,
                capacity,
            } => write!(
                f,
                "bin count {requested} is outside {}..={capacity}",
                quadrature::MIN_BINS
            ),
            Self::QuadratureMismatch => {
                f.write_str("quadrature was tabulated for a different noise model")
            }
            Self::NonFinitePosition => f.write_str("vehicle position is not finite"),
            Self::NonFiniteMeasurement => f.write_str("reading is not finite"),
            Self::TeamSize => f.write_str("team size not supported by this MI call"),
            Self::Censored => f.write_str("this MI call does not take a 'no return' outcome"),
            Self::CensorGrid { requested } => write!(
                f,
                "{requested} bins cannot hold the returns and the kernel's reach past the \
                 maximum range: use more bins"
            ),
            Self::VehicleIndex => f.write_str("vehicle index out of range or paired with itself"),
            Self::KernelTooWide { taps, capacity } => write!(
                f,
                "the noise kernel needs {taps} taps on this grid, capacity is {capacity}"
            ),
            Self::ScratchTooSmall { needed, capacity } => write!(
                f,
                "the MI call needs {needed} floats of scratch work, capacity is {capacity}"
            ),
        }
    }
}

impl core::error::Error for MiError {}

/// Which quadrature path to take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MiMethod {
    /// Kernel evaluated for every particle at every bin.
    Direct,
    /// Binned deposit and convolution with the tabulated kernel.
    #[default]
    Fast,
}

/// An MI value with the two entropies it is the difference of (nats).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MiResult {
    /// `max(0, h_z - h_z_given_theta)`.
    pub mi: f32,
    /// Entropy of the predicted measurement(s), `H(z)` (joint for several vehicles).
    pub h_z: f32,
    /// `H(z | theta)`, the expected entropy of the sensor noise.
    pub h_z_given_theta: f32,
}

impl MiResult {
    fn new(h_z: f32, h_z_given_theta: f32) -> Self {
        Self {
            mi: (h_z - h_z_given_theta).max(0.0),
            h_z,
            h_z_given_theta,
        }
    }
}

/// The MI engine for one sensor model (shared by the team) on one grid.
#[derive(Debug, Clone, Copy)]
pub struct Mi<'a, S: Sensor, const QMAX: usize, const TAPS: usize = QMAX> {
    sensor: &'a S,
    quad: &'a Quadrature<QMAX, TAPS>,
    pair_quad: &'a Quadrature<QMAX, TAPS>,
    method: MiMethod,
}

impl<'a, S: Sensor, const QMAX: usize, const TAPS: usize> Mi<'a, S, QMAX, TAPS> {
    /// An engine; `Err(QuadratureMismatch)` if `quad` was built for another noise model.
    pub fn new(
        sensor: &'a S,
        quad: &'a Quadrature<QMAX, TAPS>,
        method: MiMethod,
    ) -> Result<Self, MiError> {
        Self::with_pair_grid(sensor, quad, quad, method)
    }

    /// An engine whose fast pairwise path sweeps the coarser grid `pair_quad`.
    ///
    /// The 2-D density is smooth on the scale of sigma and the sweep costs
    /// O(N + Q^2 R), so a planner may trade accuracy for speed here. At sigma =
    /// 0.1 a 64-bin pair grid has a quarter of the rows and of the kernel taps of
    /// the 256-bin one. Its error against the exact value, measured over random
    /// clouds by the accuracy tests (`tests/tests/mi_accuracy.rs`), is up to 1.5e-3
    /// nats for the wrapped model (4.7e-3 with clutter eps = 0.2). For the bounded
    /// model it is up to 3.1e-2 nats when both vehicles see the cloud within a few
    /// sigma of bearing +-pi: there the grid is too coarse for the end correction,
    /// and the direct sum on the same grid errs 2.9e-2. 256 bins keep it below
    /// 5e-4.
    /// The direct path, the single MI and the joint MI of three vehicles keep
    /// `quad`; the joint MI of two is the pairwise term, on `pair_quad`.
    pub fn with_pair_grid(
        sensor: &'a S,
        quad: &'a Quadrature<QMAX, TAPS>,
        pair_quad: &'a Quadrature<QMAX, TAPS>,
        method: MiMethod,
    ) -> Result<Self, MiError> {
        if !quad.matches(sensor.noise()) || !pair_quad.matches(sensor.noise()) {
            return Err(MiError::QuadratureMismatch);
        }
        Ok(Self {
            sensor,
            quad,
            pair_quad,
            method,
        })
    }

    /// The path this engine takes.
    pub fn method(&self) -> MiMethod {
        self.method
    }

    /// Floats of [`MiScratch`] work [`Self::single`] needs: `3 Q + 64` on the fast
    /// path (deposit, variance, densities and a prediction batch), `Q + 64` on the
    /// direct one.
    pub fn single_work_floats(&self) -> usize {
        let q = self.quad.bins();
        match self.method {
            MiMethod::Fast => 3 * q + CHUNK,
            MiMethod::Direct => q + CHUNK,
        }
    }

    /// Floats of [`MiScratch`] work [`Self::pair`] needs. Fast: `(H + 8) Q` for the
    /// Q bins of the pair grid, with H = min(2 R + 1, Q) pending rows (R the kernel
    /// half-width), the two marginals, a bin's two densities and its two deposits
    /// (the prediction batches reuse the deposits' floats). Direct: `Q + 128` on
    /// the single grid (a row of cells and two prediction batches).
    pub fn pair_work_floats(&self) -> usize {
        match self.method {
            MiMethod::Fast => {
                let quad = self.pair_quad;
                let (q, r) = (quad.bins(), quad.radius());
                let (before, after) = ring_window(q, r, quad.domain().periodic);
                ((before + after + 1).min(q) + 8) * q
            }
            MiMethod::Direct => self.quad.bins() + 2 * CHUNK,
        }
    }

    /// Floats of [`MiScratch`] work [`Self::joint`] of `team` vehicles over
    /// `particles` particles needs: the single MI's for one, the pair's for two,
    /// `3 n + 3 Q` for three (their predictions and one cell's deposit); 0 for a
    /// team size the call rejects anyway.
    pub fn joint_work_floats(&self, team: usize, particles: usize) -> usize {
        match team {
            1 => self.single_work_floats(),
            2 => self.pair_work_floats(),
            3 => 3 * particles + 3 * self.quad.bins(),
            _ => 0,
        }
    }

    /// Single-vehicle MI `I(z; theta)` for a vehicle measuring from `at` (Eq. 19).
    pub fn single<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> Result<MiResult, MiError> {
        self.session(filter, scratch).single(at)
    }

    /// [`Self::single`] within a session (see [`Self::pair_in`]).
    fn single_in<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> Result<MiResult, MiError> {
        check_position(&at)?;
        check_work::<W>(self.single_work_floats())?;
        Ok(match self.method {
            MiMethod::Fast => self.single_fast(filter, &at, scratch),
            MiMethod::Direct => self.single_direct(filter, &at, scratch),
        })
    }

    /// Pairwise MI `I(z_i, z_j; theta)` for vehicles at `a` and `b`; `h_z` is the joint
    /// entropy `H(z_i, z_j)`.
    pub fn pair<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: Vector2<f32>,
        b: Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> Result<MiResult, MiError> {
        self.session(filter, scratch).pair(a, b)
    }

    /// [`Self::pair`], reusing the pairwise side the scratch holds: only sound
    /// while `filter` is the one it was computed on, which an [`MiSession`]
    /// guarantees.
    fn pair_in<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: Vector2<f32>,
        b: Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> Result<MiResult, MiError> {
        check_position(&a)?;
        check_position(&b)?;
        check_work::<W>(self.pair_work_floats())?;
        Ok(match self.method {
            MiMethod::Fast => self.pair_fast(filter, &a, &b, scratch),
            MiMethod::Direct => self.pair_direct(filter, &a, &b, scratch),
        })
    }

    /// The pairwise objective `V_p` of vehicle `i` in a team at `team` (Eq. 21). For a
    /// team of one it is the single MI.
    pub fn pairwise_objective<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        team: &[Vector2<f32>],
        i: usize,
        scratch: &mut MiScratch<N, W>,
    ) -> Result<f32, MiError> {
        if team.is_empty() {
            return Err(MiError::TeamSize);
        }
        let own = *team.get(i).ok_or(MiError::VehicleIndex)?;
        for x in team {
            check_position(x)?;
        }
        let mut session = self.session(filter, scratch);
        let single = session.single(own)?.mi;
        let n = team.len();
        if n == 1 {
            return Ok(single);
        }
        let mut v = -((n - 2) as f32) * single;
        for (j, other) in team.iter().enumerate() {
            if j != i {
                v += session.pair(own, *other)?.mi;
            }
        }
        Ok(v)
    }

    /// The joint MI `I(z_1, ..., z_n; theta)` of a team of 1 to 3 vehicles on the
    /// Q^n grid (Eq. 11 with Eqs. 15-18). For n = 3 the fast path is exact in the
    /// first two measurements and binned in the third: O(Q^2 (N + Q R)).
    pub fn joint<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        team: &[Vector2<f32>],
        scratch: &mut MiScratch<N, W>,
    ) -> Result<MiResult, MiError> {
        self.session(filter, scratch).joint(team)
    }

    /// [`Self::joint`] within a session (see [`Self::pair_in`]).
    fn joint_in<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        team: &[Vector2<f32>],
        scratch: &mut MiScratch<N, W>,
    ) -> Result<MiResult, MiError> {
        for x in team {
            check_position(x)?;
        }
        match team {
            [a] => self.single_in(filter, *a, scratch),
            [a, b] => self.pair_in(filter, *a, *b, scratch),
            [a, b, c] => {
                if self.noise().censor().is_some() {
                    return Err(MiError::Censored);
                }
                check_work::<W>(self.joint_work_floats(3, filter.len()))?;
                Ok(self.joint3(filter, [a, b, c], scratch))
            }
            _ => Err(MiError::TeamSize),
        }
    }

    fn noise(&self) -> &S::Noise {
        self.sensor.noise()
    }

    /// `p(z | psi)` split as in the noise model: the peak at bin centre `q`.
    #[inline]
    fn peak_at(&self, q: usize, psi: f32) -> f32 {
        let noise = self.noise();
        noise.peak(noise.offset(self.quad.center(q), psi))
    }

    /// Full density `p(z_q | psi)`.
    #[inline]
    fn density_at(&self, q: usize, psi: f32) -> f32 {
        self.peak_at(q, psi) + self.noise().floor(psi)
    }
}

/// `Err(ScratchTooSmall)` when a call needs more than the `W` work floats.
fn check_work<const W: usize>(needed: usize) -> Result<(), MiError> {
    if needed > W {
        Err(MiError::ScratchTooSmall {
            needed,
            capacity: W,
        })
    } else {
        Ok(())
    }
}

/// `s.split_at_mut(n)`, or all of `s` and nothing if it is shorter than `n`
/// (callers size their scratch so it never is): a split without a panic path.
fn split_mut(s: &mut [f32], n: usize) -> (&mut [f32], &mut [f32]) {
    let n = n.min(s.len());
    s.split_at_mut(n)
}

/// The first `n` floats of `s` (all of `s` if it is shorter; callers size their
/// scratch so it never is).
fn cut(s: &[f32], n: usize) -> &[f32] {
    &s[..n.min(s.len())]
}

fn check_position(x: &Vector2<f32>) -> Result<(), MiError> {
    if x.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(MiError::NonFinitePosition)
    }
}

/// The entropy `-sum_k w_k ln w_k` of the particle weights: an upper bound (up to
/// quadrature error) on any MI the set can carry, since theta takes N values.
pub fn weight_entropy<const N: usize, const D: usize>(filter: &ParticleFilter<N, D>) -> f32 {
    filter
        .weights()
        .iter()
        .map(|&w| if w > 0.0 { -w * math::ln(w) } else { 0.0 })
        .sum()
}

#[cfg(test)]
mod tests;
