#!/usr/bin/env bash
# Builds the libFuzzer target with clang into build-fuzz/ and runs it for a
# bounded time on a seed corpus of the test shaders. Usage: fuzz.sh [seconds]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-30}
command -v clang++-14 >/dev/null || { echo "fuzz.sh: clang++-14 missing (scripts/setup.sh installs it)"; exit 1; }
cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++-14 -DOMMX_FUZZ=ON \
  > build-fuzz.log 2>&1 || { cat build-fuzz.log; exit 1; }
cmake --build build-fuzz --target ommx-fuzz-lower -j"$(nproc)" >> build-fuzz.log 2>&1 || { tail -50 build-fuzz.log; exit 1; }
rm -f build-fuzz.log
corpus=build-fuzz/corpus
mkdir -p "$corpus"
# Seeds: the test shaders, KHR-mode ones included, through ommx-glslc (build/).
[ -x build/bin/ommx-glslc ] || cmake --build build --target ommx-glslc -j"$(nproc)"
for f in tests/shaders/*.comp tests/shaders/stages/omm_stage.*; do
  build/bin/ommx-glslc -Iglsl -o "$corpus/$(basename "$f").spv" "$f"
done
# -timeout: a single input taking over 10 s is a hang.
exec build-fuzz/bin/ommx-fuzz-lower -artifact_prefix=build-fuzz/ -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 \
  -print_final_stats=1 "$corpus"
