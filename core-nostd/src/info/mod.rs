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
//! needs 3 N + 3 Q. The fast path deposits
//! predictions on the grid by linear (cloud-in-cell) weights with a curvature
//! correction and convolves with the tabulated kernel (see [`quadrature`]). Every
//! path predicts with [`Sensor::predict_for_mi`], in batches of 64 as it goes
//! ([`Sensor::predict_all_for_mi`]; the bearing sensor's is a
//! branch-free polynomial arctangent within 2.5e-7 rad of `atan2`, which
//! vectorizes), so no path but the joint MI of three holds a prediction per
//! particle, and the convolution runs offset by offset over all output bins,
//! which vectorizes too while each bin sums in one fixed order on every target.
//! The weights are the filter's own (it keeps them linear).
//! The fast pairwise path is the same on both axes, a 2-D cloud-in-cell deposit
//! convolved with the product kernel, but it never holds the Q x Q grid: each
//! particle's two grid coordinates are packed in 16 bits each
//! ([`Quadrature::pack`], within 1e-3 sigma of the prediction at the paper's
//! sigma, 1.5e-7 nats of entropy), the particles are
//! counting-sorted by their first bearing bin, each bin's deposit along the second
//! axis takes the upper linear first-axis weight of the bin below's particles and
//! the lower one of its own (on a periodic domain the bins within reach of
//! the seam are visited twice, once on each side), the bin's densities along the second axis
//! are computed once and scattered into the at most 2 R + 1 pending rows within the
//! kernel's reach (the ring), and a row's entropy is summed as soon as its last bin
//! is in. Its error budget is the 1-D one on each axis.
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
//! Invariants: results are finite for finite inputs; `mi >= 0`; an `Err` is
//! returned for a non-finite vehicle position, a bad team size or index, or a
//! [`Quadrature`] built for a different noise model.

pub mod memo;
pub mod quadrature;

pub use memo::MiMemo;
pub use quadrature::Quadrature;

/// Default work capacity of [`MiScratch`] (floats, 8 KiB): the fast single MI on up
/// to 661 bins, the fast pairwise term on a 64-bin pair grid at sigma = 0.1 (1 344,
/// [`Mi::pair_work_floats`]), the joint MI of three vehicles on 256 bins over up to
/// 426 particles.
pub const DEFAULT_WORK: usize = 2048;

/// Predictions a path computes per batch ([`Sensor::predict_all_for_mi`]): enough
/// for the batch to vectorize, and no per-particle array.
const CHUNK: usize = 64;

use crate::filter::{FilterScratch, ParticleFilter};
use crate::math;
use crate::sensor::{NoiseModel, Sensor};
use core::fmt;
use nalgebra::Vector2;
use quadrature::Deposit;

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
            Self::TeamSize => f.write_str("team size not supported by this MI call"),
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

/// Working memory for MI evaluations over up to N particles: `6 N + 4 W + 20`
/// bytes for an even N (2 more of padding for an odd one).
///
/// Per particle it holds only what the fast pairwise path keeps between calls (the
/// first vehicle's packed grid coordinates and sort order, 6 bytes, in the arrays
/// the filter works in between evaluations); the weights are the filter's own, and
/// every prediction is computed in batches of [`CHUNK`] as it is used. The `W`
/// work floats are carved per call: what each path needs is
/// [`Mi::single_work_floats`], [`Mi::pair_work_floats`] and
/// [`Mi::joint_work_floats`], and a call that needs more is an `Err`
/// ([`MiError::ScratchTooSmall`]), never a truncation.
#[derive(Debug, Clone)]
pub struct MiScratch<const N: usize, const W: usize = DEFAULT_WORK> {
    /// The fast pairwise side: `words` hold each particle's packed a-coordinate in
    /// the low half and b-coordinate in the high half, `counts` the particles of
    /// non-zero weight sorted by a-bin.
    shared: FilterScratch<N>,
    /// Per-bin arrays, prediction batches and the joint MI's predictions.
    work: [f32; W],
    /// Whose first-vehicle side of the fast pairwise path `shared` holds (only ever
    /// set inside an [`MiSession`], whose filter cannot change).
    side: Option<PairSide>,
}

/// The first vehicle's half of the fast pairwise path, held in [`MiScratch`]: the
/// position it was computed for (f32 bits), the particles of non-zero weight and
/// `sum_k w_k c(psi_a,k)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PairSide {
    key: [u32; 2],
    h_a: f32,
    /// At most N, which the u16 `order` indices already bound.
    m: u16,
}

impl<const N: usize, const W: usize> MiScratch<N, W> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self {
            shared: FilterScratch::new(),
            work: [0.0; W],
            side: None,
        }
    }

    /// The filter's scratch, carved from this one: an agent fuses and plans at
    /// different times, so one set of arrays serves both (saving `6 N` bytes).
    /// Whatever an MI session had kept here is forgotten.
    pub fn filter_scratch(&mut self) -> &mut FilterScratch<N> {
        self.side = None;
        &mut self.shared
    }
}

impl<const N: usize, const W: usize> Default for MiScratch<N, W> {
    fn default() -> Self {
        Self::new()
    }
}

/// Densities below this add nothing an f32 entropy can hold: a cell of density p
/// contributes `-p ln p <= 2.8e-11` per unit area, at most 1.1e-9 nats over the
/// whole (2 pi)^2 pair domain, far below the 3.6e-7 nats an f32 `H(z)` of ~6 nats
/// resolves. Skipping their `ln` saves most of the pairwise grid's (where the
/// bounded model's floor leaves most cells at ~1e-20).
const NEGLIGIBLE_DENSITY: f32 = 1e-12;

/// `-p ln p` for the entropy sums; 0 for p below [`NEGLIGIBLE_DENSITY`] (including
/// p <= 0: the corrected fast kernel can dip a hair below 0 in far tails, where the
/// true density is ~0 too).
#[inline]
fn neg_p_ln_p(p: f32) -> f32 {
    if p > NEGLIGIBLE_DENSITY {
        -p * math::ln(p)
    } else {
        0.0
    }
}

/// The midpoint rule along one axis of the grid, fed bin values in order.
///
/// Summation is compensated (Kahan), so Q^2 or Q^3 cells lose no accuracy to f32
/// rounding. On a bounded domain the integrand `-p ln p` need not vanish at the
/// ends, where the midpoint rule errs by `-(h^2/24) (F'(hi) - F'(lo))`; that term
/// is added back with F' from a quadratic through the three end bins (the
/// Euler-Maclaurin end correction). That estimate needs F smooth over three bins,
/// so it is applied only on grids with `h <= 0.3 sigma`
/// ([`Quadrature::end_corrected`]): there it removes ~85% of the end error (at
/// sigma = 0.1, Q = 256 the worst one-vehicle error drops from 1.15e-3 to 2e-4
/// nats); on coarser grids it can overshoot, and is skipped. A periodic domain
/// needs no correction.
struct AxisSum {
    sum: f32,
    comp: f32,
    first: [f32; 3],
    last: [f32; 3],
    count: usize,
}

impl AxisSum {
    fn new() -> Self {
        Self {
            sum: 0.0,
            comp: 0.0,
            first: [0.0; 3],
            last: [0.0; 3],
            count: 0,
        }
    }

    #[inline]
    fn push(&mut self, v: f32) {
        let y = v - self.comp;
        let t = self.sum + y;
        self.comp = (t - self.sum) - y;
        self.sum = t;
        if self.count < 3 {
            self.first[self.count] = v;
        }
        self.last = [self.last[1], self.last[2], v];
        self.count += 1;
    }

    /// The integral over the axis for bin width `h`, end-corrected if `correct`.
    fn integral(&self, h: f32, correct: bool) -> f32 {
        if !correct || self.count < 6 {
            return self.sum * h;
        }
        let [f0, f1, f2] = self.first;
        let [g2, g1, g0] = self.last;
        let end = (2.0 * g0 - 3.0 * g1 + g2) + (2.0 * f0 - 3.0 * f1 + f2);
        (self.sum + end / 24.0) * h
    }
}

/// Lanes of [`row_integral`]'s sum.
const LANES: usize = 8;

/// [`AxisSum`]'s integral of one grid row of cell values, summed in [`LANES`]
/// independent lanes instead of one compensated chain: a row of Q <= 256 cells
/// loses at most ~Q / LANES roundings per lane, and the lanes run in parallel
/// (the compensated chain's latency dominated the pairwise sweep). The rows'
/// integrals are still summed by an [`AxisSum`].
fn row_integral(values: &[f32], h: f32, correct: bool) -> f32 {
    let mut lanes = [0.0f32; LANES];
    let chunks = values.chunks_exact(LANES);
    let tail: f32 = chunks.remainder().iter().sum();
    for chunk in chunks {
        for (l, &v) in lanes.iter_mut().zip(chunk) {
            *l += v;
        }
    }
    let sum = ((lanes[0] + lanes[4]) + (lanes[1] + lanes[5]))
        + ((lanes[2] + lanes[6]) + (lanes[3] + lanes[7]))
        + tail;
    match (values, correct) {
        // The pattern needs six cells, as AxisSum's correction does.
        ([f0, f1, f2, .., g2, g1, g0], true) => {
            let end = (2.0 * g0 - 3.0 * g1 + g2) + (2.0 * f0 - 3.0 * f1 + f2);
            (sum + end / 24.0) * h
        }
        _ => sum * h,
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
    /// O(N + Q^2 R), so a planner may trade accuracy for speed here: at sigma =
    /// 0.1 a 64-bin pair grid has a quarter of the rows and of the kernel taps of
    /// the 256-bin one, and its error against the exact value, measured over random
    /// clouds by the accuracy tests (`tests/tests/mi_accuracy.rs`), is up to 1.5e-3
    /// nats for the wrapped model (4.7e-3 with clutter eps = 0.2) and up to 3.1e-2
    /// nats for the bounded model when both vehicles see the cloud within a few
    /// sigma of bearing +-pi (where the grid is too coarse for the end correction,
    /// and the direct sum on the same grid errs 2.9e-2); 256 bins keep it below
    /// 2.2e-4.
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

    /// A session of evaluations on `filter`, which it keeps borrowed: while the
    /// particles cannot change, the fast pairwise path computes each first-vehicle
    /// side once and reuses it for every pair with the same first position (the
    /// planner's pattern: its own position fixed while a teammate's moves).
    pub fn session<'s, const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &'s ParticleFilter<N, D>,
        scratch: &'s mut MiScratch<N, W>,
    ) -> MiSession<'a, 's, S, N, D, QMAX, TAPS, W> {
        // The scratch may hold another filter's side.
        scratch.side = None;
        MiSession {
            // Field by field: `Mi` is `Copy` only for a `Copy` sensor.
            mi: Mi {
                sensor: self.sensor,
                quad: self.quad,
                pair_quad: self.pair_quad,
                method: self.method,
            },
            filter,
            scratch,
        }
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

    fn single_fast<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let quad = self.quad;
        let noise = self.noise();
        let q = quad.bins();
        let (mass, rest) = split_mut(&mut scratch.work, q);
        let (var, rest) = split_mut(rest, q);
        let (density, rest) = split_mut(rest, q);
        let batch = split_mut(rest, CHUNK).0;
        let mut dep = Deposit::new(mass, var);
        let (mut floor, mut h_cond) = (0.0f32, 0.0f32);
        for_each_prediction(self.sensor, at, filter, batch, |w, psi| {
            dep.put(quad, psi, w);
            let (f, c) = noise.floor_and_entropy(psi);
            floor += w * f;
            h_cond += w * c;
        });
        // Outside the deposit's reach the density is the floor alone.
        let (lo, hi) = dep.support(quad).unwrap_or((1, 0));
        let density = density.get_mut(lo..=hi).unwrap_or(&mut []);
        dep.convolve_into(quad, lo, density);
        let floor_only = neg_p_ln_p(floor);
        let mut sum = AxisSum::new();
        for b in 0..q {
            sum.push(match b.checked_sub(lo).and_then(|i| density.get(i)) {
                Some(&d) => neg_p_ln_p(floor + d),
                None => floor_only,
            });
        }
        let correct = quad.end_corrected();
        MiResult::new(sum.integral(quad.bin_width(), correct), h_cond)
    }

    fn single_direct<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let noise = self.noise();
        let q = self.quad.bins();
        let (density, rest) = split_mut(&mut scratch.work, q);
        let batch = split_mut(rest, CHUNK).0;
        density.fill(0.0);
        let (mut floor, mut h_cond) = (0.0f32, 0.0f32);
        for_each_prediction(self.sensor, at, filter, batch, |w, psi| {
            floor += w * noise.floor(psi);
            h_cond += w * noise.conditional_entropy(psi);
            for (b, d) in density.iter_mut().enumerate() {
                *d += w * self.peak_at(b, psi);
            }
        });
        let mut sum = AxisSum::new();
        for &p in density.iter() {
            sum.push(neg_p_ln_p(floor + p));
        }
        let correct = self.quad.end_corrected();
        MiResult::new(sum.integral(self.quad.bin_width(), correct), h_cond)
    }

    fn pair_direct<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        b: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let noise = self.noise();
        let q = self.quad.bins();
        let (cells, rest) = split_mut(&mut scratch.work, q);
        let (batch_a, rest) = split_mut(rest, CHUNK);
        let batch_b = split_mut(rest, CHUNK).0;
        // The predictions are made again for each row: O(N Q) of them against the
        // O(N Q^2) kernel evaluations, and no per-particle array.
        let mut h_cond = 0.0f32;
        for_each_pair_prediction(
            self.sensor,
            [a, b],
            filter,
            [batch_a, batch_b],
            |w, pa, pb| {
                h_cond += w * (noise.conditional_entropy(pa) + noise.conditional_entropy(pb));
            },
        );
        let (hw, correct) = (self.quad.bin_width(), self.quad.end_corrected());
        let mut rows = AxisSum::new();
        for qa in 0..q {
            cells.fill(0.0);
            let mut row_floor = 0.0f32;
            for_each_pair_prediction(
                self.sensor,
                [a, b],
                filter,
                [batch_a, batch_b],
                |w, pa, pb| {
                    let r = w * self.density_at(qa, pa);
                    row_floor += r * noise.floor(pb);
                    for (qb, cell) in cells.iter_mut().enumerate() {
                        *cell += r * self.peak_at(qb, pb);
                    }
                },
            );
            let mut row = AxisSum::new();
            for &p in cells.iter() {
                row.push(neg_p_ln_p(row_floor + p));
            }
            rows.push(row.integral(hw, correct));
        }
        MiResult::new(rows.integral(hw, correct), h_cond)
    }

    /// The first vehicle's side of the fast pairwise path from `a`, kept in `scratch`
    /// ([`PairSide`]): each particle's packed a-coordinate (in the low half of its
    /// word) and the particles of non-zero weight counting-sorted by a-bin (stable,
    /// so each bin keeps particle order). Skipped when the scratch already holds the
    /// side of these exact position bits (a session keeps the filter borrowed, so
    /// the particles are the same).
    fn fill_pair_side<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> PairSide {
        let key = [a[0].to_bits(), a[1].to_bits()];
        if let Some(side) = scratch.side.filter(|s| s.key == key) {
            return side;
        }
        let quad = self.pair_quad;
        let noise = self.noise();
        let MiScratch {
            shared:
                FilterScratch {
                    words,
                    counts: order,
                },
            work,
            ..
        } = scratch;
        let weights = filter.weights();
        let mut h_a = 0.0f32;
        let batch = split_mut(work, CHUNK).0;
        for_each_prediction_and_word(self.sensor, a, filter, batch, words, |w, pa, word| {
            h_a += w * noise.conditional_entropy(pa);
            *word = u32::from(quad.pack(quad.coordinate(pa)));
        });

        // Counting sort by key (`Quadrature::packed_key`): `slots[k]` counts key k,
        // then is where its run starts, then its fill cursor (integers below 2^24
        // are exact in f32).
        let slots = split_mut(work, quad.bins() + 1).0;
        slots.fill(0.0);
        let live = || {
            weights
                .iter()
                .zip(words.iter())
                .enumerate()
                .filter(|(_, (&w, _))| w > 0.0)
                .map(|(i, (_, &word))| (i, quad.packed_key(word as u16)))
        };
        for (_, k) in live() {
            if let Some(s) = slots.get_mut(k) {
                *s += 1.0;
            }
        }
        let mut m = 0.0f32;
        for s in slots.iter_mut() {
            let count = *s;
            *s = m;
            m += count;
        }
        for (i, k) in live() {
            // Keys are at most Q and each particle gets its own slot below m <= n.
            if let Some(s) = slots.get_mut(k) {
                if let Some(o) = order.get_mut(*s as usize) {
                    *o = i as u16;
                }
                *s += 1.0;
            }
        }
        let side = PairSide {
            key,
            h_a,
            m: m as u16,
        };
        scratch.side = Some(side);
        side
    }

    fn pair_fast<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        b: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let PairSide { m, h_a, .. } = self.fill_pair_side(filter, a, scratch);
        let quad = self.pair_quad;
        let noise = self.noise();
        let (q, r) = (quad.bins(), quad.radius());
        let periodic = quad.domain().periodic;
        let (before, after) = ring_window(q, r, periodic);
        let height = (before + after + 1).min(q);
        let MiScratch {
            shared:
                FilterScratch {
                    words,
                    counts: order,
                },
            work,
            ..
        } = scratch;
        let weights = filter.weights();
        // The work holds `pair_work_floats` = (H + 8) Q floats (checked by the caller).
        let (marg_a, rest) = split_mut(work, q);
        let (marg_b, rest) = split_mut(rest, q);
        let (dm, rest) = split_mut(rest, q);
        let (dv, rest) = split_mut(rest, q);
        let (rows, rest) = split_mut(rest, height * q);
        let bank = split_mut(rest, 4 * q).0;

        // p(z_a, z_b) = S(a, b) + A(a) + B(b) + C, splitting each density into peak
        // and floor: S = sum w g g, A = sum w f_b g_a, B = sum w f_a g_b, C = sum w f_a f_b.
        // Pass 1: the separable terms, the b half of H(z | theta) (the side holds the
        // a half) and each particle's packed b coordinate, into its word's high half.
        // f_a is the floor at the packed a-coordinate, as every term here sees it.
        let (mut h_b, mut c) = (0.0f32, 0.0f32);
        {
            let mut dep_a = Deposit::new(&mut *dm, &mut *dv);
            let (mb, rest) = split_mut(bank, q);
            let (vb, batch) = split_mut(rest, q);
            let mut dep_b = Deposit::new(mb, vb);
            for_each_prediction_and_word(self.sensor, b, filter, batch, words, |w, pb, word| {
                let xa = *word as u16;
                let (fb, cb) = noise.floor_and_entropy(pb);
                let wfa = w * noise.floor(quad.packed_measurement(xa));
                h_b += w * cb;
                c += wfa * fb;
                dep_a.put_packed(quad, xa, w * fb);
                let xb = quad.pack(quad.coordinate(pb));
                dep_b.put_packed(quad, xb, wfa);
                *word = u32::from(xa) | u32::from(xb) << 16;
            });
            dep_a.convolve_into(quad, 0, marg_a);
            dep_b.convolve_into(quad, 0, marg_b);
        }
        let h_cond = h_a + h_b;
        let words: &[u32] = words;
        // The sorted particles, and the run of those whose a-key is k.
        let sorted = order.get(..usize::from(m)).unwrap_or(&[]);
        let key_of = |i: u16| {
            words
                .get(usize::from(i))
                .map_or(0, |&word| quad.packed_key(word as u16))
        };
        let mut runs = Runs::new(sorted);
        // The key of a-bin s: j + 1 on a bounded Z (bins -1 to Q - 1 hold
        // particles), s mod Q on a periodic one.
        let key_of_bin = |s: isize| {
            if periodic {
                Some(s.rem_euclid((q as isize).max(1)) as usize)
            } else if (-1..q as isize).contains(&s) {
                Some((s + 1) as usize)
            } else {
                None
            }
        };

        // Pass 2, bin by bin along a: bin s's deposit along b takes the upper linear
        // a-weight of each particle of bin s - 1, then the lower one of each of bin
        // s (with the a-variance share as in the 1-D path, in a second deposit); its b
        // densities are computed once and scattered into the pending rows within R
        // (a ring of H rows), and a row's entropy is summed once its last bin is in.
        rows.fill(0.0);
        let (mut dep, mut dep_var) = deposit_pair(bank, q);
        let taps = quad.kernel_taps();
        let (hw, correct) = (quad.bin_width(), quad.end_corrected());
        let mut out = AxisSum::new();
        let mut closed = 0usize;
        let mut close = |qa: usize, rows: &mut [f32]| {
            // Row qa of the ring and its marginal: there for every qa < Q.
            // H >= 1 (Q >= MIN_BINS); `max` spares the division-by-zero path.
            let from = (qa % height.max(1)) * q;
            let (Some(row), Some(&ma)) = (rows.get_mut(from..from + q), marg_a.get(qa)) else {
                return;
            };
            let base = ma + c;
            for (v, &mb) in row.iter_mut().zip(cut(&marg_b[..], q)) {
                *v = neg_p_ln_p(*v + base + mb);
            }
            out.push(row_integral(row, hw, correct));
            row.fill(0.0);
        };
        // A periodic Z starts R bins early, so the rows of the first bins have every
        // bin within reach before they close.
        let (first, last) = if periodic {
            (-(before as isize), (q - 1 + after) as isize)
        } else {
            (-1, q as isize)
        };
        for s in first..=last {
            for (bin, upper) in [(s - 1, true), (s, false)] {
                let Some(k) = key_of_bin(bin) else {
                    continue;
                };
                for &i in runs.get(k, key_of) {
                    let i = usize::from(i);
                    // Sorted particle indices, each below n <= N.
                    let (Some(&w), Some(&word)) = (weights.get(i), words.get(i)) else {
                        continue;
                    };
                    let fa = quad.unpack_split(word as u16).1;
                    let ga = fa * (1.0 - fa);
                    let wa = if upper { fa * w } else { (1.0 - fa) * w };
                    let (j, fb) = quad.unpack_split((word >> 16) as u16);
                    Deposit::put_split_each(
                        [&mut dep, &mut dep_var],
                        q,
                        periodic,
                        (j, fb, fb * (1.0 - fb)),
                        [wa, wa * ga],
                    );
                }
            }
            let lo = (s - after as isize).max(0);
            let hi = (s + before as isize).min(q as isize - 1);
            if lo <= hi {
                // The bin's b densities once, then each pending row takes its kernel
                // share of them as one contiguous run.
                let support = dep.support(quad);
                let densities = support
                    .and_then(|(b0, b1)| Some((b0, dm.get_mut(b0..=b1)?, dv.get_mut(b0..=b1)?)));
                if let Some((b0, dm, dv)) = densities {
                    dep.convolve_into(quad, b0, dm);
                    dep_var.convolve_into(quad, b0, dv);
                    for qa in lo as usize..=hi as usize {
                        let t = (qa as isize - s).unsigned_abs();
                        let from = (qa % height.max(1)) * q + b0;
                        // qa, qb < Q and t <= R: all there.
                        let (Some(row), Some(&[p, cv])) =
                            (rows.get_mut(from..from + dm.len()), taps.get(t))
                        else {
                            continue;
                        };
                        for (r, (&m, &v)) in row.iter_mut().zip(dm.iter().zip(dv.iter())) {
                            *r += p * m - cv * v;
                        }
                    }
                }
            }
            // Rows whose window [qa - R, qa + after] is now all in.
            while closed < q && (closed + after) as isize <= s {
                close(closed, rows);
                closed += 1;
            }
            dep.clear();
            dep_var.clear();
        }
        while closed < q {
            close(closed, rows);
            closed += 1;
        }
        MiResult::new(out.integral(hw, correct), h_cond)
    }

    fn joint3<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: [&Vector2<f32>; 3],
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let quad = self.quad;
        let noise = self.noise();
        let q = quad.bins();
        let (states, w) = (filter.states(), filter.weights());
        let n = states.len();
        // The work holds `joint_work_floats(3, n)` = 3 n + 3 Q floats (checked by the caller).
        let (p0, rest) = split_mut(&mut scratch.work, n);
        let (p1, rest) = split_mut(rest, n);
        let (p2, rest) = split_mut(rest, n);
        let (mass, rest) = split_mut(rest, q);
        let (var, rest) = split_mut(rest, q);
        let density = split_mut(rest, q).0;
        for (p, x) in [&mut *p0, &mut *p1, &mut *p2].into_iter().zip(at) {
            self.sensor.predict_all_for_mi(x, states, p);
        }
        let (p0, p1, p2) = (&*p0, &*p1, &*p2);
        let h_cond: f32 = w
            .iter()
            .zip(p0.iter().zip(p1.iter().zip(p2.iter())))
            .filter(|(&wk, _)| wk > 0.0)
            .map(|(&wk, (&a, (&b, &c)))| {
                wk * (noise.conditional_entropy(a)
                    + noise.conditional_entropy(b)
                    + noise.conditional_entropy(c))
            })
            .sum();
        let (hw, correct) = (quad.bin_width(), quad.end_corrected());
        let mut planes = AxisSum::new();
        for qa in 0..q {
            let mut rows = AxisSum::new();
            for qb in 0..q {
                let mut cells = AxisSum::new();
                // Particle k's (w, psi_0, psi_1, psi_2), zipped: no index to check;
                // particles of zero weight add nothing.
                let particles = w
                    .iter()
                    .zip(p0.iter())
                    .zip(p1.iter())
                    .zip(p2.iter())
                    .filter(|(((&wk, _), _), _)| wk > 0.0);
                let v =
                    |wk: f32, a: f32, b: f32| wk * self.density_at(qa, a) * self.density_at(qb, b);
                match self.method {
                    MiMethod::Fast => {
                        let mut dep = Deposit::new(&mut *mass, &mut *var);
                        let mut floor = 0.0f32;
                        for (((&wk, &a), &b), &pc) in particles {
                            let vk = v(wk, a, b);
                            if vk > 0.0 {
                                dep.put(quad, pc, vk);
                                floor += vk * noise.floor(pc);
                            }
                        }
                        dep.convolve_into(quad, 0, density);
                        for &d in density.iter() {
                            cells.push(neg_p_ln_p(floor + d));
                        }
                    }
                    MiMethod::Direct => {
                        for qc in 0..q {
                            let p: f32 = particles
                                .clone()
                                .map(|(((&wk, &a), &b), &pc)| v(wk, a, b) * self.density_at(qc, pc))
                                .sum();
                            cells.push(neg_p_ln_p(p));
                        }
                    }
                }
                rows.push(cells.integral(hw, correct));
            }
            planes.push(rows.integral(hw, correct));
        }
        MiResult::new(planes.integral(hw, correct), h_cond)
    }
}

/// The runs of one key in the pairwise sweep's sorted particles. The sweep asks for
/// keys in increasing order, each twice in a row (as bin s - 1's and as bin s's),
/// but where a periodic domain wraps: a run then starts where the one before it
/// ended and is scanned to its end, and any other key is found by bisection.
struct Runs<'a> {
    sorted: &'a [u16],
    /// The last key asked for and its run.
    last: Option<(usize, usize, usize)>,
}

impl<'a> Runs<'a> {
    fn new(sorted: &'a [u16]) -> Self {
        Self { sorted, last: None }
    }

    /// The particles of key `k` (`key_of` gives a particle's).
    fn get(&mut self, k: usize, key_of: impl Fn(u16) -> usize) -> &'a [u16] {
        let sorted = self.sorted;
        let (lo, hi) = match self.last {
            Some((last, lo, hi)) if last == k => (lo, hi),
            Some((last, _, end)) if last + 1 == k => {
                let len = sorted
                    .get(end..)
                    .unwrap_or(&[])
                    .iter()
                    .take_while(|&&i| key_of(i) == k)
                    .count();
                (end, end + len)
            }
            _ => (
                sorted.partition_point(|&i| key_of(i) < k),
                sorted.partition_point(|&i| key_of(i) <= k),
            ),
        };
        self.last = Some((k, lo, hi));
        sorted.get(lo..hi).unwrap_or(&[])
    }
}

/// Calls `f(w, psi)` for each particle of `filter` of non-zero weight, in order,
/// with its prediction from `at`, made in batches of `batch.len()`
/// ([`Sensor::predict_all_for_mi`], the same bits as one by one).
fn for_each_prediction<S: Sensor, const N: usize, const D: usize>(
    sensor: &S,
    at: &Vector2<f32>,
    filter: &ParticleFilter<N, D>,
    batch: &mut [f32],
    mut f: impl FnMut(f32, f32),
) {
    let (states, weights) = (filter.states(), filter.weights());
    if batch.is_empty() {
        // No room for a batch (callers size the work so there is): one by one.
        for (s, &w) in states.iter().zip(weights) {
            if w > 0.0 {
                f(w, sensor.predict_for_mi(at, s));
            }
        }
        return;
    }
    let size = batch.len();
    for (states, weights) in states.chunks(size).zip(weights.chunks(size)) {
        sensor.predict_all_for_mi(at, states, batch);
        for (&w, &psi) in weights.iter().zip(batch.iter()) {
            if w > 0.0 {
                f(w, psi);
            }
        }
    }
}

/// [`for_each_prediction`] with each particle's word of the pairwise side:
/// `f(w, psi, word)`.
fn for_each_prediction_and_word<S: Sensor, const N: usize, const D: usize>(
    sensor: &S,
    at: &Vector2<f32>,
    filter: &ParticleFilter<N, D>,
    batch: &mut [f32],
    words: &mut [u32],
    mut f: impl FnMut(f32, f32, &mut u32),
) {
    let (states, weights) = (filter.states(), filter.weights());
    if batch.is_empty() {
        // No room for a batch (callers size the work so there is): one by one.
        for ((s, &w), word) in states.iter().zip(weights).zip(words.iter_mut()) {
            if w > 0.0 {
                f(w, sensor.predict_for_mi(at, s), word);
            }
        }
        return;
    }
    let size = batch.len();
    let particles = states.chunks(size).zip(weights.chunks(size));
    for ((states, weights), words) in particles.zip(words.chunks_mut(size)) {
        sensor.predict_all_for_mi(at, states, batch);
        for ((&w, word), &psi) in weights.iter().zip(words.iter_mut()).zip(batch.iter()) {
            if w > 0.0 {
                f(w, psi, word);
            }
        }
    }
}

/// [`for_each_prediction`] for two vehicles at once: `f(w, psi_a, psi_b)`.
fn for_each_pair_prediction<S: Sensor, const N: usize, const D: usize>(
    sensor: &S,
    [a, b]: [&Vector2<f32>; 2],
    filter: &ParticleFilter<N, D>,
    [batch_a, batch_b]: [&mut [f32]; 2],
    mut f: impl FnMut(f32, f32, f32),
) {
    let (states, weights) = (filter.states(), filter.weights());
    let size = batch_a.len().min(batch_b.len());
    if size == 0 {
        for (s, &w) in states.iter().zip(weights) {
            if w > 0.0 {
                f(w, sensor.predict_for_mi(a, s), sensor.predict_for_mi(b, s));
            }
        }
        return;
    }
    for (states, weights) in states.chunks(size).zip(weights.chunks(size)) {
        sensor.predict_all_for_mi(a, states, batch_a);
        sensor.predict_all_for_mi(b, states, batch_b);
        for (&w, (&pa, &pb)) in weights.iter().zip(batch_a.iter().zip(batch_b.iter())) {
            if w > 0.0 {
                f(w, pa, pb);
            }
        }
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

/// Two deposits over Q bins each, carved from the first 4 Q floats of `bank`.
fn deposit_pair(bank: &mut [f32], q: usize) -> (Deposit<'_>, Deposit<'_>) {
    let (m, rest) = split_mut(bank, q);
    let (v, rest) = split_mut(rest, q);
    let (mv, vv) = split_mut(rest, q);
    (Deposit::new(m, v), Deposit::new(mv, split_mut(vv, q).0))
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

/// Rows before and after a bin that its kernel reaches in the pairwise sweep:
/// `(R, R)` on a bounded Z; on a periodic one `(R, min(R, Q - 1 - R))`, so a window
/// never holds a bin twice (R <= Q/2 there).
fn ring_window(q: usize, r: usize, periodic: bool) -> (usize, usize) {
    if periodic {
        (r, r.min(q.saturating_sub(1 + r)))
    } else {
        (r, r)
    }
}

fn check_position(x: &Vector2<f32>) -> Result<(), MiError> {
    if x.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(MiError::NonFinitePosition)
    }
}

/// MI evaluations on one particle set that share work between calls
/// ([`Mi::session`]); each result is the one the engine's own method gives.
#[derive(Debug)]
pub struct MiSession<
    'a,
    's,
    S: Sensor,
    const N: usize,
    const D: usize,
    const QMAX: usize,
    const TAPS: usize,
    const W: usize,
> {
    mi: Mi<'a, S, QMAX, TAPS>,
    filter: &'s ParticleFilter<N, D>,
    scratch: &'s mut MiScratch<N, W>,
}

impl<
        S: Sensor,
        const N: usize,
        const D: usize,
        const QMAX: usize,
        const TAPS: usize,
        const W: usize,
    > MiSession<'_, '_, S, N, D, QMAX, TAPS, W>
{
    /// [`Mi::single`] on the session's filter.
    pub fn single(&mut self, at: Vector2<f32>) -> Result<MiResult, MiError> {
        self.mi.single_in(self.filter, at, self.scratch)
    }

    /// [`Mi::pair`] on the session's filter, the first vehicle's side reused from
    /// the previous pair if `a` is bit-identical.
    pub fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> Result<MiResult, MiError> {
        self.mi.pair_in(self.filter, a, b, self.scratch)
    }

    /// [`Mi::joint`] on the session's filter.
    pub fn joint(&mut self, team: &[Vector2<f32>]) -> Result<MiResult, MiError> {
        self.mi.joint_in(self.filter, team, self.scratch)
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
mod tests {
    extern crate std;
    use super::*;
    use crate::filter::{Domain, FilterConfig, Prior, State};
    use crate::rng::Rng;
    use crate::sensor::BearingSensor;
    use std::boxed::Box;

    type Pf = ParticleFilter<2000>;
    /// Work of a 256-bin pair grid at sigma = 0.1: (2 * 21 + 1 + 8) * 256 floats.
    const WORK_256: usize = 13_056;
    type Scratch256 = MiScratch<2000, WORK_256>;

    fn cloud(seed: u64, center: (f32, f32), spread: f32, n: usize) -> Box<Pf> {
        let domain = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        let prior = Prior::Gaussian {
            mean: State::<2>::new(center.0, center.1),
            std: State::<2>::new(spread, spread),
        };
        let mut f = Box::new(
            Pf::new(
                domain,
                FilterConfig::default(),
                n,
                &prior,
                &mut Rng::new(seed),
            )
            .unwrap(),
        );
        let mut s = Box::new(crate::filter::FilterScratch::new());
        f.update(|x| -0.05 * (x[0] - center.0), &mut s).unwrap();
        f
    }

    #[test]
    fn a_session_gives_the_bits_of_fresh_evaluations() {
        let sensors = [
            BearingSensor::bounded(0.1).unwrap(),
            BearingSensor::wrapped(0.1, 0.1).unwrap(),
        ];
        for sensor in &sensors {
            let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
            let pair_quad = Quadrature::<256>::new(sensor.noise(), 64).unwrap();
            let mi = Mi::with_pair_grid(sensor, &quad, &pair_quad, MiMethod::Fast).unwrap();
            let mut half = cloud(3, (20.0, 20.0), 6.0, 800);
            // Half the particles at weight exactly 0 (exp(-200) underflows f32).
            let mut s = Box::new(crate::filter::FilterScratch::new());
            half.update(|x| if x[0] < 20.0 { -200.0 } else { 0.0 }, &mut s)
                .unwrap();
            for f in [cloud(1, (25.0, 28.0), 4.0, 1000), half] {
                let (a, b, c) = (
                    Vector2::new(5.0f32, 5.0),
                    Vector2::new(9.0f32, 5.0),
                    Vector2::new(5.0f32, 9.0),
                );
                let calls: [(Vector2<f32>, Option<Vector2<f32>>); 7] = [
                    (a, Some(b)),
                    (a, Some(c)),
                    (a, None),
                    (b, Some(a)),
                    (a, Some(b)),
                    (c, None),
                    (c, Some(b)),
                ];
                let mut scratch = Box::new(Scratch256::new());
                // Another cloud's weights and side left in the scratch must not leak.
                mi.pair(&cloud(9, (10.0, 10.0), 2.0, 500), a, b, &mut scratch)
                    .unwrap();
                let mut session = mi.session(&f, &mut scratch);
                for (x, y) in calls {
                    let mut fresh = Box::new(Scratch256::new());
                    let (got, want) = match y {
                        Some(y) => (
                            session.pair(x, y).unwrap(),
                            mi.pair(&f, x, y, &mut fresh).unwrap(),
                        ),
                        None => (
                            session.single(x).unwrap(),
                            mi.single(&f, x, &mut fresh).unwrap(),
                        ),
                    };
                    assert_eq!(got.mi.to_bits(), want.mi.to_bits(), "{x:?} {y:?}");
                    assert_eq!(got.h_z.to_bits(), want.h_z.to_bits());
                    assert_eq!(
                        got.h_z_given_theta.to_bits(),
                        want.h_z_given_theta.to_bits()
                    );
                }
            }
        }
    }

    #[test]
    fn a_grid_tabulated_for_another_model_is_refused() {
        let clean = BearingSensor::wrapped(0.1, 0.0).unwrap();
        let cluttered = BearingSensor::wrapped(0.1, 0.2).unwrap();
        let bounded = BearingSensor::bounded(0.1).unwrap();
        let quad = Quadrature::<64>::new(clean.noise(), 64).unwrap();
        for other in [&cluttered, &bounded] {
            let e = Mi::new(other, &quad, MiMethod::Fast).unwrap_err();
            assert_eq!(e, MiError::QuadratureMismatch);
        }
        assert!(Mi::new(&clean, &quad, MiMethod::Fast).is_ok());
    }

    #[test]
    fn scratch_size_is_as_documented() {
        // Per particle a word and a u16 (6 N), the work (4 W) and the pairwise
        // side's key (20 bytes with its Option): the mission's, N = 1000 with the
        // 64-bin pair grid's 1 344 floats, is 11 396 bytes.
        assert_eq!(core::mem::size_of::<MiScratch<1000, 1344>>(), 11_396);
        assert_eq!(
            core::mem::size_of::<MiScratch<1000, 1344>>(),
            6 * 1000 + 4 * 1344 + 20
        );
    }

    #[test]
    fn work_too_small_for_a_call_is_an_error() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
        let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
        assert_eq!(mi.pair_work_floats(), WORK_256);
        assert_eq!(mi.single_work_floats(), 3 * 256 + CHUNK);
        let f = cloud(1, (20.0, 20.0), 4.0, 100);
        let (a, b, c) = (
            Vector2::new(5.0, 5.0),
            Vector2::new(35.0, 10.0),
            Vector2::new(5.0, 35.0),
        );
        let mut small = Box::new(MiScratch::<2000, { WORK_256 - 1 }>::new());
        assert_eq!(
            mi.pair(&f, a, b, &mut small),
            Err(MiError::ScratchTooSmall {
                needed: WORK_256,
                capacity: WORK_256 - 1
            })
        );
        let mut exact = Box::new(MiScratch::<2000, WORK_256>::new());
        assert!(mi.pair(&f, a, b, &mut exact).is_ok());
        assert!(mi.single(&f, a, &mut small).is_ok());
        let mut tiny = Box::new(MiScratch::<2000, { 3 * 256 + CHUNK - 1 }>::new());
        assert_eq!(
            mi.single(&f, a, &mut tiny),
            Err(MiError::ScratchTooSmall {
                needed: 3 * 256 + CHUNK,
                capacity: 3 * 256 + CHUNK - 1
            })
        );
        // The joint MI of three holds the cloud's predictions: 3 n + 3 Q.
        assert_eq!(mi.joint_work_floats(3, 100), 3 * 100 + 3 * 256);
        let mut joint = Box::new(MiScratch::<2000, { 3 * 100 + 3 * 256 }>::new());
        assert!(mi.joint(&f, &[a, b, c], &mut joint).is_ok());
        let mut short = Box::new(MiScratch::<2000, { 3 * 100 + 3 * 256 - 1 }>::new());
        assert!(matches!(
            mi.joint(&f, &[a, b, c], &mut short),
            Err(MiError::ScratchTooSmall { .. })
        ));
    }

    #[test]
    fn a_packed_coordinate_is_within_half_a_step_and_keeps_its_bin_range() {
        for (q, periodic_model) in [
            (4, false),
            (64, false),
            (255, false),
            (256, true),
            (4096, true),
        ] {
            let sensor = if periodic_model {
                BearingSensor::wrapped(0.1, 0.0).unwrap()
            } else {
                BearingSensor::bounded(0.1).unwrap()
            };
            let Ok(quad) = Quadrature::<4096>::new(sensor.noise(), q) else {
                continue;
            };
            // 2^-F bins, F = 16 - bits(Q).
            let step = quad.bin_width() * (q + 1).next_power_of_two() as f32 / 65_536.0;
            let mut worst = 0.0f32;
            for i in 0..=20_000 {
                let psi = -core::f32::consts::PI + i as f32 * (core::f32::consts::TAU / 20_000.0);
                let psi = psi.min(core::f32::consts::PI - 1e-6);
                let x = quad.coordinate(psi);
                let v = quad.pack(x);
                let (j, f) = quad.unpack_split(v);
                assert!(
                    (-1..q as isize).contains(&j) && (0.0..1.0).contains(&f),
                    "{q} {psi}"
                );
                let err = ((j as f32 + f) - x).abs() * quad.bin_width();
                worst = worst.max(err);
                assert!(quad.packed_key(v) <= q, "{q}");
                let back = quad.packed_measurement(v);
                assert!((back - psi).abs() <= 0.5 * step + 1e-5, "{q} {psi} {back}");
            }
            assert!(worst <= 0.5 * step * 1.001 + 1e-6, "{q}: {worst} vs {step}");
            assert!(
                step <= core::f32::consts::TAU / 32_768.0 * 1.0001,
                "{q}: {step}"
            );
        }
    }

    #[test]
    fn fast_and_direct_agree_on_varied_clouds() {
        let mut scratch = Box::new(MiScratch::<2000, WORK_256>::new());
        for sensor in [
            BearingSensor::bounded(0.1).unwrap(),
            BearingSensor::wrapped(0.1, 0.05).unwrap(),
        ] {
            let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
            let fast = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
            let direct = Mi::new(&sensor, &quad, MiMethod::Direct).unwrap();
            for (seed, c, sp) in [
                (1, (20.0, 20.0), 8.0),
                (2, (30.0, 30.0), 1.0),
                (3, (30.0, 30.0), 0.01),
                (4, (5.0, 20.0), 3.0),
            ] {
                let f = cloud(seed, c, sp, 1000);
                for at in [
                    Vector2::new(5.0, 5.0),
                    Vector2::new(35.0, 20.0),
                    Vector2::new(20.0, 21.0),
                ] {
                    let a = fast.single(&f, at, &mut scratch).unwrap();
                    let b = direct.single(&f, at, &mut scratch).unwrap();
                    // Third-order CIC residual, bounded by ~(h/sigma)^3/50 = 3e-4 (seen: 1e-5).
                    assert!(
                        (a.h_z - b.h_z).abs() < 3e-4,
                        "{seed} {at:?}: {a:?} vs {b:?}"
                    );
                    assert_eq!(a.h_z_given_theta, b.h_z_given_theta);
                }
                // Direct pairwise is O(N Q^2): a smaller cloud keeps the test quick.
                let f = cloud(seed, c, sp, 200);
                let (x, y) = (Vector2::new(5.0, 5.0), Vector2::new(35.0, 10.0));
                let a = fast.pair(&f, x, y, &mut scratch).unwrap();
                let b = direct.pair(&f, x, y, &mut scratch).unwrap();
                assert!((a.h_z - b.h_z).abs() < 3e-4, "{seed}: {a:?} vs {b:?}");
            }
        }
    }
}
