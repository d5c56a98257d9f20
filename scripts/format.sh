#!/usr/bin/env bash
# clang-format-14 over every tracked C++ file (.clang-format settles style).
#   scripts/format.sh           reformat in place
#   scripts/format.sh --check   list what deviates and fail (CI)
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(git ls-files '*.cpp' '*.h' '*.cc' '*.hpp' '*.inc')
if [ "${1:-}" = --check ]; then
  clang-format-14 --dry-run -Werror "${files[@]}"
  echo "format: ${#files[@]} C++ files formatted"
else
  clang-format-14 -i "${files[@]}"
fi
