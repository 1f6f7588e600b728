//! The paper's mission inside one Cortex-M4F (QEMU `mps2-an386`): a 4-vehicle
//! pairwise team, every vehicle its own core `Agent`, linked by an in-memory
//! broadcast of encoded frames, measuring a simulated target with seeded noise
//! (`cosearch_firmware::mission`, the code the ARM Linux and host builds run).
//!
//! Output is defmt over semihosting (decode with `defmt-print -e <elf>`): one
//! `RESULT` line per step and a final one with the estimate's exact bits. The
//! program exits through semihosting with status 0 only when the target was
//! localized within D; an error, a panic or a HardFault exits 1. On the host it is
//! an empty program, so workspace builds stay target-independent.

#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
mod bare {
    use cortex_m as _;
    use cortex_m_rt::{entry, exception, ExceptionFrame};
    use cortex_m_semihosting::debug::{self, EXIT_FAILURE, EXIT_SUCCESS};
    use cosearch_core::agent::Strategy;
    use cosearch_firmware::mission::{self, paper, MissionAgent, MissionError};
    use defmt_semihosting as _;

    const SEED: u64 = 1;
    const TEAM: usize = 4;

    #[entry]
    fn main() -> ! {
        paint_stack();
        let result = run();
        defmt::println!("FOOTPRINT stack_peak_bytes {=u32}", stack_peak());
        defmt::println!(
            "FOOTPRINT vehicle_ram_bytes {=u32}",
            core::mem::size_of::<MissionAgent>() as u32
        );
        let status = match result {
            Ok(true) => EXIT_SUCCESS,
            Ok(false) => {
                defmt::error!("the target was not localized within D");
                EXIT_FAILURE
            }
            Err(e) => {
                defmt::error!("mission failed: {}", e);
                EXIT_FAILURE
            }
        };
        debug::exit(status);
        loop {
            cortex_m::asm::wfi();
        }
    }

    fn run() -> Result<bool, MissionError> {
        let build = |id| mission::build(id, TEAM, Strategy::Pairwise, SEED);
        // About 55 KB each, on the 4 MiB stack of the board.
        let mut agents: [MissionAgent; TEAM] = [build(0)?, build(1)?, build(2)?, build(3)?];
        let bus = mission::MissionBus::new();
        let outcome = mission::fly(&mut agents, &bus, SEED, paper::TARGET, |r| {
            defmt::println!(
                "RESULT step {=u32} estimate {=u32:x} {=u32:x} rounds {=u8}",
                r.step,
                r.estimate[0].to_bits(),
                r.estimate[1].to_bits(),
                r.rounds
            );
            defmt::info!(
                "step {=u32}: error {=f32} m, P(D) {=f32}, separation {=f32} m",
                r.step,
                r.error_m,
                r.p_in_d,
                r.min_separation_m
            );
        })?;
        let e = outcome.last.estimate;
        defmt::println!(
            "RESULT final estimate {=u32:x} {=u32:x} localized {=u8}",
            e[0].to_bits(),
            e[1].to_bits(),
            u8::from(outcome.localized)
        );
        defmt::info!(
            "final error {=f32} m, smallest separation {=f32} m",
            outcome.last.error_m,
            outcome.min_separation_m
        );
        Ok(outcome.localized)
    }

    /// Word written over the unused stack before the mission, to find its peak.
    const PAINT: u32 = 0xDEAD_C0DE;
    /// Bytes below the current stack pointer left unpainted (this function's frame).
    const MARGIN: usize = 256;

    extern "C" {
        /// End of .bss/.uninit: the stack can grow down to here (cortex-m-rt).
        static __sheap: u32;
        /// Initial stack pointer, the top of RAM (cortex-m-rt).
        static _stack_start: u32;
    }

    fn stack_bounds() -> (usize, usize) {
        // Only the addresses of the linker symbols are taken, never their contents.
        (
            core::ptr::addr_of!(__sheap) as usize,
            core::ptr::addr_of!(_stack_start) as usize,
        )
    }

    /// Stack painting: fills the free stack below the current frame with `PAINT`.
    #[allow(unsafe_code)]
    fn paint_stack() {
        let (bottom, _) = stack_bounds();
        let sp = cortex_m::register::msp::read() as usize - MARGIN;
        let mut at = (bottom + 3) & !3;
        while at < sp {
            // SAFETY: [__sheap, sp - MARGIN) is RAM that nothing uses yet (no heap,
            // statics end at __sheap, live stack frames are above sp), word-aligned.
            unsafe { core::ptr::write_volatile(at as *mut u32, PAINT) };
            at += 4;
        }
    }

    /// Bytes of stack used at the deepest point since [`paint_stack`]: from the top
    /// of RAM down to the lowest word no longer painted.
    #[allow(unsafe_code)]
    fn stack_peak() -> u32 {
        let (bottom, top) = stack_bounds();
        let mut at = (bottom + 3) & !3;
        // SAFETY: reads words of the same region paint_stack wrote, all in RAM.
        while at < top && unsafe { core::ptr::read_volatile(at as *const u32) } == PAINT {
            at += 4;
        }
        (top - at) as u32
    }

    // The default HardFault handler spins forever; exit instead so QEMU reports it.
    #[allow(unsafe_code)]
    #[exception]
    unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
        debug::exit(EXIT_FAILURE);
        loop {
            cortex_m::asm::wfi();
        }
    }

    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
        defmt::error!("panic");
        debug::exit(EXIT_FAILURE);
        loop {
            cortex_m::asm::wfi();
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    println!(
        "mission-m4f is a bare-metal image: firmware/run.sh m4f builds and runs it under QEMU"
    );
}
