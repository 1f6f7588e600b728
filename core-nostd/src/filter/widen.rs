//! Widening a filter found wrong: a share of the particles drawn again,
//! uniformly over the domain (the consistency monitor's recovery,
//! `crate::monitor`).
//!
//! After a widening the particle set stands for the mixture
//! `(1 - share) p(theta | z_1..t) + share U(domain)`: the posterior the filter
//! had, kept, and a uniform part that puts particles wherever the target may
//! be, so that the next readings can find a target the posterior had
//! excluded. The uniform part is the field's, not the configured prior's: a
//! prior that excludes the truth is one of the faults this recovers from.
//!
//! Invariants: the set is first resampled to equal weights (the configured
//! scheme), then each particle is drawn again with probability `share`, so the
//! weights stay equal and normalized and every state lies in the domain.

use super::{FilterScratch, ParticleFilter, State};
use crate::rng::Rng;

impl<const N: usize, const D: usize> ParticleFilter<N, D> {
    /// Widens the set by `share` in [0, 1] (clamped; NaN is 0). Returns how many
    /// particles were drawn again.
    pub fn widen(&mut self, share: f32, rng: &mut Rng, scratch: &mut FilterScratch<N>) -> usize {
        let share = if share.is_nan() {
            0.0
        } else {
            share.clamp(0.0, 1.0)
        };
        self.resample(self.config.resampler, rng, scratch);
        let (lo, hi) = (self.domain.lo(), self.domain.hi());
        let n = self.n();
        let mut drawn = 0;
        for s in &mut self.states[..n] {
            if rng.uniform() < share {
                *s = State::from_fn(|a, _| rng.uniform_in(lo[a], hi[a]));
                drawn += 1;
            }
        }
        drawn
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Domain, FilterConfig, Prior};
    use super::*;

    #[test]
    fn widening_keeps_equal_weights_in_the_domain_and_draws_about_its_share() {
        let domain = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        let point = Prior::Uniform {
            lo: State::<2>::new(7.0, 8.0),
            hi: State::<2>::new(7.0, 8.0),
        };
        let mut rng = Rng::new(5);
        let mut f =
            ParticleFilter::<1000>::new(domain, FilterConfig::default(), 1000, &point, &mut rng)
                .unwrap();
        let mut scratch = FilterScratch::new();
        f.update(|s| -s[0], &mut scratch).unwrap();
        let drawn = f.widen(0.5, &mut rng, &mut scratch);
        // Binomial(1000, 0.5): 4.5 standard deviations either side.
        assert!((430..=570).contains(&drawn), "{drawn}");
        let moved = f
            .states()
            .iter()
            .filter(|s| **s != State::<2>::new(7.0, 8.0))
            .count();
        assert_eq!(moved, drawn);
        assert!(f.states().iter().all(|s| domain.contains(s)));
        let w = f.weights()[0];
        assert!(f.weights().iter().all(|&x| x == w));
        assert!((f.weights().iter().sum::<f32>() - 1.0).abs() < 1e-4);
        for share in [f32::NAN, -1.0, 0.0] {
            assert_eq!(f.widen(share, &mut rng, &mut scratch), 0, "{share}");
        }
        assert_eq!(f.widen(7.0, &mut rng, &mut scratch), 1000);
    }
}
