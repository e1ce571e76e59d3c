#!/bin/bash
# foliage-ext's reading of the scene file (docs/foliage-scene.md): a file
# cut short anywhere, with a byte too many, or with a bad index type is
# refused before any Vulkan call, with exit status 1 and a message naming the
# file and the field (never a crash, never a render).
set -u
demo="$1"
sample="$2"
out="$3"
rm -rf "$out"
mkdir -p "$out"
"$demo" --width 8 --height 8 --layers 1 --repetitions 1 --out "$out" --export "$out/good.scene" \
  > "$out/demo.log" || { echo "ommx-demo --export failed"; cat "$out/demo.log"; exit 1; }
size=$(stat -c %s "$out/good.scene")
status=0
expect() {  # file, text the message must contain
  local msg rc
  msg=$("$sample" "$1" -o "$out/never.png" 2>&1 >/dev/null)
  rc=$?
  if [ "$rc" -ne 1 ] || [[ "$msg" != *"$1: $2"* ]] || [ -e "$out/never.png" ]; then
    echo "FAIL $1: exit $rc, message '$msg' (wanted '$1: $2')"
    status=1
  fi
}
for cut in 0 3 4 16 50 112 $((size / 2)) $((size - 1)); do
  head -c "$cut" "$out/good.scene" > "$out/cut$cut.scene"
  expect "$out/cut$cut.scene" ""
done
expect "$out/cut4.scene" "version"
cp "$out/good.scene" "$out/long.scene" && printf 'x' >> "$out/long.scene"
expect "$out/long.scene" "end (byte $size): 1 bytes after the last field"
printf 'XXXX' | cat - <(tail -c +5 "$out/good.scene") > "$out/magic.scene"
expect "$out/magic.scene" "magic (byte 0): not a foliage scene file"
# The micromap index type: just before the index bytes, one index per card
# triangle (the card vertex count follows the header, params and texels).
u32at() { od -An -tu4 -j "$1" -N4 "$out/good.scene" | tr -d ' '; }
alpha=$(u32at 112)
vertices=$(u32at $((116 + alpha * alpha * 4)))
triangles=$((vertices / 3))
for width in 2 4; do
  bytes=$((triangles * width))
  if [ "$(u32at $((size - bytes - 4)))" = "$bytes" ]; then typeAt=$((size - bytes - 8)); fi
done
if [ -z "${typeAt:-}" ]; then echo "FAIL: cannot find the index type in good.scene"; exit 1; fi
cp "$out/good.scene" "$out/type.scene"
printf '\x07\x00\x00\x00' | dd of="$out/type.scene" bs=1 seek="$typeAt" conv=notrunc status=none
expect "$out/type.scene" "micromap index type (byte $typeAt): 7 is neither UINT16 (0) nor UINT32 (1)"
[ "$status" -eq 0 ] && echo "ok: every damaged file refused, naming the field"
exit $status
