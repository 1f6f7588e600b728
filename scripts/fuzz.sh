#!/usr/bin/env bash
# Runs every cargo-fuzz target (fuzz/fuzz_targets) for a short budget on a scratch
# copy of its committed seed corpus (fuzz/corpus/<target>); fails on any crash,
# whose reproducer libFuzzer leaves in fuzz/artifacts/<target>/. Part of the test
# command; cargo-fuzz and g++ are installed first if missing (scripts/setup.sh
# fuzz). A longer run: FUZZ_SECONDS=600 bash scripts/fuzz.sh
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh
secs="${FUZZ_SECONDS:-20}"
bash scripts/setup.sh fuzz
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
for t in msg_decode link_deframe; do
    step "fuzz $t for $secs s"
    mkdir -p "$scratch/$t"
    # cargo-fuzz needs nightly flags; RUSTC_BOOTSTRAP lets the stable toolchain take them.
    RUSTC_BOOTSTRAP=1 cargo fuzz run "$t" "$scratch/$t" "fuzz/corpus/$t" -- \
        -max_total_time="$secs" -rss_limit_mb=2048 -print_final_stats=1 2>"$scratch/$t.log" || {
        tail -n 40 "$scratch/$t.log"
        echo "fuzz $t: crash (reproducer in fuzz/artifacts/$t/)" >&2
        exit 1
    }
    grep -E 'stat::number_of_executed_units|Done [0-9]+ runs' "$scratch/$t.log" | tail -n 2
done
echo "fuzz targets: no crash"
