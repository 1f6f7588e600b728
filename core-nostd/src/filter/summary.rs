//! What the filter says about the target: the paper's Fig. 3-6 panels (b)-(d).
//!
//! - [`ParticleFilter::estimate`]: MMSE estimate, the weighted mean.
//! - [`ParticleFilter::covariance`]: weighted covariance `sum w (x - m)(x - m)^T`
//!   (the biased, "population" form; with normalized weights there is no n - 1).
//! - [`ParticleFilter::prob_in_square`]: P(theta in D) for an axis-aligned square D
//!   of the given side on the position axes (closed: points on the edge count).
//! - [`ParticleFilter::entropy`]: a histogram estimate of the differential entropy
//!   of the position marginal, in nats.
//!
//! The entropy estimate: particles' weights are summed into square cells of side
//! `c` anchored at the domain's lower corner, `P_j` per occupied cell, and
//! `H = -sum_j P_j ln(P_j / c^2)`, the entropy of the piecewise-constant density.
//! Its bias is documented, not corrected:
//! - finite samples bias it low, by about `(M - 1) / (2 Neff)` nats for M occupied
//!   cells (Miller-Madow), and it can never exceed `ln(n c^2)` (every particle in a
//!   cell of its own): for n = 1000 and c = 1 m that is 6.91 nats, below the 7.38
//!   nats of the uniform prior over the paper's 40 m field;
//! - a posterior narrower than a cell saturates at `ln(c^2)` (all mass in one cell),
//!   so the estimate is floored at `2 ln c` (0 nats for c = 1 m);
//! - for densities smooth on the scale of c the discretization error is O(c^2).
//!
//! Invariants: every output is finite for a valid filter; queries with bad arguments
//! return `Err(InvalidArgument)`.

use super::{FilterError, FilterScratch, ParticleFilter, State};
use crate::math;
use nalgebra::{SMatrix, Vector2};

impl<const N: usize, const D: usize> ParticleFilter<N, D> {
    /// MMSE estimate: the weighted mean of the particles.
    pub fn estimate(&self) -> State<D> {
        let mut m = State::<D>::zeros();
        for (s, w) in self.states().iter().zip(self.weights().iter().copied()) {
            m += s * w;
        }
        // The mean of points in a box is in the box; rounding must not push it out.
        let (lo, hi) = (self.domain.lo(), self.domain.hi());
        State::from_fn(|a, _| math::clamp(m[a], lo[a], hi[a]))
    }

    /// MMSE estimate of the position (axes 0 and 1).
    pub fn position_estimate(&self) -> Vector2<f32> {
        let m = self.estimate();
        Vector2::new(m[0], m[1])
    }

    /// Weighted covariance about the MMSE estimate (two passes: the centred form
    /// keeps f32 cancellation small when the cloud is far from the origin).
    pub fn covariance(&self) -> SMatrix<f32, D, D> {
        let m = self.estimate();
        let mut c = SMatrix::<f32, D, D>::zeros();
        for (s, w) in self.states().iter().zip(self.weights().iter().copied()) {
            let d = s - m;
            for i in 0..D {
                for j in i..D {
                    c[(i, j)] += w * d[i] * d[j];
                }
            }
        }
        for i in 0..D {
            for j in 0..i {
                c[(i, j)] = c[(j, i)];
            }
        }
        c
    }

    /// P(theta in D): weight of the particles whose position lies in the closed square
    /// of side `side` centred on `center`.
    pub fn prob_in_square(&self, center: Vector2<f32>, side: f32) -> Result<f32, FilterError> {
        if !(side.is_finite() && side > 0.0 && center.iter().all(|c| c.is_finite())) {
            return Err(FilterError::InvalidArgument);
        }
        let h = 0.5 * side;
        let p: f32 = self
            .states()
            .iter()
            .zip(self.weights().iter().copied())
            .filter(|(s, _)| (s[0] - center[0]).abs() <= h && (s[1] - center[1]).abs() <= h)
            .map(|(_, w)| w)
            .sum();
        Ok(p.clamp(0.0, 1.0))
    }

    /// P(theta in D) for the square D of side `side` centred on the MMSE estimate.
    pub fn prob_near_estimate(&self, side: f32) -> Result<f32, FilterError> {
        self.prob_in_square(self.position_estimate(), side)
    }

    /// Histogram estimate of the position marginal's differential entropy, in nats,
    /// with square cells of side `cell` (see the module docs for its bias).
    /// Sorts particle indices by cell in `scratch`: O(n log n), no grid array.
    pub fn entropy(&self, cell: f32, scratch: &mut FilterScratch<N>) -> Result<f32, FilterError> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(FilterError::InvalidArgument);
        }
        let (lo, hi) = (self.domain.lo(), self.domain.hi());
        let cols = math::floor((hi[0] - lo[0]) / cell) + 1.0;
        let rows = math::floor((hi[1] - lo[1]) / cell) + 1.0;
        // Cell ids must be exact integers in f32 arithmetic and fit a u64.
        if cols * rows > 16_777_216.0 || !(cols * rows).is_finite() {
            return Err(FilterError::InvalidArgument);
        }
        let cols = cols as u64;
        let cell_of = |s: &State<D>| -> u64 {
            let ix = (math::floor((s[0] - lo[0]) / cell) as u64).min(cols - 1);
            let iy = math::floor((s[1] - lo[1]) / cell) as u64;
            iy * cols + ix
        };
        let n = self.n();
        let order = &mut scratch.counts[..n];
        for (k, o) in order.iter_mut().enumerate() {
            *o = k as u16;
        }
        order.sort_unstable_by_key(|&k| cell_of(&self.states[usize::from(k)]));

        let mut h = 0.0f32;
        let mut run_cell = None;
        let mut run_mass = 0.0f32;
        let mut flush = |mass: f32| {
            if mass > 0.0 {
                h -= mass * math::ln(mass);
            }
        };
        for &k in order.iter() {
            let k = usize::from(k);
            let c = cell_of(&self.states[k]);
            if run_cell != Some(c) {
                flush(run_mass);
                run_cell = Some(c);
                run_mass = 0.0;
            }
            run_mass += self.weights[k];
        }
        flush(run_mass);
        Ok(h + 2.0 * math::ln(cell))
    }
}
