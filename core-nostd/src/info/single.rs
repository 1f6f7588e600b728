//! Single-vehicle MI `I(z; theta)` (Eq. 19): the direct O(N Q) sum and the fast
//! path (cloud-in-cell deposit convolved with the tabulated kernel).
//!
//! Invariant: both paths share `H(z | theta)` exactly (the same per-particle
//! sums); only `H(z)` differs, by the deposit's third-order residual. A model's
//! "no return" outcome adds `-A ln A` to `H(z)`, `A = sum_k w_k atom(psi_k)`,
//! and its density is summed over the returned bins only.

use super::entropy::{neg_p_ln_p, AxisSum};
use super::predict::for_each_prediction;
use super::quadrature::Deposit;
use super::{split_mut, Mi, MiResult, MiScratch, Quadrature, CHUNK};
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
    /// `sum_k w_k atom(psi_k)`, the probability of "no return".
    pub atom: f32,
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

/// `-int p ln p dz` over the returned bins of `quad` (all of them but for a
/// censored model), for the density `floor + density[b - lo]` (the floor alone
/// outside the window that starts at bin `lo`).
pub(super) fn grid_entropy<const QMAX: usize, const TAPS: usize>(
    quad: &Quadrature<QMAX, TAPS>,
    floor: f32,
    density: &[f32],
    lo: usize,
) -> f32 {
    let floor_only = neg_p_ln_p(floor);
    let mut sum = AxisSum::new();
    for b in 0..quad.returned_bins() {
        sum.push(match b.checked_sub(lo).and_then(|i| density.get(i)) {
            Some(&d) => neg_p_ln_p(floor + d),
            None => floor_only,
        });
    }
    sum.integral(quad.bin_width(), quad.end_corrected())
}

/// The first `n` floats of `s` (all of it if shorter).
fn cut_mut(s: &mut [f32], n: usize) -> &mut [f32] {
    let n = n.min(s.len());
    &mut s[..n]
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
        let h_z = grid_entropy(quad, p.floor, density, p.lo) + neg_p_ln_p(p.atom);
        MiResult::new(h_z, p.h_cond)
    }

    /// The fast path's predictive density of a vehicle at `at` (the deposit
    /// convolved with the kernel): written to bins `lo..=hi` of the third Q
    /// floats of the work (read back with [`predictive_window`]), with the
    /// floor and `H(z | theta)` it goes with. The single MI and the
    /// consistency monitor's surprise share it. Needs `3 Q + 64` work floats.
    /// Never inlined: one copy serves both (the flight image has little flash).
    #[inline(never)]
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
        let (mut floor, mut h_cond, mut atom) = (0.0f32, 0.0f32, 0.0f32);
        // Known at compile time for a concrete model: nothing added without a censor.
        let censored = noise.censor().is_some();
        for_each_prediction(self.sensor, at, filter, batch, |w, psi| {
            dep.put(quad, psi, w);
            let (f, c) = noise.floor_and_entropy(psi);
            floor += w * f;
            h_cond += w * c;
            if censored {
                atom += w * noise.atom(psi);
            }
        });
        // Outside the deposit's reach the density is the floor alone.
        let (lo, hi) = dep.support(quad).unwrap_or((1, 0));
        let window = density.get_mut(lo..=hi).unwrap_or(&mut []);
        dep.convolve_into(quad, lo, window);
        FastPredictive {
            floor,
            h_cond,
            atom,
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
        let (mut floor, mut h_cond, mut atom) = (0.0f32, 0.0f32, 0.0f32);
        let returned = cut_mut(density, self.quad.returned_bins());
        let censored = noise.censor().is_some();
        for_each_prediction(self.sensor, at, filter, batch, |w, psi| {
            floor += w * noise.floor(psi);
            h_cond += w * noise.conditional_entropy(psi);
            if censored {
                atom += w * noise.atom(psi);
            }
            for (b, d) in returned.iter_mut().enumerate() {
                *d += w * self.peak_at(b, psi);
            }
        });
        let h_z = grid_entropy(self.quad, floor, returned, 0) + neg_p_ln_p(atom);
        MiResult::new(h_z, h_cond)
    }
}
