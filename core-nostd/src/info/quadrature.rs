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
//! `R = ceil(5 sigma / h)`. There the Gaussian is 3.7e-6 of its peak, and the mass
//! beyond is 5.7e-7, below what the f32 entropy sums resolve. R is capped at Q/2
//! for a periodic Z (the table is then the whole circle) and at `min(Q, QMAX - 1)`
//! otherwise. A kernel wider than the grid is truncated at its span, which happens
//! only for sigma comparable to |Z|.
//!
//! The table holds `TAPS` entries (8 bytes each), a const generic that defaults to
//! QMAX, which any kernel on any grid fits. A smaller table saves RAM where sigma is
//! known: the paper's sigma = 0.1 needs 22 taps on 256 bins, 7 on 64. A grid whose
//! kernel needs more is an `Err` ([`MiError::KernelTooWide`]), never a truncation.
//!
//! The convolution (`Deposit::convolve_into`) pairs the two bins at each offset
//! (one multiply per tap for both) and sums each output bin's offsets in
//! increasing order, so its bits do not depend on how the cells are fetched.
//!
//! A noise model with a "no return" outcome ([`NoiseModel::censor`], the range
//! sensor's maximum range c) is gridded so that c falls on a bin edge: the
//! first `Q_r` bins, up to c, are readings (the returned bins), and the rest
//! extend the grid at least 8 sigma beyond c, only so that predictions beyond
//! c (clamped to the grid's top) deposit their kernels where they belong. The
//! entropy sums read the returned bins only; the outcome itself is a point
//! mass the MI paths add from the model's [`NoiseModel::atom`].
//!
//! Invariants: `4 <= Q <= QMAX`; `R < TAPS`; all table entries finite; `Q_r = Q`
//! without a censor, else `2 <= Q_r` and `Q - Q_r > R`.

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
/// `QMAX` is the compile-time bin capacity, `TAPS` that of the kernel table; the bin
/// count Q is chosen at run time.
#[derive(Debug, Clone)]
pub struct Quadrature<const QMAX: usize, const TAPS: usize = QMAX> {
    q: usize,
    /// Bins that are readings: Q, or those below the censoring point (Q fits 16 bits).
    returned: u16,
    /// The grid's span (the model's, or extended to whole bins past its censor).
    domain: MeasurementDomain,
    /// The top of the model's own domain, to recognize it (the rest is the grid's).
    model_hi: f32,
    h: f32,
    /// `1 / h`, so placing a prediction on the grid takes no division.
    inv_h: f32,
    sigma: f32,
    /// `peak(0)` and `floor(0)` of the model tabulated, to recognize it.
    signature: (f32, f32),
    radius: usize,
    /// Fraction bits of a packed coordinate ([`Self::pack`]).
    frac_bits: u32,
    /// `2^-F`, exact.
    frac_unit: f32,
    /// [`Self::packed_measurement`] as `v * slope + offset`: one multiply-add.
    packed_slope: f32,
    packed_offset: f32,
    /// `[g(t h), h^2 / 2 g''(t h)]` for `t = 0..=R`, side by side as the
    /// convolution reads them.
    taps: [[f32; 2]; TAPS],
}

impl<const QMAX: usize, const TAPS: usize> Quadrature<QMAX, TAPS> {
    // Bins (plus one) are stored as u16 and `Q - 1e-3` must round below Q in f32.
    const CAPACITY_OK: () = assert!(QMAX >= MIN_BINS && QMAX <= 32_768 && TAPS >= 1);

    /// Zeros, held only by an agent not yet built (`Agent::empty`), which refuses
    /// every call that would read it.
    pub(crate) const fn unset() -> Self {
        const NONE: MeasurementDomain = MeasurementDomain {
            lo: 0.0,
            hi: 0.0,
            periodic: false,
        };
        Self {
            q: 0,
            returned: 0,
            domain: NONE,
            model_hi: 0.0,
            h: 0.0,
            inv_h: 0.0,
            sigma: 0.0,
            signature: (0.0, 0.0),
            radius: 0,
            frac_bits: 0,
            frac_unit: 0.0,
            packed_slope: 0.0,
            packed_offset: 0.0,
            taps: [[0.0; 2]; TAPS],
        }
    }

    /// Tabulates `noise` on `q` bins.
    pub fn new(noise: &impl NoiseModel, q: usize) -> Result<Self, MiError> {
        let () = Self::CAPACITY_OK;
        if !(MIN_BINS..=QMAX).contains(&q) {
            return Err(MiError::InvalidBins {
                requested: q,
                capacity: QMAX,
            });
        }
        let model = noise.domain();
        let (domain, returned) = match noise.censor() {
            None => (model, q),
            Some(c) => {
                // Whole bins up to c, so the grid's top is at or beyond the model's.
                let share = (c - model.lo) / model.width();
                let returned = (q as f32 * share) as usize;
                if !(share > 0.0 && share < 1.0) || returned < 2 {
                    return Err(MiError::CensorGrid { requested: q });
                }
                let h = (c - model.lo) / returned as f32;
                let hi = model.lo + q as f32 * h;
                let grid = MeasurementDomain { hi, ..model };
                (grid, returned)
            }
        };
        let h = domain.width() / q as f32;
        let sigma = noise.sigma();
        let cap = if domain.periodic {
            q / 2
        } else {
            q.min(QMAX - 1)
        };
        let want = math::ceil_to_usize(REACH_SIGMAS * sigma / h);
        let radius = want.min(cap);
        // Beyond a censor, the kernel of a prediction clamped to the top must not
        // reach the returned bins.
        if returned < q && q - returned <= radius {
            return Err(MiError::CensorGrid { requested: q });
        }
        if radius >= TAPS {
            return Err(MiError::KernelTooWide {
                taps: radius + 1,
                capacity: TAPS,
            });
        }
        // Q <= 32 768 takes at most 16 bits; the rest of a u16 is fraction.
        let frac_bits = 16u32.saturating_sub(usize::BITS - q.leading_zeros());
        let mut taps = [[0.0; 2]; TAPS];
        for (t, tap) in taps.iter_mut().enumerate().take(radius + 1) {
            let d = t as f32 * h;
            *tap = [noise.peak(d), 0.5 * h * h * noise.peak_curvature(d)];
        }
        if taps.iter().flatten().any(|v| !v.is_finite()) {
            return Err(MiError::InvalidBins {
                requested: q,
                capacity: QMAX,
            });
        }
        Ok(Self {
            q,
            returned: returned as u16,
            domain,
            model_hi: model.hi,
            h,
            inv_h: 1.0 / h,
            sigma,
            signature: (noise.peak(0.0), noise.floor(0.0)),
            radius,
            frac_bits,
            frac_unit: 1.0 / (1u32 << frac_bits) as f32,
            // z = lo + (x + 1/2) h with x = v 2^-F - 1.
            packed_slope: h / (1u32 << frac_bits) as f32,
            packed_offset: domain.lo - 0.5 * h,
            taps,
        })
    }

    /// The kernel taps `[g(t h), h^2 / 2 g''(t h)]`, `t = 0..=R`.
    pub(super) fn kernel_taps(&self) -> &[[f32; 2]] {
        // `new` keeps radius < TAPS; the `min` shows it.
        &self.taps[..=self.radius.min(TAPS.saturating_sub(1))]
    }

    /// Number of bins Q.
    pub fn bins(&self) -> usize {
        // `new` keeps q <= QMAX; the `min` lets the optimizer see it.
        self.q.min(QMAX)
    }

    /// Bins that are readings, `Q_r`: all Q but for a censored model (see the
    /// module docs).
    pub fn returned_bins(&self) -> usize {
        usize::from(self.returned).min(self.bins())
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

    /// The span the grid covers: the model's measurement domain, extended to a
    /// whole bin count past a censor.
    pub fn domain(&self) -> MeasurementDomain {
        self.domain
    }

    /// Whether this grid was tabulated for `noise`.
    pub(super) fn matches(&self, noise: &impl NoiseModel) -> bool {
        self.sigma == noise.sigma()
            && MeasurementDomain {
                hi: self.model_hi,
                ..self.domain
            } == noise.domain()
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

    /// A [`Self::coordinate`] packed in 16 bits, so the fast pairwise path keeps two
    /// per particle in one word: `x + 1` in fixed point with `F = 16 - bits(Q)`
    /// fraction bits, rounded to nearest. The step, `2^-F` bins, is at most
    /// `|Z| / 2^15` whatever Q (1.9e-4 rad for bearings), so the packed coordinate
    /// is within `|Z| / 2^16` of `x` (9.6e-5 rad, 1e-3 sigma at the paper's
    /// sigma = 0.1): moving every prediction by that little changes an entropy by
    /// about `(9.6e-5 / sigma)^2 / 6`, 1.5e-7 nats, below f32 resolution of ~6 nats.
    /// The bin `j` it unpacks to stays in `[-1, Q - 1]`, as `x`'s does.
    #[inline]
    pub(super) fn pack(&self, x: f32) -> u16 {
        let scale = (1u32 << self.frac_bits) as f32;
        // x + 1 >= 0, so truncating after + 0.5 rounds; `as` saturates.
        let v = ((x + 1.0) * scale + 0.5) as u32;
        // At most Q + 1 - 2^-F, which fits 16 bits since Q + 1 <= 2^bits(Q).
        let top = ((self.q as u32 + 1) << self.frac_bits).saturating_sub(1);
        v.min(top).min(u32::from(u16::MAX)) as u16
    }

    /// A [`Self::pack`]ed coordinate as bin and fraction, exactly (the fraction
    /// has at most 16 significant bits).
    #[inline]
    pub(super) fn unpack_split(&self, v: u16) -> (isize, f32) {
        let v = u32::from(v);
        let j = (v >> self.frac_bits) as isize - 1;
        let mask = (1u32 << self.frac_bits) - 1;
        let f = (v & mask) as f32 * self.frac_unit;
        (j, f)
    }

    /// The bin key of a packed coordinate in the pairwise sweep: `j + 1` (in
    /// `0..=Q`) on a bounded Z, `j mod Q` on a periodic one.
    #[inline]
    pub(super) fn packed_key(&self, v: u16) -> usize {
        let k = (u32::from(v) >> self.frac_bits) as usize;
        if self.domain.periodic {
            // k = j + 1 in 0..=Q; j = -1 is bin Q - 1.
            if k == 0 {
                self.q.saturating_sub(1)
            } else {
                (k - 1) % self.q.max(1)
            }
        } else {
            k
        }
    }

    /// The measurement at a packed coordinate, `lo + (x + 1/2) h` as one
    /// multiply-add (a few f32 roundings of it), within the packing step of the
    /// prediction it came from.
    #[inline]
    pub(super) fn packed_measurement(&self, v: u16) -> f32 {
        f32::from(v) * self.packed_slope + self.packed_offset
    }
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

    #[inline(always)]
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
    #[inline(always)]
    pub fn put<const QMAX: usize, const TAPS: usize>(
        &mut self,
        quad: &Quadrature<QMAX, TAPS>,
        psi: f32,
        w: f32,
    ) {
        self.put_coordinate(quad, quad.coordinate(psi), w);
    }

    /// Deposits weight `w` at grid coordinate `x` (from [`Quadrature::coordinate`]).
    #[inline(always)]
    pub fn put_coordinate<const QMAX: usize, const TAPS: usize>(
        &mut self,
        quad: &Quadrature<QMAX, TAPS>,
        x: f32,
        w: f32,
    ) {
        let (j, f) = Quadrature::<QMAX, TAPS>::split(x);
        self.put_fraction(quad, j, f, w);
    }

    /// Deposits weight `w` at a [`Quadrature::pack`]ed coordinate.
    #[inline(always)]
    pub fn put_packed<const QMAX: usize, const TAPS: usize>(
        &mut self,
        quad: &Quadrature<QMAX, TAPS>,
        v: u16,
        w: f32,
    ) {
        let (j, f) = quad.unpack_split(v);
        self.put_fraction(quad, j, f, w);
    }

    /// Deposits weight `w` a fraction `f` of the way from bin `j` to `j + 1`.
    #[inline(always)]
    fn put_fraction<const QMAX: usize, const TAPS: usize>(
        &mut self,
        quad: &Quadrature<QMAX, TAPS>,
        j: isize,
        f: f32,
        w: f32,
    ) {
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

    /// The deposit convolved with the corrected kernel at output bins
    /// `from..from + out.len()`, written to `out`: for each bin `b`,
    /// `sum_j mass_j g(z_b - c_j) - var_j h^2/2 g''(z_b - c_j)` summed by offset
    /// `t = |b - j|` with the two bins at each offset taken together,
    /// `p_0 m_b - c_0 v_b + sum_{t = 1..=R} [p_t (m_{b-t} + m_{b+t}) - c_t (v_{b-t} + v_{b+t})]`
    /// (one multiply per tap for two bins). The cells are the grid's bins, the guard
    /// bins -1 and Q of a bounded domain (what fell beyond its ends), and 0 beyond
    /// those; on a periodic domain bins wrap, and the offset of exactly half the
    /// circle, whose two bins are one, has its tap halved so the bin counts once.
    /// Callers keep `from + out.len() <= Q`; a window beyond the arrays is written 0.
    ///
    /// Offset by offset over all the bins, so each bin's sum runs in the order above
    /// whichever way its cells are fetched (as slices where both bins of the offset
    /// are in the arrays, which vectorizes; cell by cell at the ends: guards,
    /// periodic wrap, zeros), and the same bits on every target.
    pub fn convolve_into<const QMAX: usize, const TAPS: usize>(
        &self,
        quad: &Quadrature<QMAX, TAPS>,
        from: usize,
        out: &mut [f32],
    ) {
        let n = quad.q.min(self.mass.len()).min(self.var.len());
        let end = from + out.len();
        let taps = quad.kernel_taps();
        let (Some(&[p0, c0]), Some(m0), Some(v0)) = (
            taps.first(),
            self.mass.get(from..end),
            self.var.get(from..end),
        ) else {
            out.fill(0.0);
            return;
        };
        for (o, (&m, &v)) in out.iter_mut().zip(m0.iter().zip(v0)) {
            *o = p0 * m - c0 * v;
        }
        if self.lo > self.hi {
            return;
        }
        // Offsets beyond the touched span [lo, hi] reach no deposit from any output
        // bin (on a periodic domain too: an offset that wraps is at least as far).
        let far = (end as isize - 1 - self.lo).max(self.hi - from as isize);
        let reach = (far.max(0) as usize).min(taps.len() - 1);
        let (lo, hi) = (self.lo, self.hi);
        for (t, &[p, c]) in taps.iter().enumerate().take(reach + 1).skip(1) {
            let ti = t as isize;
            // The bins with a touched cell at offset t: [lo + t, hi + t] (left cell)
            // and [lo - t, hi - t] (right one); the others add a zero term, skipped.
            // On a periodic domain the cells wrap, so every bin is visited.
            let ranges = if quad.domain.periodic {
                [(0, n as isize - 1), (1, 0)]
            } else if lo + ti <= hi - ti + 1 {
                [(lo - ti, hi + ti), (1, 0)]
            } else {
                [(lo - ti, hi - ti), (lo + ti, hi + ti)]
            };
            for (r0, r1) in ranges {
                let r0 = r0.max(from as isize);
                let r1 = r1.min(end as isize - 1);
                if r0 <= r1 {
                    self.add_offset(quad, (t, p, c), (r0 as usize, r1 as usize + 1), from, out);
                }
            }
        }
    }

    /// Adds the offset-`t` terms (taps `p`, `c`) of [`Self::convolve_into`] to the
    /// output bins `b0..b1` (within `from..from + out.len()`).
    #[inline]
    fn add_offset<const QMAX: usize, const TAPS: usize>(
        &self,
        quad: &Quadrature<QMAX, TAPS>,
        (t, p, c): (usize, f32, f32),
        (b0, b1): (usize, usize),
        from: usize,
        out: &mut [f32],
    ) {
        let n = quad.q.min(self.mass.len()).min(self.var.len());
        // Bins whose both cells at offset t are in the arrays: b in [t, n - 1 - t].
        let (i0, i1) = (b0.max(t), b1.min(n.saturating_sub(t)));
        if i0 < i1 {
            if let (Some(o), Some(ml), Some(mr), Some(vl), Some(vr)) = (
                out.get_mut(i0 - from..i1 - from),
                self.mass.get(i0 - t..i1 - t),
                self.mass.get(i0 + t..i1 + t),
                self.var.get(i0 - t..i1 - t),
                self.var.get(i0 + t..i1 + t),
            ) {
                for (o, ((&ml, &mr), (&vl, &vr))) in
                    o.iter_mut().zip(ml.iter().zip(mr).zip(vl.iter().zip(vr)))
                {
                    *o += p * (ml + mr) - c * (vl + vr);
                }
            }
        }
        let (e0, e1) = (i0.min(b1), i1.max(i0).min(b1));
        for b in (b0..e0).chain(e1..b1) {
            if let Some(o) = out.get_mut(b - from) {
                *o += self.edge_term(quad, b as isize, t as isize, p, c);
            }
        }
    }

    /// The offset-`t` term of [`Self::convolve_into`] at bin `b` where a cell is
    /// beyond the arrays: a guard, a wrapped bin of a periodic domain or nothing.
    fn edge_term<const QMAX: usize, const TAPS: usize>(
        &self,
        quad: &Quadrature<QMAX, TAPS>,
        b: isize,
        t: isize,
        p: f32,
        c: f32,
    ) -> f32 {
        let n = quad.q as isize;
        let periodic = quad.domain.periodic;
        let cell = |i: isize| -> (f32, f32) {
            let i = if periodic { i.rem_euclid(n.max(1)) } else { i };
            if i == -1 {
                self.guard_lo
            } else if i == n {
                self.guard_hi
            } else {
                let i = i as usize;
                match (self.mass.get(i), self.var.get(i)) {
                    (Some(&m), Some(&v)) => (m, v),
                    _ => (0.0, 0.0),
                }
            }
        };
        let ((ml, vl), (mr, vr)) = (cell(b - t), cell(b + t));
        // Half the circle away both sides are one bin: its tap halved (exactly), it
        // counts once.
        let (p, c) = if periodic && 2 * t == n {
            (0.5 * p, 0.5 * c)
        } else {
            (p, c)
        };
        p * (ml + mr) - c * (vl + vr)
    }

    /// Output bins that can be non-zero: the touched span widened by R, clipped to
    /// the grid (the whole grid when the span wraps around a periodic domain).
    pub fn support<const QMAX: usize, const TAPS: usize>(
        &self,
        quad: &Quadrature<QMAX, TAPS>,
    ) -> Option<(usize, usize)> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::Sensor;
    use crate::sensor::{BoundedGaussian, WrappedGaussian};

    /// [`Deposit::convolve_into`]'s formula bin by bin, every cell fetched with
    /// wrap, guards and zeros, in the documented order.
    fn reference<const QMAX: usize, const TAPS: usize>(
        dep: &Deposit<'_>,
        quad: &Quadrature<QMAX, TAPS>,
        b: usize,
    ) -> f32 {
        let n = quad.bins() as isize;
        let periodic = quad.domain().periodic;
        let cell = |i: isize| {
            let i = if periodic { i.rem_euclid(n) } else { i };
            match i {
                -1 => dep.guard_lo,
                i if i == n => dep.guard_hi,
                i if (0..n).contains(&i) => (dep.mass[i as usize], dep.var[i as usize]),
                _ => (0.0, 0.0),
            }
        };
        let taps = quad.kernel_taps();
        let b = b as isize;
        let (m0, v0) = cell(b);
        let mut s = taps[0][0] * m0 - taps[0][1] * v0;
        for (t, &[p, c]) in taps.iter().enumerate().skip(1) {
            let t = t as isize;
            let ((ml, vl), (mr, vr)) = (cell(b - t), cell(b + t));
            // Half the circle away both sides are the same bin: count it once.
            let (p, c) = if periodic && 2 * t == n {
                (p / 2.0, c / 2.0)
            } else {
                (p, c)
            };
            s += p * (ml + mr) - c * (vl + vr);
        }
        s
    }

    /// Deposits `k` predictions spread over `[lo, hi]` with varied weights.
    fn fill<const QMAX: usize, const TAPS: usize>(
        dep: &mut Deposit<'_>,
        quad: &Quadrature<QMAX, TAPS>,
        lo: f32,
        hi: f32,
    ) {
        let k = 37;
        for i in 0..k {
            let u = i as f32 / (k - 1) as f32;
            dep.put(quad, lo + (hi - lo) * u, 0.5 + (i % 5) as f32 * 0.25);
        }
    }

    fn check<const QMAX: usize, const TAPS: usize>(
        quad: &Quadrature<QMAX, TAPS>,
        spans: &[(f32, f32)],
    ) {
        let q = quad.bins();
        for &(lo, hi) in spans {
            let (mut mass, mut var) = ([0.0f32; QMAX], [0.0f32; QMAX]);
            let mut dep = Deposit::new(&mut mass[..q], &mut var[..q]);
            fill(&mut dep, quad, lo, hi);
            let mut all = [0.0f32; QMAX];
            dep.convolve_into(quad, 0, &mut all[..q]);
            for b in 0..q {
                let want = reference(&dep, quad, b);
                assert_eq!(
                    all[b].to_bits(),
                    want.to_bits(),
                    "bin {b} of {q}, span {lo}..{hi}"
                );
            }
            // Any window of output bins gives the bins' same bits.
            for (from, len) in [(0, 1), (3, 10), (q / 2, q / 4), (q - 5, 5)] {
                let mut part = [0.0f32; QMAX];
                dep.convolve_into(quad, from, &mut part[..len]);
                for i in 0..len {
                    assert_eq!(
                        part[i].to_bits(),
                        all[from + i].to_bits(),
                        "bin {}",
                        from + i
                    );
                }
            }
        }
    }

    #[test]
    fn convolution_is_its_formula_on_a_bounded_grid_edges_and_guards_included() {
        let pi = core::f32::consts::PI;
        for (sigma, q) in [(0.1, 256), (0.1, 64), (0.5, 64), (3.0, 16)] {
            let noise = BoundedGaussian::new(sigma).unwrap();
            let quad = Quadrature::<256>::new(&noise, q).unwrap();
            // Middle, both ends (guards), a single point, the whole domain.
            check(
                &quad,
                &[(-0.3, 0.4), (-pi, -2.9), (2.9, pi), (1.0, 1.0), (-pi, pi)],
            );
        }
    }

    #[test]
    fn convolution_is_its_formula_on_a_periodic_grid_half_circle_tap_included() {
        let pi = core::f32::consts::PI;
        // sigma 2 on 16 bins: R = Q/2, the tap that reaches the same bin both ways.
        for (sigma, q) in [(0.1, 256), (0.2, 64), (2.0, 16)] {
            let noise = WrappedGaussian::new(sigma, 0.05).unwrap();
            let quad = Quadrature::<256>::new(&noise, q).unwrap();
            if sigma == 2.0 {
                assert_eq!(2 * quad.radius(), q);
            }
            check(
                &quad,
                &[(-0.3, 0.4), (-pi, -2.9), (2.9, 3.1), (3.0, 3.0), (-pi, 3.1)],
            );
        }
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
                crate::sensor::BearingSensor::wrapped(0.1, 0.0).unwrap()
            } else {
                crate::sensor::BearingSensor::bounded(0.1).unwrap()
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
}
