#!/usr/bin/env bash
# Installs what ommx needs on Debian 12 (bookworm). Idempotent: when every
# package is present and lavapipe is new enough it only checks and returns.
#
# lavapipe in bookworm (Mesa 22) has no VK_KHR_ray_query; Mesa 25 from
# bookworm-backports does, so mesa-vulkan-drivers comes from there.
set -euo pipefail

# --print-backports-source: print the backports line this machine would get
# (or "configured") and change nothing. OMMX_APT_DIR stands in for /etc/apt
# (tests/setup_sources_test.sh).
APT_DIR=${OMMX_APT_DIR:-/etc/apt}
print_only=0
[ "${1:-}" = "--print-backports-source" ] && print_only=1

PACKAGES=(
  cmake g++ pkg-config
  glslang-tools glslang-dev
  spirv-tools spirv-headers
  libvulkan-dev vulkan-validationlayers
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libtinygltf-dev libstb-dev
  clang-14 libclang-rt-14-dev clang-format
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

if [ ${#missing[@]} -eq 0 ] && [ $mesa_ok -eq 1 ] && [ $print_only -eq 0 ]; then
  exit 0
fi

# The apt sources in effect: one-line .list files and deb822 .sources files,
# comments dropped, printed as "URI SUITE" pairs of active deb entries.
apt_sources() {
  local f
  for f in "$APT_DIR"/sources.list "$APT_DIR"/sources.list.d/*.list; do
    [ -f "$f" ] || continue
    # deb [options] URI SUITE COMPONENTS...
    sed -E 's/#.*//; s/\[[^]]*\]//' "$f" | awk '$1 == "deb" { print $2, $3 }'
  done
  for f in "$APT_DIR"/sources.list.d/*.sources; do
    [ -f "$f" ] || continue
    awk 'function flush() { if (deb && !off) for (i in u) for (j in su) print u[i], su[j];
                            deb = 0; off = 0; delete u; delete su }
         /^[ \t]*#/ { next }
         /^[ \t]*$/ { flush(); next }
         tolower($1) == "types:" { for (i = 2; i <= NF; i++) if ($i == "deb") deb = 1 }
         tolower($1) == "enabled:" { if (tolower($2) == "no") off = 1 }
         tolower($1) == "uris:" { for (i = 2; i <= NF; i++) u[i] = $i }
         tolower($1) == "suites:" { for (i = 2; i <= NF; i++) su[i] = $i }
         END { flush() }' "$f"
  done
}

# Backports counts as configured whatever file names it (an active entry);
# otherwise it comes from the mirror or proxy the machine already uses for
# bookworm itself, so machines that cannot reach deb.debian.org still work.
have_backports=0
apt_sources | awk '$2 == "bookworm-backports"' | grep -q . && have_backports=1
mirror=$(apt_sources | awk '$2 == "bookworm" { print $1; exit }')
if [ $have_backports -eq 0 ] && [ -z "$mirror" ]; then
  echo "ommx setup: no active 'bookworm' apt source to derive bookworm-backports from;" >&2
  echo "  add one line 'deb <your Debian mirror> bookworm-backports main' to /etc/apt/sources.list.d/" >&2
  exit 1
fi
backports_line="deb $mirror bookworm-backports main"
if [ $print_only -eq 1 ]; then
  [ $have_backports -eq 1 ] && echo configured || echo "$backports_line"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "ommx setup: missing packages: ${missing[*]} $([ $mesa_ok -eq 1 ] || echo 'mesa-vulkan-drivers>=25 (bookworm-backports)')" >&2
  echo "run as root (or with sudo):" >&2
  [ $have_backports -eq 1 ] || echo "  echo '$backports_line' > $APT_DIR/sources.list.d/ommx-bookworm-backports.list" >&2
  echo "  apt-get update && apt-get install -y ${missing[*]} && apt-get install -y -t bookworm-backports ${BACKPORTS_PACKAGES[*]}" >&2
  exit 1
fi

export DEBIAN_FRONTEND=noninteractive
if [ $have_backports -eq 0 ]; then
  echo "ommx setup: adding bookworm-backports to apt sources"
  echo "$backports_line" > "$APT_DIR"/sources.list.d/ommx-bookworm-backports.list
fi
echo "ommx setup: installing ${missing[*]} ${BACKPORTS_PACKAGES[*]}"
apt-get update -qq
if [ ${#missing[@]} -gt 0 ]; then
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
apt-get install -y -qq --no-install-recommends -t bookworm-backports "${BACKPORTS_PACKAGES[@]}"
