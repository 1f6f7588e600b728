#!/usr/bin/env bash
# Builds icount.so, the instruction-counting QEMU plugin of this directory, with the
# system gcc (installed first if missing) and prints its path:
#   scripts/qemu-icount/build.sh    -> ${CARGO_TARGET_DIR:-target}/qemu-icount/icount.so
set -euo pipefail
cd "$(dirname "$0")/../.."

if ! command -v gcc >/dev/null; then
    echo "qemu-icount: installing gcc" >&2
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq gcc >&2
fi
out="${CARGO_TARGET_DIR:-target}/qemu-icount"
mkdir -p "$out"
so="$out/icount.so"
src=scripts/qemu-icount
if [ ! -e "$so" ] || [ "$src/icount.c" -nt "$so" ] || [ "$src/qemu-plugin-api.h" -nt "$so" ]; then
    gcc -shared -fPIC -O2 -Wall -Wextra -Werror -o "$so" "$src/icount.c"
fi
realpath "$so"
