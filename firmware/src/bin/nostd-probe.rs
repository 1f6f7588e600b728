//! Bare-metal proof that `cosearch-core` needs neither `std` nor `alloc`: a
//! `#![no_std]`, `#![no_main]` Cortex-M image with its own panic handler and no
//! global allocator, which runs the particle filter. On the host it is an empty
//! program so `cargo test --workspace` and clippy stay target-independent.

#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
mod bare {
    use core::hint::black_box;
    use cortex_m as _;
    use cortex_m_rt::entry;
    use cosearch_core::FilterScratch;
    use cosearch_firmware::{probe_filter, probe_filter_new, PROBE_PARTICLES};

    #[entry]
    fn main() -> ! {
        let mut scratch = FilterScratch::<PROBE_PARTICLES>::new();
        if let Ok(mut filter) = probe_filter_new(1) {
            let _ = black_box(probe_filter(&mut filter, &mut scratch, black_box(7)));
        }
        loop {
            cortex_m::asm::wfi();
        }
    }

    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
        loop {
            cortex_m::asm::bkpt();
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    println!("nostd-probe is a bare-metal image: cargo build -p cosearch-firmware --release --target thumbv7em-none-eabihf");
}
