//! Bare-metal proof that `cosearch-core` needs neither `std` nor `alloc`: a
//! `#![no_std]`, `#![no_main]` Cortex-M image with its own panic handler and no
//! global allocator, which runs the particle filter. That it links for
//! `thumbv7em-none-eabihf` is the proof. On the host it is an empty program whose
//! test runs the same exercise, so `cargo test --workspace` and clippy stay
//! target-independent.

#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

/// The exercise: a seeded filter localizing a target from position fixes.
#[cfg(any(test, target_os = "none"))]
mod exercise {
    use cosearch_core::{
        Domain, FilterConfig, FilterError, FilterScratch, ParticleFilter, Prior, Rng, State,
    };

    /// Capacity of the probe's filter: the paper's N = 1000.
    pub const PARTICLES: usize = 1000;

    /// The 40 m field.
    fn prior() -> Prior<2> {
        Prior::Uniform {
            lo: State::<2>::new(0.0, 0.0),
            hi: State::<2>::new(40.0, 40.0),
        }
    }

    /// A filter over the 40 m field, drawn from its uniform prior.
    pub fn filter(seed: u64) -> Result<ParticleFilter<PARTICLES>, FilterError> {
        let domain = Domain::new([0.0, 0.0], [40.0, 40.0])?;
        let mut rng = Rng::new(seed);
        ParticleFilter::new(
            domain,
            FilterConfig::default(),
            PARTICLES,
            &prior(),
            &mut rng,
        )
    }

    /// Five noisy position fixes (sigma 3 m) of a target at (30, 30), resampling
    /// and roughening as needed; the final MMSE estimate.
    pub fn localize(
        filter: &mut ParticleFilter<PARTICLES>,
        scratch: &mut FilterScratch<PARTICLES>,
        seed: u64,
    ) -> Result<State<2>, FilterError> {
        let mut rng = Rng::new(seed);
        filter.reinitialize(PARTICLES, &prior(), &mut rng)?;
        let target = State::<2>::new(30.0, 30.0);
        let sigma = 3.0f32;
        for _ in 0..5 {
            let z = target + State::<2>::new(sigma * rng.normal(), sigma * rng.normal());
            filter.update(|s| -0.5 * (s - z).norm_squared() / (sigma * sigma), scratch)?;
            filter.resample_if_needed(&mut rng, scratch);
        }
        Ok(filter.estimate())
    }
}

#[cfg(target_os = "none")]
mod bare {
    use crate::exercise;
    use core::hint::black_box;
    use cortex_m as _;
    use cortex_m_rt::entry;
    use cosearch_core::FilterScratch;

    #[entry]
    fn main() -> ! {
        let mut scratch = FilterScratch::<{ exercise::PARTICLES }>::new();
        if let Ok(mut filter) = exercise::filter(1) {
            let _ = black_box(exercise::localize(&mut filter, &mut scratch, black_box(7)));
        }
        loop {
            cortex_m::asm::wfi();
        }
    }

    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
        loop {
            cortex_m::asm::bkpt();
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    println!(
        "nostd-probe is a bare-metal image: cargo build -p cosearch-m4f --release --target thumbv7em-none-eabihf --bin nostd-probe"
    );
}

#[cfg(test)]
mod tests {
    use super::exercise;
    use cosearch_core::{FilterScratch, State};

    #[test]
    fn the_probe_localizes_the_target() {
        let mut f = Box::new(exercise::filter(1).unwrap());
        let mut s = Box::new(FilterScratch::new());
        let m = exercise::localize(&mut f, &mut s, 7).unwrap();
        // Five 3 m fixes: posterior std ~ 3 / sqrt(5) = 1.3 m per axis.
        assert!((m - State::<2>::new(30.0, 30.0)).norm() < 5.0, "{m:?}");
    }
}
