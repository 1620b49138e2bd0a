#!/usr/bin/env bash
# Check udev rule files with `udevadm verify` (systemd >= 254).
#
# Debian 12 ships udev 252, which has no `verify`. This script then fetches the
# bookworm-backports `udev` and `libsystemd-shared` packages (plus any of their
# libraries that are not installed), unpacks them with `dpkg-deb -x` into a cache
# folder and runs that udevadm with LD_LIBRARY_PATH: nothing is installed and the
# system's apt sources are not changed (a private apt configuration is used).
#
# Usage: tools/verify-udev.sh [RULES...]        (default: udev/70-puppet.rules)
# Environment:
#   UDEVADM              a udevadm >= 254 to use instead of looking for one
#   PUPPET_UDEV_CACHE    where the unpacked packages go
#                        (default: ${XDG_CACHE_HOME:-~/.cache}/puppet/udev-backports)
#   DEBIAN_MIRROR        the Debian archive to fetch from (default: the one this
#                        machine's apt sources use for bookworm)
# Needs: bash, apt-get and dpkg-deb (any Debian or Debian-based system); root is not
# required when downloading works for the user. Exit status: 0 valid, 1 invalid,
# 2 could not check.

set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
cache="${PUPPET_UDEV_CACHE:-${XDG_CACHE_HOME:-${HOME:-/tmp}/.cache}/puppet/udev-backports}"
# The Debian archive this machine's apt already uses for bookworm (deb822 .sources
# files or the classic sources.list), so the script goes where apt is allowed to go.
system_mirror() {
    local uri=""
    if compgen -G "/etc/apt/sources.list.d/*.sources" >/dev/null; then
        uri="$(awk 'BEGIN{IGNORECASE=1}
            /^[[:space:]]*$/ {u=""; next}
            /^URIs:/ {u=$2}
            /^Suites:/ {for (i = 2; i <= NF; i++) if ($i == "bookworm" && u != "") {print u; exit}}' \
            /etc/apt/sources.list.d/*.sources 2>/dev/null)"
    fi
    if [ -z "$uri" ] && [ -f /etc/apt/sources.list ]; then
        uri="$(sed -e 's/\[[^]]*\]//' /etc/apt/sources.list \
            | awk '$1 == "deb" && $3 == "bookworm" {print $2; exit}')"
    fi
    printf '%s' "$uri"
}
mirror="${DEBIAN_MIRROR:-$(system_mirror)}"
suite="bookworm-backports"
min_version=254

say() { printf 'verify-udev: %s\n' "$*" >&2; }
fail() { say "$*"; exit 2; }

if [ "$#" -eq 0 ]; then
    set -- "$repo/udev/70-puppet.rules"
fi
for rules in "$@"; do
    [ -f "$rules" ] || fail "no such rules file: $rules"
done

version_of() {  # version number of a udevadm, or 0
    local v
    v="$("$@" --version 2>/dev/null | head -n1 | grep -oE '^[0-9]+' || true)"
    echo "${v:-0}"
}

run_verify() {  # run_verify CMD... -- verify every rules file with it
    local status=0
    for rules in "${rules_files[@]}"; do
        if "$@" verify "$rules"; then
            say "ok: $rules"
        else
            say "INVALID: $rules"
            status=1
        fi
    done
    exit "$status"
}
rules_files=("$@")

# 1. A given or installed udevadm that is new enough.
for candidate in "${UDEVADM:-}" "$(command -v udevadm 2>/dev/null || true)"; do
    if [ -n "$candidate" ] && [ -x "$candidate" ] && [ "$(version_of "$candidate")" -ge "$min_version" ]; then
        say "using $candidate (systemd $(version_of "$candidate"))"
        run_verify "$candidate"
    fi
done

# 2. A backports udevadm unpacked earlier.
find_unpacked() {
    udevadm_bin=""
    for p in "$cache/root/usr/bin/udevadm" "$cache/root/bin/udevadm"; do
        [ -x "$p" ] && { udevadm_bin="$p"; break; }
    done
    libdirs=""
    if [ -d "$cache/root" ]; then
        while IFS= read -r d; do
            libdirs="${libdirs:+$libdirs:}$d"
        done < <(find "$cache/root" -name '*.so*' -printf '%h\n' 2>/dev/null | sort -u)
    fi
}
unpacked_works() {
    find_unpacked
    [ -n "$udevadm_bin" ] || return 1
    [ "$(LD_LIBRARY_PATH="$libdirs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" version_of "$udevadm_bin")" -ge "$min_version" ]
}

if ! unpacked_works; then
    # 3. Fetch the backports packages with a private apt configuration.
    command -v apt-get >/dev/null || fail "no udevadm >= $min_version and no apt-get to fetch one; set UDEVADM"
    [ -n "$mirror" ] || fail "no Debian bookworm source in /etc/apt to fetch udev from; set DEBIAN_MIRROR or UDEVADM"
    command -v dpkg-deb >/dev/null || fail "dpkg-deb is needed to unpack the backports packages"
    arch="$(dpkg --print-architecture)"
    work="$(mktemp -d)"
    trap 'rm -rf "$work"' EXIT
    mkdir -p "$work/lists/partial" "$work/archives/partial" "$work/sources.d" "$work/prefs.d"
    {
        echo "deb $mirror bookworm main"
        echo "deb $mirror $suite main"
    } >"$work/sources.list"
    touch "$work/status"
    chmod -R a+rwX "$work"  # apt's download sandbox user must write here
    apt_opts=(
        -o "Dir::Etc::SourceList=$work/sources.list"
        -o "Dir::Etc::SourceParts=$work/sources.d"
        -o "Dir::Etc::PreferencesParts=$work/prefs.d"
        -o "Dir::State::Lists=$work/lists"
        -o "Dir::State::status=$work/status"
        -o "Dir::Cache=$work/cache"
        -o "Dir::Cache::archives=$work/archives"
        -o "APT::Architecture=$arch"
        -o "Debug::NoLocking=1"
        -o "Acquire::Retries=3"
        -o "Acquire::Languages=none"
    )
    [ "$(id -u)" -eq 0 ] || apt_opts+=(-o "APT::Sandbox::User=$(id -un)")
    say "fetching udev and libsystemd-shared from $suite ($mirror)"
    apt-get "${apt_opts[@]}" -qq update >"$work/update.log" 2>&1 \
        || { cat "$work/update.log" >&2; fail "apt-get update failed (network?)"; }

    # The backports udev, the matching libsystemd-shared, and every library either
    # needs that this system does not have.
    cd "$work/archives"
    apt-get "${apt_opts[@]}" -qq download "udev/$suite" "libsystemd-shared/$suite" >"$work/dl.log" 2>&1 \
        || { cat "$work/dl.log" >&2; fail "could not download udev and libsystemd-shared from $suite"; }
    deps=""
    for deb in ./*.deb; do
        deps="$deps,$(dpkg-deb -f "$deb" Depends 2>/dev/null || true)"
    done
    missing=()
    while IFS= read -r pkg; do
        [ -n "$pkg" ] || continue
        case "$pkg" in udev|libsystemd-shared|systemd*|adduser|debconf*|init-system-helpers) continue ;; esac
        if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
            missing+=("$pkg")
        fi
    done < <(echo "$deps" | tr ',' '\n' | sed -E 's/\|.*//; s/\(.*\)//; s/:any//; s/[[:space:]]//g' | sort -u)
    if [ "${#missing[@]}" -gt 0 ]; then
        say "also fetching libraries not installed here: ${missing[*]}"
        apt-get "${apt_opts[@]}" -qq download "${missing[@]}" >>"$work/dl.log" 2>&1 \
            || say "warning: could not download some of: ${missing[*]} (trying without)"
    fi
    rm -rf "$cache.new"
    mkdir -p "$cache.new/root"
    for deb in ./*.deb; do
        dpkg-deb -x "$deb" "$cache.new/root"
    done
    ls ./*.deb >"$cache.new/packages.txt"
    cd - >/dev/null
    rm -rf "$cache"
    mkdir -p "$(dirname "$cache")"
    mv "$cache.new" "$cache"
    unpacked_works || {
        find_unpacked
        LD_LIBRARY_PATH="$libdirs" ldd "${udevadm_bin:-/nonexistent}" 2>&1 | grep 'not found' >&2 || true
        fail "the unpacked udevadm does not run (missing libraries above?)"
    }
fi

find_unpacked
say "using $udevadm_bin (systemd $(LD_LIBRARY_PATH="$libdirs" version_of "$udevadm_bin"), unpacked in $cache)"
run_verify env LD_LIBRARY_PATH="$libdirs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" "$udevadm_bin"
