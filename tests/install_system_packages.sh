#!/usr/bin/env bash
# tests/install_system_packages.sh - install the Debian packages that `make test` needs.
#
# Quick when they are all there (one dpkg-query). Otherwise installs the missing ones with
# apt-get: directly as root, through sudo otherwise. Where neither works (no apt-get, no root,
# no sudo), prints one line naming the missing packages and exits 1.
#
#   tests/install_system_packages.sh          install what is missing
#   tests/install_system_packages.sh --list   print the package list and exit
set -euo pipefail

# host C: gcc, clang and its sanitizer runtime, 32-bit multilib for the -m32 tier;
# Cortex-M: arm-none-eabi gcc/binutils/newlib, qemu-system-arm (the mps2 boards);
# the real-SocketCAN tier (hil/rig/vm): qemu-system-x86, busybox-static, can-utils, iproute2, cpio,
# xz and zstd (hil/rig/vm/setup.sh downloads the Debian kernel package itself);
# static analysis of the C (tests/test_static_analysis.py): cppcheck (with its MISRA addon),
# clang-tidy; chromium renders the HTML report headless (tests/test_report.py).
PACKAGES=(
    make gcc clang libclang-rt-14-dev gcc-multilib cppcheck clang-tidy chromium
    gcc-arm-none-eabi binutils-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
    qemu-system-x86 busybox-static can-utils iproute2 cpio xz-utils zstd
)

if [ "${1:-}" = --list ]; then
    printf '%s\n' "${PACKAGES[@]}"
    exit 0
fi

missing=()
if command -v dpkg-query >/dev/null; then
    for p in "${PACKAGES[@]}"; do
        status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
        [ "$status" = "install ok installed" ] || missing+=("$p")
    done
else
    missing=("${PACKAGES[@]}")
fi
[ ${#missing[@]} -eq 0 ] && exit 0

fail() {
    echo "make test needs the Debian packages ${missing[*]}: $1; install them and run it again" >&2
    exit 1
}
command -v apt-get >/dev/null || fail "apt-get not found (not a Debian-like system)"
if [ "$(id -u)" = 0 ]; then
    as_root=()
elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
    as_root=(sudo -n)
else
    fail "not root and sudo is not available without a password"
fi

echo "installing Debian packages: ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
"${as_root[@]}" apt-get update -q >/dev/null || fail "apt-get update failed"
"${as_root[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null \
    || fail "apt-get install failed"
