//! # cosearch-sim
//!
//! The host side of cosearch: it drives `cosearch-core` in a simulated world. Each
//! command of the `cosearch` binary is a function here so tests call the same code.
//!
//! - [`filter_demo`]: the particle filter alone, localizing a fixed target from
//!   noisy position fixes (the main job until the full mission simulator lands).

#![deny(missing_docs)]

pub mod filter_demo;
