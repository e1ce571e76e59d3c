#!/usr/bin/env bash
# The C++ sources and headers in the repository's clang-format style
# (.clang-format): `clang-format --dry-run --Werror` over every tracked .cpp,
# .h and .hpp file. Exit 1 with clang-format's report of each misformatted
# line; `clang-format -i FILE` fixes one. Usage: format_check.sh [source-dir]
set -euo pipefail
cd "${1:-$(dirname "$0")/..}"
command -v clang-format >/dev/null || { echo "format_check.sh: clang-format missing (scripts/setup.sh installs it)"; exit 1; }
# Files not ours to format would be excluded here; today there are none
# (assets/src/tinygltf_includes.h keeps its include order with
# "clang-format off").
exclude='^$'
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -t files < <(git ls-files '*.cpp' '*.h' '*.hpp' | grep -Ev "$exclude")
else
  mapfile -t files < <(find . -path ./build -prune -o \( -name '*.cpp' -o -name '*.h' -o -name '*.hpp' \) -print |
                       sed 's|^\./||' | grep -Ev "$exclude")
fi
[ ${#files[@]} -gt 0 ] || { echo "format_check.sh: no C++ files found"; exit 1; }
if clang-format --dry-run --Werror "${files[@]}"; then
  echo "format: ${#files[@]} files formatted ($(clang-format --version))"
else
  echo "format: misformatted files above ($(clang-format --version)); fix with clang-format -i"
  exit 1
fi
