#!/usr/bin/env bash
# A soak of the distributed service on this host: deploy/local.sh with M
# actors (fast preset, the replay's rate limiter on, replay checkpoints every
# 30 s) for MINUTES minutes. Every 30 s it records the replay's and the
# learner's resident memory, the learner's progress and whether every process
# still runs; at the end it prints a Markdown table and a verdict: no process
# restarted or died, and RSS after the warm-up (the first 2 minutes) grew by
# less than 10 %. Not run by CI (it takes the whole machine for MINUTES).
#
#   scripts/soak.sh [--minutes 10] [--actors 8] [--run-dir runs/soak]
#
# Exit 0 if the verdict holds, 1 otherwise. DESAC=path picks the binary.
set -euo pipefail
cd "$(dirname "$0")/.."

minutes=10 actors=8 run_dir=runs/soak
while [ $# -gt 0 ]; do
  case "$1" in
    --minutes) minutes=$2; shift 2 ;;
    --actors) actors=$2; shift 2 ;;
    --run-dir) run_dir=$2; shift 2 ;;
    *) echo "soak.sh: unknown argument '$1' (see the comment at the top)" >&2; exit 2 ;;
  esac
done
export DESAC=${DESAC:-build/bin/desac}
[ -x "$DESAC" ] || { echo "soak.sh: no binary at $DESAC (run scripts/build.sh)" >&2; exit 1; }
rm -rf "$run_dir"
deploy/local.sh up --actors "$actors" --run-dir "$run_dir" \
  --replay-arg --checkpoint-dir --replay-arg "$run_dir/replay" --replay-arg --checkpoint-every-s --replay-arg 30 \
  -- --updates 1000000000 --eval-every 0 --eval-episodes 0 > /dev/null
trap 'deploy/local.sh down --run-dir "$run_dir" > /dev/null || true' EXIT

rss_mb() { awk '/^VmRSS/ {printf "%.0f", $2 / 1024}' "/proc/$1/status" 2>/dev/null || echo -1; }
declare -A pid
for f in "$run_dir"/pids/*.pid; do pid[$(basename "$f" .pid)]=$(cat "$f"); done
started=$(date +%s) samples=() dead=""
echo "| minute | replay RSS (MB) | learner RSS (MB) | updates | env steps | actors connected | replay size |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
while [ $(( $(date +%s) - started )) -lt $(( minutes * 60 )) ]; do
  sleep 30
  for name in "${!pid[@]}"; do
    [ -r "/proc/${pid[$name]}/stat" ] || dead="$dead $name"
  done
  status=$(deploy/local.sh status --run-dir "$run_dir" --json || echo '{}')
  row=$(printf '%s %s %s %s %s %s %s' "$(awk -v s=$(( $(date +%s) - started )) 'BEGIN {printf "%.1f", s / 60}')" \
    "$(rss_mb "${pid[replay]}")" \
    "$(rss_mb "${pid[learner]}")" "$(jq -r '.updates // -1' <<< "$status")" \
    "$(jq -r '.env_steps // -1' <<< "$status")" "$(jq -r '.actors_connected // -1' <<< "$status")" \
    "$(jq -r '.replay_size // -1' <<< "$status")")
  samples+=("$row")
  echo "| ${row// / | } |"
  [ -z "$dead" ] || break
done

# RSS after the warm-up: the first sample at or after minute 2, against the last.
verdict=0
read -r _ replay0 learner0 _ <<< "$(printf '%s\n' "${samples[@]}" | awk '$1 >= 2' | head -1)"
read -r _ replay1 learner1 _ <<< "${samples[-1]}"
echo
if [ -n "$dead" ]; then
  echo "soak: FAILED: gone before the end:$dead (logs in $run_dir/logs)"
  verdict=1
fi
if [ -n "${replay0:-}" ]; then
  for pair in "replay $replay0 $replay1" "learner $learner0 $learner1"; do
    read -r name first last <<< "$pair"
    growth=$(awk -v a="$first" -v b="$last" 'BEGIN {printf "%.1f", 100 * (b - a) / a}')
    echo "soak: $name RSS ${first} MB at minute 2, ${last} MB at the end (${growth} %)"
    awk -v g="$growth" 'BEGIN {exit !(g < 10)}' || { echo "soak: FAILED: $name RSS grew ${growth} %"; verdict=1; }
  done
  [ "$verdict" = 0 ] && echo "soak: passed: $actors actors for $minutes minutes, no process lost, RSS flat after the warm-up"
else
  [ "$verdict" = 0 ] && echo "soak: no process lost; shorter than the 2-minute warm-up, so no RSS verdict"
fi
exit "$verdict"
