#!/usr/bin/env bash
# Flies the paper's 4-vehicle pairwise mission natively and on the three flight
# computer targets under QEMU (firmware/run.sh), and checks that every run exits 0
# (target localized within D) and prints the same RESULT lines: bit-identical
# estimates on x86_64, Cortex-M4F, armv7 and the soft-float PXA255 class. Then
# checks the M4F image's footprint against firmware/footprint.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
for t in host m4f armv7 pxa255; do
    step "firmware/run.sh $t"
    start=$(date +%s)
    if ! bash firmware/run.sh "$t" >"$out/$t.log"; then
        cat "$out/$t.log"
        echo "firmware/run.sh $t: the mission failed or did not localize the target" >&2
        exit 1
    fi
    grep '^RESULT' "$out/$t.log" >"$out/$t.result" || true
    [ -s "$out/$t.result" ] || { cat "$out/$t.log"; echo "$t: no RESULT lines" >&2; exit 1; }
    tail -n 1 "$out/$t.result"
    echo "($(( $(date +%s) - start )) s)"
    if [ "$t" != host ] && ! diff -u "$out/host.result" "$out/$t.result"; then
        echo "$t: the mission differs from the host run (see the diff above)" >&2
        exit 1
    fi
done
echo "all four targets flew the same mission, bit for bit"

COSEARCH_M4F_LOG="$out/m4f.log" bash scripts/footprint.sh --check
