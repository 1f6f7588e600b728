//! # cosearch-sim
//!
//! The host side of cosearch: it drives `cosearch-core` in a simulated world. Each
//! command of the `cosearch` binary is a function here so tests call the same code.
//!
//! - [`filter_demo`]: the particle filter alone, localizing a fixed target from
//!   noisy position fixes.
//! - [`input`]: particle CSV files and sensor options, with messages naming the
//!   line or option at fault.
//! - [`mi_cmd`]: `cosearch mi`, single and pairwise MI of a particle file.
//! - [`mi_map`]: `cosearch mi-map`, a heat map of single-vehicle MI over the field.
//! - [`scenario`]: mission parameters in TOML, and the paper presets.
//! - [`world`]: the simulated world (target, agents, radio) that runs a mission.
//! - [`radio`]: its radio: frames sealed and opened as on a vehicle, impairments,
//!   hostile frames, rejections.
//! - [`relay`]: the same impairments on a team of processes' UDP radio.
//! - [`server`]: the world as a server for vehicle processes (`cosearch world`).
//! - [`team`]: `cosearch team`, a mission flown by one process per vehicle.
//! - [`summary`]: mission summaries.
//! - [`figures`]: the paper's pictures of a mission (PNG and SVG).
//! - [`batch`]: Monte Carlo over seeds, shards, merge and strategy comparison.

#![deny(missing_docs)]

pub mod batch;
pub mod figures;
pub mod filter_demo;
pub mod input;
pub mod mi_cmd;
pub mod mi_map;
pub mod radio;
pub mod relay;
pub mod scenario;
pub mod server;
pub mod summary;
pub mod team;
pub mod world;
