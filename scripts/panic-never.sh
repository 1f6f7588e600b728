#!/usr/bin/env bash
# The panic-never check of the flight image: builds m4f/src/bin/panic-never.rs
# exactly as firmware/run.sh builds the Cortex-M4F mission image (target
# thumbv7em-none-eabihf, profile `flash`, DEFMT_LOG=info) with the
# feature `panic-never`, whose panic handler calls a symbol defined nowhere. The
# image links only if no panic is reachable from one vehicle's control step.
#
#   scripts/panic-never.sh      exit 0: proven; 1: a panic survives (each one
#                               listed as file:line:col); 2: the build failed for
#                               another reason (or, with --own-code, no python3)
#   scripts/panic-never.sh --own-code
#                               the same, but a failure whose every surviving site
#                               lies outside this workspace (in `core` or a
#                               dependency: the known ones are documented in the
#                               binary) exits 0: a guard that the workspace's own
#                               code adds no panic path, while those remain
#
# On failure the binary is built again with an ordinary panic handler, and the
# panic locations left in its .rodata (the `core::panic::Location` of every
# surviving panic site) are listed; that needs python3, else only the failure is
# reported. CARGO_TARGET_DIR is honoured.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

own_code=0
case "${1:-}" in
"") ;;
--own-code) own_code=1 ;;
*)
    echo "usage: scripts/panic-never.sh [--own-code]" >&2
    exit 2
    ;;
esac

TARGET=thumbv7em-none-eabihf
need_target "$TARGET" >&2

build() {
    DEFMT_LOG=info cargo build -q -p cosearch-m4f --profile flash \
        --target "$TARGET" --bin panic-never "$@"
}

log="$(mktemp)"
trap 'rm -f "$log"' EXIT
if build --features panic-never 2>"$log"; then
    echo "panic-never: OK, the flight image links with a panic handler that cannot: no panic is reachable from a vehicle's control step"
    exit 0
fi
if ! grep -q cosearch_panic_never_a_panic_path_survived "$log"; then
    cat "$log" >&2
    echo "panic-never: the build failed for another reason than a reachable panic (see above)" >&2
    exit 2
fi

cat >&2 <<'EOF'
panic-never: the proof does not link: a panic is still reachable from a vehicle's
control step (the link needs the undefined symbol
cosearch_panic_never_a_panic_path_survived, called by the panic handler). m4f/src/bin/panic-never.rs documents the known sites;
remove a new one with a change that keeps the bits (get/get_mut, zips, `min` on
indices; `cargo test -p cosearch-sim --test golden` must still pass).
EOF

elf="${CARGO_TARGET_DIR:-target}/$TARGET/flash/panic-never"
if ! command -v python3 >/dev/null 2>&1; then
    echo "panic-never: (python3 not found: the panic sites are not listed)" >&2
    [ "$own_code" -eq 0 ] || exit 2
    exit 1
fi
if ! build 2>"$log"; then
    cat "$log" >&2
    echo "panic-never: (the listing build failed)" >&2
    exit 1
fi
echo "panic-never: the panic sites left in the image (file:line:col):" >&2
status=0
python3 - "$elf" >&2 <<'EOF' || status=$?
# Every `core::panic::Location` in .rodata: (file ptr, file len, line, col), the
# file a path ending in ".rs". With the ordinary handler the image keeps one for each
# surviving panic site (and the linker drops the unreferenced ones).
import re, struct, sys
data = open(sys.argv[1], "rb").read()
assert data[:4] == b"\x7fELF" and data[4] == 1 and data[5] == 1, "32-bit little-endian ELF"
shoff, = struct.unpack_from("<I", data, 0x20)
shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x2E)
secs = [struct.unpack_from("<IIIIIIIIII", data, shoff + i * shentsize) for i in range(shnum)]
stroff = secs[shstrndx][4]
def name(s):
    return data[stroff + s[0]:data.index(b"\0", stroff + s[0])].decode()
alloc = [(s[3], s[4], s[5]) for s in secs if s[2] & 2 and s[1] != 8]
def read(addr, n):
    for va, off, size in alloc:
        if va <= addr and addr + n <= va + size:
            return data[off + addr - va:off + addr - va + n]
    return None
found = set()
for s in secs:
    if name(s) != ".rodata":
        continue
    off, size = s[4], s[5]
    for o in range(0, size - 15, 4):
        p, n, line, col = struct.unpack_from("<IIII", data, off + o)
        if 3 < n < 400 and 0 < line < 1_000_000 and col < 10_000:
            b = read(p, n)
            if b and b.endswith(b".rs"):
                try:
                    found.add((b.decode(), line, col))
                except UnicodeDecodeError:
                    pass
short = lambda f: re.sub(r"^.*/(library|registry/src/[^/]+)/", "", f)
# The workspace's own files are named relative to it; core's and the
# dependencies' by absolute paths (the toolchain's and cargo's registry).
own = sorted(t for t in found if not t[0].startswith("/"))
for f, line, col in own:
    print(f"  {f}:{line}:{col}   <- this workspace")
for f, line, col in sorted(t for t in found if t[0].startswith("/")):
    print(f"  {short(f)}:{line}:{col}")
print(f"  ({len(found)} sites, {len(own)} in this workspace)")
if not found:
    print("  (none found in .rodata: see the link error above)")
sys.exit(3 if own or not found else 0)
EOF
if [ "$own_code" -eq 1 ]; then
    if [ "$status" -eq 0 ]; then
        echo "panic-never: --own-code: every surviving panic site is in core or a dependency (known, see m4f/src/bin/panic-never.rs); none in this workspace" >&2
        exit 0
    fi
    echo "panic-never: --own-code: FAILED: a panic site in this workspace's code (marked above)" >&2
fi
exit 1
