#!/usr/bin/env bash
# Builds icount.so, the instruction-counting QEMU plugin of this directory, with the
# system gcc (installed first if missing) and prints its path:
#   scripts/qemu-icount/build.sh    -> ${CARGO_TARGET_DIR:-target}/qemu-icount/icount.so
set -euo pipefail
cd "$(dirname "$0")/../.."
. scripts/lib.sh

command -v gcc >/dev/null || need_apt gcc >&2
out="${CARGO_TARGET_DIR:-target}/qemu-icount"
mkdir -p "$out"
so="$out/icount.so"
src=scripts/qemu-icount
if [ ! -e "$so" ] || [ "$src/icount.c" -nt "$so" ] || [ "$src/qemu-plugin-api.h" -nt "$so" ]; then
    gcc -shared -fPIC -O2 -Wall -Wextra -Werror -o "$so" "$src/icount.c"
fi
realpath "$so"
