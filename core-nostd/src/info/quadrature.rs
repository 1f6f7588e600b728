//! The measurement grid and the tabulated noise kernel for the fast MI path.
//!
//! Grid: Q midpoint bins over Z, `z_q = lo + (q + 1/2) h`, `h = |Z| / Q`.
//!
//! Fast path (cloud-in-cell with a curvature correction): a particle whose
//! prediction psi sits a fraction `f` of the way from bin centre `j` to `j + 1` is
//! deposited as mass `(1 - f) w` at `j` and `f w` at `j + 1` (linear deposit). The
//! density the grid then represents is, to second order in h,
//! `w [g(z - psi) + f (1 - f) h^2 / 2 g''(z - psi)]`: linear deposit keeps the mean
//! and adds variance `f (1 - f) h^2`. That extra variance, which would bias H(z)
//! by up to `h^2 / (12 sigma^2)` nats (0.005 at sigma Q = 25.6), is removed by also
//! depositing `w f (1 - f)` and subtracting its convolution with
//! `h^2 / 2 g''`. What remains is the third-order term, about `(h / sigma)^3 / 50`
//! nats (3e-4 at sigma Q = 25.6 for a cloud collapsed on one point, far less for a
//! spread cloud; measured about a quarter of that).
//!
//! The kernel tables hold `g(t h)` and `h^2 / 2 g''(t h)` for `t = 0..=R`, with
//! `R = ceil(5 sigma / h)` (the Gaussian is 3.7e-6 of its peak there and the mass
//! beyond is 5.7e-7, below what the f32 entropy sums resolve), capped
//! at Q/2 for a periodic Z (the table is then the whole circle) and at
//! `min(Q, QMAX - 1)` otherwise (a kernel wider than the grid is truncated at its
//! span; this only happens for sigma comparable to |Z|).
//!
//! Invariants: `4 <= Q <= QMAX`; all table entries finite.

use super::MiError;
use crate::math;
use crate::sensor::{MeasurementDomain, NoiseModel};

/// Widest bin, in sigmas, on which the end correction of the entropy sums applies.
const END_CORRECTION_MAX_H: f32 = 0.3;

/// Kernel reach in standard deviations.
const REACH_SIGMAS: f32 = 5.0;

/// The smallest grid accepted.
pub const MIN_BINS: usize = 4;

/// Measurement grid plus the noise kernel tabulated on it, for one noise model.
/// `QMAX` is the compile-time capacity; the bin count Q is chosen at run time.
#[derive(Debug, Clone)]
pub struct Quadrature<const QMAX: usize> {
    q: usize,
    domain: MeasurementDomain,
    h: f32,
    /// `1 / h`, so placing a prediction on the grid takes no division.
    inv_h: f32,
    sigma: f32,
    /// `peak(0)` and `floor(0)` of the model tabulated, to recognize it.
    signature: (f32, f32),
    radius: usize,
    peak: [f32; QMAX],
    curvature: [f32; QMAX],
}

impl<const QMAX: usize> Quadrature<QMAX> {
    // Bins (plus one) are stored as u16 and `Q - 1e-3` must round below Q in f32.
    const CAPACITY_OK: () = assert!(QMAX >= MIN_BINS && QMAX <= 32_768);

    /// Tabulates `noise` on `q` bins.
    pub fn new(noise: &impl NoiseModel, q: usize) -> Result<Self, MiError> {
        let () = Self::CAPACITY_OK;
        if !(MIN_BINS..=QMAX).contains(&q) {
            return Err(MiError::InvalidBins {
                requested: q,
                capacity: QMAX,
            });
        }
        let domain = noise.domain();
        let h = domain.width() / q as f32;
        let sigma = noise.sigma();
        let cap = if domain.periodic {
            q / 2
        } else {
            q.min(QMAX - 1)
        };
        let want = math::ceil_to_usize(REACH_SIGMAS * sigma / h);
        // cap <= QMAX - 1 already (q / 2 < QMAX); the second `min` shows it.
        let radius = want.min(cap).min(QMAX - 1);
        let mut peak = [0.0; QMAX];
        let mut curvature = [0.0; QMAX];
        for (t, (p, c)) in peak
            .iter_mut()
            .zip(&mut curvature)
            .enumerate()
            .take(radius + 1)
        {
            let d = t as f32 * h;
            *p = noise.peak(d);
            *c = 0.5 * h * h * noise.peak_curvature(d);
        }
        if peak.iter().chain(&curvature).any(|v| !v.is_finite()) {
            return Err(MiError::InvalidBins {
                requested: q,
                capacity: QMAX,
            });
        }
        Ok(Self {
            q,
            domain,
            h,
            inv_h: 1.0 / h,
            sigma,
            signature: (noise.peak(0.0), noise.floor(0.0)),
            radius,
            peak,
            curvature,
        })
    }

    /// The kernel taps `g(t h)` and `h^2 / 2 g''(t h)`, `t = 0..=R`.
    pub(super) fn kernel_taps(&self) -> (&[f32], &[f32]) {
        // `new` keeps radius <= QMAX - 1; the `min` shows it.
        let r = self.radius.min(QMAX - 1);
        (&self.peak[..=r], &self.curvature[..=r])
    }

    /// Number of bins Q.
    pub fn bins(&self) -> usize {
        // `new` keeps q <= QMAX; the `min` lets the optimizer see it.
        self.q.min(QMAX)
    }

    /// Bin width h.
    pub fn bin_width(&self) -> f32 {
        self.h
    }

    /// Centre of bin q.
    pub fn center(&self, q: usize) -> f32 {
        self.domain.lo + (q as f32 + 0.5) * self.h
    }

    /// Kernel half-width R in bins.
    pub fn radius(&self) -> usize {
        self.radius
    }

    /// Whether entropy sums on this grid take the midpoint rule's end correction:
    /// a bounded domain with bins at most 0.3 sigma wide (see `info::AxisSum`).
    pub fn end_corrected(&self) -> bool {
        !self.domain.periodic && self.h <= END_CORRECTION_MAX_H * self.sigma
    }

    /// The measurement domain the grid covers.
    pub fn domain(&self) -> MeasurementDomain {
        self.domain
    }

    /// Whether this grid was tabulated for `noise`.
    pub(super) fn matches(&self, noise: &impl NoiseModel) -> bool {
        self.sigma == noise.sigma()
            && self.domain == noise.domain()
            && self.signature == (noise.peak(0.0), noise.floor(0.0))
    }

    /// `psi` in bin units from the first bin centre, clamped to [-1, Q) (0 if not
    /// finite): split into the bin `j` left of it (possibly -1 or Q for a bounded
    /// domain; wrapped for a periodic one) and the fraction `f` in [0, 1) towards
    /// `j + 1`, kept by callers that deposit one
    /// prediction many times.
    #[inline]
    pub(super) fn coordinate(&self, psi: f32) -> f32 {
        let x = (psi - self.domain.lo) * self.inv_h - 0.5;
        if !x.is_finite() {
            return 0.0;
        }
        // Predictions lie in Z; the clamp only guards against rounding at its ends.
        math::clamp(x, -1.0, self.q as f32 - 1e-3)
    }

    /// A [`Self::coordinate`] as bin and fraction.
    #[inline]
    pub(super) fn split(x: f32) -> (isize, f32) {
        // x >= -1, so truncating x + 1 is floor(x) + 1 (cheaper than a soft floorf).
        let j = (x + 1.0) as isize - 1;
        (j, x - j as f32)
    }

    /// Kernel offset in bins between deposit bin `j` and output bin `q`, or `None`
    /// beyond the kernel's reach.
    #[inline]
    fn offset(&self, j: isize, q: isize) -> Option<usize> {
        let mut t = (q - j).unsigned_abs();
        if self.domain.periodic {
            t %= self.q;
            t = t.min(self.q - t);
        }
        (t <= self.radius).then_some(t)
    }
}

/// `v[from..=to]`, or nothing if that is not inside `v` (callers stay inside).
#[inline]
fn span(v: &[f32], from: usize, to: usize) -> &[f32] {
    v.get(from..=to).unwrap_or(&[])
}

/// A deposit of linear (cloud-in-cell) masses and their variance correction on Q
/// bins, with one guard bin beyond each end of a bounded domain.
#[derive(Debug)]
pub(super) struct Deposit<'a> {
    mass: &'a mut [f32],
    var: &'a mut [f32],
    guard_lo: (f32, f32),
    guard_hi: (f32, f32),
    /// Lowest and highest bins touched (guards -1 and Q included); lo > hi if none.
    lo: isize,
    hi: isize,
}

impl<'a> Deposit<'a> {
    /// A cleared deposit over the first Q entries of the two arrays.
    pub fn new(mass: &'a mut [f32], var: &'a mut [f32]) -> Self {
        mass.fill(0.0);
        var.fill(0.0);
        Self {
            mass,
            var,
            guard_lo: (0.0, 0.0),
            guard_hi: (0.0, 0.0),
            lo: isize::MAX,
            hi: isize::MIN,
        }
    }

    /// Empties the deposit (zeroing only what it touched).
    pub fn clear(&mut self) {
        if self.lo <= self.hi {
            let q = self.mass.len() as isize;
            let (lo, hi) = (self.lo.max(0) as usize, self.hi.min(q - 1));
            if hi >= lo as isize {
                let hi = hi as usize;
                if let Some(m) = self.mass.get_mut(lo..=hi) {
                    m.fill(0.0);
                }
                if let Some(v) = self.var.get_mut(lo..=hi) {
                    v.fill(0.0);
                }
            }
        }
        self.guard_lo = (0.0, 0.0);
        self.guard_hi = (0.0, 0.0);
        self.lo = isize::MAX;
        self.hi = isize::MIN;
    }

    #[inline]
    fn add(&mut self, q: isize, periodic: bool, j: isize, m: f32, v: f32) {
        let j = if periodic && (j < 0 || j >= q) {
            j.rem_euclid(q.max(1))
        } else {
            j
        };
        self.lo = self.lo.min(j);
        self.hi = self.hi.max(j);
        if j < 0 {
            self.guard_lo.0 += m;
            self.guard_lo.1 += v;
        } else if j >= q {
            self.guard_hi.0 += m;
            self.guard_hi.1 += v;
        } else if let (Some(mi), Some(vi)) =
            (self.mass.get_mut(j as usize), self.var.get_mut(j as usize))
        {
            // 0 <= j < q, the deposit's length.
            *mi += m;
            *vi += v;
        }
    }

    /// Deposits weight `w` at prediction `psi`.
    #[inline]
    pub fn put<const QMAX: usize>(&mut self, quad: &Quadrature<QMAX>, psi: f32, w: f32) {
        self.put_coordinate(quad, quad.coordinate(psi), w);
    }

    /// Deposits weight `w` at grid coordinate `x` (from [`Quadrature::coordinate`]).
    #[inline]
    pub fn put_coordinate<const QMAX: usize>(&mut self, quad: &Quadrature<QMAX>, x: f32, w: f32) {
        let (j, f) = Quadrature::<QMAX>::split(x);
        self.put_split(
            quad.q,
            quad.domain.periodic,
            j,
            (1.0 - f) * w,
            f * w,
            f * (1.0 - f),
        );
    }

    /// Deposits a prediction already split by [`Quadrature::split`] into bin `j` and
    /// the linear masses `m0` at `j` and `m1` at `j + 1` (weights `(1 - f) w` and
    /// `f w`), with `g = f (1 - f)` the share of each mass that is variance
    /// correction: what [`Self::put_coordinate`] deposits, for callers that deposit
    /// one prediction many times with different weights.
    #[inline(always)]
    pub fn put_split(&mut self, q: usize, periodic: bool, j: isize, m0: f32, m1: f32, g: f32) {
        if j >= 0 && (j as usize) + 1 < q && self.put_interior(j, m0, m1, g) {
            return;
        }
        let q = q as isize;
        self.add(q, periodic, j, m0, m0 * g);
        self.add(q, periodic, j + 1, m1, m1 * g);
    }

    /// The interior case of [`Self::put_split`]: bins `j >= 0` and `j + 1` both within
    /// the arrays (callers have checked `j + 1 < q`). Returns whether they were (and
    /// the masses went in).
    #[inline(always)]
    fn put_interior(&mut self, j: isize, m0: f32, m1: f32, g: f32) -> bool {
        let i = j as usize;
        let (Some(m), Some(v)) = (self.mass.get_mut(i..i + 2), self.var.get_mut(i..i + 2)) else {
            return false;
        };
        m[0] += m0;
        m[1] += m1;
        v[0] += m0 * g;
        v[1] += m1 * g;
        self.lo = self.lo.min(j);
        self.hi = self.hi.max(j + 1);
        true
    }

    /// [`Self::put_split`] of one split prediction into each of `deps` with its
    /// weight in `weights` (masses `(1 - f) w` and `f w`), the bounds checked once
    /// for the interior bins every prediction but the edge ones falls in. The fast
    /// pairwise sweep puts every particle into four deposits so.
    #[inline(always)]
    pub fn put_split_each<const K: usize>(
        deps: [&mut Self; K],
        q: usize,
        periodic: bool,
        (j, f, g): (isize, f32, f32),
        weights: [f32; K],
    ) {
        let i = j as usize;
        if j >= 0
            && i + 1 < q
            && deps
                .iter()
                .all(|d| d.mass.len() > i + 1 && d.var.len() > i + 1)
        {
            for (d, w) in deps.into_iter().zip(weights) {
                // Every deposit is long enough (checked above): this always lands.
                d.put_interior(j, (1.0 - f) * w, f * w, g);
            }
            return;
        }
        for (d, w) in deps.into_iter().zip(weights) {
            d.put_split(q, periodic, j, (1.0 - f) * w, f * w, g);
        }
    }

    /// The deposit convolved with the corrected kernel at output bin `b`:
    /// `sum_j mass_j g(z_b - c_j) - var_j h^2/2 g''(z_b - c_j)`.
    #[inline]
    pub fn density_at<const QMAX: usize>(&self, quad: &Quadrature<QMAX>, b: usize) -> f32 {
        if self.lo > self.hi {
            return 0.0;
        }
        let bi = b as isize;
        let n = quad.q as isize;
        let r = quad.radius as isize;
        let (peak, curv) = quad.kernel_taps();
        // Offsets are at most R, within the taps; a tap beyond would weigh nothing.
        let tap = |t: usize| match (peak.get(t), curv.get(t)) {
            (Some(&p), Some(&c)) => (p, c),
            _ => (0.0, 0.0),
        };
        if quad.domain.periodic && (bi < r || bi + r >= n || 2 * r + 1 >= n) {
            // Windows that wrap around the circle: index modulo Q.
            let mut s = 0.0;
            for j in 0..n {
                if let (Some(t), Some(m), Some(v)) = (
                    quad.offset(j, bi),
                    self.mass.get(j as usize),
                    self.var.get(j as usize),
                ) {
                    let (p, c) = tap(t);
                    s += m * p - v * c;
                }
            }
            return s;
        }
        // Bins left of b (offsets b - j) and right of b (offsets j - b), as slices
        // so the loops run without bounds checks (`span`: within the grid always).
        let a0 = (bi - r).max(self.lo).max(0);
        let a1 = (bi + r).min(self.hi).min(n - 1);
        let mut s = 0.0;
        if a0 <= bi && a0 <= a1 {
            let (from, to) = (a0 as usize, bi.min(a1) as usize);
            let (ms, vs) = (span(self.mass, from, to), span(self.var, from, to));
            for (k, (m, v)) in ms.iter().zip(vs).enumerate() {
                let (p, c) = tap(b - from - k);
                s += m * p - v * c;
            }
        }
        if a1 > bi && (bi + 1).max(a0) <= a1 {
            let (from, to) = ((bi + 1).max(a0) as usize, a1 as usize);
            let (ms, vs) = (span(self.mass, from, to), span(self.var, from, to));
            for (k, (m, v)) in ms.iter().zip(vs).enumerate() {
                let (p, c) = tap(from + k - b);
                s += m * p - v * c;
            }
        }
        if self.lo < 0 && bi < r {
            let (p, c) = tap((bi + 1) as usize);
            s += self.guard_lo.0 * p - self.guard_lo.1 * c;
        }
        if self.hi >= n && n - bi <= r {
            let (p, c) = tap((n - bi) as usize);
            s += self.guard_hi.0 * p - self.guard_hi.1 * c;
        }
        s
    }

    /// Output bins that can be non-zero: the touched span widened by R, clipped to
    /// the grid (the whole grid when the span wraps around a periodic domain).
    pub fn support<const QMAX: usize>(&self, quad: &Quadrature<QMAX>) -> Option<(usize, usize)> {
        if self.lo > self.hi {
            return None;
        }
        let n = quad.q as isize;
        let r = quad.radius as isize;
        let (lo, hi) = (self.lo, self.hi);
        if quad.domain.periodic && (hi - lo + 2 * r + 1 >= n || lo - r < 0 || hi + r >= n) {
            return Some((0, quad.q - 1));
        }
        Some(((lo - r).max(0) as usize, (hi + r).min(n - 1) as usize))
    }
}
