#!/usr/bin/env bash
# The demo command: set up, build, run the demo on lavapipe.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
export VK_DRIVER_FILES=/usr/share/vulkan/icd.d/lvp_icd.json
exec build/bin/ommx-demo "$@"
