#!/usr/bin/env bash
# The README's main command: installs what is missing, builds, and runs the
# main job, the embedded `desac train` (fast preset, DESAC, about 5 minutes
# on 2 cores). Arguments go to `desac train`, e.g. --algo sac or --preset paper.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh
exec build/bin/desac train "$@"
