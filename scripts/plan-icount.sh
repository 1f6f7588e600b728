#!/usr/bin/env bash
# x86_64 instructions of one planning step (Algorithm 1, all rounds) of the bench's
# 4-vehicle pairwise team (N = 1000, Q = 256, pair grid 64) at each optimizer
# budget given as COARSE,EVALS,SWEEPS (default: the budgets of the README's
# "Optimizer budget" table), counted by valgrind (cachegrind): the count of
# `bench --count plan-step --repeat 1` minus that of `--repeat 0`, so start-up and
# setup cancel. Deterministic: the same binary gives the same numbers.
#
#   bash scripts/plan-icount.sh                 # the table's budgets
#   bash scripts/plan-icount.sh 3,36,2 7,160,2  # chosen ones
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

command -v valgrind >/dev/null 2>&1 || need_apt valgrind >&2
cargo build -q --release -p cosearch-bench --features std --bin bench >&2
bin=target/release/bench

count() {
    valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null \
        "$bin" --count plan-step --optimizer "$1" --repeat "$2" 2>&1 >/dev/null |
        awk '/I *refs/ { gsub(",", "", $NF); print $NF }'
}

budgets=("$@")
[ "${#budgets[@]}" -gt 0 ] || budgets=(7,160,2 5,80,2 4,48,2 3,36,2 4,32,2 4,48,1 3,30,1)
printf '%-10s %15s\n' budget instructions
for b in "${budgets[@]}"; do
    setup=$(count "$b" 0)
    one=$(count "$b" 1)
    printf '%-10s %15d\n' "$b" "$((one - setup))"
done
