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
//! - `panic-never` (bin): one mission vehicle's control step in the Cortex-M4F
//!   image, linked (feature `panic-never`) with a panic handler that cannot resolve,
//!   so it links only if no panic is reachable; `scripts/panic-never.sh` runs the
//!   check and lists what is left (see the binary's docs).
//!
//! ## Drivers and the vehicle runtime
//!
//! Everything below is `no_std`, allocation-free, non-blocking and generic over the
//! embedded-hal 1.0 / embedded-io 0.6 traits, so it runs on a HAL's UARTs and PWM
//! channels as well as on the in-memory doubles the host tests use.
//!
//! - [`line`](mod@line): NMEA-style `$<body>*hh` sentences (XOR checksum), bounded line buffer.
//! - [`bearing`]: the bearing-sensor line protocol (`$BRQ` / `$BRG`) and its serial driver.
//! - [`link`]: core's `msg` frames over a byte stream with a CRC-16 and COBS framing.
//! - [`bus`]: an in-memory broadcast medium, so one MCU can run several vehicles.
//! - [`setpoint`]: where each step's control goes: a `$CTL` line, or two PWM channels.
//! - [`time`]: the millisecond time base, with two clocks for tests and simulations.
//! - [`runtime`]: [`Vehicle`], one agent and its drivers as a non-blocking state machine.
//! - [`sim`]: a simulated bearing sensor (core's sensor model) and plant.
//! - [`bench`](mod@bench): the cost workloads (MI, filter, planning, a full step) that
//!   `cosearch bench`, the `bench` binary and the criterion benches time; with the
//!   `std` feature, the timed report.
//! - [`mission`]: the paper's mission flown by a team of [`Vehicle`]s on one
//!   [`Bus`], the same code in the Cortex-M4F image (`mission-m4f` bin, under QEMU),
//!   the ARM Linux builds and on the host (`mission` bin); see `firmware/run.sh`.
//!
//! With the `defmt` feature the runtime logs its phase changes and errors through
//! defmt, and the public types implement `defmt::Format`; without it nothing of
//! defmt is compiled.

#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

#[macro_use]
mod log;
mod io;

pub mod bearing;
pub mod bench;
pub mod bus;
pub mod line;
pub mod link;
pub mod mission;
pub mod runtime;
pub mod setpoint;
pub mod sim;
pub mod time;

#[cfg(test)]
mod testutil;
#[cfg(test)]
mod vehicle_tests;

pub use bearing::{BearingError, BearingReading, BearingSource, SerialBearing};
pub use bus::{Bus, BusPort};
pub use link::{Link, LinkError, SerialLink};
pub use runtime::{Event, Phase, RuntimeConfig, Stats, Vehicle, VehicleError};
pub use setpoint::{PwmSetpoint, SerialSetpoint, SetpointError, SetpointSink};
pub use time::{CellClock, StepClock, TimeBase};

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
