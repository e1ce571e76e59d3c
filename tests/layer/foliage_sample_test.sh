#!/bin/bash
# foliage-ext (Vulkan + VK_EXT_opacity_micromap only, through the ommx layer)
# renders ommx-demo's exported foliage scene; its images must equal the
# demo's ommx-mode images byte for byte, the default frame and the forced
# 2-state frame (the one that differs from alpha testing, so it shows whether
# the micromaps are applied at all).
set -eu
demo="$1"
sample="$2"
out="$3"
rm -rf "$out"
mkdir -p "$out"
"$demo" --repetitions 1 --out "$out" --export "$out/foliage.scene" > "$out/demo.log"
"$sample" "$out/foliage.scene" -o "$out/foliage_ext.png" --validation
"$sample" "$out/foliage.scene" -o "$out/foliage_ext_2state.png" --force-2-state --validation
status=0
for pair in "ommx.png foliage_ext.png" "ommx_2state.png foliage_ext_2state.png"; do
  set -- $pair
  if cmp -s "$out/$1" "$out/$2"; then
    echo "identical: $out/$1 $out/$2"
  else
    echo "DIFFERENT: $out/$1 $out/$2"
    status=1
  fi
done
exit $status
