# shellcheck shell=bash
# Helpers sourced by the scripts of this directory and by firmware/run.sh:
#
#   . "$(dirname "$0")/lib.sh"            (from scripts/*.sh)
#
#   step MESSAGE...                  the "==> MESSAGE" banner (stdout)
#   need_apt PKG...                  installs the Debian packages not installed yet
#   need_target TRIPLE...            rustup target add, for the missing ones
#   need_component NAME...           rustup component add, for the missing ones
#   need_cargo_tool NAME...          cargo install NAME --locked, unless the command
#                                    NAME is on PATH (defmt-print, cargo-fuzz)
#   need_venv DIR PKG==VER...        a Python virtual environment at DIR with those
#                                    PyPI packages (python3-venv from Debian if the
#                                    system's python3 cannot make one)
#   check_growth WHO FILE UPDATE CURRENT
#                                    fails when a figure of CURRENT grew by more
#                                    than 10 % over the one committed in FILE
#
# What is already there is left alone, so these are cheap to call again. The rustup
# helpers do nothing without rustup (a toolchain not managed by rustup has to bring
# its targets and components itself). The banners and the installers' output go to
# stdout: a script whose stdout is data (firmware/run.sh, qemu-icount/build.sh)
# sends them to stderr.

step() { printf '\n==> %s\n' "$*"; }

# The pymavlink that plays the autopilot in scripts/mavlink-check.sh.
PYMAVLINK=pymavlink==2.4.50

# Root runs apt-get itself; anyone else through sudo.
as_root() {
    if [ "$(id -u)" -eq 0 ]; then
        "$@"
    else
        sudo "$@"
    fi
}

# need_apt PKG...: installs those of the Debian packages that dpkg does not list as
# installed, without their recommends. `apt-get update` runs at most once per run:
# COSEARCH_APT_UPDATED, exported, tells the scripts started from here that it ran.
need_apt() {
    local missing=() p
    if ! command -v dpkg-query >/dev/null 2>&1; then
        echo "need_apt: no dpkg here; not checking for $*" >&2
        return 0
    fi
    for p in "$@"; do
        # ${Status} is dpkg-query's field, not the shell's.
        # shellcheck disable=SC2016
        [ "$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null)" = "install ok installed" ] || missing+=("$p")
    done
    [ "${#missing[@]}" -gt 0 ] || return 0
    step "apt-get install ${missing[*]}"
    if [ -z "${COSEARCH_APT_UPDATED:-}" ]; then
        as_root env DEBIAN_FRONTEND=noninteractive apt-get update -qq
        export COSEARCH_APT_UPDATED=1
    fi
    as_root env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

# need_target TRIPLE...: the rustup targets (standard library) not installed yet.
need_target() {
    command -v rustup >/dev/null 2>&1 || return 0
    local installed t
    installed=$(rustup target list --installed)
    for t in "$@"; do
        grep -qx "$t" <<<"$installed" || { step "rustup target add $t"; rustup target add "$t"; }
    done
}

# need_component NAME...: the rustup components not installed yet (rustup lists
# most with the host triple appended: clippy-x86_64-unknown-linux-gnu, rust-src).
need_component() {
    command -v rustup >/dev/null 2>&1 || return 0
    local installed host c
    installed=$(rustup component list --installed)
    host=$(rustc -vV | sed -n 's/^host: //p')
    for c in "$@"; do
        grep -qx -e "$c" -e "$c-$host" <<<"$installed" ||
            { step "rustup component add $c"; rustup component add "$c"; }
    done
}

# need_cargo_tool NAME...: `cargo install NAME --locked` when no command NAME is on
# PATH (the crates used here install a binary of their own name).
need_venv() {
    local dir=$1 p missing=()
    shift
    if ! python3 -c 'import venv, ensurepip' >/dev/null 2>&1; then
        need_apt python3 python3-venv
    fi
    [ -x "$dir/bin/python" ] || { step "python3 -m venv $dir"; python3 -m venv "$dir"; }
    for p in "$@"; do
        "$dir/bin/python" -m pip show -q "${p%%==*}" >/dev/null 2>&1 || missing+=("$p")
    done
    [ "${#missing[@]}" -eq 0 ] || {
        step "pip install ${missing[*]} (into $dir)"
        "$dir/bin/python" -m pip install -q --disable-pip-version-check "${missing[@]}"
    }
}

need_cargo_tool() {
    local t
    for t in "$@"; do
        command -v "$t" >/dev/null 2>&1 || { step "cargo install $t"; cargo install "$t" --locked; }
    done
}

# check_growth WHO FILE UPDATE CURRENT: the "a figure grew by more than 10 % over the
# committed file" check. CURRENT has one figure a line, "KEY... VALUE" (the key is
# every field but the last, e.g. "text_bytes 1234" or "pxa255 team_step_instructions
# 5678"), and so has FILE (plus # comments). Prints on stderr, as "WHO: ...", each
# figure that FILE lacks (run UPDATE) or that grew by more than 10 %, and returns 1
# if there was one; 0 when all are within 10 % of FILE (or smaller).
check_growth() {
    local who=$1 file=$2 update=$3 current=$4 status=0 line key value committed
    while read -r line; do
        [ -n "$line" ] || continue
        key=${line% *}
        value=${line##* }
        committed=$(awk -v k="$key" '
            $1 != "#" { v = $NF; $NF = ""; sub(/ +$/, ""); if ($0 == k) { print v; exit } }' "$file")
        if [ -z "$committed" ]; then
            echo "$who: $key is not in $file (run $update)" >&2
            status=1
        elif ! [[ "$value" =~ ^[0-9]+$ && "$committed" =~ ^[0-9]+$ ]]; then
            echo "$who: $key: '$value' against '$committed' in $file, not two counts" >&2
            status=1
        elif [ $((value * 10)) -gt $((committed * 11)) ]; then
            echo "$who: $key grew from $committed to $value (> 10 %); update $file if intended" >&2
            status=1
        fi
    done <<<"$current"
    return "$status"
}
