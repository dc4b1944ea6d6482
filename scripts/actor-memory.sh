#!/usr/bin/env bash
# Resident memory of one actor process (16 envs) serving a local replay and
# learner, for `desac actor` and the torch-free `desac-actor`: VmRSS after
# SECONDS of stepping, and its env steps/s (docs/BENCHMARKS.md, "Actor memory").
#
#   scripts/actor-memory.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}
bin=build/bin
dir=$(mktemp -d)
trap 'jobs -p | xargs -r kill 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$dir"' EXIT
address() {  # log: the HOST:PORT its "listening on" line names
  for _ in $(seq 100); do
    grep -o "listening on 127.0.0.1:[0-9]*" "$1" 2>/dev/null | head -1 | cut -d' ' -f3 && return
    sleep 0.1
  done
  echo "actor-memory: no 'listening on' in $1" >&2
  exit 1
}
echo "| actor | VmRSS after $seconds s | env steps/s |"
echo "| --- | --- | --- |"
for actor in "$bin/desac actor" "$bin/desac-actor"; do
  "$bin/desac" replay --listen 127.0.0.1:0 > "$dir/replay.log" 2>&1 &
  replay=$(address "$dir/replay.log")
  "$bin/desac" learner --listen 127.0.0.1:0 --replay "$replay" --updates 1000000 --out "$dir/run" > "$dir/learner.log" 2>&1 &
  learner=$(address "$dir/learner.log")
  # shellcheck disable=SC2086
  $actor --replay "$replay" --learner "$learner" --envs 16 > "$dir/actor.log" 2>&1 &
  pid=$!
  sleep "$seconds"
  rss=$(awk '/VmRSS/ {printf "%.0f MB", $2 / 1024}' "/proc/$pid/status")
  rate=$(grep -o "env steps ([0-9]*/s)" "$dir/actor.log" | tail -1 | grep -o "[0-9]*/s" || true)  # none before its first report
  echo "| \`${actor#"$bin/"}\` | $rss | ${rate:-?} |"
  jobs -p | xargs -r kill 2>/dev/null; wait 2>/dev/null || true
  rm -rf "$dir/run"
done
