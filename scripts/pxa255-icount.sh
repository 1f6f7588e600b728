#!/usr/bin/env bash
# Instructions of one MI evaluation and of one agent step on the ARM Linux builds,
# counted under qemu-arm (which has no -icount) by the TCG plugin in
# scripts/qemu-icount, against the figures committed in firmware/footprint-pxa255.txt.
#
#   scripts/pxa255-icount.sh            print the figures; fail when one grew by
#                                       more than 10 % over the committed one
#   scripts/pxa255-icount.sh --update   print them and rewrite the file
#
# Targets: pxa255 (armv5te-unknown-linux-gnueabi, soft-float, under
# qemu-arm -cpu pxa255) and armv7 (armv7-unknown-linux-gnueabihf, under qemu-arm),
# the release `bench` binaries that `firmware/run.sh bench-pxa255|bench-armv7`
# build. The plugin counts the whole process, so each figure is a difference:
# `bench --count W --repeat K` minus `--repeat 0` (the same setup, start-up and
# exit), divided by K. The counts are deterministic: every run gets the same empty
# environment and program path (see count), and two runs give the same number,
# which the script checks on the cheap workload; they change with the code, the
# compiler and the QEMU version. 30-40 s once the binaries are built.
#
# single_mi_instructions: one fast single MI, N = 1000, Q = 256, on the bench
#   fixture's cloud (`MiBench::single`, the `single MI fast` row of `cosearch
#   bench`), the mean of 10 calls.
# team_step_instructions: one full step of the 4-vehicle pairwise team, N = 1000,
#   all four vehicles in one process (`bench::team_step` from `report::team`'s
#   first planning step: Algorithm 1 over a lossless exchange, act, sense, share,
#   fuse).
# agent_step_instructions: its quarter, one vehicle's step (the target: 400 M on
#   the PXA255, 1 s at 400 MHz).
# The M4F's agent_step_instructions (firmware/footprint.txt) is the quarter of the
# dearest step of the flown mission instead, with its radio framing and log lines.
# The same can be had here, in 2.5 min, from the plugin's marks at each line the
# mission binary writes (two per step, the RESULT line first):
#   qemu-arm -cpu pxa255 -L /usr/arm-linux-gnueabi -plugin icount.so,marks=1 \
#       -d plugin -D marks.log target/armv5te-unknown-linux-gnueabi/release/mission
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh
mode="${1:-}"
case "$mode" in
"" | --update) ;;
*)
    echo "usage: scripts/pxa255-icount.sh [--update]" >&2
    exit 2
    ;;
esac
file=firmware/footprint-pxa255.txt
TIMEOUT="${COSEARCH_QEMU_TIMEOUT:-600}"
target_dir="${CARGO_TARGET_DIR:-target}"

plugin="$(bash scripts/qemu-icount/build.sh)"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT

# count TARGET WORKLOAD K: instructions of one `bench --count WORKLOAD --repeat K`.
count() {
    local qemu=(qemu-arm) bin
    case "$1" in
    pxa255)
        qemu+=(-cpu pxa255 -L /usr/arm-linux-gnueabi)
        bin="$target_dir/armv5te-unknown-linux-gnueabi/release/bench"
        ;;
    armv7)
        qemu+=(-L /usr/arm-linux-gnueabihf)
        bin="$target_dir/armv7-unknown-linux-gnueabihf/release/bench"
        ;;
    esac
    : >"$log"
    # An empty environment and a fixed program path: both go on the guest's stack,
    # and where the stack starts moves a few alignment-dependent copies by tens of
    # instructions.
    (cd "$(dirname "$bin")" && env -i PATH=/usr/bin:/bin timeout "$TIMEOUT" "${qemu[@]}" -plugin "$plugin" \
        -d plugin -D "$log" ./bench --count "$2" --repeat "$3" >/dev/null)
    local n
    n=$(awk '$1 == "icount" && $2 == "instructions" { print $3 }' "$log")
    if ! [[ "$n" =~ ^[0-9]+$ ]]; then
        echo "icount: no count from $1 bench --count $2 --repeat $3" >&2
        cat "$log" >&2
        exit 1
    fi
    echo "$n"
}

current=""
for t in pxa255 armv7; do
    # firmware/run.sh builds the binary (installing what is missing) and runs it
    # once: the setup alone, uncounted. RUSTC_BOOTSTRAP, which the PXA255 build
    # needs, for both: proc-macro2's build script reruns when it changes, and with
    # it every crate above, half a minute per switch between the two targets (the
    # armv7 counts are the same either way).
    RUSTC_BOOTSTRAP=1 bash firmware/run.sh "bench-$t" --count single-mi --repeat 0 >/dev/null
    mi0=$(count "$t" single-mi 0)
    again=$(count "$t" single-mi 0)
    if [ "$mi0" != "$again" ]; then
        echo "icount: $t counts differ between two identical runs ($mi0, $again)" >&2
        exit 1
    fi
    mi=$(( ($(count "$t" single-mi 10) - mi0) / 10 ))
    step=$(( $(count "$t" team-step 1) - $(count "$t" team-step 0) ))
    figures="$t single_mi_instructions $mi
$t team_step_instructions $step
$t agent_step_instructions $(( step / 4 ))"
    echo "$figures"
    current="${current:+$current
}$figures"
done
agent=$(awk '$1 == "pxa255" && $2 == "agent_step_instructions" { print $3 }' <<<"$current")
if [ "$agent" -le 400000000 ]; then
    echo "pxa255 agent step within 400M instructions: yes ($(( agent / 1000000 ))M)"
else
    echo "pxa255 agent step within 400M instructions: no ($(( agent / 1000000 ))M, $(( agent / 4000000 ))% of it)"
fi

if [ "$mode" = --update ]; then
    {
        echo "# Instruction counts of the PXA255 (soft-float) and armv7 bench builds under qemu-arm"
        echo "# (scripts/pxa255-icount.sh --update; the keys are explained in that script)."
        echo "# scripts/pxa255-icount.sh fails when a figure grows by more than 10 % over these."
        echo "$current"
    } >"$file"
    echo "wrote $file"
    exit 0
fi
check_growth icount "$file" "scripts/pxa255-icount.sh --update" "$current"
echo "instruction counts within 10 % of $file"
