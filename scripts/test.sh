#!/usr/bin/env bash
# The test command: set up, build, run the whole suite (GPU tests on
# lavapipe included). The last line is the summary: "N passed, N failed".
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
export VK_DRIVER_FILES=/usr/share/vulkan/icd.d/lvp_icd.json
export VK_ICD_FILENAMES=$VK_DRIVER_FILES
status=0
(cd build && ctest --output-on-failure -j2 "$@") 2>&1 | tee build/ctest.log || status=$?
summary=$(grep -E "tests passed, [0-9]+ tests? failed out of [0-9]+" build/ctest.log | tail -1 || true)
if [ -z "$summary" ]; then
  echo "0 passed, 1 failed"
  exit 1
fi
total=$(sed -E 's/.*out of ([0-9]+).*/\1/' <<<"$summary")
failed=$(sed -E 's/.*tests passed, ([0-9]+) tests? failed.*/\1/' <<<"$summary")
echo "$((total - failed)) passed, ${failed} failed"
[ "$failed" -eq 0 ] && [ "$status" -eq 0 ]
