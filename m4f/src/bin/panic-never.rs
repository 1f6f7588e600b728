//! Link-time proof that the control step of a mission vehicle cannot panic (the
//! panic-never technique). This bare-metal Cortex-M4F image is built exactly as
//! the mission image (`thumbv7em-none-eabihf`, profile `flash`, feature `defmt`,
//! `DEFMT_LOG=info`). It drives one `Vehicle` of the paper's mission through its
//! control steps.
//!
//! With the feature `panic-never`, its `#[panic_handler]` calls a function that is
//! defined nowhere. Optimization removes every panic it can prove unreachable. A
//! panic left on the path still calls the handler, so the call to the undefined
//! symbol `cosearch_panic_never_a_panic_path_survived` stays and the link fails:
//! the image links if and only if no panic is reachable from its entry point.
//! Without the feature the handler is an ordinary one that keeps every panic's
//! `core::panic::Location`, so the image always links and its panic sites can be
//! listed.
//!
//! The entry point runs the per-vehicle part of `firmware::mission::fly`. One
//! vehicle built by `mission::vehicle` (the mission's drivers: the simulated
//! bearing sensor behind the serial bearing protocol, the framed serial link on the
//! in-memory bus, the simulated plant, the shared clock) is polled forever through
//! every phase of the runtime, and read after each step by `mission::observe` as
//! `fly` does.
//!
//! Everything the step depends on is opaque to the optimizer through
//! `core::hint::black_box`: the whole agent (strategy, team, filter and planner
//! state, so the single, pairwise and joint paths and both MI methods count), the
//! bus contents (any bytes a peer or a noisy radio may send), the true state, the
//! clock, the runtime configuration, the target and the seed. Every step's outputs
//! go through `black_box` too, so none is dead code. Building the agent
//! (`mission::build`) is setup, before the agent is made opaque; its panics count
//! too.
//!
//! Check: `scripts/panic-never.sh` exits 0 when the image links, 1 with the list of
//! panic sites when it does not. `scripts/panic-never.sh --own-code` passes while
//! every site left is outside this workspace, a guard against new ones of its own.
//! On the host this is an empty program, so workspace builds and clippy stay
//! target-independent.
//!
//! # Status: the check fails, on library code only
//!
//! No panic of this workspace's own code is on the path: indices and lengths are
//! bounded where the optimizer can see it, `get` and zips replace indexing, and
//! `math::clamp` replaces `f32::clamp`. What still links the handler is in
//! dependencies and in `core`, each believed unreachable but not provable by the
//! optimizer (`scripts/panic-never.sh` lists them with file:line:col):
//!
//! - the `cobs` crate's decoder (`cobs::decode_in_place`, two bounds checks): the
//!   link's deframer, on every received frame. Its index never passes the frame it
//!   walks; the well-kept crate is kept rather than a decoder of our own.
//! - the `mavlink-core` crate's frame serializer (`lib.rs:1037,1040`: slicing
//!   the 280-byte frame buffer by the message's length): every frame sent to
//!   the autopilot; the lengths are the message types' own, below the buffer's.
//! - `core` unstable sort (`slice/sort/shared/smallsort.rs:860`,
//!   `panic_on_ord_violation`): `Planner::feasible_search` orders repair candidates
//!   with `f32::total_cmp`, a total order, so it cannot fire. The sort stays because
//!   ties (equidistant grid points) must keep exactly its order.
//! - postcard varint encoding (`postcard/src/varint.rs:34,38,68,72`: bounds checks
//!   on the varint buffer): `Message::encode` of every frame sent; the loop writes
//!   at most the buffer's `varint_max` bytes, but its trip count is not visible.
//! - defmt-semihosting (`src/lib.rs:69,95,118`: "logger taken reentrantly", "release
//!   / write out of context") and semihosting (`src/fd.rs:70`, `assert!(fd != -1)`):
//!   the QEMU image's log transport. Nothing logs from an interrupt and every log
//!   call acquires first, so none can fire; a flight board's logger replaces them.

#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
mod bare {
    use core::cell::Cell;
    use core::hint::black_box;
    use cortex_m_rt::entry;
    use cosearch_config::paper;
    use cosearch_core::agent::Strategy;
    use cosearch_firmware::mission::{self, MissionBus, MissionError};
    use cosearch_firmware::{Event, RuntimeConfig};
    use defmt_semihosting as _;

    /// Builds vehicle 0 of the paper's team and flies it forever (or returns the
    /// setup's error).
    fn fly_one() -> Result<(), MissionError> {
        let team = black_box(mission::TEAM);
        let id = black_box(0);
        let mut agent = mission::build(id, team, black_box(Strategy::Pairwise), black_box(1))?;
        // From here on the agent may be in any state a mission can leave it in.
        let agent = black_box(&mut agent);
        let bus = MissionBus::new();
        let bus = black_box(&bus);
        let truth = Cell::new(black_box(agent.kinematics()));
        let clock = Cell::new(black_box(0u64));
        let port = bus.port(id).ok_or(MissionError::Team)?;
        let mut v = mission::vehicle(
            agent,
            port,
            black_box(RuntimeConfig::simulated(team)),
            black_box(1),
            black_box(paper::TARGET),
            &truth,
            &clock,
            cosearch_firmware::sim::Perfect,
        )?;
        loop {
            match v.poll() {
                Ok(Event::Advanced { .. }) => {
                    black_box(mission::observe(&v));
                }
                r => {
                    let _ = black_box(r);
                }
            }
            // Peers, the plant and time: anything may have changed.
            black_box(&truth);
            black_box(bus);
            clock.set(black_box(clock.get().wrapping_add(1)));
        }
    }

    #[entry]
    fn main() -> ! {
        let _ = black_box(fly_one());
        loop {
            cortex_m::asm::wfi();
        }
    }

    /// The check (feature `panic-never`): a panic anywhere reachable makes the link
    /// fail on this handler's call to a symbol that is defined nowhere.
    #[cfg(feature = "panic-never")]
    #[allow(unsafe_code)]
    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
        extern "Rust" {
            /// Defined nowhere: a reachable panic makes the link fail on this name.
            fn cosearch_panic_never_a_panic_path_survived() -> !;
        }
        // SAFETY: never runs; if a call to it survives optimization the image does
        // not link at all.
        unsafe { cosearch_panic_never_a_panic_path_survived() }
    }

    /// Without the check: an ordinary handler that keeps each panic's location
    /// (so every surviving panic site's `core::panic::Location` stays in the image,
    /// where `scripts/panic-never.sh` finds and lists them).
    #[cfg(not(feature = "panic-never"))]
    #[panic_handler]
    fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
        black_box(info.location());
        loop {
            cortex_m::asm::bkpt();
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    println!(
        "panic-never is a bare-metal link check (no panic on a vehicle's control step): \
         scripts/panic-never.sh builds it for thumbv7em-none-eabihf"
    );
}
