#!/usr/bin/env bash
# The README's main command: installs what is missing, builds, and runs the
# main job. Arguments go to the job.
#
# The learner (`desac train`) is not built yet; until it is, the main job is a
# scripted demonstration of the radar environment: due west through the radar,
# 13.9 degrees off it, and a random policy.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh
for args in "--heading -90" "--heading -76.1" "--policy random"; do
  echo "== desac env $args --episodes 20000 --threads $(nproc) $*"
  # shellcheck disable=SC2086
  build/bin/desac env $args --episodes 20000 --threads "$(nproc)" "$@"
done
