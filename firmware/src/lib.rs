//! # cosearch-firmware
//!
//! Embedded glue around `cosearch-core`: the same core code that the host simulator
//! drives, packaged for flight computers. The library part is host-testable; the
//! bare-metal binaries in `src/bin/` build only for `thumbv*-none-eabi*` targets.
//!
//! - `nostd-probe` (bin): a `#![no_std]`, `#![no_main]` Cortex-M image with its own
//!   panic handler and no global allocator that runs the particle filter. That it
//!   links for `thumbv7em-none-eabihf` is the proof that core needs neither `std`
//!   nor `alloc`.

#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use cosearch_core::{
    Domain, FilterConfig, FilterError, FilterScratch, ParticleFilter, Prior, Rng, State,
};

/// Capacity of the probe's filter: the paper's N = 1000.
pub const PROBE_PARTICLES: usize = 1000;

/// Runs a short, seeded filter exercise: uniform prior over the paper's 40 m field,
/// five noisy position fixes of a target at (30, 30), resampling and roughening as
/// needed. Returns the final MMSE estimate. Used by the bare-metal probe and, on the
/// host, by its test, so both run the same code.
pub fn probe_filter(
    filter: &mut ParticleFilter<PROBE_PARTICLES>,
    scratch: &mut FilterScratch<PROBE_PARTICLES>,
    seed: u64,
) -> Result<State<2>, FilterError> {
    let mut rng = Rng::new(seed);
    let prior = Prior::Uniform {
        lo: State::<2>::new(0.0, 0.0),
        hi: State::<2>::new(40.0, 40.0),
    };
    filter.reinitialize(PROBE_PARTICLES, &prior, &mut rng)?;
    let target = State::<2>::new(30.0, 30.0);
    let sigma = 3.0f32;
    for _ in 0..5 {
        let z = target + State::<2>::new(sigma * rng.normal(), sigma * rng.normal());
        filter.update(|s| -0.5 * (s - z).norm_squared() / (sigma * sigma), scratch)?;
        filter.resample_if_needed(&mut rng, scratch);
    }
    Ok(filter.estimate())
}

/// A filter for [`probe_filter`], built in place by the caller.
pub fn probe_filter_new(seed: u64) -> Result<ParticleFilter<PROBE_PARTICLES>, FilterError> {
    let domain = Domain::new([0.0, 0.0], [40.0, 40.0])?;
    let prior = Prior::Uniform {
        lo: State::<2>::new(0.0, 0.0),
        hi: State::<2>::new(40.0, 40.0),
    };
    ParticleFilter::new(
        domain,
        FilterConfig::default(),
        PROBE_PARTICLES,
        &prior,
        &mut Rng::new(seed),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probe_localizes_the_target() {
        let mut f = Box::new(probe_filter_new(1).unwrap());
        let mut s = Box::new(FilterScratch::new());
        let m = probe_filter(&mut f, &mut s, 7).unwrap();
        // Five 3 m fixes: posterior std ~ 3 / sqrt(5) = 1.3 m per axis.
        assert!((m - State::<2>::new(30.0, 30.0)).norm() < 5.0, "{m:?}");
    }
}
