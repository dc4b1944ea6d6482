#!/usr/bin/env bash
# End-to-end env steps per second against the actor count: replay, learner and
# M actors on loopback (deploy/local.sh), each env step costing --cost-us
# microseconds (busy or sleeping), the rate limiter off so that only the
# actors set the pace. Prints a Markdown table with the ratio to linear and the
# share of time the learner waited for data.
#
#   scripts/bench-actors.sh [--cost-us 500] [--mode busy|sleep] [--actors "1 2 4 8"]
#                           [--envs 16] [--seconds 20]
set -euo pipefail
cd "$(dirname "$0")/.."

cost=500 mode=busy actor_counts="1 2 4 8" envs=16 seconds=20
while [ $# -gt 0 ]; do
  case "$1" in
    --cost-us) cost=$2; shift 2 ;;
    --mode) mode=$2; shift 2 ;;
    --actors) actor_counts=$2; shift 2 ;;
    --envs) envs=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    *) echo "bench-actors.sh: unknown argument '$1' (see the comment at the top)" >&2; exit 2 ;;
  esac
done
command -v jq >/dev/null || { echo "bench-actors.sh: needs jq (scripts/install-deps.sh)" >&2; exit 1; }

run_dir=$(mktemp -d /tmp/desac-bench-actors.XXXXXX)
trap 'deploy/local.sh down --run-dir "$run_dir" >/dev/null 2>&1 || true' EXIT
echo "| actors | env steps/s | per actor | ratio to linear | learner updates/s | learner waiting for data |"
echo "| --- | --- | --- | --- | --- | --- |"
base=
for m in $actor_counts; do
  deploy/local.sh up --actors "$m" --envs "$envs" --run-dir "$run_dir" \
    --replay-arg --samples-per-insert --replay-arg 0 --replay-arg --min-size --replay-arg 1000 \
    --actor-arg --env-step-cost-us --actor-arg "$cost" --actor-arg --env-step-cost-mode --actor-arg "$mode" \
    -- --threads 1 --eval-episodes 0 --updates 100000000 > /dev/null
  sleep "$seconds"  # the status' rates cover the last 10 s
  s=$(deploy/local.sh status --json --run-dir "$run_dir")
  deploy/local.sh down --run-dir "$run_dir" > /dev/null
  rate=$(jq .env_steps_per_second <<< "$s")
  base=${base:-$(awk -v r="$rate" -v m="$m" 'BEGIN { print r / m }')}
  awk -v m="$m" -v r="$rate" -v b="$base" -v u="$(jq .updates_per_second <<< "$s")" \
      -v w="$(jq .data_wait_share <<< "$s")" \
      'BEGIN { printf "| %d | %.0f | %.0f | %.2f | %.1f | %.1f%% |\n", m, r, r / m, r / (b * m), u, 100 * w }'
done
