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
//! | path | single | pairwise | needs |
//! | --- | --- | --- | --- |
//! | direct | O(N Q) kernel evaluations | O(N Q^2) | 2 N f32 (single), 4 N f32 (pair) |
//! | fast | O(N + Q R) | O(N + Q^2 R) | 2 N + 3 Q f32 (single); 4 N f32 + N u16 + 4 Q f32 + Q u16 + (2 R + 9) Q f32 (pair) |
//!
//! with R the kernel half-width in bins ([`Quadrature`]). The fast path deposits
//! predictions on the grid by linear (cloud-in-cell) weights with a curvature
//! correction and convolves with the tabulated kernel (see [`quadrature`]). Every
//! path predicts with [`Sensor::predict_for_mi`], the fast ones for the whole cloud
//! in one pass ([`Sensor::predict_all_for_mi`]; the bearing sensor's is a
//! branch-free polynomial arctangent within 2.5e-7 rad of `atan2`, which
//! vectorizes), and the convolution runs offset by offset over all output bins,
//! which vectorizes too while each bin sums in one fixed order on every target.
//! The fast pairwise path is the same on both axes, a 2-D cloud-in-cell deposit
//! convolved with the product kernel, but it never holds the Q x Q grid: the particles are
//! counting-sorted by their first bearing bin, each bin's second bearings are
//! deposited once (with the particle's two linear first-axis weights, into that
//! bin's deposit and the next one's; on a periodic domain the bins within reach of
//! the seam are visited twice, once on each side), the bin's densities along the second axis
//! are computed once and scattered into the at most 2 R + 1 pending rows within the
//! kernel's reach (the ring), and a row's entropy is summed as soon as its last bin
//! is in. Its error budget is the 1-D one on each axis.
//! The first vehicle's half of that work (its bearings, their sort, its share of
//! `H(z | theta)`) depends on its position alone, and every path needs the weights
//! `exp(log w_k)`: an [`MiSession`], which keeps the filter borrowed so the
//! particles cannot change, computes the weights once and a first-vehicle side once
//! per position, and gives the same bits as fresh calls (a unit test holds this).
//! A planner holds its own position while a teammate's moves, so most of its pair
//! evaluations reuse the side.
//! [`MiScratch`] holds all of it; at N = 1000, Q = 256 and the default ring it is
//! 30 824 bytes (asserted by a unit test). The ring's capacity is a const generic
//! (`RING` floats); a pair grid that needs more ([`Mi::pair_ring_floats`]) is an
//! `Err`, never a truncation.
//!
//! Invariants: results are finite for finite inputs; `mi >= 0`; an `Err` is
//! returned for a non-finite vehicle position, a bad team size or index, or a
//! [`Quadrature`] built for a different noise model.

pub mod memo;
pub mod quadrature;

pub use memo::MiMemo;
pub use quadrature::Quadrature;

/// Default ring capacity of [`MiScratch`] (floats): a 64-bin pair grid at sigma = 0.1
/// needs 1 344 ([`Mi::pair_ring_floats`]).
pub const DEFAULT_RING: usize = 2048;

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
    /// The [`MiScratch`] ring is too small for the pair grid ([`Mi::pair_ring_floats`]).
    RingTooSmall {
        /// Floats the pair grid needs.
        needed: usize,
        /// The compile-time ring capacity.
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
            Self::RingTooSmall { needed, capacity } => write!(
                f,
                "the pair grid needs a scratch ring of {needed} floats, capacity is {capacity}"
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

/// Working memory for MI evaluations over up to N particles and QMAX bins.
#[derive(Debug, Clone)]
pub struct MiScratch<const N: usize, const QMAX: usize, const RING: usize = DEFAULT_RING> {
    /// The paths' per-particle weight (or a-coordinate) and sort order, in the
    /// arrays the filter works in between evaluations ([`MiScratch::filter_scratch`]).
    shared: FilterScratch<N>,
    psi: [[f32; N]; 3],
    bin_start: [u16; QMAX],
    mass: [f32; QMAX],
    var: [f32; QMAX],
    marg_a: [f32; QMAX],
    marg_b: [f32; QMAX],
    /// The fast pairwise sweep's pending rows and per-bin deposits.
    ring: [f32; RING],
    /// Whose first-vehicle side of the fast pairwise path the arrays above hold
    /// (only ever set inside an [`MiSession`], whose filter cannot change).
    side: Option<PairSide>,
    /// Whether `psi[0]` holds `exp` of the session filter's log-weights, in
    /// particle order (set and read only inside an [`MiSession`]).
    weighted: bool,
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

impl<const N: usize, const QMAX: usize, const RING: usize> MiScratch<N, QMAX, RING> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self {
            shared: FilterScratch::new(),
            psi: [[0.0; N]; 3],
            bin_start: [0; QMAX],
            mass: [0.0; QMAX],
            var: [0.0; QMAX],
            marg_a: [0.0; QMAX],
            marg_b: [0.0; QMAX],
            ring: [0.0; RING],
            side: None,
            weighted: false,
        }
    }
}

impl<const N: usize, const QMAX: usize, const RING: usize> MiScratch<N, QMAX, RING> {
    /// The filter's scratch, carved from this one: an agent fuses and plans at
    /// different times, so one set of arrays serves both (saving `6 N` bytes).
    /// Whatever an MI session had kept here is forgotten.
    pub fn filter_scratch(&mut self) -> &mut FilterScratch<N> {
        self.side = None;
        self.weighted = false;
        &mut self.shared
    }
}

impl<const N: usize, const QMAX: usize, const RING: usize> Default for MiScratch<N, QMAX, RING> {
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
pub struct Mi<'a, S: Sensor, const QMAX: usize> {
    sensor: &'a S,
    quad: &'a Quadrature<QMAX>,
    pair_quad: &'a Quadrature<QMAX>,
    method: MiMethod,
}

impl<'a, S: Sensor, const QMAX: usize> Mi<'a, S, QMAX> {
    /// An engine; `Err(QuadratureMismatch)` if `quad` was built for another noise model.
    pub fn new(
        sensor: &'a S,
        quad: &'a Quadrature<QMAX>,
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
        quad: &'a Quadrature<QMAX>,
        pair_quad: &'a Quadrature<QMAX>,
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

    /// Single-vehicle MI `I(z; theta)` for a vehicle measuring from `at` (Eq. 19).
    pub fn single<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> Result<MiResult, MiError> {
        self.session(filter, scratch).single(at)
    }

    /// [`Self::single`] within a session (see [`Self::pair_in`]).
    fn single_in<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> Result<MiResult, MiError> {
        check_position(&at)?;
        Ok(match self.method {
            MiMethod::Fast => self.single_fast(filter, &at, scratch),
            MiMethod::Direct => self.single_direct(filter, &at, scratch),
        })
    }

    /// Pairwise MI `I(z_i, z_j; theta)` for vehicles at `a` and `b`; `h_z` is the joint
    /// entropy `H(z_i, z_j)`.
    pub fn pair<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: Vector2<f32>,
        b: Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> Result<MiResult, MiError> {
        self.session(filter, scratch).pair(a, b)
    }

    /// [`Self::pair`], reusing the weights and the pairwise side the scratch holds:
    /// only sound while `filter` is the one they were computed on, which an
    /// [`MiSession`] guarantees.
    fn pair_in<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: Vector2<f32>,
        b: Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> Result<MiResult, MiError> {
        check_position(&a)?;
        check_position(&b)?;
        Ok(match self.method {
            MiMethod::Fast => self.pair_fast(filter, &a, &b, scratch)?,
            MiMethod::Direct => self.pair_direct(filter, &a, &b, scratch),
        })
    }

    /// The pairwise objective `V_p` of vehicle `i` in a team at `team` (Eq. 21). For a
    /// team of one it is the single MI.
    pub fn pairwise_objective<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        team: &[Vector2<f32>],
        i: usize,
        scratch: &mut MiScratch<N, QMAX, RING>,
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
    pub fn session<'s, const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &'s ParticleFilter<N, D>,
        scratch: &'s mut MiScratch<N, QMAX, RING>,
    ) -> MiSession<'a, 's, S, N, D, QMAX, RING> {
        // The scratch may hold another filter's weights and side.
        scratch.side = None;
        scratch.weighted = false;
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
    pub fn joint<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        team: &[Vector2<f32>],
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> Result<MiResult, MiError> {
        self.session(filter, scratch).joint(team)
    }

    /// [`Self::joint`] within a session (see [`Self::pair_in`]).
    fn joint_in<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        team: &[Vector2<f32>],
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> Result<MiResult, MiError> {
        for x in team {
            check_position(x)?;
        }
        match team {
            [a] => self.single_in(filter, *a, scratch),
            [a, b] => self.pair_in(filter, *a, *b, scratch),
            [a, b, c] => Ok(self.joint3(filter, [a, b, c], scratch)),
            _ => Err(MiError::TeamSize),
        }
    }

    fn noise(&self) -> &S::Noise {
        self.sensor.noise()
    }

    /// Fills `weight[..m]` and `psi[v][..m]` for each vehicle `v` in `at`, keeping only
    /// particles of non-zero weight; returns m.
    fn prepare<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: &[&Vector2<f32>],
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> usize {
        // The arrays below hold the pairwise side and the session's weights; they
        // are about to be overwritten.
        scratch.side = None;
        scratch.weighted = false;
        let mut m = 0;
        for (s, &lw) in filter.states().iter().zip(filter.log_weights()) {
            let w = math::exp(lw);
            if w <= 0.0 {
                continue;
            }
            // At most one slot per particle, so m < n <= N here.
            let Some(slot) = scratch.shared.values.get_mut(m) else {
                break;
            };
            *slot = w;
            for (psi, x) in scratch.psi.iter_mut().zip(at) {
                if let Some(p) = psi.get_mut(m) {
                    *p = self.sensor.predict_for_mi(x, s);
                }
            }
            m += 1;
        }
        m.min(N)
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

    fn single_fast<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: &Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> MiResult {
        let quad = self.quad;
        let noise = self.noise();
        let q = quad.bins();
        session_weights(filter, scratch);
        let [weight, predicted, _] = &mut scratch.psi;
        self.sensor
            .predict_all_for_mi(at, filter.states(), predicted);
        let mut dep = Deposit::new(&mut scratch.mass[..q], &mut scratch.var[..q]);
        let density = &mut scratch.marg_a;
        let (mut floor, mut h_cond) = (0.0f32, 0.0f32);
        let n = filter.states().len();
        for (&w, &psi) in weight.iter().zip(predicted.iter()).take(n) {
            if w <= 0.0 {
                continue;
            }
            dep.put(quad, psi, w);
            let (f, c) = noise.floor_and_entropy(psi);
            floor += w * f;
            h_cond += w * c;
        }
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

    fn single_direct<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: &Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> MiResult {
        let m = self.prepare(filter, &[at], scratch);
        let noise = self.noise();
        let (w, psi) = (&scratch.shared.values[..m], &scratch.psi[0][..m]);
        let floor: f32 = w.iter().zip(psi).map(|(w, &p)| w * noise.floor(p)).sum();
        let h_cond: f32 = w
            .iter()
            .zip(psi)
            .map(|(w, &p)| w * noise.conditional_entropy(p))
            .sum();
        let mut sum = AxisSum::new();
        for b in 0..self.quad.bins() {
            let p: f32 = w
                .iter()
                .zip(psi)
                .map(|(w, &p)| w * self.peak_at(b, p))
                .sum();
            sum.push(neg_p_ln_p(floor + p));
        }
        let correct = self.quad.end_corrected();
        MiResult::new(sum.integral(self.quad.bin_width(), correct), h_cond)
    }

    fn pair_direct<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        b: &Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> MiResult {
        let m = self.prepare(filter, &[a, b], scratch);
        let noise = self.noise();
        let q = self.quad.bins();
        let [psi_a, psi_b, row] = &mut scratch.psi;
        let w = &scratch.shared.values[..m];
        let h_cond: f32 = (0..m)
            .map(|k| {
                w[k] * (noise.conditional_entropy(psi_a[k]) + noise.conditional_entropy(psi_b[k]))
            })
            .sum();
        let (hw, correct) = (self.quad.bin_width(), self.quad.end_corrected());
        let mut rows = AxisSum::new();
        for qa in 0..q {
            let mut row_floor = 0.0f32;
            for k in 0..m {
                row[k] = w[k] * self.density_at(qa, psi_a[k]);
                row_floor += row[k] * noise.floor(psi_b[k]);
            }
            let mut cells = AxisSum::new();
            for qb in 0..q {
                let p: f32 = (0..m).map(|k| row[k] * self.peak_at(qb, psi_b[k])).sum();
                cells.push(neg_p_ln_p(row_floor + p));
            }
            rows.push(cells.integral(hw, correct));
        }
        MiResult::new(rows.integral(hw, correct), h_cond)
    }

    /// Floats of [`MiScratch`] ring the fast pairwise path needs on this engine's
    /// pair grid: `(H + 8) Q` for Q bins, with H = min(2 R + 1, Q) pending rows
    /// (R the kernel half-width) and four deposits for each of two bins.
    pub fn pair_ring_floats(&self) -> usize {
        let quad = self.pair_quad;
        let (q, r) = (quad.bins(), quad.radius());
        let (before, after) = ring_window(q, r, quad.domain().periodic);
        ((before + after + 1).min(q) + 8) * q
    }

    /// The first vehicle's side of the fast pairwise path from `a`, kept in `scratch`
    /// ([`PairSide`]): each particle's weight `w`, a-grid coordinate (NaN for a zero
    /// weight), `w f_a` and the particles counting-sorted by a-bin. Skipped when the
    /// scratch already holds the side of these exact position bits (a session keeps
    /// the filter borrowed, so the particles are the same).
    fn fill_pair_side<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> PairSide {
        let key = [a[0].to_bits(), a[1].to_bits()];
        if let Some(side) = scratch.side.filter(|s| s.key == key) {
            return side;
        }
        let quad = self.pair_quad;
        let noise = self.noise();
        let q = quad.bins();
        let periodic = quad.domain().periodic;
        session_weights(filter, scratch);
        let MiScratch {
            shared:
                FilterScratch {
                    values: coord_a,
                    counts: order,
                },
            psi: [weight, predicted, w_floor],
            bin_start,
            mass,
            ..
        } = scratch;
        let states = filter.states();
        self.sensor.predict_all_for_mi(a, states, predicted);
        let mut h_a = 0.0f32;
        let slots = coord_a
            .iter_mut()
            .zip(weight.iter().zip(w_floor.iter_mut()));
        for (&pa, (xa, (&w, wf))) in predicted.iter().zip(slots).take(states.len()) {
            // The same test as `prepare` and `single_fast`.
            if w <= 0.0 {
                *xa = f32::NAN;
                continue;
            }
            let (fa, ca) = noise.floor_and_entropy(pa);
            h_a += w * ca;
            *xa = quad.coordinate(pa);
            *wf = w * fa;
        }

        // Counting sort of the particles by the a-bin of their lower linear weight:
        // key j + 1 (j >= -1) on a bounded Z, j mod Q on a periodic one. `bin_start[i]`
        // is where key i + 1 starts (key 0 starts at 0); `mass` is the fill cursor.
        let key_of = |x: f32| pair_key::<QMAX>(x, q, periodic);
        bin_start[..q].fill(0);
        let mut key0 = 0u16;
        for &x in coord_a[..states.len()].iter().filter(|x| !x.is_nan()) {
            match key_of(x) {
                0 => key0 += 1,
                // Keys are at most Q (coordinates are clamped below Q).
                k => {
                    if let Some(b) = bin_start.get_mut(k - 1) {
                        *b += 1;
                    }
                }
            }
        }
        let mut acc = key0;
        for s in &mut bin_start[..q] {
            let count = *s;
            *s = acc;
            acc += count;
        }
        {
            let (mut cursor0, cursor) = (0usize, &mut mass[..q]);
            cursor.fill(0.0);
            for (i, &x) in coord_a[..states.len()].iter().enumerate() {
                if x.is_nan() {
                    continue;
                }
                let k = key_of(x);
                let slot = if k == 0 {
                    cursor0 += 1;
                    cursor0 - 1
                } else {
                    let Some(at) = cursor.get_mut(k - 1) else {
                        continue;
                    };
                    // Integers below 2^24 are exact in f32.
                    *at += 1.0;
                    run_start(bin_start, k) + *at as usize - 1
                };
                // slot < m <= N: each particle gets its own.
                if let Some(o) = order.get_mut(slot) {
                    *o = i as u16;
                }
            }
        }
        let side = PairSide { key, h_a, m: acc };
        scratch.side = Some(side);
        side
    }

    fn pair_fast<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        b: &Vector2<f32>,
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> Result<MiResult, MiError> {
        let needed = self.pair_ring_floats();
        if needed > RING {
            return Err(MiError::RingTooSmall {
                needed,
                capacity: RING,
            });
        }
        let PairSide { m, h_a, .. } = self.fill_pair_side(filter, a, scratch);
        let m = usize::from(m);
        let quad = self.pair_quad;
        let noise = self.noise();
        let (q, r) = (quad.bins(), quad.radius());
        let periodic = quad.domain().periodic;
        let (before, after) = ring_window(q, r, periodic);
        let height = (before + after + 1).min(q);
        let MiScratch {
            shared:
                FilterScratch {
                    values: coord_a,
                    counts: order,
                },
            psi: [weight, coord_b, w_floor],
            bin_start,
            mass,
            var,
            marg_a,
            marg_b,
            ring,
            ..
        } = scratch;
        let states = filter.states();

        // p(z_a, z_b) = S(a, b) + A(a) + B(b) + C, splitting each density into peak
        // and floor: S = sum w g g, A = sum w f_b g_a, B = sum w f_a g_b, C = sum w f_a f_b.
        // Pass 1: the separable terms, the b half of H(z | theta) (the side holds the
        // a half) and each particle's b coordinate.
        let (mut h_b, mut c) = (0.0f32, 0.0f32);
        {
            let (mb, rest) = split_mut(ring, q);
            let mut dep_a = Deposit::new(&mut mass[..q], &mut var[..q]);
            let mut dep_b = Deposit::new(mb, split_mut(rest, q).0);
            // b's predictions first, each replaced by its grid coordinate below.
            self.sensor.predict_all_for_mi(b, states, coord_b);
            let side = coord_a.iter().zip(weight.iter().zip(w_floor.iter()));
            for (xb, (&xa, (&w, &wfa))) in coord_b.iter_mut().zip(side).take(states.len()) {
                if xa.is_nan() {
                    continue;
                }
                let pb = *xb;
                let (fb, cb) = noise.floor_and_entropy(pb);
                h_b += w * cb;
                c += wfa * fb;
                dep_a.put_coordinate(quad, xa, w * fb);
                dep_b.put(quad, pb, wfa);
                *xb = quad.coordinate(pb);
            }
            dep_a.convolve_into(quad, 0, &mut marg_a[..q]);
            dep_b.convolve_into(quad, 0, &mut marg_b[..q]);
        }
        let h_cond = h_a + h_b;
        // Run bounds of key k (k <= Q, so the entries are there; 0 and m otherwise).
        let start = |k: usize| run_start(bin_start, k);
        let end = |k: usize| {
            if k < q {
                bin_start.get(k).map_or(m, |&b| usize::from(b))
            } else {
                m
            }
        };

        // Pass 2, bin by bin along a: each particle's b-prediction deposited with its
        // two linear a-weights into the deposits of its bin and the next (the mass,
        // and the a-variance share as in the 1-D path), and each complete bin's b
        // densities scattered into the pending rows within R (ring of H rows).
        // The ring holds `needed` = (H + 8) Q floats (checked above): H rows, two
        // banks of four deposits.
        let (ring, _) = split_mut(ring, needed);
        let (rows, banks) = split_mut(ring, height * q);
        rows.fill(0.0);
        let (bank0, bank1) = split_mut(banks, 4 * q);
        let (mut cur, mut next) = (deposit_pair(bank0, q), deposit_pair(bank1, q));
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
        // A periodic Z starts one bin early so the first bin scattered has its
        // neighbour's upper weights; that warm-up bin itself is not scattered.
        let (first, last) = if periodic {
            (-(before as isize) - 1, (q - 1 + after) as isize)
        } else {
            (-1, q as isize)
        };
        for s in first..=last {
            let k = if periodic {
                s.rem_euclid((q as isize).max(1)) as usize
            } else {
                (s + 1) as usize
            };
            // The upper guard bin (key Q + 1) holds no particle of its own.
            let run = if k <= q { start(k)..end(k) } else { 0..0 };
            for &i in order.get(run).unwrap_or(&[]) {
                let i = usize::from(i);
                // Sorted particle indices, each below n <= N.
                let (Some(&w), Some(&xa), Some(&xb)) =
                    (weight.get(i), coord_a.get(i), coord_b.get(i))
                else {
                    continue;
                };
                let fa = Quadrature::<QMAX>::split(xa).1;
                let (w0, w1, ga) = ((1.0 - fa) * w, fa * w, fa * (1.0 - fa));
                let (j, fb) = Quadrature::<QMAX>::split(xb);
                Deposit::put_split_each(
                    [&mut cur.0, &mut cur.1, &mut next.0, &mut next.1],
                    q,
                    periodic,
                    (j, fb, fb * (1.0 - fb)),
                    [w0, w0 * ga, w1, w1 * ga],
                );
            }
            let lo = (s - after as isize).max(0);
            let hi = (s + before as isize).min(q as isize - 1);
            if !(periodic && s == first) && lo <= hi {
                // The bin's b densities once (the pass-1 deposits are done with
                // `mass` and `var`), then each pending row takes its kernel share of
                // them as one contiguous run.
                let support = cur.0.support(quad);
                let densities = support
                    .and_then(|(b0, b1)| Some((b0, mass.get_mut(b0..=b1)?, var.get_mut(b0..=b1)?)));
                if let Some((b0, dm, dv)) = densities {
                    cur.0.convolve_into(quad, b0, dm);
                    cur.1.convolve_into(quad, b0, dv);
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
            core::mem::swap(&mut cur, &mut next);
            next.0.clear();
            next.1.clear();
        }
        while closed < q {
            close(closed, rows);
            closed += 1;
        }
        Ok(MiResult::new(out.integral(hw, correct), h_cond))
    }

    fn joint3<const N: usize, const D: usize, const RING: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: [&Vector2<f32>; 3],
        scratch: &mut MiScratch<N, QMAX, RING>,
    ) -> MiResult {
        let m = self.prepare(filter, &at, scratch);
        let quad = self.quad;
        let noise = self.noise();
        let q = quad.bins();
        let MiScratch {
            shared: FilterScratch { values: weight, .. },
            psi,
            mass,
            var,
            marg_a: density,
            ..
        } = scratch;
        let w = &weight[..m];
        let [p0, p1, p2] = psi;
        let (p0, p1, p2) = (&p0[..m], &p1[..m], &p2[..m]);
        let h_cond: f32 = (0..m)
            .map(|k| {
                w[k] * (noise.conditional_entropy(p0[k])
                    + noise.conditional_entropy(p1[k])
                    + noise.conditional_entropy(p2[k]))
            })
            .sum();
        let (hw, correct) = (quad.bin_width(), quad.end_corrected());
        let mut planes = AxisSum::new();
        for qa in 0..q {
            let mut rows = AxisSum::new();
            for qb in 0..q {
                let mut cells = AxisSum::new();
                // Particle k's (w, psi_0, psi_1, psi_2), zipped: no index to check.
                let particles = w.iter().zip(p0).zip(p1).zip(p2);
                let v =
                    |wk: f32, a: f32, b: f32| wk * self.density_at(qa, a) * self.density_at(qb, b);
                match self.method {
                    MiMethod::Fast => {
                        let mut dep = Deposit::new(&mut mass[..q], &mut var[..q]);
                        let mut floor = 0.0f32;
                        for (((&wk, &a), &b), &pc) in particles {
                            let vk = v(wk, a, b);
                            if vk > 0.0 {
                                dep.put(quad, pc, vk);
                                floor += vk * noise.floor(pc);
                            }
                        }
                        let density = &mut density[..q];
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

/// The particle weights `exp(log w_k)` of `filter`, in particle order, computed
/// into `scratch.psi[0]` once per session (every evaluation needs them, and `exp`
/// was a tenth of a planning step), with one `exp` for a resampled cloud.
fn session_weights<const N: usize, const D: usize, const QMAX: usize, const RING: usize>(
    filter: &ParticleFilter<N, D>,
    scratch: &mut MiScratch<N, QMAX, RING>,
) {
    if !scratch.weighted {
        let lws = filter.log_weights();
        let first = lws.first().map_or(0, |l| l.to_bits());
        let weights = scratch.psi[0].iter_mut().zip(lws);
        if lws.iter().all(|l| l.to_bits() == first) {
            // Equal log-weights (every resampling leaves them so): one `exp`, the
            // same bits as N of them.
            let w = math::exp(f32::from_bits(first));
            weights.for_each(|(slot, _)| *slot = w);
        } else {
            weights.for_each(|(slot, &lw)| *slot = math::exp(lw));
        }
        scratch.weighted = true;
    }
}

/// The counting-sort key of a-coordinate `x` in the fast pairwise path: the bin of
/// its lower linear weight plus one (j >= -1) on a bounded Z, that bin mod Q on a
/// periodic one.
fn pair_key<const QMAX: usize>(x: f32, q: usize, periodic: bool) -> usize {
    let j = Quadrature::<QMAX>::split(x).0;
    if periodic {
        // q >= MIN_BINS; `max` spares the division-by-zero path.
        j.rem_euclid((q as isize).max(1)) as usize
    } else {
        (j + 1) as usize
    }
}

/// Where key `k`'s run starts in the sorted order: 0 for key 0, else
/// `bin_start[k - 1]` (0 if out of range, which no caller asks).
fn run_start(bin_start: &[u16], k: usize) -> usize {
    if k == 0 {
        0
    } else {
        bin_start.get(k - 1).map_or(0, |&b| usize::from(b))
    }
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
    const RING: usize,
> {
    mi: Mi<'a, S, QMAX>,
    filter: &'s ParticleFilter<N, D>,
    scratch: &'s mut MiScratch<N, QMAX, RING>,
}

impl<S: Sensor, const N: usize, const D: usize, const QMAX: usize, const RING: usize>
    MiSession<'_, '_, S, N, D, QMAX, RING>
{
    /// [`Mi::single`] on the session's filter.
    pub fn single(&mut self, at: Vector2<f32>) -> Result<MiResult, MiError> {
        self.mi.single_in(self.filter, at, self.scratch)
    }

    /// [`Mi::pair`] on the session's filter, the first vehicle's side reused from
    /// the previous pair if `a` is bit-identical (and the weights from any earlier
    /// call).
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
        .log_weights()
        .iter()
        .map(|&lw| {
            let w = math::exp(lw);
            if w > 0.0 {
                -w * lw
            } else {
                0.0
            }
        })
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
    type Scratch256 = MiScratch<2000, 256>;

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

    /// Ring of a 256-bin pair grid at sigma = 0.1: (2 * 21 + 1 + 8) * 256 floats.
    const RING_256: usize = 13_056;

    #[test]
    fn scratch_size_is_as_documented() {
        // Weights (N f32), three prediction arrays (3 N f32), order (N u16), bin
        // starts (Q u16), four row arrays (4 Q f32), the ring (RING f32), and the
        // key of the pairwise side and the weights flag (24 bytes): 18 N + 18 Q +
        // 4 RING + 24.
        assert_eq!(core::mem::size_of::<MiScratch<1000, 256>>(), 30_824);
    }

    #[test]
    fn a_ring_too_small_for_the_pair_grid_is_an_error() {
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let quad = Quadrature::<256>::new(sensor.noise(), 256).unwrap();
        let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
        assert_eq!(mi.pair_ring_floats(), RING_256);
        let f = cloud(1, (20.0, 20.0), 4.0, 100);
        let (a, b) = (Vector2::new(5.0, 5.0), Vector2::new(35.0, 10.0));
        let mut small = Box::new(MiScratch::<2000, 256, { RING_256 - 1 }>::new());
        assert_eq!(
            mi.pair(&f, a, b, &mut small),
            Err(MiError::RingTooSmall {
                needed: RING_256,
                capacity: RING_256 - 1
            })
        );
        let mut exact = Box::new(MiScratch::<2000, 256, RING_256>::new());
        assert!(mi.pair(&f, a, b, &mut exact).is_ok());
        // The single MI needs no ring.
        assert!(mi.single(&f, a, &mut small).is_ok());
    }

    #[test]
    fn fast_and_direct_agree_on_varied_clouds() {
        let mut scratch = Box::new(MiScratch::<2000, 256, RING_256>::new());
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
