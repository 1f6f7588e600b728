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
//!
//! Cost, counted in instructions: `firmware/run.sh m4f` runs QEMU with
//! `-icount shift=0`, so virtual time advances 1 ns per instruction. SysTick,
//! clocked at the board's 25 MHz, then ticks once per 40 instructions; a
//! calibration loop of known length checks that ratio (`ICOUNT
//! calibration_per_mille`). The `ICOUNT` lines give one fast single MI evaluation
//! (N = 1000, Q = 256), the sealing and the opening of the team's largest frame
//! (a 4-vehicle proposal), and the dearest interval between two step reports of
//! the mission. That interval is one full step of the team (sense, exchange, fuse,
//! plan, act, for all four vehicles on this one core) plus the previous report's
//! log lines; the first one also holds the mission's setup. Its quarter is one
//! vehicle's step.
//!
//! A watchdog guards the loop: the board's CMSDK APB watchdog (`watchdog`),
//! started before the first step and fed after every step. A loop that stalls
//! lets it time out twice, 2^24 ticks of its 25 MHz clock each (0.67 s): the
//! first timeout's NMI marks the reset in RAM that startup leaves alone
//! (`.uninit`), the second resets the board, 1.34 s after the last feed. Booting with
//! that mark, the image does not fly the mission again: vehicle 0 enters the
//! safe state (`mission::recover`: it holds where its autopilot says it is and
//! tells the team it is out) and the image reports `WATCHDOG` lines and exits 0
//! when it held. The feature `watchdog-stall` stalls the loop when step 3 is done, so
//! `firmware/run.sh m4f-watchdog` checks that whole path under QEMU.

#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
mod bare {
    use core::sync::atomic::{AtomicU32, Ordering};
    use cortex_m::peripheral::syst::SystClkSource;
    use cortex_m::peripheral::SYST;
    use cortex_m_rt::{entry, exception, ExceptionFrame};
    use cortex_m_semihosting::debug::{self, EXIT_FAILURE, EXIT_SUCCESS};
    use cosearch_config::paper;
    use cosearch_core::agent::{AgentError, Strategy};
    use cosearch_core::capacity::flight;
    use cosearch_core::msg::{Message, ProposalWire};
    use cosearch_core::seal::{max_sealed_len, Opener, Sealer};
    use cosearch_core::vehicle::Kinematics;
    use cosearch_core::{Mi, MiMethod, MiScratch, Quadrature, Sensor};
    use cosearch_firmware::mission::{self, MissionAgent, MissionError, TEAM};
    use defmt_semihosting as _;

    /// The CMSDK APB watchdog of the MPS2 boards (ARM DDI0479C, at 0x4000_8000
    /// on QEMU's `mps2-an386`, clocked at 25 MHz): its counter reloads from
    /// `LOAD`; at zero it raises its interrupt (the NMI here) and reloads;
    /// at zero again with the interrupt still raised it resets the board.
    /// Feeding clears the interrupt and reloads. Its registers take writes
    /// only while unlocked.
    #[allow(unsafe_code)]
    mod watchdog {
        const BASE: usize = 0x4000_8000;
        const LOAD: usize = BASE;
        const CONTROL: usize = BASE + 0x008;
        const INTCLR: usize = BASE + 0x00C;
        const LOCK: usize = BASE + 0xC00;
        const UNLOCK: u32 = 0x1ACC_E551;
        /// Interrupt and reset enabled.
        const INTEN_RESEN: u32 = 0b11;

        fn write(at: usize, value: u32) {
            // SAFETY: a word-aligned register of the watchdog, which nothing
            // else on this single-core image touches.
            unsafe { core::ptr::write_volatile(at as *mut u32, value) };
        }

        /// Starts it: an interrupt after `ticks` of its clock without a feed,
        /// a reset after twice that.
        pub fn start(ticks: u32) {
            write(LOCK, UNLOCK);
            write(LOAD, ticks);
            write(CONTROL, INTEN_RESEN);
            write(LOCK, 0);
        }

        /// Feeds it: the count starts again from `LOAD`.
        pub fn feed() {
            write(LOCK, UNLOCK);
            write(INTCLR, 1);
            write(LOCK, 0);
        }

        /// Stops it (the mission is over).
        pub fn stop() {
            write(LOCK, UNLOCK);
            write(CONTROL, 0);
            write(LOCK, 0);
        }
    }

    /// Watchdog ticks without a feed before its interrupt (25 MHz: 0.67 s;
    /// under `-icount shift=0`, 671 M instructions, above four times the
    /// dearest team step). The reset comes after twice this.
    const WATCHDOG_TICKS: u32 = 1 << 24;
    /// The reset mark, in RAM that startup neither loads nor zeroes.
    #[allow(unsafe_code)]
    #[link_section = ".uninit.cosearch_watchdog"]
    static mut RESET_MARK: core::mem::MaybeUninit<u32> = core::mem::MaybeUninit::uninit();
    /// The mark's value while the mission flies.
    const FLYING: u32 = 0x464C_5947;
    /// Its value once the watchdog timed out: the reset that follows is its.
    const BARKED: u32 = 0x4241_524B;

    #[allow(unsafe_code)]
    fn mark(value: u32) {
        // SAFETY: a word of .uninit written through a raw pointer, never
        // referenced; the NMI and the main loop write whole words.
        unsafe {
            core::ptr::addr_of_mut!(RESET_MARK)
                .cast::<u32>()
                .write_volatile(value)
        };
    }

    #[allow(unsafe_code)]
    fn marked() -> u32 {
        // SAFETY: as `mark`; a volatile word read of RAM startup left alone
        // (after power-up it holds whatever the RAM came up with, which only
        // the two marks below are taken for).
        unsafe {
            core::ptr::addr_of!(RESET_MARK)
                .cast::<u32>()
                .read_volatile()
        }
    }

    /// The watchdog's first timeout: the reset follows; mark it.
    #[allow(unsafe_code)]
    #[exception]
    unsafe fn NonMaskableInt() {
        mark(BARKED);
    }

    /// One vehicle's RAM budget on the flight controller: the image does not build
    /// when a mission `Agent` outgrows it (`FOOTPRINT vehicle_ram_bytes` reports
    /// the figure).
    const VEHICLE_RAM_BUDGET: usize = 32 * 1024;
    const _: () = assert!(core::mem::size_of::<MissionAgent>() <= VEHICLE_RAM_BUDGET);

    /// SysTick reload: the full 24-bit range.
    const RELOAD: u32 = 0x00FF_FFFF;
    /// Instructions per SysTick tick under `-icount shift=0` on a 25 MHz board.
    const INSTRUCTIONS_PER_TICK: u64 = 40;
    /// SysTick wraps so far (its exception counts them).
    static WRAPS: AtomicU32 = AtomicU32::new(0);

    #[exception]
    fn SysTick() {
        WRAPS.fetch_add(1, Ordering::Relaxed);
    }

    fn start_ticks() {
        if let Some(p) = cortex_m::Peripherals::take() {
            let mut syst = p.SYST;
            syst.set_clock_source(SystClkSource::Core);
            syst.set_reload(RELOAD);
            syst.clear_current();
            syst.enable_interrupt();
            syst.enable_counter();
            // The current value reads 0 until the first tick loads the reload value.
            while SYST::get_current() == 0 {}
        }
    }

    /// SysTick ticks since [`start_ticks`] (a wrap between the two reads retries).
    fn ticks() -> u64 {
        loop {
            let w = WRAPS.load(Ordering::Relaxed);
            let current = SYST::get_current();
            if WRAPS.load(Ordering::Relaxed) == w {
                return u64::from(w) * (u64::from(RELOAD) + 1) + u64::from(RELOAD - current);
            }
        }
    }

    fn instructions(from: u64, to: u64) -> u32 {
        ((to - from) * INSTRUCTIONS_PER_TICK).min(u64::from(u32::MAX)) as u32
    }

    /// Counts a loop of exactly 2 instructions per iteration (`subs`, `bne`): per
    /// mille of the expected count, 1000 when the tick ratio is right.
    #[allow(unsafe_code)]
    fn calibration() -> u32 {
        const ITERATIONS: u32 = 2_000_000;
        let t0 = ticks();
        // SAFETY: a register-only countdown loop; no memory, no stack.
        unsafe {
            core::arch::asm!(
                "1:",
                "subs {n}, {n}, #1",
                "bne 1b",
                n = inout(reg) ITERATIONS => _,
                options(nomem, nostack),
            );
        }
        let t1 = ticks();
        let measured = instructions(t0, t1);
        (u64::from(measured) * 1000 / (2 * u64::from(ITERATIONS))) as u32
    }

    /// Instructions of one fast single MI and of the consistency monitor's
    /// test of one reading (`Mi::surprise`), on vehicle 0's prior, N = 1000,
    /// Q = 256.
    fn mi_instructions(agent: &MissionAgent) -> Result<(u32, u32), MissionError> {
        let mi_error = |e| MissionError::Agent(AgentError::Mi(e));
        let quad =
            Quadrature::<{ flight::BINS }>::new(agent.sensor().noise(), paper::PARAMS.mi.bins)
                .map_err(mi_error)?;
        let mi = Mi::new(agent.sensor(), &quad, MiMethod::Fast).map_err(mi_error)?;
        let mut scratch = MiScratch::<{ flight::PARTICLES }, { flight::WORK }>::new();
        let at = agent.kinematics().position;
        let t0 = ticks();
        let single = mi.single(agent.filter(), at, &mut scratch);
        let t1 = ticks();
        let surprise = mi.surprise(agent.filter(), at, 0.7, &mut scratch);
        let t2 = ticks();
        single.and(surprise).map_err(mi_error)?;
        Ok((instructions(t0, t1), instructions(t1, t2)))
    }

    /// Sealing by vehicle 1, then opening by vehicle 0, of a 4-vehicle proposal
    /// with the mission's key and digest: (seal, open) instructions.
    fn frame_instructions() -> Result<(u32, u32), MissionError> {
        let seal = mission::seal(TEAM, Strategy::Pairwise, mission::SEED);
        let mut sealer = Sealer::new(seal.key.clone(), 1, seal.digest);
        let mut opener = Opener::<TEAM>::new(seal.key, 0, TEAM, seal.digest);
        let points = heapless::Vec::from_slice(&[[0.5f32, -0.25]; TEAM]).unwrap_or_default();
        let msg = Message::<TEAM>::Proposal(ProposalWire {
            from: 1,
            step: 7,
            round: 3,
            beta: 0.125,
            done: false,
            controls: points.clone(),
            reference: points,
            state: [9.0, 5.0, 0.5, 0.5],
            stale: 0,
            lost: 0,
        });
        let mut buf = [0u8; max_sealed_len(TEAM)];
        let t0 = ticks();
        let sealed = sealer.seal(&msg, 1, &mut buf);
        let t1 = ticks();
        let sealed = sealed.map_err(|_| MissionError::Team)?;
        let opened = opener.open(sealed);
        let t2 = ticks();
        opened.map_err(|_| MissionError::Team)?;
        Ok((instructions(t0, t1), instructions(t1, t2)))
    }

    /// After a watchdog reset: vehicle 0 in the safe state for 3 s of its
    /// clock. `Ok(true)` when it stayed out, held still with at least one hold
    /// every 50 ms and told the team.
    fn recover(agent: &mut MissionAgent) -> Result<bool, MissionError> {
        let bus = mission::MissionBus::new();
        let at = Kinematics {
            position: paper::STARTS[0].into(),
            velocity: [0.0, 0.0].into(),
        };
        let r = mission::recover(agent, &bus, at, 3_000)?;
        defmt::println!(
            "WATCHDOG recovered out {=bool} holds {=u32} notices {=u32} moved_m {=f32}",
            r.out,
            r.setpoints,
            r.notices,
            r.moved_m
        );
        Ok(r.out && r.setpoints >= 55 && r.notices >= 3 && r.moved_m == 0.0)
    }

    #[entry]
    fn main() -> ! {
        paint_stack();
        start_ticks();
        defmt::println!("ICOUNT calibration_per_mille {=u32}", calibration());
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
        // Built where they live, on the board's 4 MiB stack, one sensor model cloned
        // into each: an array literal of calls writes each agent into its slot,
        // where `core::array::from_fn` at opt-level s built the array in a
        // temporary and copied it (128 KB more peak stack).
        let sensor = mission::sensor()?;
        let empty = || MissionAgent::empty(sensor.clone());
        let mut agents: [MissionAgent; TEAM] = [empty(), empty(), empty(), empty()];
        for (id, agent) in agents.iter_mut().enumerate() {
            mission::init(agent, id, TEAM, Strategy::Pairwise, mission::SEED)?;
        }
        let reset = marked();
        if reset == FLYING || reset == BARKED {
            mark(0);
            defmt::println!(
                "WATCHDOG reset during the mission (barked {=bool})",
                reset == BARKED
            );
            return recover(&mut agents[0]);
        }
        let (single, surprise) = mi_instructions(&agents[0])?;
        defmt::println!("ICOUNT single_mi_instructions {=u32}", single);
        defmt::println!("ICOUNT surprise_instructions {=u32}", surprise);
        let (seal, open) = frame_instructions()?;
        defmt::println!("ICOUNT seal_frame_instructions {=u32}", seal);
        defmt::println!("ICOUNT open_frame_instructions {=u32}", open);
        let bus = mission::MissionBus::new();
        let (mut last, mut dearest) = (ticks(), 0u32);
        mark(FLYING);
        watchdog::start(WATCHDOG_TICKS);
        let outcome = mission::fly(&mut agents, &bus, mission::SEED, paper::TARGET, |r| {
            watchdog::feed();
            // A slow step's bark is over: only a stall leaves the mark so.
            mark(FLYING);
            // The stall test: the loop hangs; the watchdog must take over.
            if cfg!(feature = "watchdog-stall") && r.step == 3 {
                loop {
                    cortex_m::asm::nop();
                }
            }
            let now = ticks();
            dearest = dearest.max(instructions(last, now));
            last = now;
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
            let h = r.health;
            if !h.consistent || h.stuck != 0 || h.suspect != 0 {
                defmt::warn!(
                    "step {=u32}: monitor: consistent {=bool}, widened {=u16} times, stuck {=u32:b}, suspect {=u32:b}",
                    r.step,
                    h.consistent,
                    h.widenings,
                    h.stuck,
                    h.suspect
                );
            }
        })?;
        watchdog::stop();
        mark(0);
        defmt::println!("ICOUNT team_step_max_instructions {=u32}", dearest);
        defmt::println!(
            "ICOUNT agent_step_instructions {=u32}",
            dearest / TEAM as u32
        );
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
