//! The entropy sums of the MI: `-p ln p` of a density, and the midpoint rule
//! along a grid axis with Kahan compensation and the Euler-Maclaurin end
//! correction (the integral of Eq. 15 on the Q bins of a [`super::Quadrature`]).
//!
//! Invariant: a sum of finite values is finite; densities below
//! `NEGLIGIBLE_DENSITY` contribute exactly 0.

use crate::math;

/// contributes `-p ln p <= 2.8e-11` per unit area, at most 1.1e-9 nats over the
/// whole (2 pi)^2 pair domain, far below the 3.6e-7 nats an f32 `H(z)` of ~6 nats
/// resolves. Skipping their `ln` saves most of the pairwise grid's (where the
/// bounded model's floor leaves most cells at ~1e-20).
const NEGLIGIBLE_DENSITY: f32 = 1e-12;

/// `-p ln p` for the entropy sums; 0 for p below [`NEGLIGIBLE_DENSITY`] (including
/// p <= 0: the corrected fast kernel can dip a hair below 0 in far tails, where the
/// true density is ~0 too).
#[inline]
pub(super) fn neg_p_ln_p(p: f32) -> f32 {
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
pub(super) struct AxisSum {
    sum: f32,
    comp: f32,
    first: [f32; 3],
    last: [f32; 3],
    count: usize,
}

impl AxisSum {
    pub(super) fn new() -> Self {
        Self {
            sum: 0.0,
            comp: 0.0,
            first: [0.0; 3],
            last: [0.0; 3],
            count: 0,
        }
    }

    #[inline]
    pub(super) fn push(&mut self, v: f32) {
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
    pub(super) fn integral(&self, h: f32, correct: bool) -> f32 {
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
pub(super) fn row_integral(values: &[f32], h: f32, correct: bool) -> f32 {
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
