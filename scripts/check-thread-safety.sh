#!/usr/bin/env bash
# Clang's thread-safety analysis over every file that declares or takes an
# annotated lock (ABSL_GUARDED_BY, ABSL_EXCLUSIVE_LOCKS_REQUIRED): a field read
# or written without its mutex, or a *Locked function called without it, is an
# error. GCC ignores the annotations, so this runs clang (Debian's clang, which
# scripts/install-deps.sh installs), syntax only.
#
#   scripts/check-thread-safety.sh [BUILD_DIR]    (default build; needs its generated proto headers)
#
# Exit 0: clean; 1: a finding, or no clang++ (the check is never skipped).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
clang=$(command -v clang++ || command -v clang++-14 || true)
if [ -z "$clang" ]; then
  echo "check-thread-safety: clang++ not installed (scripts/install-deps.sh installs it)" >&2
  exit 1
fi
pattern='ABSL_(GUARDED_BY|EXCLUSIVE_LOCKS_REQUIRED|LOCKS_EXCLUDED)'
# A header is checked through its .cc, or by itself where it has none (a
# header-only class: skipping those left rpc/remote_transition_sink.h unchecked).
mapfile -t files < <({
  grep -lE "$pattern" -- */*.cc
  for h in $(grep -lE "$pattern" -- */*.h); do
    if [ -f "${h%.h}.cc" ]; then echo "${h%.h}.cc"; else echo "$h"; fi
  done
} | grep -v '^build\|^tests/' | sort -u)
status=0
for f in "${files[@]}"; do
  language=()
  [ "${f##*.}" = h ] && language=(-x c++)
  if ! "$clang" -std=c++17 -fsyntax-only -Wthread-safety -Werror=thread-safety -Wno-unknown-warning-option \
      -Wno-pragma-once-outside-header -I. -I"$build/proto" -isystem /usr/include/eigen3 "${language[@]}" "$f"; then
    status=1
  fi
done
echo "check-thread-safety: ${#files[@]} files, $([ $status = 0 ] && echo clean || echo FINDINGS)"
exit $status
