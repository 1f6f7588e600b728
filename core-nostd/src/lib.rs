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

#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod filter;
pub mod math;
pub mod rng;

pub use filter::{
    Domain, FilterConfig, FilterError, FilterScratch, ParticleFilter, Prior, Resampler, State,
    UpdateReport,
};
pub use rng::Rng;
