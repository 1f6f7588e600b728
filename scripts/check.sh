#!/usr/bin/env bash
# The test suite, from a fresh machine: installs what the chosen stages need
# (scripts/setup.sh), then runs them in the order given. The README's test command
# and CI's .ci/run both call it with no argument: every stage, in the order below.
#
#   scripts/check.sh [stage...]     no stage: quick host cross qemu fuzz
#
#   quick   cargo fmt --check; clippy of the whole workspace, all targets, with
#           -D warnings, and of cosearch-core as the flight images build it
#           (without the feature joint); the unit tests of cosearch-core (both
#           ways), cosearch-config and cosearch-firmware (about two minutes once
#           built)
#   host    every host test: cargo test --workspace (quick's unit tests again,
#           with the rest: the integration, doc and CLI tests); the vehicle
#           against pymavlink playing its autopilot (scripts/mavlink-check.sh)
#   cross   no_std builds of cosearch-core for Cortex-M4F (thumbv7em-none-eabihf)
#           and Cortex-M0 (thumbv6m-none-eabi, soft-float); the bare-metal
#           nostd-probe linked with no allocator; the panic-never check of the M4F
#           image (scripts/panic-never.sh --own-code)
#   qemu    the mission on x86_64, Cortex-M4F, armv7 and PXA255 under QEMU, bit for
#           bit, and the M4F footprint (scripts/firmware-missions.sh); the M4F
#           watchdog's stall test (firmware/run.sh m4f-watchdog); the PXA255 and
#           armv7 instruction counts (scripts/pxa255-icount.sh), both against the
#           committed figures; a team of armv7 and of PXA255 cosearch-vehicle
#           processes under qemu-arm (scripts/vehicle-arm.sh)
#   fuzz    20 s of each fuzz target from its seed corpus (scripts/fuzz.sh)
#
# Each stage ends with its time; an unknown stage is a usage error (exit 2).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

ALL_STAGES=(quick host cross qemu fuzz)
usage() {
    echo "usage: scripts/check.sh [quick|host|cross|qemu|fuzz ...]   (no stage: all five, in that order)" >&2
    exit 2
}

stage_quick() {
    step "cargo fmt --check"
    cargo fmt --all -- --check

    step "cargo clippy (all targets, warnings are errors)"
    cargo clippy --workspace --all-targets -- -D warnings
    cargo clippy -p cosearch-core --no-default-features --all-targets -- -D warnings

    step "unit tests of cosearch-core, cosearch-config and cosearch-firmware"
    cargo test -p cosearch-core -p cosearch-config -p cosearch-firmware --lib
    cargo test -p cosearch-core --no-default-features --lib
}

stage_host() {
    step "host tests"
    cargo test --workspace

    step "the vehicle against an autopilot played by pymavlink"
    bash scripts/mavlink-check.sh
}

stage_cross() {
    step "no_std: cosearch-core alone for Cortex-M4F and Cortex-M0 (soft-float)"
    for t in thumbv7em-none-eabihf thumbv6m-none-eabi; do
        cargo build -p cosearch-core --release --target "$t"
    done

    step "no_std + no alloc: link the bare-metal probe that runs the filter"
    cargo build -p cosearch-m4f --release --target thumbv7em-none-eabihf --bin nostd-probe

    step "panic-never: no panic of this workspace's code on a vehicle's control step (M4F image)"
    bash scripts/panic-never.sh --own-code
}

stage_qemu() {
    step "the mission on x86_64, Cortex-M4F, armv7 and PXA255 under QEMU: same bits, footprint"
    bash scripts/firmware-missions.sh

    step "the M4F image's watchdog: a stalled loop resets the board into the safe state"
    firmware/run.sh m4f-watchdog >/dev/null

    step "instruction counts of the PXA255 (soft-float) and armv7 builds under qemu-arm, against firmware/footprint-pxa255.txt"
    bash scripts/pxa255-icount.sh

    step "a team of armv7 and of PXA255 vehicle processes under qemu-arm around the host's world"
    bash scripts/vehicle-arm.sh
}

stage_fuzz() {
    step "fuzz the message decoder and the link framing (20 s each, from the seed corpora)"
    bash scripts/fuzz.sh
}

stages=("$@")
[ "${#stages[@]}" -gt 0 ] || stages=("${ALL_STAGES[@]}")
for s in "${stages[@]}"; do
    case " ${ALL_STAGES[*]} " in
    *" $s "*) ;;
    *)
        echo "check.sh: unknown stage '$s'" >&2
        usage
        ;;
    esac
done

bash scripts/setup.sh "${stages[@]}"

for s in "${stages[@]}"; do
    start=$SECONDS
    "stage_$s"
    step "stage $s passed ($((SECONDS - start)) s)"
done

if [ "${stages[*]}" = "${ALL_STAGES[*]}" ]; then
    step "all checks passed"
else
    step "checks passed: ${stages[*]}"
fi
