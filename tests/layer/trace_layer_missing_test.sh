#!/bin/bash
# ommx-trace --layer run from a folder with no layer beside it, and with the
# loader's search paths emptied, must fail naming the layer and where it
# looked, and must print no results (it never falls back to the library).
set -u
trace="$1"
scene="$2"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/bin"
cp "$trace" "$tmp/bin/ommx-trace"
out=$(env -u VK_ADD_LAYER_PATH -u VK_LAYER_PATH -u VK_INSTANCE_LAYERS XDG_DATA_DIRS="$tmp" \
  XDG_DATA_HOME="$tmp" HOME="$tmp" "$tmp/bin/ommx-trace" "$scene" --layer 2>"$tmp/err")
rc=$?
err=$(cat "$tmp/err")
if [ "$rc" -ne 1 ]; then
  echo "expected exit status 1 without the layer, got $rc"; exit 1
fi
if [ -n "$out" ]; then
  echo "expected no results on standard output without the layer, got: $out"; exit 1
fi
for want in "VK_LAYER_OMMX_opacity_micromap is not available" "$tmp/layer"; do
  if [[ "$err" != *"$want"* ]]; then
    echo "expected the error to contain '$want', got: $err"; exit 1
  fi
done
echo "ok: $err"
