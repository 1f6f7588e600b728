#!/usr/bin/env bash
# Flies a team of ARM Linux vehicle processes: cosearch-vehicle built for armv7
# (hard-float) and for the PXA255 class (armv5te, soft-float), each vehicle under
# qemu-arm, around the host's world server (cosearch team --vehicle-cmd). Checks
# that every process flew every step and exited 0, that the team kept d_min - eps,
# and says whether the estimates equal the host run's bit for bit (they do when no
# runtime deadline fired; an emulated soft-float vehicle is slow enough that a
# teammate may skip it as silent, which is safe but flies another plan).
#
#   scripts/vehicle-arm.sh [armv7|pxa255 ...]     no argument: both
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

targets=("$@")
[ "${#targets[@]}" -gt 0 ] || targets=(armv7 pxa255)
preset=paper-2-pairwise
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT

# The vehicle profile: release code without the fat-LTO link (Cargo.toml).
cargo build -q --profile vehicle -p cosearch-sim --bin cosearch
cosearch=target/vehicle/cosearch
"$cosearch" run --preset "$preset" --out "$out/host" >/dev/null

for t in "${targets[@]}"; do
    bash scripts/setup.sh "$t" >&2
    case "$t" in
    armv7)
        CARGO_TARGET_ARMV7_UNKNOWN_LINUX_GNUEABIHF_LINKER=arm-linux-gnueabihf-gcc \
            cargo build -q -p cosearch-firmware --features std --bin cosearch-vehicle \
            --profile vehicle --target armv7-unknown-linux-gnueabihf
        cmd="qemu-arm -L /usr/arm-linux-gnueabihf target/armv7-unknown-linux-gnueabihf/vehicle/cosearch-vehicle"
        ;;
    pxa255)
        RUSTC_BOOTSTRAP=1 CARGO_TARGET_ARMV5TE_UNKNOWN_LINUX_GNUEABI_LINKER=arm-linux-gnueabi-gcc \
            cargo build -q -Zbuild-std=std,panic_abort -p cosearch-firmware --features std \
            --bin cosearch-vehicle --profile vehicle --target armv5te-unknown-linux-gnueabi
        cmd="qemu-arm -cpu pxa255 -L /usr/arm-linux-gnueabi target/armv5te-unknown-linux-gnueabi/vehicle/cosearch-vehicle"
        ;;
    *)
        echo "vehicle-arm.sh: unknown target '$t' (armv7 or pxa255)" >&2
        exit 2
        ;;
    esac
    step "$preset as a team of $t vehicle processes under qemu-arm"
    start=$SECONDS
    "$cosearch" team --preset "$preset" --time-scale 2 --vehicle-cmd "$cmd" --out "$out/$t" | head -n 1
    python3 - "$out/host/trace.json" "$out/$t/trace.json" "$out/$t/team.json" "$t" <<'EOF'
import json, sys
host, team, meta = (json.load(open(p)) for p in sys.argv[1:4])
target = sys.argv[4]
ok = True
for v in meta["vehicles"]:
    if v["exit_codes"] != [0] or v["steps_reported"] != len(host["steps"]):
        print(f"{target}: vehicle {v['id']}: {v}", file=sys.stderr)
        ok = False
safe = 2.0 - 0.05
closest = min(s["min_separation_m"] for s in team["steps"])
if closest < safe:
    print(f"{target}: closest pass {closest:.3f} m < {safe} m", file=sys.stderr)
    ok = False
same = [a["estimate"] == b["estimate"] for a, b in zip(host["steps"], team["steps"])]
timeouts = sum(v["plan_timeouts"] for v in meta["vehicles"])
print(f"{target}: {len(team['steps'])} steps, closest pass {closest:.2f} m, "
      f"estimates equal to the host run's at {sum(same)} of {len(same)} steps, "
      f"{timeouts} plan timeouts, {meta['wall_s']:.1f} s")
sys.exit(0 if ok else 1)
EOF
    echo "($((SECONDS - start)) s)"
done
