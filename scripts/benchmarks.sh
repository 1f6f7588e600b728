#!/usr/bin/env bash
# Regenerates BENCHMARKS.md, docs/bench.json and docs/bench-cost.{png,svg} from one
# `cosearch bench --sweep` run on this machine (release build, one thread). Run it
# on an otherwise idle machine: the run takes about 20 s, after the release build of
# cosearch-sim (about 2 min on this 2-core machine with its dependencies built).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p cosearch-sim
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
target/release/cosearch bench --sweep --budget-ms "${BUDGET_MS:-500}" --json \
    --markdown BENCHMARKS.md --commit "$commit" --plot docs >docs/bench.json
echo "wrote BENCHMARKS.md, docs/bench.json, docs/bench-cost.png and docs/bench-cost.svg"
