#!/usr/bin/env bash
# Installs what the named stages need and nothing else: Debian packages, rustup
# targets and components, cargo tools (whatever is already there is left alone).
# scripts/check.sh calls it for the stages it runs, firmware/run.sh for its target.
#
#   scripts/setup.sh [stage...]     no stage: all five of scripts/check.sh
#
#   quick    rustfmt, clippy
#   host     pymavlink from PyPI in a virtual environment (target/pyvenv) for
#            scripts/mavlink-check.sh; nothing else beyond cargo (the figures'
#            font ships in host-sim/assets)
#   cross    the thumbv7em-none-eabihf and thumbv6m-none-eabi targets
#   qemu     m4f + armv7 + pxa255 below, gcc for the qemu-icount plugin and
#            binutils (`size`) for scripts/footprint.sh
#   fuzz     cargo-fuzz, and g++ for the libFuzzer it builds
#   m4f      firmware/run.sh m4f: qemu-system-arm, thumbv7em-none-eabihf, defmt-print
#   armv7    firmware/run.sh armv7: qemu-user, the armhf cross gcc and libc, the
#            armv7-unknown-linux-gnueabihf target
#   pxa255   firmware/run.sh pxa255: qemu-user, the armel cross gcc and libc,
#            rust-src (std is built from it for armv5te)
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

usage() {
    echo "usage: scripts/setup.sh [quick|host|cross|qemu|fuzz|m4f|armv7|pxa255 ...]" >&2
    exit 2
}

apt=() targets=() components=() tools=() pymavlink=0


stage() {
    case "$1" in
    quick) components+=(rustfmt clippy) ;;
    host) pymavlink=1 ;;
    cross) targets+=(thumbv7em-none-eabihf thumbv6m-none-eabi) ;;
    qemu)
        stage m4f
        stage armv7
        stage pxa255
        apt+=(gcc binutils)
        ;;
    fuzz)
        apt+=(g++)
        tools+=(cargo-fuzz)
        ;;
    m4f)
        apt+=(qemu-system-arm)
        targets+=(thumbv7em-none-eabihf)
        tools+=(defmt-print)
        ;;
    armv7)
        apt+=(qemu-user gcc-arm-linux-gnueabihf libc6-dev-armhf-cross)
        targets+=(armv7-unknown-linux-gnueabihf)
        ;;
    pxa255)
        apt+=(qemu-user gcc-arm-linux-gnueabi libc6-dev-armel-cross)
        components+=(rust-src)
        ;;
    *) usage ;;
    esac
}

[ "$#" -gt 0 ] || set -- quick host cross qemu fuzz
for s in "$@"; do
    stage "$s"
done

# Each list once, in order, so one apt-get install takes every missing package.
uniq_words() { awk '!seen[$0]++' < <(printf '%s\n' "$@"); }
[ "${#apt[@]}" -eq 0 ] || mapfile -t apt < <(uniq_words "${apt[@]}")
[ "${#targets[@]}" -eq 0 ] || mapfile -t targets < <(uniq_words "${targets[@]}")
[ "${#components[@]}" -eq 0 ] || mapfile -t components < <(uniq_words "${components[@]}")
[ "${#tools[@]}" -eq 0 ] || mapfile -t tools < <(uniq_words "${tools[@]}")

# Packages first: cargo install builds with the system's compilers.
[ "${#apt[@]}" -eq 0 ] || need_apt "${apt[@]}"
[ "${#targets[@]}" -eq 0 ] || need_target "${targets[@]}"
[ "${#components[@]}" -eq 0 ] || need_component "${components[@]}"
[ "${#tools[@]}" -eq 0 ] || need_cargo_tool "${tools[@]}"
[ "$pymavlink" -eq 0 ] || need_venv target/pyvenv "$PYMAVLINK"
