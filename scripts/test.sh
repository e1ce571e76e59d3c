#!/usr/bin/env bash
# The test command: set up, build, run the whole suite (GPU tests on
# lavapipe included, the clang-format check among them), then the unit tests
# that need no GPU again in a Debug build under AddressSanitizer and UBSan
# (scripts/sanitize.sh, build/asan). The last line is the summary of both:
# "N passed, N failed".
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
export VK_DRIVER_FILES=/usr/share/vulkan/icd.d/lvp_icd.json
export VK_ICD_FILENAMES=$VK_DRIVER_FILES
status=0
(cd build && ctest --output-on-failure -j2 "$@") 2>&1 | tee build/ctest.log || status=$?
asan_status=0
bash scripts/sanitize.sh build 2>&1 | tee build/ctest-asan.log || asan_status=$?

# counts <ctest log>: "passed failed" from ctest's summary line, or nothing.
counts() {
  local summary total failed
  summary=$(grep -E "tests passed, [0-9]+ tests? failed out of [0-9]+" "$1" | tail -1 || true)
  [ -n "$summary" ] || return 0
  total=$(sed -E 's/.*out of ([0-9]+).*/\1/' <<<"$summary")
  failed=$(sed -E 's/.*tests passed, ([0-9]+) tests? failed.*/\1/' <<<"$summary")
  echo "$((total - failed)) $failed"
}
passed=0
failed=0
for log in build/ctest.log build/ctest-asan.log; do
  c=$(counts "$log")
  if [ -z "$c" ]; then  # the run did not reach ctest's summary (a build failed)
    failed=$((failed + 1))
    continue
  fi
  passed=$((passed + ${c% *}))
  failed=$((failed + ${c#* }))
done
echo "${passed} passed, ${failed} failed"
[ "$failed" -eq 0 ] && [ "$status" -eq 0 ] && [ "$asan_status" -eq 0 ]
