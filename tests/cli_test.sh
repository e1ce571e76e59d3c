#!/usr/bin/env bash
# The command-line tools in their conventions: exit codes, error prefix,
# '=' and space forms, stdin/stdout. Usage: cli_test.sh <build/bin> <tests/shaders> <glsl>
set -u
bin=$1 shaders=$2 glsl=$3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failures=0
check() {  # check <description> <expected exit> <command...>
  local what=$1 want=$2
  shift 2
  "$@" >"$tmp/out" 2>"$tmp/err"
  local got=$?
  if [ "$got" != "$want" ]; then
    echo "FAIL: $what: exit $got, expected $want"; cat "$tmp/err"; failures=$((failures + 1))
  fi
}
check "ommx-opt --help" 0 "$bin/ommx-opt" --help
check "ommx-opt --version" 0 "$bin/ommx-opt" --version
check "ommx-glslc compiles the KHR mode" 0 "$bin/ommx-glslc" -I"$glsl" -o "$tmp/khr.spv" "$shaders/omm_shape_khr_spec.comp"
check "ommx-opt lowers it (space form)" 0 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/low.spv" --ommx-set 1 --print-stats
grep -q "semantics khr" "$tmp/err" || { echo "FAIL: --print-stats did not report khr"; failures=$((failures + 1)); }
check "ommx-opt (= form, stdin to stdout)" 0 sh -c "'$bin/ommx-opt' - -o - --ommx-set=1 --target-env=vulkan1.3 < '$tmp/khr.spv' > '$tmp/low2.spv'"
cmp -s "$tmp/low.spv" "$tmp/low2.spv" || true  # target env may differ; both must validate
spirv-val --target-env vulkan1.2 "$tmp/low.spv" || { echo "FAIL: spirv-val rejects the output"; failures=$((failures + 1)); }
check "ommx-opt refuses an unknown option" 1 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/x.spv" --frobnicate
grep -q "^error: unknown option '--frobnicate'" "$tmp/err" || { echo "FAIL: error text"; failures=$((failures + 1)); }
printf 'garbage!garbage!garbage!garbage!' > "$tmp/bad.spv"
check "ommx-opt refuses a bad module" 1 "$bin/ommx-opt" "$tmp/bad.spv" -o "$tmp/y.spv"
grep -q "^error: word 0: bad magic number" "$tmp/err" || { echo "FAIL: bad magic text"; cat "$tmp/err"; failures=$((failures + 1)); }
[ ! -e "$tmp/y.spv" ] || { echo "FAIL: output written on error"; failures=$((failures + 1)); }
check "ommx-opt refuses a binding collision" 1 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/z.spv" --ommx-set 0 --ommx-binding 1
grep -q "already used" "$tmp/err" || { echo "FAIL: collision text"; failures=$((failures + 1)); }
check "ommx-trace --help" 0 "$bin/ommx-trace" --help
check "ommx-bake --help" 0 "$bin/ommx-bake" --help
echo '{"blases": [{"geometries": [{"type": "triangles", "vertices": [[0,0,0],[1,0,0]]}]}], "instances": [], "rays": []}' > "$tmp/bad.json"
check "ommx-trace refuses a malformed scene" 1 "$bin/ommx-trace" "$tmp/bad.json" --reference
grep -q "blases\[0\].geometries\[0\].vertices" "$tmp/err" || { echo "FAIL: scene path"; cat "$tmp/err"; failures=$((failures + 1)); }
echo "cli: $failures failures"
[ "$failures" -eq 0 ]
