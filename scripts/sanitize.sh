#!/usr/bin/env bash
# The unit tests that need no GPU (label "host" in tests/CMakeLists.txt:
# core_tests, lowering_tests, gltf_tests, scene_json_tests,
# chain_edit_tests) built in Debug, so that every assert is compiled in, with
# AddressSanitizer and UBSan (any report aborts the test), into
# <build-dir>/asan, and run there with ctest. Extra arguments go to ctest.
#
# Usage: sanitize.sh [build-dir (default <source>/build)] [ctest options...]
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
build=$(mkdir -p "${1:-$src/build}" && cd "${1:-$src/build}" && pwd)
shift $(($# > 0 ? 1 : 0))
asan=$build/asan
mkdir -p "$asan"
log=$asan/build.log
# UBSan's vptr check needs the typeinfo of every polymorphic class it meets;
# the packaged glslang is built without RTTI, so that check is off.
flags="-fsanitize=address,undefined -fno-sanitize=vptr -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
cmake -S "$src" -B "$asan" -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS="$flags" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DOMMX_BUILD_SAMPLES=OFF -DOMMX_BUILD_BENCHMARKS=OFF -DOMMX_INSTALL=OFF >"$log" 2>&1 ||
  { cat "$log"; exit 1; }
targets=(core_tests lowering_tests gltf_tests scene_json_tests chain_edit_tests)
cmake --build "$asan" --target "${targets[@]}" -j"$(nproc)" >>"$log" 2>&1 || { tail -50 "$log"; exit 1; }
export ASAN_OPTIONS=${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
cd "$asan"
exec ctest -L host --output-on-failure -j"$(nproc)" "$@"
