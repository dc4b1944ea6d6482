#!/usr/bin/env bash
# Resident memory of the processes that need no LibTorch, with and without it:
# one actor (16 envs) serving a local replay and learner, for `desac actor` and
# the torch-free `desac-actor` (VmRSS after SECONDS of stepping, and its env
# steps/s); then the replay, `desac replay` and `desac-replay`, idle and after
# SECONDS of serving that learner and an actor (docs/BENCHMARKS.md, "Memory of
# the torch-free binaries").
#
#   scripts/service-memory.sh [SECONDS]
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
  echo "service-memory: no 'listening on' in $1" >&2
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
  { jobs -p | xargs -r kill; } 2>/dev/null || true  # one may have ended already
  wait 2>/dev/null || true
  rm -rf "$dir/run"
done
echo
echo "| replay | VmRSS idle (2 s after it listens) | VmRSS after $seconds s serving |"
echo "| --- | --- | --- |"
for replay in "$bin/desac replay" "$bin/desac-replay"; do
  # shellcheck disable=SC2086
  $replay --listen 127.0.0.1:0 > "$dir/replay.log" 2>&1 &
  pid=$!
  replay_address=$(address "$dir/replay.log")
  sleep 2
  idle=$(awk '/VmRSS/ {printf "%.0f MB", $2 / 1024}' "/proc/$pid/status")
  "$bin/desac" learner --listen 127.0.0.1:0 --replay "$replay_address" --updates 1000000 --out "$dir/run" > "$dir/learner.log" 2>&1 &
  learner=$(address "$dir/learner.log")
  "$bin/desac-actor" --replay "$replay_address" --learner "$learner" --envs 16 > "$dir/actor.log" 2>&1 &
  sleep "$seconds"
  serving=$(awk '/VmRSS/ {printf "%.0f MB", $2 / 1024}' "/proc/$pid/status")
  echo "| \`${replay#"$bin/"}\` | $idle | $serving |"
  { jobs -p | xargs -r kill; } 2>/dev/null || true  # one may have ended already
  wait 2>/dev/null || true
  rm -rf "$dir/run"
done
