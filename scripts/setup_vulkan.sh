#!/usr/bin/env bash
# Make SAPIEN rendering work on a machine without a GPU: SAPIEN 3.0.3 needs a Vulkan driver with
# VK_KHR_external_semaphore_fd, which Mesa's lavapipe has from Mesa 24.3 on. Debian 12's own Mesa
# (22.3) is too old; bookworm-backports carries a new enough one, Debian 13 has it in main.
# Usage: setup_vulkan.sh PYTHON. Exit 0 when rendering works afterwards, 1 otherwise.
set -u
py="${1:-python3}"
here="$(cd "$(dirname "$0")" && pwd)"
check() { "$py" "$here/check_render.py" >/dev/null 2>&1; }

check && exit 0

missing="SAPIEN cannot render (no usable Vulkan driver): depth/RGB observations are unavailable, state-only simulation still works"
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "$missing; install Mesa's Vulkan driver (mesa-vulkan-drivers >= 24.3) and libvulkan1 as root."
    exit 1
fi

. /etc/os-release
echo "Installing Mesa lavapipe (CPU Vulkan driver) for ${PRETTY_NAME:-this system} ..."
apt_opts=(-y -q -o Dpkg::Use-Pty=0)
if [ "${VERSION_CODENAME:-}" = bookworm ]; then
    # Add bookworm-backports from the mirror this machine already uses.
    list=/etc/apt/sources.list.d/auxdistill-backports.sources
    if [ ! -f "$list" ]; then
        uri=$(grep -h -m1 -E '^URIs:' /etc/apt/sources.list.d/debian.sources 2>/dev/null | awk '{print $2}')
        [ -n "$uri" ] || uri=$(grep -h -m1 -E '^deb ' /etc/apt/sources.list 2>/dev/null | awk '{print $2}')
        if [ -z "$uri" ]; then
            echo "$missing; no Debian mirror found in the apt sources to add bookworm-backports from."
            exit 1
        fi
        printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' "$uri" > "$list"
    fi
    apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install "${apt_opts[@]}" -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
else
    apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install "${apt_opts[@]}" mesa-vulkan-drivers libvulkan1 >/dev/null
fi

if check; then
    echo "Vulkan rendering works (Mesa lavapipe)."
    exit 0
fi
echo "$missing; installing mesa-vulkan-drivers did not give a working driver ($("$py" "$here/check_render.py" 2>&1 | tail -n1))."
exit 1
