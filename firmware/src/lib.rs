//! # cosearch-firmware
//!
//! The vehicle runtime around `cosearch-core`: drivers, radio framing and the
//! non-blocking runtime that flies one agent, the same core code that the host
//! simulator drives, packaged for flight computers. `no_std`, allocation-free,
//! non-blocking and generic over the embedded-io 0.6 traits, so it runs on a
//! HAL's UARTs (a sensor, the radio, the autopilot's MAVLink port) as well as on
//! sockets and the in-memory doubles the host tests use.
//!
//! - [`line`](mod@line): NMEA-style `$<body>*hh` sentences (XOR checksum), bounded line buffer.
//! - [`autopilot`]: the autopilot's side: position + velocity setpoints out, the
//!   navigation solution in, MAVLink 2 on a byte stream ([`MavAutopilot`]).
//! - [`bearing`]: the bearing-sensor line protocol (`$BRQ` / `$BRG`) and its serial driver.
//! - [`decimal`]: decimal text to f32, correctly rounded, without `core`'s tables.
//! - [`link`]: sealed frames (`cosearch_core::seal`) over a byte stream with a
//!   CRC-16 and COBS framing.
//! - [`bus`]: an in-memory broadcast medium, so one MCU can run several vehicles.
//! - [`time`]: the millisecond time base, with two clocks for tests and simulations.
//! - [`runtime`]: [`Vehicle`], one agent and its drivers as a non-blocking state
//!   machine; it seals what it sends and opens what it receives.
//! - [`sim`]: a simulated bearing sensor (core's sensor model) and autopilot.
//! - `process` (feature `std`): the vehicle as a Linux process, its radio and its
//!   autopilot on UDP, its sensor on TCP (the `cosearch-vehicle` program).
//! - [`mission`]: the paper's mission flown by a team of [`Vehicle`]s on one
//!   [`Bus`]: the same code in the Cortex-M4F image (crate `cosearch-m4f`, under
//!   QEMU), the ARM Linux builds and on the host (the `mission` binary of this
//!   crate); see `firmware/run.sh`.
//!
//! With the `defmt` feature the runtime logs its phase changes and errors through
//! defmt, and the public types implement `defmt::Format`; without it nothing of
//! defmt is compiled. The transport is the binary's choice.

#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

#[macro_use]
mod log;
mod io;

pub mod autopilot;
pub mod bearing;
pub mod bus;
pub mod decimal;
pub mod line;
pub mod link;
pub mod mission;
#[cfg(feature = "std")]
pub mod process;
pub mod runtime;
pub mod sim;
pub mod time;

#[cfg(test)]
mod testutil;
#[cfg(test)]
mod vehicle_tests;

pub use autopilot::{Autopilot, MavAutopilot, MavConfig};
pub use bearing::{BearingError, BearingReading, BearingSource, SerialBearing};
pub use bus::{Bus, BusPort};
pub use link::{Link, LinkError, SerialLink};
pub use runtime::{
    Event, FailsafeAction, FailsafeReason, Phase, RuntimeConfig, SealConfig, Stats, TeamAgent,
    Vehicle, VehicleError,
};
pub use time::{CellClock, StepClock, TimeBase};
