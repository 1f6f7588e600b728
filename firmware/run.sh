#!/usr/bin/env bash
# Builds the paper's mission for one target, runs it under QEMU and exits with the
# mission's status (0 only when the target was localized within D).
#
#   firmware/run.sh m4f     Cortex-M4F image (profile `flash`: opt-level s),
#                           qemu-system-arm -machine mps2-an386, defmt over
#                           semihosting decoded by defmt-print
#   firmware/run.sh m4f-watchdog
#                           the same image with the feature watchdog-stall: its
#                           loop stalls when step 3 is done, the board's watchdog resets
#                           it, and it boots into the safe state (exit 0 only when
#                           the WATCHDOG lines show it reset and held)
#   firmware/run.sh armv7   armv7-unknown-linux-gnueabihf binary under qemu-arm
#   firmware/run.sh pxa255  armv5te-unknown-linux-gnueabi (soft-float, built from
#                           rust-src) under qemu-arm -cpu pxa255
#   firmware/run.sh host    the same mission natively, for comparison
#   firmware/run.sh bench-armv7|bench-pxa255|bench-host [ARGS]
#                           the `bench` binary (the report of `cosearch bench`:
#                           what each operation costs) instead of the mission,
#                           e.g. `firmware/run.sh bench-pxa255 --budget-ms 50`
#
# What is missing (Debian packages, rustup targets and components, defmt-print) is
# installed first, by scripts/setup.sh. The mission's lines go to stdout; the
# `RESULT` lines carry the estimate's exact bits, so runs on different targets can
# be compared with diff. Every QEMU run is under `timeout`.
set -euo pipefail
cd "$(dirname "$0")/.."

target="${1:-}"
# The program to run on a Linux target: the mission (cosearch-firmware) or the
# bench report (cosearch-bench).
package=(-p cosearch-firmware --bin mission)
bin=mission
case "$target" in
bench-m4f)
    echo "run.sh: the bench binary needs std; on the M4F, firmware/run.sh m4f prints the ICOUNT figures" >&2
    exit 2
    ;;
bench-*)
    package=(-p cosearch-bench --features std --bin bench)
    bin=bench
    target="${target#bench-}"
    ;;
esac
TIMEOUT="${COSEARCH_QEMU_TIMEOUT:-900}"

# What the target needs (scripts/setup.sh lists it), on stderr: stdout is the run's.
case "$target" in
m4f | armv7 | pxa255) bash scripts/setup.sh "$target" >&2 ;;
m4f-watchdog) bash scripts/setup.sh m4f >&2 ;;
esac

case "$target" in
m4f | m4f-watchdog)
    features=()
    if [ "$target" = m4f-watchdog ]; then features=(--features watchdog-stall); fi
    DEFMT_LOG=info cargo build -q -p cosearch-m4f --profile flash \
        --target thumbv7em-none-eabihf --bin mission-m4f "${features[@]}" >&2
    elf=target/thumbv7em-none-eabihf/flash/mission-m4f
    raw="$(mktemp)"
    trap 'rm -f "$raw"' EXIT
    status=0
    # -icount shift=0: one instruction per virtual ns, so SysTick counts instructions.
    timeout "$TIMEOUT" qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -icount shift=0 -nographic \
        -monitor none -serial none -semihosting-config enable=on,target=native \
        -kernel "$elf" >"$raw" || status=$?
    if [ "$target" = m4f ]; then
        timeout 120 defmt-print -e "$elf" <"$raw" || status=1
        exit "$status"
    fi
    # The stall test: the mission's first steps, then the reset, then the
    # safe state; the image exits 0 only from the safe state when it held.
    decoded="$(timeout 120 defmt-print -e "$elf" <"$raw")" || status=1
    printf '%s\n' "$decoded"
    grep -q '^RESULT step 2 ' <<<"$decoded" || { echo "run.sh: the mission did not fly step 2" >&2; exit 1; }
    grep -q '^RESULT step 3 ' <<<"$decoded" && { echo "run.sh: the loop did not stall" >&2; exit 1; }
    grep -q '^WATCHDOG reset during the mission (barked true)' <<<"$decoded" ||
        { echo "run.sh: no watchdog reset" >&2; exit 1; }
    grep -q '^WATCHDOG recovered out true ' <<<"$decoded" || { echo "run.sh: no safe state" >&2; exit 1; }
    exit "$status"
    ;;
armv7)
    CARGO_TARGET_ARMV7_UNKNOWN_LINUX_GNUEABIHF_LINKER=arm-linux-gnueabihf-gcc \
        cargo build -q "${package[@]}" --release --target armv7-unknown-linux-gnueabihf >&2
    exec timeout "$TIMEOUT" qemu-arm -L /usr/arm-linux-gnueabihf \
        "target/armv7-unknown-linux-gnueabihf/release/$bin" "${@:2}"
    ;;
pxa255)
    # No prebuilt std for armv5te: build it from rust-src (a stable toolchain needs
    # RUSTC_BOOTSTRAP for -Zbuild-std).
    RUSTC_BOOTSTRAP=1 CARGO_TARGET_ARMV5TE_UNKNOWN_LINUX_GNUEABI_LINKER=arm-linux-gnueabi-gcc \
        cargo build -q -Zbuild-std=std,panic_abort "${package[@]}" --release \
        --target armv5te-unknown-linux-gnueabi >&2
    exec timeout "$TIMEOUT" qemu-arm -cpu pxa255 -L /usr/arm-linux-gnueabi \
        "target/armv5te-unknown-linux-gnueabi/release/$bin" "${@:2}"
    ;;
host)
    cargo build -q "${package[@]}" --release >&2
    exec "target/release/$bin" "${@:2}"
    ;;
*)
    echo "usage: firmware/run.sh m4f|armv7|pxa255|host|bench-armv7|bench-pxa255|bench-host [ARGS]" >&2
    exit 2
    ;;
esac
