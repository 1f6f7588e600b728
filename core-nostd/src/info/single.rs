//! Single-vehicle MI `I(z; theta)` (Eq. 19): the direct O(N Q) sum and the fast
//! path (cloud-in-cell deposit convolved with the tabulated kernel).
//!
//! Invariant: both paths share `H(z | theta)` exactly (the same per-particle
//! sums); only `H(z)` differs, by the deposit's third-order residual.

use super::entropy::{neg_p_ln_p, AxisSum};
use super::predict::for_each_prediction;
use super::quadrature::Deposit;
use super::{split_mut, Mi, MiResult, MiScratch, CHUNK};
use crate::filter::ParticleFilter;
use crate::sensor::{NoiseModel, Sensor};
use nalgebra::Vector2;

/// What [`Mi::fast_predictive`] computed besides the density.
#[derive(Debug, Clone, Copy)]
pub(super) struct FastPredictive {
    /// `sum_k w_k f(psi_k)`, the floor under the whole grid.
    pub floor: f32,
    /// `sum_k w_k c(psi_k)`.
    pub h_cond: f32,
    /// The bins the density covers (`lo > hi`: none).
    pub lo: usize,
    pub hi: usize,
}

/// The density [`Mi::fast_predictive`] wrote: bins `lo..=hi` of the third `q`
/// floats of `work` (empty when `lo > hi`).
pub(super) fn predictive_window(work: &[f32], q: usize, lo: usize, hi: usize) -> &[f32] {
    work.get(2 * q..3 * q)
        .and_then(|d| d.get(lo..=hi))
        .unwrap_or(&[])
}

impl<S: Sensor, const QMAX: usize, const TAPS: usize> Mi<'_, S, QMAX, TAPS> {
    pub(super) fn single_fast<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let quad = self.quad;
        let q = quad.bins();
        let p = self.fast_predictive(filter, at, scratch);
        let density = predictive_window(&scratch.work, q, p.lo, p.hi);
        let floor_only = neg_p_ln_p(p.floor);
        let mut sum = AxisSum::new();
        for b in 0..q {
            sum.push(match b.checked_sub(p.lo).and_then(|i| density.get(i)) {
                Some(&d) => neg_p_ln_p(p.floor + d),
                None => floor_only,
            });
        }
        let correct = quad.end_corrected();
        MiResult::new(sum.integral(quad.bin_width(), correct), p.h_cond)
    }

    /// The fast path's predictive density of a vehicle at `at` (the deposit
    /// convolved with the kernel): written to bins `lo..=hi` of the third Q
    /// floats of the work (read back with [`predictive_window`]), with the
    /// floor and `H(z | theta)` it goes with. The single MI and the
    /// consistency monitor's surprise share it. Needs `3 Q + 64` work floats.
    pub(super) fn fast_predictive<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        at: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> FastPredictive {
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
        let window = density.get_mut(lo..=hi).unwrap_or(&mut []);
        dep.convolve_into(quad, lo, window);
        FastPredictive {
            floor,
            h_cond,
            lo,
            hi,
        }
    }

    pub(super) fn single_direct<const N: usize, const D: usize, const W: usize>(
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
}
