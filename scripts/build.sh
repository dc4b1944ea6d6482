#!/usr/bin/env bash
# Configures and builds everything into build/ (Release). Extra arguments go to
# the CMake configure step, e.g. -DDESAC_BUILD_BENCHMARKS=OFF.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build build -j "${DESAC_JOBS:-$(nproc)}"
