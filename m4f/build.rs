//! Links the bare-metal images with cortex-m-rt's `link.x`, defmt's `defmt.x` and
//! the board's `memory.x` (QEMU mps2-an386: 4 MiB of flash at 0x0, 4 MiB of RAM at
//! 0x2000_0000). A host build, whose binaries are stubs, is left alone.

use std::{env, fs, path::PathBuf};

fn main() {
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    let target = env::var("TARGET").unwrap_or_default();
    if target.starts_with("thumb") {
        let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
        fs::copy("memory.x", out.join("memory.x")).expect("memory.x is in the crate root");
        println!("cargo:rustc-link-search={}", out.display());
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
        println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
    }
}
