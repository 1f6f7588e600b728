#!/usr/bin/env bash
# Footprint of the Cortex-M4F mission image and of one vehicle, against the figures
# committed in firmware/footprint.txt.
#
#   scripts/footprint.sh            print the current figures
#   scripts/footprint.sh --check    fail when one grew by more than 10 %, or when the
#                                   flash passes 128 KiB or one vehicle 32 KiB
#   scripts/footprint.sh --update   rewrite firmware/footprint.txt
#
# text = vector table + .text + .rodata (flash), data = .data, bss = .bss +
# .uninit (RAM); with COSEARCH_M4F_LOG naming the output of `firmware/run.sh m4f`,
# also its FOOTPRINT lines: vehicle_ram_bytes = size_of one mission Agent on the M4F
# (N = 1000, Q = 256, 4-vehicle team) and stack_peak_bytes = the painted-stack peak,
# and its ICOUNT lines, instructions counted under `-icount shift=0`:
# single_mi_instructions (one fast single MI, N = 1000, Q = 256),
# surprise_instructions (the consistency monitor's test of one reading, as many),
# seal_frame_instructions and open_frame_instructions (sealing and opening a
# 4-vehicle proposal, the largest frame: HMAC-SHA256 and the checks),
# team_step_max_instructions (the dearest interval between two step reports: a full
# step of the 4-vehicle pairwise team on the one core, with its log lines) and agent_step_instructions (its quarter: one vehicle's step).
# Installs the thumbv7em target if it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh
mode="${1:-}"
file=firmware/footprint.txt

need_target thumbv7em-none-eabihf >&2

DEFMT_LOG=info cargo build -q -p cosearch-m4f --profile flash --target thumbv7em-none-eabihf --bin mission-m4f
elf=target/thumbv7em-none-eabihf/flash/mission-m4f
section() { size -A "$elf" | awk -v s="$1" '$1 == s { v = $2 } END { print v + 0 }'; }
text=$(( $(section .vector_table) + $(section .text) + $(section .rodata) ))
data=$(( $(section .data) + 0 ))
bss=$(( $(section .bss) + $(section .uninit) ))
current="text_bytes $text
data_bytes $data
bss_bytes $bss"
if [ -n "${COSEARCH_M4F_LOG:-}" ]; then
    # The instruction counts assume SysTick ticks once per 40 instructions; a run
    # whose calibration loop says otherwise is neither checked nor recorded.
    cal=$(awk '$1 == "ICOUNT" && $2 == "calibration_per_mille" { print $3; exit }' "$COSEARCH_M4F_LOG")
    if ! [[ "$cal" =~ ^[0-9]+$ ]] || [ "$cal" -lt 995 ] || [ "$cal" -gt 1005 ]; then
        echo "footprint: SysTick calibration '${cal:-missing}' per mille, not 1000: the instruction counts are off" >&2
        exit 1
    fi
    for key in vehicle_ram_bytes stack_peak_bytes single_mi_instructions surprise_instructions \
        seal_frame_instructions open_frame_instructions \
        team_step_max_instructions agent_step_instructions; do
        value=$(awk -v k="$key" '($1 == "FOOTPRINT" || $1 == "ICOUNT") && $2 == k { print $3; exit }' "$COSEARCH_M4F_LOG")
        if [ -z "$value" ]; then
            echo "footprint: $COSEARCH_M4F_LOG has no FOOTPRINT/ICOUNT $key line" >&2
            exit 1
        fi
        current="$current
$key $value"
    done
elif [ "$mode" = --update ]; then
    echo "footprint: --update needs COSEARCH_M4F_LOG (the output of firmware/run.sh m4f)" >&2
    exit 1
fi
echo "$current"

case "$mode" in
--update)
    {
        echo "# Footprint and instruction counts of the M4F mission image and one vehicle"
        echo "# (scripts/footprint.sh --update; the keys are explained in that script)."
        echo "# The test command fails when a figure grows by more than 10 % over these."
        echo "$current"
    } >"$file"
    echo "wrote $file"
    ;;
--check)
    status=0
    check_growth footprint "$file" "scripts/footprint.sh --update" "$current" || status=1
    # The targets themselves, whatever the committed figures say.
    for limit in "text_bytes 131072" "vehicle_ram_bytes 32768"; do
        read -r key max <<<"$limit"
        value=$(awk -v k="$key" '$1 == k { print $2 }' <<<"$current")
        if [ -n "$value" ] && [ "$value" -gt "$max" ]; then
            echo "footprint: $key is $value, over its target of $max" >&2
            status=1
        fi
    done
    [ "$status" -eq 0 ] && echo "footprint within 10 % of $file and within its targets"
    exit "$status"
    ;;
esac
