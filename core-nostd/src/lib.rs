//! # cosearch-core
//!
//! The algorithm of cooperative information-theoretic search (Hoffmann, Waslander,
//! Tomlin), for flight computers: `#![no_std]`, no allocation, fixed capacity as
//! const generics, f32 throughout, sans-IO (time, measurements and RNG seeds come in
//! as arguments; results go out as return values).
//!
//! Modules:
//! - [`math`]: the only caller of `libm`; log-sum-exp and angle wrapping.
//! - [`rng`]: seedable xoshiro128++ with uniform and normal draws, the same stream on
//!   every target.
//! - [`filter`]: the target-state particle filter (paper Sec. III.B, Eqs. 12-13).
//! - [`sensor`]: bearings-only sensor models (Eq. 29): bounded modified Gaussian and
//!   wrapped Gaussian with clutter.
//! - [`info`]: mutual information from the particle set (Eqs. 14-21), direct and fast.
//! - [`vehicle`]: double-integrator dynamics (Eq. 30, semi-implicit) and the
//!   feasible control box that keeps a vehicle in the field.
//! - [`penalty`]: collision and consensus penalties and the beta schedule (Eqs. 24-28).
//! - [`optimize`]: bounded derivative-free maximization over control boxes.
//! - [`agent`]: one vehicle (filter + sensor + MI + planner) driven by explicit calls.
//! - [`capacity`]: the standard capacity sets (flight computer, host simulator) and
//!   their agent types.
//! - [`msg`]: wire messages with a bounded, versioned binary encoding.
//! - [`seal`]: authenticated frames (HMAC-SHA256 under a team key), replay
//!   windows and the team's configuration digest.
//! - [`planner`]: Algorithm 1 as a per-vehicle state machine, and the centralized
//!   reference (Eq. 23).

#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod agent;
pub mod capacity;
pub mod filter;
pub mod info;
pub mod mask;
pub mod math;
pub mod monitor;
pub mod msg;
pub mod optimize;
pub mod penalty;
pub mod planner;
pub mod rng;
pub mod seal;
pub mod sensor;
pub mod vehicle;

#[cfg(test)]
mod testkit;

pub use capacity::{FlightAgent, SimAgent};
pub use filter::{
    Domain, FilterConfig, FilterError, FilterScratch, ParticleFilter, Prior, Resampler, State,
    UpdateReport,
};
pub use info::{Mi, MiError, MiMethod, MiResult, MiScratch, MiSession, Quadrature};
pub use rng::Rng;
pub use sensor::{
    AnySensor, BearingSensor, NoiseModel, RangeConfig, RangeScale, RangeSensor, Sensor, SensorError,
};
