//! Roughening after resampling (Gordon, Salmond and Smith, 1993).
//!
//! A stationary target has no process noise, so resampled copies would stay stacked
//! on one point forever (particle deprivation). Roughening adds independent Gaussian
//! jitter per axis with standard deviation `sigma_a = K * E_a * n^(-1/D)`, where
//! `E_a = max - min` of the particles on axis a, K the configured constant.
//!
//! Invariants: jittered particles are folded back into the domain by reflection
//! ([`super::Domain::fold`]), so they always stay inside (a jitter that overflows
//! f32, from a huge K, redraws the coordinate uniformly over its axis instead); a cloud with zero spread on
//! an axis (all particles equal there, or n = 1) gets no jitter on it: roughening
//! cannot invent a spread the data does not have.

use super::{ParticleFilter, State};
use crate::math;
use crate::rng::Rng;

impl<const N: usize, const D: usize> ParticleFilter<N, D> {
    /// Per-axis roughening standard deviations `K E_a n^(-1/D)` for the current set.
    pub fn roughening_sigma(&self) -> State<D> {
        let states = self.states();
        let scale = self.config.roughening * math::powf(states.len() as f32, -1.0 / D as f32);
        State::from_fn(|a, _| {
            let (lo, hi) = states
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), s| {
                    (lo.min(s[a]), hi.max(s[a]))
                });
            scale * (hi - lo)
        })
    }

    /// Jitters every particle by the roughening noise, keeping it in the domain.
    /// Weights are untouched.
    pub fn roughen(&mut self, rng: &mut Rng) {
        let sigma = self.roughening_sigma();
        if sigma.iter().all(|&s| s == 0.0) {
            return;
        }
        let domain = self.domain;
        let (lo, hi) = (domain.lo(), domain.hi());
        let n = self.n();
        for s in &mut self.states[..n] {
            for a in 0..D {
                if sigma[a] > 0.0 {
                    let x = s[a] + sigma[a] * rng.normal();
                    // A jitter too wide for f32 is uniform over the axis (the limit of
                    // an ever wider folded Gaussian), not the axis midpoint `fold`
                    // would make of it: that collapsed the whole cloud onto one point.
                    s[a] = if x.is_finite() {
                        x
                    } else {
                        rng.uniform_in(lo[a], hi[a])
                    };
                }
            }
            domain.fold(s);
        }
    }
}
