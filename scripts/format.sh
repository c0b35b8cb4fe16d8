#!/usr/bin/env bash
# Formats the C++ sources with the committed .clang-format (clang-format 14, Debian 12).
#   scripts/format.sh          rewrite every file in place
#   scripts/format.sh --check  list files that differ from the format and exit 1 if any
set -euo pipefail
cd "$(dirname "$0")/.."
# Exit 77 is CTest's "skipped" (format_check): no formatter, or no git checkout to list files from.
command -v clang-format >/dev/null || { echo "SKIP: clang-format is not installed (scripts/setup.sh)"; exit 77; }
git rev-parse --is-inside-work-tree >/dev/null 2>&1 || { echo "SKIP: not a git checkout"; exit 77; }
mapfile -t files < <(git ls-files 'core/*.h' 'core/*.cpp' 'proto/*.h' 'proto/*.cpp' 'server/*.h' 'server/*.cpp' \
                                  'client/*.h' 'client/*.cpp' 'tests/*.h' 'tests/*.cpp' 'bench/*.h' 'bench/*.cpp')
if [ "${1:-}" = "--check" ]; then
  bad=0
  for f in "${files[@]}"; do
    if ! clang-format --dry-run --Werror "$f" >/dev/null 2>&1; then echo "not formatted: $f"; bad=1; fi
  done
  [ $bad = 0 ] && echo "PASS: ${#files[@]} files formatted as .clang-format says"
  exit $bad
fi
clang-format -i "${files[@]}"
