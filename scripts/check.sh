#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs what is missing, then runs
# formatting, lints, every host test and the no_std builds. The README's test
# command and CI's .ci/run both call exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

# --- system packages (Debian) ------------------------------------------------
# plotters draws text through fontconfig + freetype and needs one font installed.
apt_needed=()
command -v pkg-config >/dev/null 2>&1 || apt_needed+=(pkg-config)
pkg-config --exists fontconfig 2>/dev/null || apt_needed+=(libfontconfig1-dev)
pkg-config --exists freetype2 2>/dev/null || apt_needed+=(libfreetype-dev)
# cargo-fuzz builds libFuzzer, which is C++.
command -v c++ >/dev/null 2>&1 || apt_needed+=(g++)
{ command -v fc-list >/dev/null 2>&1 && [ -n "$(fc-list 2>/dev/null | head -n 1)" ]; } || apt_needed+=(fontconfig fonts-dejavu-core)
if [ ${#apt_needed[@]} -gt 0 ]; then
  step "apt-get install ${apt_needed[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${apt_needed[@]}"
fi

# --- toolchain pieces -------------------------------------------------------
NOSTD_TARGETS=(thumbv7em-none-eabihf thumbv6m-none-eabi)
if command -v rustup >/dev/null 2>&1; then
  installed_targets=$(rustup target list --installed)
  for t in "${NOSTD_TARGETS[@]}"; do
    grep -qx "$t" <<<"$installed_targets" || { step "rustup target add $t"; rustup target add "$t"; }
  done
  installed_components=$(rustup component list --installed)
  for c in rustfmt clippy; do
    grep -q "^$c" <<<"$installed_components" || { step "rustup component add $c"; rustup component add "$c"; }
  done
fi

# --- checks -----------------------------------------------------------------
step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "host tests"
cargo test --workspace

step "no_std: cosearch-core alone for Cortex-M4F and Cortex-M0 (soft-float)"
for t in "${NOSTD_TARGETS[@]}"; do
  cargo build -p cosearch-core --release --target "$t"
done

step "no_std + no alloc: link the bare-metal probe that runs the filter"
cargo build -p cosearch-m4f --release --target thumbv7em-none-eabihf --bin nostd-probe

step "panic-never: no panic of this workspace's code on a vehicle's control step (M4F image)"
bash scripts/panic-never.sh --own-code

step "the mission on x86_64, Cortex-M4F, armv7 and PXA255 under QEMU: same bits, footprint"
bash scripts/firmware-missions.sh

step "instruction counts of the PXA255 (soft-float) and armv7 builds under qemu-arm, against firmware/footprint-pxa255.txt"
bash scripts/pxa255-icount.sh

step "fuzz the message decoder and the link framing (20 s each, from the seed corpora)"
bash scripts/fuzz.sh

step "all checks passed"
