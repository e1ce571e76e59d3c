#!/usr/bin/env bash
# Builds one libFuzzer target with clang (ASan + UBSan) and runs it for a
# bounded time on a seed corpus from the tests.
#
# Usage: fuzz.sh [lower|gltf|scene] [seconds] [build-dir]
#   build-dir: the main build (default <source>/build); its ommx-glslc makes
#   the lowering seeds. The fuzz build, corpora and crash artifacts all go to
#   <build-dir>/fuzz, never into the source tree.
# A crash, a hang (one input over 10 s) or an out-of-memory exits non-zero and
# leaves the input as <build-dir>/fuzz/<target>-crash-*.
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
target=${1:-lower}
seconds=${2:-30}
build=$(mkdir -p "${3:-$src/build}" && cd "${3:-$src/build}" && pwd)
case $target in
  lower | gltf | scene) ;;
  *) echo "fuzz.sh: unknown target '$target' (lower, gltf or scene)"; exit 2 ;;
esac
[[ $seconds =~ ^[0-9]+$ ]] || { echo "fuzz.sh: seconds must be a whole number, got '$seconds'"; exit 2; }
command -v clang++-14 >/dev/null || { echo "fuzz.sh: clang++-14 missing (scripts/setup.sh installs it)"; exit 1; }
fuzz=$build/fuzz
mkdir -p "$fuzz"
log=$fuzz/build.log
# ctest may run the three fuzz tests at once: one configure + build at a time.
(
  flock 9
  cmake -S "$src" -B "$fuzz/build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++-14 \
    -DOMMX_FUZZ=ON >"$log" 2>&1 || { cat "$log"; exit 1; }
  # All three at once: ctest starts them together, and one build of the
  # shared libraries with every core beats three in a row.
  cmake --build "$fuzz/build" --target ommx-fuzz-lower ommx-fuzz-gltf ommx-fuzz-scene -j"$(nproc)" >>"$log" 2>&1 ||
    { tail -50 "$log"; exit 1; }
) 9>"$fuzz/build.lock"

corpus=$fuzz/corpus-$target
mkdir -p "$corpus"
case $target in
  lower)
    # The test shaders, KHR-mode ones included, through ommx-glslc.
    [ -x "$build/bin/ommx-glslc" ] || cmake --build "$build" --target ommx-glslc -j"$(nproc)"
    for f in "$src"/tests/shaders/*.comp "$src"/tests/shaders/stages/omm_stage.*; do
      "$build/bin/ommx-glslc" -I"$src/glsl" -o "$corpus/$(basename "$f").spv" "$f"
    done
    # Inputs that once crashed it, replayed first under the sanitizers.
    cp "$src"/tests/data/fuzz/lower/* "$corpus/"
    ;;
  gltf) cp "$src"/tests/data/gltf/*.gltf "$src"/tests/data/gltf/*.glb "$corpus/" ;;
  scene) cp "$src"/tests/scenes/*.json "$src"/tests/data/scenes/*.json "$corpus/" ;;
esac
# -timeout: a single input taking over 10 s is a hang; -rss_limit_mb: the
# limits the loaders apply must keep every input far below it.
dict=()
case $target in
  gltf) dict=(-dict="$src/assets/fuzz/gltf.dict") ;;
  scene) dict=(-dict="$src/trace/fuzz/scene.dict") ;;
esac
exec "$fuzz/build/bin/ommx-fuzz-$target" "${dict[@]}" -artifact_prefix="$fuzz/$target-" -max_total_time="$seconds" \
  -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 "$corpus"
