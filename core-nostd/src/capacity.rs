//! The standard capacity sets: the compile-time capacities that the flight
//! computers and the host simulator build agents with, named, so that a type
//! reads [`FlightAgent`] rather than seven numbers.
//!
//! A capacity is an upper bound, not a setting: an agent runs any configuration
//! that fits it (fewer particles, a smaller team, coarser grids) and refuses one
//! that does not with an `Err` when it is built ([`Agent::new`]).

use crate::agent::Agent;
use crate::sensor::BearingSensor;

/// The flight computer's vehicle: the paper's mission in 32 KiB of RAM (31 960 B
/// on the Cortex-M4F).
pub mod flight {
    /// Particles N: the paper's 1000.
    pub const PARTICLES: usize = 1000;
    /// Largest team: the paper's four vehicles.
    pub const TEAM: usize = 4;
    /// Bins of the MI grids: the paper's Q = 256.
    pub const BINS: usize = 256;
    /// Taps of a kernel table: sigma = 0.1 needs 22 on 256 bins, 7 on 64.
    pub const TAPS: usize = 32;
    /// Floats of MI work: the fast pair term on the 64-bin pair grid at sigma =
    /// 0.1, `(2 * 6 + 1 + 8) * 64` (`Mi::pair_work_floats`); the single MI on 256
    /// bins needs 832.
    pub const WORK: usize = 1344;
    /// MI memo slots (20 bytes each).
    pub const MEMO: usize = 256;
}

/// The host simulator's vehicle: up to 4096 particles, eight vehicles, 512 bins.
pub mod sim {
    /// Particles N.
    pub const PARTICLES: usize = 4096;
    /// Largest team.
    pub const TEAM: usize = 8;
    /// Bins of the MI grids.
    pub const BINS: usize = 512;
    /// Taps of a kernel table: any kernel on the grid.
    pub const TAPS: usize = BINS;
    /// Floats of MI work: a 256-bin pair grid at sigma = 0.1 needs 13 056, the
    /// joint MI of three over every particle `3 * 4096 + 3 * 512`.
    pub const WORK: usize = 16_384;
    /// MI memo slots.
    pub const MEMO: usize = 512;
}

/// An agent of the [`flight`] capacity set.
pub type FlightAgent<S = BearingSensor> = Agent<
    S,
    { flight::PARTICLES },
    { flight::TEAM },
    { flight::BINS },
    { flight::TAPS },
    { flight::WORK },
    { flight::MEMO },
>;

/// An agent of the [`sim`] capacity set.
pub type SimAgent<S = BearingSensor> = Agent<
    S,
    { sim::PARTICLES },
    { sim::TEAM },
    { sim::BINS },
    { sim::TAPS },
    { sim::WORK },
    { sim::MEMO },
>;
