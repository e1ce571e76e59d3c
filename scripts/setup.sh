#!/usr/bin/env bash
# Installs what ommx needs on Debian 12 (bookworm). Idempotent: when every
# package is present and lavapipe is new enough it only checks and returns.
#
# lavapipe in bookworm (Mesa 22) has no VK_KHR_ray_query; Mesa 25 from
# bookworm-backports does, so mesa-vulkan-drivers comes from there.
set -euo pipefail

PACKAGES=(
  cmake g++ pkg-config
  glslang-tools glslang-dev
  spirv-tools spirv-headers
  libvulkan-dev vulkan-validationlayers
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libtinygltf-dev libstb-dev
  clang-14 libclang-rt-14-dev
)
BACKPORTS_PACKAGES=(mesa-vulkan-drivers)
# Mesa 25 is the first lavapipe with ray queries that we measured; 22 has none.
MIN_MESA_MAJOR=24

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

mesa_ok=0
if v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null) && [ -n "$v" ]; then
  major=${v%%.*}; major=${major#*:}
  [ "$major" -ge "$MIN_MESA_MAJOR" ] 2>/dev/null && mesa_ok=1
fi

if [ ${#missing[@]} -eq 0 ] && [ $mesa_ok -eq 1 ]; then
  exit 0
fi

backports_line="deb http://deb.debian.org/debian bookworm-backports main"
have_backports=0
if grep -rqsE "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
  have_backports=1
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "ommx setup: missing packages: ${missing[*]} $([ $mesa_ok -eq 1 ] || echo 'mesa-vulkan-drivers>=25 (bookworm-backports)')" >&2
  echo "run as root (or with sudo):" >&2
  [ $have_backports -eq 1 ] || echo "  echo '$backports_line' > /etc/apt/sources.list.d/bookworm-backports.list" >&2
  echo "  apt-get update && apt-get install -y ${missing[*]} && apt-get install -y -t bookworm-backports ${BACKPORTS_PACKAGES[*]}" >&2
  exit 1
fi

export DEBIAN_FRONTEND=noninteractive
if [ $have_backports -eq 0 ]; then
  echo "ommx setup: adding bookworm-backports to apt sources"
  echo "$backports_line" > /etc/apt/sources.list.d/bookworm-backports.list
fi
echo "ommx setup: installing ${missing[*]} ${BACKPORTS_PACKAGES[*]}"
apt-get update -qq
if [ ${#missing[@]} -gt 0 ]; then
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
apt-get install -y -qq --no-install-recommends -t bookworm-backports "${BACKPORTS_PACKAGES[@]}"
