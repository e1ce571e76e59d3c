#!/usr/bin/env bash
# scripts/setup.sh derives the bookworm-backports source from the machine's
# own apt sources (mirrors and proxies included) and recognises backports
# configured under any file name. Usage: setup_sources_test.sh <scripts/setup.sh>
set -u
setup=$1
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failures=0
expect() {  # expect <description> <expected output> (reads $tmp/apt)
  local got
  got=$(OMMX_APT_DIR="$tmp/apt" bash "$setup" --print-backports-source 2>&1)
  if [ "$got" != "$2" ]; then
    echo "FAIL: $1: got '$got', expected '$2'"; failures=$((failures + 1))
  fi
}
fresh() { rm -rf "$tmp/apt"; mkdir -p "$tmp/apt/sources.list.d"; }

fresh
cat > "$tmp/apt/sources.list.d/debian.sources" <<'S'
Types: deb
# a comment inside the stanza
URIs: http://mirror.example.internal/debian
Suites: bookworm bookworm-updates
Components: main

Types: deb
URIs: http://mirror.example.internal/debian-security
Suites: bookworm-security
Components: main
S
expect "deb822 mirror" "deb http://mirror.example.internal/debian bookworm-backports main"

fresh
echo "deb [signed-by=/usr/share/keyrings/k.gpg] http://127.0.0.1:3142/debian bookworm main contrib" > "$tmp/apt/sources.list"
expect "one-line source through a proxy, with options" "deb http://127.0.0.1:3142/debian bookworm-backports main"

fresh
echo "deb http://127.0.0.1:3142/debian bookworm main" > "$tmp/apt/sources.list"
echo "deb http://127.0.0.1:3142/debian bookworm-backports main" > "$tmp/apt/sources.list.d/zz-local-extra.list"
expect "backports under another file name" "configured"

fresh
echo "deb http://127.0.0.1:3142/debian bookworm main" > "$tmp/apt/sources.list"
echo "# deb http://127.0.0.1:3142/debian bookworm-backports main" > "$tmp/apt/sources.list.d/old.list"
expect "a commented-out backports line does not count" "deb http://127.0.0.1:3142/debian bookworm-backports main"

fresh
printf 'Types: deb\nURIs: http://m.internal/debian\nSuites: bookworm-backports\nEnabled: no\n\nTypes: deb\nURIs: http://m.internal/debian\nSuites: bookworm\n' \
  > "$tmp/apt/sources.list.d/x.sources"
expect "a disabled deb822 backports stanza does not count" "deb http://m.internal/debian bookworm-backports main"

fresh
echo "deb-src http://m.internal/debian bookworm main" > "$tmp/apt/sources.list"
got=$(OMMX_APT_DIR="$tmp/apt" bash "$setup" --print-backports-source 2>&1); rc=$?
if [ $rc -eq 0 ] || ! grep -q "no active 'bookworm' apt source" <<<"$got"; then
  echo "FAIL: no bookworm source: rc $rc, '$got'"; failures=$((failures + 1))
fi

[ $failures -eq 0 ] && echo "setup sources: all cases pass"
exit $((failures > 0))
