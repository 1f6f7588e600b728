#!/usr/bin/env bash
# The vehicle against an autopilot played by pymavlink (tests/mavlink/autopilot.py):
# a MAVLink implementation no one on the team wrote decodes everything the vehicle
# sends, checks the ids, CRCs, type mask, frame, altitude and setpoint rate, feeds
# LOCAL_POSITION_NED back, then stops feeding it and sees the vehicle fail safe.
#
#   scripts/mavlink-check.sh        (the host stage of scripts/check.sh runs it)
#
# pymavlink comes from PyPI into target/pyvenv (scripts/lib.sh need_venv).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

need_venv target/pyvenv "$PYMAVLINK"
step "cargo build --profile vehicle: cosearch (its world and vehicle commands)"
cargo build -q --profile vehicle -p cosearch-sim --bin cosearch
cosearch=target/vehicle/cosearch

dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# The world writes a vehicle's configuration (and the key) first, then serves:
# only the file is wanted here.
"$cosearch" world --preset paper-2-single --dir "$dir" >/dev/null 2>&1 &
world=$!
for _ in $(seq 100); do
    [ -s "$dir/vehicle-1.toml" ] && break
    sleep 0.1
done
kill "$world" 2>/dev/null || true
wait "$world" 2>/dev/null || true
[ -s "$dir/vehicle-0.toml" ] || { echo "mavlink-check: cosearch world wrote no configuration" >&2; exit 1; }

step "pymavlink plays the autopilot of one vehicle"
target/pyvenv/bin/python tests/mavlink/autopilot.py "$dir" "$cosearch" vehicle || {
    echo "mavlink-check: the vehicle's log:" >&2
    cat "$dir/pymavlink-vehicle.log" >&2 || true
    exit 1
}
