#!/usr/bin/env bash
# The package as other projects take it. Usage:
#   package_test.sh install <ommx build dir> <work dir>   cmake --install to a prefix, then a
#                                                          find_package(ommx) consumer builds and runs
#   package_test.sh subdirectory <ommx source> <work dir>  an add_subdirectory(ommx) consumer
set -euo pipefail
mode=$1 from=$2 work=$3
here=$(cd "$(dirname "$0")" && pwd)
rm -rf "$work" && mkdir -p "$work"
case "$mode" in
  install)
    cmake --install "$from" --prefix "$work/prefix" > "$work/install.log"
    for f in include/ommx/core/micromap.h include/ommx/passes/lower_ray_queries.h \
             include/ommx/runtime/scene_tables.h include/ommx/assets/bake.h \
             include/ommx/micromap.glsl include/ommx/constants.h \
             lib/cmake/ommx/ommxConfig.cmake lib/cmake/ommx/ommxConfigVersion.cmake \
             bin/ommx-opt bin/ommx-glslc bin/ommx-bake bin/ommx-trace; do
      [ -e "$work/prefix/$f" ] || { echo "package_test: $f not installed"; exit 1; }
    done
    # The layer: its manifest in the explicit-layer folder, naming (relative
    # to itself) the installed library.
    manifest="$work/prefix/share/vulkan/explicit_layer.d/VkLayer_ommx_opacity_micromap.json"
    [ -f "$manifest" ] || { echo "package_test: layer manifest not installed"; exit 1; }
    library=$(sed -nE 's/.*"library_path" *: *"([^"]+)".*/\1/p' "$manifest")
    (cd "$(dirname "$manifest")" && [ -f "$library" ]) ||
      { echo "package_test: the manifest's library_path '$library' does not resolve"; exit 1; }
    # The installed ommx-trace --layer finds the installed layer by itself.
    scene="$here/../scenes/basic.json"
    out=$(VK_DRIVER_FILES=${VK_DRIVER_FILES:-/usr/share/vulkan/icd.d/lvp_icd.json} \
          "$work/prefix/bin/ommx-trace" "$scene" --layer --check 2>&1) ||
      { echo "package_test: the installed ommx-trace --layer failed: $out"; exit 1; }
    [[ "$out" == *"from $work/prefix/share/vulkan/explicit_layer.d)"* ]] ||
      { echo "package_test: the installed ommx-trace did not use the installed layer: $out"; exit 1; }
    # Test-only code stays out of the package.
    if find "$work/prefix" -path '*vkutil*' -o -path '*trace/*.h' | grep -q .; then
      echo "package_test: test-only headers were installed"; exit 1
    fi
    cmake -S "$here/find_package" -B "$work/consumer" -DCMAKE_PREFIX_PATH="$work/prefix" > "$work/configure.log" ||
      { cat "$work/configure.log"; exit 1; }
    ;;
  subdirectory)
    cmake -S "$here/add_subdirectory" -B "$work/consumer" -DOMMX_SOURCE_DIR="$from" > "$work/configure.log" ||
      { cat "$work/configure.log"; exit 1; }
    ;;
  *) echo "usage: package_test.sh install|subdirectory <dir> <work dir>"; exit 2 ;;
esac
cmake --build "$work/consumer" -j2 > "$work/build.log" 2>&1 || { tail -40 "$work/build.log"; exit 1; }
"$work/consumer/consumer"
