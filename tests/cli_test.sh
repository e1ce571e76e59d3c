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
# The target env only chooses the validation rules: the module through
# stdin/stdout with vulkan1.3 is byte for byte the one written to a file,
# and it validates under vulkan1.3 as the first does under vulkan1.2.
cmp -s "$tmp/low.spv" "$tmp/low2.spv" || { echo "FAIL: stdin/stdout with --target-env=vulkan1.3 differs from the file output"; failures=$((failures + 1)); }
spirv-val --target-env vulkan1.2 "$tmp/low.spv" || { echo "FAIL: spirv-val rejects the output"; failures=$((failures + 1)); }
spirv-val --target-env vulkan1.3 "$tmp/low2.spv" || { echo "FAIL: spirv-val (vulkan1.3) rejects the stdout output"; failures=$((failures + 1)); }
check "ommx-opt refuses an unknown option" 1 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/x.spv" --frobnicate
grep -q "^error: unknown option '--frobnicate'" "$tmp/err" || { echo "FAIL: error text"; failures=$((failures + 1)); }
printf 'garbage!garbage!garbage!garbage!' > "$tmp/bad.spv"
check "ommx-opt refuses a bad module" 1 "$bin/ommx-opt" "$tmp/bad.spv" -o "$tmp/y.spv"
grep -q "^error: word 0: bad magic number" "$tmp/err" || { echo "FAIL: bad magic text"; cat "$tmp/err"; failures=$((failures + 1)); }
[ ! -e "$tmp/y.spv" ] || { echo "FAIL: output written on error"; failures=$((failures + 1)); }
check "ommx-opt refuses a binding collision" 1 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/z.spv" --ommx-set 0 --ommx-binding 1
grep -q "already used" "$tmp/err" || { echo "FAIL: collision text"; failures=$((failures + 1)); }
# Ray-tracing stages (docs/ray-tracing.md): lowered on their own, with the set given.
check "ommx-glslc compiles an any-hit shader" 0 "$bin/ommx-glslc" -o "$tmp/ahit.spv" "$shaders/rt/omm_pipeline.rahit"
check "ommx-opt wants --ommx-set for a ray-tracing stage" 1 "$bin/ommx-opt" "$tmp/ahit.spv" -o "$tmp/ahit.low.spv"
grep -q "needs --ommx-set" "$tmp/err" || { echo "FAIL: set text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-opt lowers the any-hit shader" 0 "$bin/ommx-opt" "$tmp/ahit.spv" -o "$tmp/ahit.low.spv" --ommx-set 1 --print-stats
grep -q "1 any-hit and 0 intersection prologues" "$tmp/err" || { echo "FAIL: any-hit stats"; cat "$tmp/err"; failures=$((failures + 1)); }
spirv-val --target-env vulkan1.2 "$tmp/ahit.low.spv" || { echo "FAIL: spirv-val rejects the any-hit"; failures=$((failures + 1)); }
# Layer mode: no table, so no set to give; the registry is read instead.
check "ommx-opt lowers the any-hit shader in layer mode" 0 "$bin/ommx-opt" "$tmp/ahit.spv" -o "$tmp/ahit.layer.spv" --registry-address 0x7f0000001000 --print-stats
grep -q "1 any-hit and 0 intersection prologues; layer mode" "$tmp/err" || { echo "FAIL: layer any-hit stats"; cat "$tmp/err"; failures=$((failures + 1)); }
spirv-val --target-env vulkan1.2 "$tmp/ahit.layer.spv" || { echo "FAIL: spirv-val rejects the layer-mode any-hit"; failures=$((failures + 1)); }
# As many descriptor bindings as the input: the layer mode adds none. (Both
# disassemblies must succeed, or 0 = 0 would pass on missing files.)
if spirv-dis "$tmp/ahit.layer.spv" -o "$tmp/ahit.layer.txt" && spirv-dis "$tmp/ahit.spv" -o "$tmp/ahit.txt"; then
  [ "$(grep -c DescriptorSet "$tmp/ahit.layer.txt")" = "$(grep -c DescriptorSet "$tmp/ahit.txt")" ] || { echo "FAIL: the layer-mode any-hit binds a descriptor"; failures=$((failures + 1)); }
else
  echo "FAIL: spirv-dis of the any-hit modules"; failures=$((failures + 1))
fi
check "ommx-opt refuses a set with a registry address for a ray-tracing stage" 1 "$bin/ommx-opt" "$tmp/ahit.spv" -o "$tmp/w.spv" --registry-address 0x7f0000001000 --ommx-set 1
grep -q "^error: --ommx-set: --registry-address selects layer mode, which binds no table buffer" "$tmp/err" || { echo "FAIL: layer set text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-opt refuses a registry address after a binding" 1 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/w.spv" --ommx-binding 2 --registry-address 0x7f0000001000
grep -q "^error: --registry-address: layer mode binds no table buffer, so it takes no --ommx-set or --ommx-binding" "$tmp/err" || { echo "FAIL: binding then registry address text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-opt writes the supplied any-hit" 0 "$bin/ommx-opt" --supplied-any-hit --ommx-set 2 -o "$tmp/supplied.spv"
spirv-val --target-env vulkan1.2 "$tmp/supplied.spv" || { echo "FAIL: spirv-val rejects the supplied any-hit"; failures=$((failures + 1)); }
check "ommx-trace --help" 0 "$bin/ommx-trace" --help
check "ommx-bake --help" 0 "$bin/ommx-bake" --help
echo '{"blases": [{"geometries": [{"type": "triangles", "vertices": [[0,0,0],[1,0,0]]}]}], "instances": [], "rays": []}' > "$tmp/bad.json"
check "ommx-trace refuses a malformed scene" 1 "$bin/ommx-trace" "$tmp/bad.json" --reference
grep -q "blases\[0\].geometries\[0\].vertices" "$tmp/err" || { echo "FAIL: scene path"; cat "$tmp/err"; failures=$((failures + 1)); }
# Malformed input and options: exit 1 and one line naming what and where.
printf '{"blases": [], "instances": [], "rays": [{"origin": [0, 0, 1e999], "direction": [0, 0, -1]}]}' > "$tmp/overflow.json"
check "ommx-trace refuses a number that overflows a double" 1 "$bin/ommx-trace" "$tmp/overflow.json" --reference
grep -q "rays\[0\].origin\[2\]: invalid JSON at line 1, column .*number overflow" "$tmp/err" || { echo "FAIL: overflow text"; cat "$tmp/err"; failures=$((failures + 1)); }
[ "$(wc -l < "$tmp/err")" -eq 1 ] || { echo "FAIL: overflow error is not one line"; failures=$((failures + 1)); }
check "ommx-trace refuses a negative --max-tests" 1 "$bin/ommx-trace" "$tmp/overflow.json" --max-tests -5
grep -q "^ommx-trace: --max-tests: '-5'" "$tmp/err" || { echo "FAIL: --max-tests text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-trace refuses --layer with --reference alone" 1 "$bin/ommx-trace" "$tmp/overflow.json" --layer --reference
grep -q "^ommx-trace: --layer traces on the device" "$tmp/err" || { echo "FAIL: --layer --reference text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-demo refuses --export with --benchmark" 1 "$bin/ommx-demo" --benchmark --export "$tmp/x.scene"
grep -q "^ommx-demo: --export writes the default frame" "$tmp/err" || { echo "FAIL: --export text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "foliage-ext --help" 0 "$bin/foliage-ext" --help
check "foliage-ext refuses an unknown option" 1 "$bin/foliage-ext" --frobnicate
grep -q "^foliage-ext: unknown or incomplete option '--frobnicate'" "$tmp/err" || { echo "FAIL: foliage-ext option text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "foliage-ext refuses a missing scene file" 1 "$bin/foliage-ext" "$tmp/none.scene"
grep -q "^foliage-ext: cannot read '$tmp/none.scene'" "$tmp/err" || { echo "FAIL: foliage-ext missing file text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-demo refuses --alpha-layers with --alpha-texture" 1 "$bin/ommx-demo" --alpha-layers 2 --alpha-texture
grep -q "^ommx-demo: --alpha-layers layers the buffer" "$tmp/err" || { echo "FAIL: --alpha-layers --alpha-texture text"; cat "$tmp/err"; failures=$((failures + 1)); }
for opt in "--width -5" "--height 0" "--level 13" "--layers 2.5" "--repetitions x" "--grid 1e999" "--partition-run -1" "--alpha-layers 0" "--alpha-layers 65"; do
  check "ommx-demo refuses $opt" 1 "$bin/ommx-demo" $opt
  grep -q "^ommx-demo: ${opt%% *}: '${opt#* }' is not an integer in" "$tmp/err" || { echo "FAIL: ommx-demo $opt text"; cat "$tmp/err"; failures=$((failures + 1)); }
done
for opt in "--level 3.5" "--threads -5" "--format 3" "--max-memory -1" "--texels-per-micro 1e999"; do
  check "ommx-bake refuses $opt" 1 "$bin/ommx-bake" in.gltf -o "$tmp/o.gltf" $opt
  grep -q "^ommx-bake: ${opt%% *}: " "$tmp/err" || { echo "FAIL: ommx-bake $opt text"; cat "$tmp/err"; failures=$((failures + 1)); }
done
# Layer mode (docs/lowering.md): the registry address instead of a table buffer.
check "ommx-opt lowers in layer mode" 0 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/layer.spv" --registry-address=0x7f0000001000 --print-stats
grep -q "layer mode" "$tmp/err" || { echo "FAIL: --print-stats did not report layer mode"; failures=$((failures + 1)); }
spirv-val --target-env vulkan1.2 "$tmp/layer.spv" || { echo "FAIL: spirv-val rejects the layer-mode output"; failures=$((failures + 1)); }
check "ommx-opt refuses a registry address that is not a number" 1 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/w.spv" --registry-address 12ab
grep -q "^error: --registry-address: expected an integer" "$tmp/err" || { echo "FAIL: registry address text"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-opt refuses a misaligned registry address" 1 "$bin/ommx-opt" "$tmp/khr.spv" -o "$tmp/w.spv" --registry-address 0x1004
grep -q "not 8-byte aligned" "$tmp/err" || { echo "FAIL: alignment text"; cat "$tmp/err"; failures=$((failures + 1)); }
# Validation rules named like spirv-val's (docs/lowering.md): a uvec3[] of
# ArrayStride 12 needs --scalar-block-layout; without it the input fails
# the same rules, so the lowering succeeds with a note on stderr.
grep -q -- "--scalar-block-layout" <("$bin/ommx-opt" --help) || { echo "FAIL: --help lacks the layout flags"; failures=$((failures + 1)); }
cat > "$tmp/scalar.spvasm" <<'ASM'
OpCapability Shader
OpMemoryModel Logical GLSL450
OpEntryPoint GLCompute %main "main" %buf
OpExecutionMode %main LocalSize 1 1 1
OpDecorate %arr ArrayStride 12
OpDecorate %block Block
OpMemberDecorate %block 0 Offset 0
OpDecorate %buf DescriptorSet 0
OpDecorate %buf Binding 0
%void = OpTypeVoid
%fn = OpTypeFunction %void
%uint = OpTypeInt 32 0
%v3uint = OpTypeVector %uint 3
%arr = OpTypeRuntimeArray %v3uint
%block = OpTypeStruct %arr
%ptr = OpTypePointer StorageBuffer %block
%buf = OpVariable %ptr StorageBuffer
%main = OpFunction %void None %fn
%entry = OpLabel
OpReturn
OpFunctionEnd
ASM
spirv-as --target-env spv1.5 "$tmp/scalar.spvasm" -o "$tmp/scalar.spv" || { echo "FAIL: spirv-as of the scalar-layout input"; failures=$((failures + 1)); }
check "ommx-opt accepts an input that fails the rules too" 0 "$bin/ommx-opt" "$tmp/scalar.spv" -o "$tmp/s1.spv"
grep -q "^ommx-opt: note: validation for vulkan1.2 skipped" "$tmp/err" || { echo "FAIL: no note"; cat "$tmp/err"; failures=$((failures + 1)); }
check "ommx-opt --scalar-block-layout --target-env auto" 0 "$bin/ommx-opt" "$tmp/scalar.spv" -o "$tmp/s2.spv" --scalar-block-layout --target-env auto
[ ! -s "$tmp/err" ] || { echo "FAIL: a note with --scalar-block-layout"; cat "$tmp/err"; failures=$((failures + 1)); }
spirv-val --target-env vulkan1.2 --scalar-block-layout "$tmp/s2.spv" || { echo "FAIL: spirv-val --scalar-block-layout rejects the output"; failures=$((failures + 1)); }
check "ommx-opt --target-env vulkan1.1 --relax-block-layout --allow-localsizeid" 0 "$bin/ommx-opt" "$tmp/scalar.spv" -o "$tmp/s3.spv" --target-env=vulkan1.1 --relax-block-layout --allow-localsizeid --skip-block-layout
check "ommx-opt refuses an unknown target env" 1 "$bin/ommx-opt" "$tmp/scalar.spv" -o "$tmp/s4.spv" --target-env vulkan1.0
grep -q "^error: --target-env: unsupported 'vulkan1.0' (expected auto, vulkan1.1, vulkan1.2 or vulkan1.3)" "$tmp/err" || { echo "FAIL: target env text"; cat "$tmp/err"; failures=$((failures + 1)); }
echo "cli: $failures failures"
[ "$failures" -eq 0 ]
