//! The target-state particle filter (paper Sec. III.B), fixed capacity, f32.
//!
//! A [`ParticleFilter<N, D>`] holds up to `N` particles (a compile-time capacity,
//! checked `0 < N <= 65535`) of a `D`-dimensional state (default 2: the target's
//! position in the plane; axes 0 and 1 are always the position, so a third axis such
//! as a beacon's orientation adds a component without changing the filter). The
//! active count `n <= N` is chosen at run time.
//!
//! Weights are kept linear and normalized, `w_k = exp((l_k - max) - ln_sum)` with
//! `l_k` the particle's log-weight and `(max, ln_sum)` their log-sum-exp. The Bayes
//! update (Eq. 12) works in logs, `l_k = ln w_k + ln p(z | theta_k)`, so no common
//! factor can underflow. It stores the result linear, which is what every reader
//! (the MI, the estimate, Neff, resampling) needs, without an `exp` per read and
//! without a second array. Zero likelihood (`-inf`) gives the particle weight 0. A
//! weight below the smallest f32 (about `e^-104` of the total) is 0, as its `exp`
//! would be to any reader.
//!
//! Invariants, held after every call, `Ok` or `Err`:
//! - every active state is finite and inside the [`Domain`];
//! - every weight is finite and >= 0, at least one is positive, and they sum to 1
//!   (to f32 rounding, about `n * 2^-24`);
//! - an `Err` leaves the filter bit-identical to before the call.
//!
//! Memory: `size_of::<ParticleFilter<1000>>()` is 12 040 bytes (8 000 of states,
//! 4 000 of weights, 40 of bookkeeping), asserted by a unit test; the update and
//! resampling use a caller-provided [`FilterScratch<N>`] of `6 N` bytes (6 000 bytes
//! at N = 1000), which a caller can share with other per-step work.

mod domain;
mod error;
pub mod resample;
mod roughen;
mod summary;
mod widen;

pub use domain::Domain;
pub use error::FilterError;
pub use resample::Resampler;

use crate::math::{self, LogSumExp};
use crate::rng::Rng;
use nalgebra::SVector;

/// A particle's state: a D-vector whose first two components are the position.
pub type State<const D: usize> = SVector<f32, D>;

/// Default Neff threshold as a fraction of n: resample when Neff < n / 2 (the paper).
pub const DEFAULT_NEFF_FRACTION: f32 = 0.5;
/// Default Gordon roughening constant K.
pub const DEFAULT_ROUGHENING: f32 = 0.7;

/// Prior distribution the particles are drawn from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prior<const D: usize> {
    /// Uniform over the box `[lo, hi]`, which must lie inside the domain (`lo <= hi`;
    /// `lo == hi` on an axis puts every particle at that coordinate).
    Uniform {
        /// Lower corner.
        lo: State<D>,
        /// Upper corner.
        hi: State<D>,
    },
    /// Independent Gaussian per axis, mean inside the domain, `std >= 0`. Draws that
    /// land outside the domain are folded back by reflection ([`Domain::fold`]), so
    /// this is exactly the Gaussian only when the domain holds nearly all its mass.
    Gaussian {
        /// Mean.
        mean: State<D>,
        /// Per-axis standard deviation.
        std: State<D>,
    },
}

/// Tunable behaviour of the filter, validated when the filter is built.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FilterConfig {
    /// Resampling scheme.
    pub resampler: Resampler,
    /// Resample when Neff < `neff_fraction * n`; in (0, 1].
    pub neff_fraction: f32,
    /// Gordon roughening constant K >= 0 (0 turns roughening off).
    pub roughening: f32,
    /// Whether the agent that owns the filter runs the consistency monitor
    /// over what it fuses ([`crate::monitor`]).
    pub monitor: bool,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            resampler: Resampler::Residual,
            neff_fraction: DEFAULT_NEFF_FRACTION,
            roughening: DEFAULT_ROUGHENING,
            monitor: true,
        }
    }
}

impl FilterConfig {
    fn validate(&self) -> Result<(), FilterError> {
        let f = self.neff_fraction;
        let k = self.roughening;
        if f > 0.0 && f <= 1.0 && k.is_finite() && k >= 0.0 {
            Ok(())
        } else {
            Err(FilterError::InvalidConfig)
        }
    }
}

/// Caller-provided working memory for [`ParticleFilter::update`], resampling and
/// [`ParticleFilter::entropy`]: `6 N` bytes. Its contents between calls mean nothing.
#[derive(Debug, Clone)]
pub struct FilterScratch<const N: usize> {
    /// A 32-bit word per particle: the update's staged log-likelihoods (f32 bits),
    /// an MI path's packed grid coordinates ([`crate::MiScratch::filter_scratch`]).
    pub(crate) words: [u32; N],
    /// Resampling's copy counts, [`ParticleFilter::entropy`]'s order; also an MI
    /// path's particle order.
    pub(crate) counts: [u16; N],
}

impl<const N: usize> FilterScratch<N> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self {
            words: [0; N],
            counts: [0; N],
        }
    }
}

impl<const N: usize> Default for FilterScratch<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// What one Bayes update did.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct UpdateReport {
    /// `ln sum_k w_k p(z | theta_k)`: log of the measurement's predictive density.
    pub log_evidence: f32,
    /// Effective sample size after the update (Eq. 13).
    pub neff: f32,
}

/// Particle filter over a D-dimensional target state with capacity N.
#[derive(Debug, Clone)]
pub struct ParticleFilter<const N: usize, const D: usize = 2> {
    states: [State<D>; N],
    /// Normalized linear weights (see the module docs).
    weights: [f32; N],
    len: usize,
    domain: Domain<D>,
    config: FilterConfig,
}

impl<const N: usize, const D: usize> ParticleFilter<N, D> {
    /// Compile-time capacity check: `0 < N <= 65535` (copy counts are `u16`) and
    /// `2 <= D <= 8` (axes 0 and 1 are the position).
    const CAPACITY_OK: () = assert!(N > 0 && N <= u16::MAX as usize && D >= 2 && D <= 8);

    /// The compile-time capacity N.
    pub const CAPACITY: usize = N;

    /// A filter of `n` particles drawn from `prior` with `rng`.
    pub fn new(
        domain: Domain<D>,
        config: FilterConfig,
        n: usize,
        prior: &Prior<D>,
        rng: &mut Rng,
    ) -> Result<Self, FilterError> {
        let mut f = Self::empty();
        f.reset(domain, config, n, prior, rng)?;
        Ok(f)
    }

    /// A filter holding no particle, to be [`reset`](Self::reset) where it lives
    /// (its arrays are zeros). Until then it estimates nothing: every weight is 0.
    pub fn empty() -> Self {
        let () = Self::CAPACITY_OK;
        Self {
            states: [State::<D>::zeros(); N],
            weights: [0.0; N],
            len: 0,
            domain: Domain::unset(),
            config: FilterConfig::default(),
        }
    }

    /// [`Self::new`] in place: `n` particles drawn from `prior` over `domain`, the
    /// arrays written where they are. `Err` leaves the filter unchanged.
    pub fn reset(
        &mut self,
        domain: Domain<D>,
        config: FilterConfig,
        n: usize,
        prior: &Prior<D>,
        rng: &mut Rng,
    ) -> Result<(), FilterError> {
        let () = Self::CAPACITY_OK;
        config.validate()?;
        self.check_count(n)?;
        check_prior(&domain, prior)?;
        self.domain = domain;
        self.config = config;
        self.reinitialize(n, prior, rng)
    }

    /// A filter holding the given particles, weights proportional to `weights`
    /// (linear, not necessarily normalized; zero is allowed, all zero is not).
    pub fn from_particles(
        domain: Domain<D>,
        config: FilterConfig,
        states: &[State<D>],
        weights: &[f32],
    ) -> Result<Self, FilterError> {
        config.validate()?;
        let mut f = Self {
            domain,
            config,
            ..Self::empty()
        };
        f.set_particles(states, weights)?;
        Ok(f)
    }

    /// Redraws `n` particles from `prior`, equally weighted.
    pub fn reinitialize(
        &mut self,
        n: usize,
        prior: &Prior<D>,
        rng: &mut Rng,
    ) -> Result<(), FilterError> {
        self.check_count(n)?;
        check_prior(&self.domain, prior)?;
        for s in &mut self.states[..n] {
            *s = match prior {
                Prior::Uniform { lo, hi } => State::from_fn(|a, _| rng.uniform_in(lo[a], hi[a])),
                Prior::Gaussian { mean, std } => {
                    let mut x = State::from_fn(|a, _| mean[a] + std[a] * rng.normal());
                    self.domain.fold(&mut x);
                    x
                }
            };
            if let Prior::Uniform { lo, hi } = prior {
                // `uniform_in` cannot return hi, but lo == hi must give exactly lo.
                for a in 0..D {
                    if lo[a] == hi[a] {
                        s[a] = lo[a];
                    }
                }
            }
        }
        self.len = n;
        self.set_uniform_weights();
        Ok(())
    }

    /// Replaces the particle set (see [`ParticleFilter::from_particles`]).
    pub fn set_particles(
        &mut self,
        states: &[State<D>],
        weights: &[f32],
    ) -> Result<(), FilterError> {
        if states.len() != weights.len() {
            return Err(FilterError::LengthMismatch);
        }
        let n = states.len();
        self.check_count(n)?;
        if let Some(index) = states.iter().position(|s| !self.domain.contains(s)) {
            return Err(FilterError::InvalidParticle { index });
        }
        if let Some(index) = weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(FilterError::InvalidWeight { index });
        }
        // Normalized in logs, so tiny (subnormal) weights keep their ratios.
        let logs = weights.iter().map(|&w| math::ln(w));
        let LogSumExp::Finite { max, ln_sum } = math::log_sum_exp_of(logs.clone()) else {
            // Every weight zero (the checks above leave no NaN or +inf).
            return Err(FilterError::InvalidWeight { index: usize::MAX });
        };
        self.states[..n].copy_from_slice(states);
        for (w, l) in self.weights.iter_mut().zip(logs) {
            *w = math::exp((l - max) - ln_sum);
        }
        self.len = n;
        Ok(())
    }

    /// Bayes update (Eq. 12): `w_k <- w_k p(z | theta_k) / sum`, given
    /// `log_likelihood(theta_k) = ln p(z | theta_k)`, called once per active particle
    /// in index order.
    ///
    /// `-inf` (zero likelihood) is allowed per particle. Errors, with the filter
    /// unchanged: [`FilterError::NonFiniteLikelihood`] for NaN or +inf,
    /// [`FilterError::ZeroLikelihood`] when every particle gets zero weight.
    pub fn update<F>(
        &mut self,
        mut log_likelihood: F,
        scratch: &mut FilterScratch<N>,
    ) -> Result<UpdateReport, FilterError>
    where
        F: FnMut(&State<D>) -> f32,
    {
        let n = self.n();
        // The staged values are f32s kept as bits in the scratch's words.
        let staged = &mut scratch.words[..n];
        // First the likelihoods alone, to find their maximum: shifting them by it keeps
        // a huge common offset (which cancels in Eq. 12) from swamping the prior
        // log-weights in f32.
        let mut ll_max = f32::NEG_INFINITY;
        for (k, (slot, s)) in staged.iter_mut().zip(&self.states).enumerate() {
            let ll = log_likelihood(s);
            if ll.is_nan() || ll == f32::INFINITY {
                return Err(FilterError::NonFiniteLikelihood { index: k });
            }
            *slot = ll.to_bits();
            ll_max = ll_max.max(ll);
        }
        if ll_max == f32::NEG_INFINITY {
            return Err(FilterError::ZeroLikelihood);
        }
        for (slot, &w) in staged.iter_mut().zip(&self.weights) {
            let ll = f32::from_bits(*slot);
            // A finite likelihood stays finite after the shift: `ll - ll_max` can
            // overflow to -inf when the two are more than f32::MAX apart, which
            // would reject a measurement some weighted particle finds possible.
            let shifted = if ll.is_finite() {
                (ll - ll_max).max(-f32::MAX)
            } else {
                ll
            };
            *slot = (math::ln(w) + shifted).to_bits();
        }
        let logs = staged.iter().map(|&b| f32::from_bits(b));
        let (max, ln_sum) = match math::log_sum_exp_of(logs.clone()) {
            LogSumExp::Finite { max, ln_sum } => (max, ln_sum),
            // Finite likelihoods only on zero-weight particles.
            LogSumExp::AllNegInfinite => return Err(FilterError::ZeroLikelihood),
            // Unreachable: ln w <= 0 plus a shifted likelihood <= 0 cannot be NaN/+inf.
            LogSumExp::NonFinite(index) => return Err(FilterError::NonFiniteLikelihood { index }),
        };
        for (w, l) in self.weights.iter_mut().zip(logs) {
            *w = math::exp((l - max) - ln_sum);
        }
        Ok(UpdateReport {
            log_evidence: ll_max + (max + ln_sum),
            neff: self.neff(),
        })
    }

    /// Effective sample size `1 / sum w_k^2` (Eq. 13), in [1, n].
    pub fn neff(&self) -> f32 {
        let s: f32 = self.weights().iter().map(|w| w * w).sum();
        if s > 0.0 {
            math::clamp(1.0 / s, 1.0, self.len as f32)
        } else {
            1.0
        }
    }

    /// Resamples (with the configured scheme) and roughens when
    /// Neff < `neff_fraction * n`. Returns whether it did.
    pub fn resample_if_needed(&mut self, rng: &mut Rng, scratch: &mut FilterScratch<N>) -> bool {
        if self.neff() >= self.config.neff_fraction * self.len as f32 {
            return false;
        }
        self.resample(self.config.resampler, rng, scratch);
        self.roughen(rng);
        true
    }

    /// Resamples now with `scheme`, leaving n equally weighted particles. Does not roughen.
    pub fn resample(&mut self, scheme: Resampler, rng: &mut Rng, scratch: &mut FilterScratch<N>) {
        let n = self.n();
        let counts = &mut scratch.counts[..n];
        // The weights are reset below, so residual resampling may use their array
        // for its cumulative residuals.
        let weights = &mut self.weights[..n];
        match scheme {
            Resampler::Systematic => {
                resample::systematic_counts(weights, rng.uniform(), counts);
            }
            Resampler::Residual => {
                resample::residual_counts(weights, rng, counts);
            }
        }
        resample::apply_counts(&mut self.states[..n], &counts[..n]);
        self.set_uniform_weights();
    }

    /// Active particle count as an index bound: `len`, which every constructor and
    /// setter keeps in `1..=N` (the `min` only lets the optimizer see it).
    fn n(&self) -> usize {
        self.len.min(N)
    }

    /// Active particle count n.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a filter holds at least one particle.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The active particle states.
    pub fn states(&self) -> &[State<D>] {
        &self.states[..self.n()]
    }

    /// The active normalized weights.
    pub fn weights(&self) -> &[f32] {
        &self.weights[..self.n()]
    }

    /// The search domain.
    pub fn domain(&self) -> &Domain<D> {
        &self.domain
    }

    /// The configuration.
    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    fn check_count(&self, n: usize) -> Result<(), FilterError> {
        if n == 0 || n > N {
            Err(FilterError::InvalidCount {
                requested: n,
                capacity: N,
            })
        } else {
            Ok(())
        }
    }

    fn set_uniform_weights(&mut self) {
        // exp(-ln n), the weight the update would give: the same bits either way.
        let w = math::exp(-math::ln(self.len as f32));
        let n = self.n();
        self.weights[..n].fill(w);
    }
}

/// `Err(InvalidPrior)` unless `prior` lies in `domain` with finite, ordered
/// parameters.
fn check_prior<const D: usize>(domain: &Domain<D>, prior: &Prior<D>) -> Result<(), FilterError> {
    let ok = match prior {
        Prior::Uniform { lo, hi } => {
            domain.contains(lo) && domain.contains(hi) && (0..D).all(|a| lo[a] <= hi[a])
        }
        Prior::Gaussian { mean, std } => {
            domain.contains(mean) && std.iter().all(|s| s.is_finite() && *s >= 0.0)
        }
    };
    if ok {
        Ok(())
    } else {
        Err(FilterError::InvalidPrior)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> Domain<2> {
        Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap()
    }

    fn uniform() -> Prior<2> {
        Prior::Uniform {
            lo: State::<2>::new(0.0, 0.0),
            hi: State::<2>::new(40.0, 40.0),
        }
    }

    #[test]
    fn size_of_filter_1000_is_as_documented() {
        assert_eq!(core::mem::size_of::<ParticleFilter<1000>>(), 12_040);
        assert!(core::mem::size_of::<ParticleFilter<1000>>() <= 16 * 1024);
        assert_eq!(core::mem::size_of::<FilterScratch<1000>>(), 6_000);
    }

    #[test]
    fn rejects_bad_counts_priors_and_configs() {
        let mut rng = Rng::new(1);
        let cfg = FilterConfig::default();
        for n in [0, 65] {
            let e = ParticleFilter::<64>::new(field(), cfg, n, &uniform(), &mut rng).unwrap_err();
            assert_eq!(
                e,
                FilterError::InvalidCount {
                    requested: n,
                    capacity: 64
                }
            );
        }
        let bad = Prior::Uniform {
            lo: State::<2>::new(f32::NAN, 0.0),
            hi: State::<2>::new(1.0, 1.0),
        };
        assert_eq!(
            ParticleFilter::<64>::new(field(), cfg, 10, &bad, &mut rng).unwrap_err(),
            FilterError::InvalidPrior
        );
        let bad_cfg = FilterConfig {
            neff_fraction: 0.0,
            ..cfg
        };
        assert_eq!(
            ParticleFilter::<64>::new(field(), bad_cfg, 10, &uniform(), &mut rng).unwrap_err(),
            FilterError::InvalidConfig
        );
    }

    #[test]
    fn rejected_update_leaves_filter_bit_identical() {
        let mut rng = Rng::new(2);
        let mut f =
            ParticleFilter::<64>::new(field(), FilterConfig::default(), 50, &uniform(), &mut rng)
                .unwrap();
        let mut scratch = FilterScratch::new();
        f.update(|s| -0.1 * s[0], &mut scratch).unwrap();
        let before = f.clone();
        let same = |a: &ParticleFilter<64>, b: &ParticleFilter<64>| {
            a.states() == b.states()
                && a.weights()
                    .iter()
                    .map(|x| x.to_bits())
                    .eq(b.weights().iter().map(|x| x.to_bits()))
        };
        let mut calls = 0;
        let e = f
            .update(
                |_| {
                    calls += 1;
                    if calls == 30 {
                        f32::NAN
                    } else {
                        0.0
                    }
                },
                &mut scratch,
            )
            .unwrap_err();
        assert_eq!(e, FilterError::NonFiniteLikelihood { index: 29 });
        assert!(same(&f, &before));
        assert_eq!(
            f.update(|_| f32::NEG_INFINITY, &mut scratch),
            Err(FilterError::ZeroLikelihood)
        );
        assert!(same(&f, &before));
        assert_eq!(
            f.update(|_| f32::INFINITY, &mut scratch).unwrap_err(),
            FilterError::NonFiniteLikelihood { index: 0 }
        );
        assert!(same(&f, &before));
    }

    #[test]
    fn likelihoods_further_apart_than_f32_max_keep_a_weighted_particle_possible() {
        // The case proptest found: particle 0's weight underflows to 0, then the
        // only weighted particle's likelihood is 3.4e38 below the best one's.
        let mut rng = Rng::new(0);
        let mut f =
            ParticleFilter::<4>::new(field(), FilterConfig::default(), 2, &uniform(), &mut rng)
                .unwrap();
        let mut scratch = FilterScratch::new();
        // The update calls the likelihood once per particle, in index order.
        let by_index = |lls: [f32; 2]| {
            let mut k = 0;
            move |_: &State<2>| {
                k += 1;
                lls[(k - 1) % 2]
            }
        };
        f.update(by_index([-f32::MAX, 0.0]), &mut scratch).unwrap();
        assert_eq!(f.weights(), &[0.0, 1.0]);
        let r = f.update(by_index([3.495e34, -f32::MAX]), &mut scratch);
        assert!(r.is_ok(), "{r:?}");
        assert_eq!(f.weights(), &[0.0, 1.0]);
    }

    #[test]
    fn single_particle_and_identical_particles_are_handled() {
        let mut rng = Rng::new(3);
        let mut scratch = FilterScratch::new();
        let point = Prior::Uniform {
            lo: State::<2>::new(7.0, 8.0),
            hi: State::<2>::new(7.0, 8.0),
        };
        let mut f =
            ParticleFilter::<16>::new(field(), FilterConfig::default(), 1, &point, &mut rng)
                .unwrap();
        f.update(|_| -3.0, &mut scratch).unwrap();
        assert_eq!(f.neff(), 1.0);
        f.resample(Resampler::Residual, &mut rng, &mut scratch);
        f.roughen(&mut rng);
        assert_eq!(f.states()[0], State::<2>::new(7.0, 8.0));

        f.reinitialize(16, &point, &mut rng).unwrap();
        assert!(!f.resample_if_needed(&mut rng, &mut scratch));
        f.update(|s| -s[0], &mut scratch).unwrap();
        assert!((f.neff() - 16.0).abs() < 1e-3);
        assert_eq!(f.covariance(), nalgebra::Matrix2::zeros());
        assert_eq!(f.prob_near_estimate(2.0).unwrap(), 1.0);
        let h = f.entropy(1.0, &mut scratch).unwrap();
        assert!(
            h.abs() < 1e-6,
            "all mass in one 1 m cell: H = ln(1) = 0, got {h}"
        );
    }
}
