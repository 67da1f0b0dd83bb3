#!/usr/bin/env bash
# hil/rig/vm/setup.sh - prepare the "real SocketCAN in a VM" tier.
#
# Idempotent. Installs the host tools (qemu, busybox-static, can-utils, iproute2,
# cpio, xz-utils), downloads Debian's linux-image-*-amd64 package (it ships
# can.ko, can-raw.ko, can-dev.ko, vcan.ko), extracts it into a cache dir (never
# into the host's /boot) and builds a busybox initramfs around hil/rig/vm/init.
#
# Cache dir: $EHSS_VM_CACHE (default /var/cache/ehss-vm). After a successful
# run it holds:
#   vmlinuz            the guest kernel (bzImage)
#   vmlinux            the same, uncompressed ELF: boots faster (PVH entry)
#   initramfs.cpio.gz  busybox + the kernel modules + hil/rig/vm/init
#   kernel-version     e.g. 6.1.0-58-amd64
#   stamp              fingerprint of the inputs; a matching stamp = nothing to do
#   pkg/*.deb          the downloaded kernel package (about 70 MB)
#
# Options / environment:
#   --force                  rebuild even if the stamp matches
#   --quiet                  print nothing when already up to date
#   EHSS_VM_KERNEL_PKG=NAME  use this kernel package instead of the one that
#                            linux-image-amd64 currently depends on
#
# Needs root (apt). Network: Debian's package archive only.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
CACHE=${EHSS_VM_CACHE:-/var/cache/ehss-vm}
FORCE=0
QUIET=0
for arg in "$@"; do
    case $arg in
        --force) FORCE=1 ;;
        --quiet) QUIET=1 ;;
        -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        *) echo "setup.sh: unknown argument: $arg" >&2; exit 2 ;;
    esac
done

# Host packages (Debian names) and a command that proves each is installed.
PKGS=(qemu-system-x86 busybox-static can-utils iproute2 cpio xz-utils zstd)
declare -A PKG_PROBE=(
    [qemu-system-x86]=/usr/bin/qemu-system-x86_64
    [busybox-static]=/bin/busybox
    [can-utils]=/usr/bin/cansend
    [iproute2]=/sbin/ip
    [cpio]=/bin/cpio
    [xz-utils]=/usr/bin/xz
    [zstd]=/usr/bin/zstd
)

# Top-level modules the guest needs; their dependencies (virtio, virtio_ring,
# virtio_pci_{legacy,modern}_dev, netfs, fscache, 9pnet, can, can-dev) are
# resolved from each .ko's own "depends=" modinfo field: modprobe/depmod are
# not used anywhere. Optional ones are taken if the kernel ships them.
REQUIRED_MODULES=(virtio_pci 9pnet_virtio 9p can-raw vcan)
OPTIONAL_MODULES=(can-bcm can-gw can-isotp vxcan virtio-rng)

log() { echo "ehss-vm setup: $*" >&2; }
die() { echo "ehss-vm setup: ERROR: $*" >&2; exit 1; }

# Fingerprint of everything the built artefacts depend on.
fingerprint() {
    {
        cat "$HERE/init" "$HERE/setup.sh"
        echo "${EHSS_VM_KERNEL_PKG:-}"
    } | sha256sum | cut -d' ' -f1
}

# True if PROBE's file is usable. busybox must be the static build: it runs
# in the initramfs, where there is no libc.
probe_ok() {
    [ -x "$1" ] || return 1
    [ "$1" != /bin/busybox ] || ! LC_ALL=C ldd "$1" >/dev/null 2>&1
}
missing_pkgs() {
    local p
    for p in "${PKGS[@]}"; do
        probe_ok "${PKG_PROBE[$p]}" || echo "$p"
    done
}
tools_present() { [ -z "$(missing_pkgs)" ]; }

up_to_date() {
    [ "$FORCE" = 0 ] && tools_present && [ -s "$CACHE/vmlinuz" ] \
        && [ -s "$CACHE/initramfs.cpio.gz" ] && [ -f "$CACHE/stamp" ] \
        && [ "$(cat "$CACHE/stamp")" = "$(fingerprint)" ]
}
done_already() {
    [ "$QUIET" = 1 ] || log "up to date ($CACHE, kernel $(cat "$CACHE/kernel-version"))"
    exit 0
}

apt_update() {
    if [ "$APT_UPDATED" = 0 ]; then
        log "apt-get update"
        apt-get update -q >/dev/null || die "apt-get update failed (is the Debian archive reachable?)"
        APT_UPDATED=1
    fi
}

# Name of the kernel package: the one linux-image-amd64 depends on now.
resolve_kernel_pkg() {
    if [ -n "${EHSS_VM_KERNEL_PKG:-}" ]; then
        echo "$EHSS_VM_KERNEL_PKG"; return
    fi
    local name try
    for try in 1 2; do
        name=$(apt-cache depends linux-image-amd64 2>/dev/null \
            | sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*-amd64\)$/\1/p' | head -n1)
        [ -z "$name" ] && [ "$try" = 1 ] && apt_update
        [ -z "$name" ] || break
    done
    [ -n "$name" ] || die "cannot resolve the kernel package behind linux-image-amd64 (apt-cache depends)"
    echo "$name"
}

# Write the uncompressed ELF kernel inside bzImage $1 to $2, as the kernel's
# scripts/extract-vmlinux does: try each compressed-stream magic in turn.
extract_vmlinux() {
    local img=$1 out=$2 magic tool off
    for magic in 'xz:\xfd7zXZ\x00' 'zstd:\x28\xb5\x2f\xfd' 'gzip:\x1f\x8b\x08'; do
        tool=${magic%%:*}
        while IFS=: read -r off _; do
            # Trailing bytes after the stream make the tool complain: ignore.
            tail -c +$((off + 1)) "$img" | "$tool" -dcq > "$out" 2>/dev/null || true
            [ "$(head -c 4 "$out" | od -An -tx1 | tr -d ' ')" = 7f454c46 ] && return 0
        done < <(LC_ALL=C grep -obUaP "${magic#*:}" "$img")
    done
    rm -f "$out"
    return 1
}

# Print a module's raw bytes (decompressed if needed: busybox insmod and the
# kernel's init_module take plain ELF).
mod_cat() {
    case $1 in
        *.ko.xz)  xz -dc "$1" ;;
        *.ko.zst) zstd -qdc "$1" ;;
        *.ko.gz)  gzip -dc "$1" ;;
        *)        cat "$1" ;;
    esac
}
# A module's dependencies, from the "depends=" field of its .modinfo section.
mod_deps() {
    mod_cat "$1" | tr '\0' '\n' | sed -n 's/^depends=//p' | tr ',' ' '
}
# Depth-first walk: appends M's dependencies, then M, to ORDER.
visit() {
    local m=${1//-/_} d
    [ -z "${SEEN[$m]:-}" ] || return 0
    SEEN[$m]=1
    [ -n "${MODFILE[$m]:-}" ] || return 1
    for d in $(mod_deps "${MODFILE[$m]}"); do
        visit "$d" || die "module $m needs $d, which $KPKG does not ship"
    done
    ORDER+=("$m")
}

main() {
    # Fast path: nothing to do.
    if up_to_date; then done_already; fi

    [ "$(id -u)" = 0 ] || die "must run as root (installs packages with apt-get)"
    command -v apt-get >/dev/null || die "apt-get not found: this needs a Debian/Ubuntu host"
    [ -f "$HERE/init" ] || die "missing $HERE/init"

    mkdir -p "$CACHE/pkg"
    # Serialise concurrent setups (e.g. parallel test workers) on one lock.
    exec 9>"$CACHE/.lock"
    flock 9
    # Another setup may have finished while we waited for the lock.
    if up_to_date; then done_already; fi

    export DEBIAN_FRONTEND=noninteractive
    APT_UPDATED=0

    # 1. Host tools.
    local missing
    mapfile -t missing < <(missing_pkgs)
    if [ ${#missing[@]} -gt 0 ]; then
        apt_update
        log "installing ${missing[*]}"
        apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null \
            || die "apt-get install ${missing[*]} failed"
    fi
    tools_present || die "still missing after apt-get install: $(missing_pkgs | tr '\n' ' ')"

    # 2. Kernel package: download the .deb once into $CACHE/pkg (never
    # installed: nothing lands in the host's /boot or /lib/modules).
    KPKG=$(resolve_kernel_pkg)
    local deb
    deb=$(find "$CACHE/pkg" -maxdepth 1 -name "${KPKG}_*.deb" | head -n1)
    if [ -z "$deb" ]; then
        log "downloading $KPKG"
        local dl=(apt-get download -q -o APT::Sandbox::User=root "$KPKG")
        (cd "$CACHE/pkg" && "${dl[@]}" >/dev/null 2>&1) \
            || { apt_update; (cd "$CACHE/pkg" && "${dl[@]}" >/dev/null); } \
            || die "apt-get download $KPKG failed"
        deb=$(find "$CACHE/pkg" -maxdepth 1 -name "${KPKG}_*.deb" | head -n1)
        [ -n "$deb" ] || die "apt-get download $KPKG left no .deb in $CACHE/pkg"
    fi
    # Drop kernel packages an earlier setup downloaded under another name.
    find "$CACHE/pkg" -maxdepth 1 -name 'linux-image-*.deb' ! -name "${KPKG}_*" -delete

    # Scratch space, removed on exit: the extracted package (~400 MB) and the
    # initramfs tree.
    WORK=$(mktemp -d "$CACHE/.build.XXXXXX")
    trap 'rm -rf "$WORK"' EXIT
    log "extracting $(basename "$deb")"
    dpkg-deb -x "$deb" "$WORK/pkg" || die "dpkg-deb -x $deb failed"
    # Modules live in /lib/modules/<version> (or /usr/lib/... after usrmerge).
    local modroot vmlinuz
    modroot=$(find "$WORK/pkg" -maxdepth 4 -type d -path '*/lib/modules/*' | head -n1)
    [ -n "$modroot" ] || die "no lib/modules/<version> in $KPKG"
    KVER=$(basename "$modroot")
    vmlinuz="$WORK/pkg/boot/vmlinuz-$KVER"
    [ -f "$vmlinuz" ] || die "no boot/vmlinuz-$KVER in $KPKG"

    # 3. Module closure in load order. Index every module file by its
    # canonical name ('-' and '_' are equivalent in module names).
    declare -gA MODFILE=() SEEN=()
    ORDER=()
    local f b m i
    while IFS= read -r -d '' f; do
        b=${f##*/}; b=${b%%.ko*}; b=${b//-/_}
        MODFILE[$b]=$f
    done < <(find "$modroot" \( -name '*.ko' -o -name '*.ko.xz' -o -name '*.ko.zst' \
        -o -name '*.ko.gz' \) -print0)
    for m in "${REQUIRED_MODULES[@]}"; do
        visit "$m" || die "module $m not found in $KPKG (built in? see boot/config-$KVER)"
    done
    for m in "${OPTIONAL_MODULES[@]}"; do
        visit "$m" || log "note: optional module $m not in $KPKG, skipped"
    done

    # 4. Initramfs: static busybox, /init, the modules numbered in load order.
    log "building initramfs (kernel $KVER, modules: ${ORDER[*]})"
    local root="$WORK/root"
    mkdir -p "$root"/{bin,dev,proc,sys,host,modules}
    cp /bin/busybox "$root/bin/busybox"
    ln -s busybox "$root/bin/sh"
    # The kernel opens /dev/console for /init before devtmpfs is mounted.
    mknod -m 600 "$root/dev/console" c 5 1
    install -m 0755 "$HERE/init" "$root/init"
    i=0
    for m in "${ORDER[@]}"; do
        mod_cat "${MODFILE[$m]}" > "$root/modules/$(printf '%02d' "$i")-$m.ko"
        i=$((i + 1))
    done
    echo "$KVER" > "$root/kernel-version"
    (cd "$root" && find . -print0 | LC_ALL=C sort -z \
        | cpio --null -o -H newc --quiet --owner 0:0 | gzip -9n) > "$WORK/initramfs.cpio.gz"

    # 5. Uncompressed kernel for a direct PVH boot: qemu jumps straight into
    # the ELF and the guest skips decompressing bzImage, which takes 3-6 s
    # under TCG. Only kernels built with CONFIG_PVH have that entry point.
    local have_elf=0
    if grep -q '^CONFIG_PVH=y' "$WORK/pkg/boot/config-$KVER" 2>/dev/null; then
        if extract_vmlinux "$vmlinuz" "$WORK/vmlinux"; then
            have_elf=1
        else
            log "note: could not extract vmlinux from bzImage; booting bzImage"
        fi
    fi

    # Publish atomically: a VM starting right now sees the old or the new set.
    mv "$WORK/initramfs.cpio.gz" "$CACHE/initramfs.cpio.gz"
    cp "$vmlinuz" "$CACHE/vmlinuz.new" && mv "$CACHE/vmlinuz.new" "$CACHE/vmlinuz"
    if [ "$have_elf" = 1 ]; then
        mv "$WORK/vmlinux" "$CACHE/vmlinux"
    else
        rm -f "$CACHE/vmlinux"
    fi
    echo "$KVER" > "$CACHE/kernel-version"
    fingerprint > "$CACHE/stamp"
    log "ready: $CACHE (kernel $KVER)"
}

main
