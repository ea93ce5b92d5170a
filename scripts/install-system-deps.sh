#!/usr/bin/env bash
# System libraries the environments need, for a Debian bookworm machine (run as root, or via sudo).
#
# - MuJoCo renders headless through EGL with Mesa's software rasteriser (llvmpipe):
#   libegl1, libegl-mesa0, libgl1-mesa-dri, libgles2, libglvnd0 (and libgl1 for OpenCV's GUI-linked build
#   that mani-skill pulls in).
# - SAPIEN (ManiSkill3) renders with Vulkan. Without a GPU that means Mesa's lavapipe driver, and
#   bookworm's own (Mesa 22) fails with ErrorFeatureNotPresent, so mesa-vulkan-drivers comes from
#   bookworm-backports (Mesa 25). The Vulkan loader is libvulkan1.
#
# Idempotent: when every package is present (and lavapipe is the backports build) it installs nothing.
# GPU users with NVIDIA drivers need none of the lavapipe part: the driver ships its own Vulkan ICD.
set -euo pipefail

BASE_PACKAGES=(libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgles2 libglvnd0 libvulkan1)
BACKPORTS_LIST=/etc/apt/sources.list.d/minco-bookworm-backports.list
MIN_LAVAPIPE_MAJOR=25

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  SUDO="sudo"
fi

package_installed() {
  dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"
}

lavapipe_is_new_enough() {
  local version
  version="$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)"
  [ -n "$version" ] && [ "${version%%.*}" -ge "$MIN_LAVAPIPE_MAJOR" ] 2>/dev/null
}

missing_base_packages() {
  local package
  for package in "${BASE_PACKAGES[@]}"; do
    package_installed "$package" || echo "$package"
  done
}

if ! grep -q '^VERSION_CODENAME=bookworm' /etc/os-release 2>/dev/null; then
  # not fatal: on other systems the user installs the equivalents (and skips the ManiSkill part)
  echo "install-system-deps: WARNING: this script targets Debian bookworm; install the equivalents of" \
       "${BASE_PACKAGES[*]} and a Mesa >= ${MIN_LAVAPIPE_MAJOR} mesa-vulkan-drivers yourself." >&2
  exit 0
fi

mapfile -t MISSING < <(missing_base_packages)
if [ "${#MISSING[@]}" -eq 0 ] && lavapipe_is_new_enough; then
  echo "install-system-deps: everything already installed"
  exit 0
fi

export DEBIAN_FRONTEND=noninteractive
# the machine's own Debian mirror, as its apt sources name it (one-line or deb822 format)
debian_mirror() {
  grep -rhoE '(deb|URIs:)[[:space:]]+[^[:space:]]+/debian/?([[:space:]]|$)' /etc/apt/sources.list /etc/apt/sources.list.d/ 2>/dev/null \
    | awk '{print $2}' | head -n 1
}

if [ ! -f "$BACKPORTS_LIST" ] && ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
  MIRROR="$(debian_mirror)"
  if [ -z "$MIRROR" ]; then
    echo "install-system-deps: found no Debian mirror in the apt sources; add bookworm-backports yourself" >&2
    exit 1
  fi
  echo "deb ${MIRROR%/} bookworm-backports main" | $SUDO tee "$BACKPORTS_LIST" >/dev/null
fi
$SUDO apt-get update -qq
if [ "${#MISSING[@]}" -gt 0 ]; then
  $SUDO apt-get install -y -qq --no-install-recommends "${MISSING[@]}"
fi
if ! lavapipe_is_new_enough; then
  $SUDO apt-get install -y -qq --no-install-recommends -t bookworm-backports mesa-vulkan-drivers
fi
echo "install-system-deps: done"
