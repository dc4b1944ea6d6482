#!/usr/bin/env bash
# The README's test command: installs what is missing, builds, and runs the
# whole test suite with ctest. Arguments go to ctest, e.g. -L unit.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh --test-tools
scripts/build.sh
cd build
ctest --output-on-failure -j "${DESAC_JOBS:-$(nproc)}" "$@"
