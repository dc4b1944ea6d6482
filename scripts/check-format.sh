#!/usr/bin/env bash
# Every C++ source is as clang-format (.clang-format: Google style, 120 columns)
# writes it. Prints the files that are not and exits 1 if any is.
#
#   scripts/check-format.sh          # check
#   scripts/check-format.sh --fix    # rewrite them in place
set -euo pipefail
cd "$(dirname "$0")/.."
format=$(command -v clang-format || command -v clang-format-14 || true)
if [ -z "$format" ]; then
  echo "check-format: clang-format not installed (scripts/install-deps.sh installs it)" >&2
  exit 1
fi
mapfile -t files < <(git ls-files '*.cc' '*.h')
if [ "${1:-}" = --fix ]; then
  "$format" -i "${files[@]}"
  exit 0
fi
bad=()
for f in "${files[@]}"; do
  "$format" --dry-run -Werror "$f" > /dev/null 2>&1 || bad+=("$f")
done
if [ ${#bad[@]} -gt 0 ]; then
  printf 'check-format: not as clang-format writes it (scripts/check-format.sh --fix): %s\n' "${bad[@]}"
  exit 1
fi
echo "check-format: ${#files[@]} files, clean"
