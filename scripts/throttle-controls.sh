#!/usr/bin/env bash
# Does u_e add anything to throttling? For each DESAC checkpoint, from one
# start: the policy alone; the uncertainty-triggered fallback (u_e > U); the
# same fallback triggered at random at the rate the uncertainty trigger fired
# (a matched-rate control); triggered by distance to the radar alone; and the
# fallback that uses only what the agent observes (least-uncertain) beside the
# oracle one (turn-away, which steers by where the radar is).
# Writes OUT (default docs/results/throttle-controls.md).
#
#   scripts/throttle-controls.sh [--start "25 -8"] [--u 1] [--distance 9] [--episodes 1000]
#                                [--seed 9100000] [--out FILE] CHECKPOINT...
set -euo pipefail
cd "$(dirname "$0")/.."
start="25 -8" u=1 distance=9 episodes=1000 seed=9100000 out=docs/results/throttle-controls.md
checkpoints=()
while [ $# -gt 0 ]; do
  case "$1" in
    --start) start=$2; shift 2 ;;
    --u) u=$2; shift 2 ;;
    --distance) distance=$2; shift 2 ;;
    --episodes) episodes=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    -*) echo "throttle-controls.sh: unknown argument '$1' (see the comment at the top)" >&2; exit 2 ;;
    *) checkpoints+=("$1"); shift ;;
  esac
done
[ ${#checkpoints[@]} -gt 0 ] || { echo "throttle-controls.sh: give one DESAC checkpoint or more" >&2; exit 2; }
desac=${DESAC:-build/bin/desac}
read -r x y <<< "$start"
cell() {  # eval flags...: "detection / mean return / share throttled"
  "$desac" eval --episodes "$episodes" --seed "$seed" --detection-scale 9 --threads "$(nproc)" \
    --start-x "$x" --start-y "$y" --json "$@" |
    jq -r '"\(.detection_probability | . * 1000 | round / 1000) / \(.return_mean | . * 10 | round / 10) / \((.throttled_share // 0) | . * 1000 | round / 1000)"'
}
{
  echo "# Throttling with controls: from ($x, $y), $episodes episodes per cell, detection scale 9"
  echo
  echo "Made by \`scripts/throttle-controls.sh --start \"$start\" --u $u --distance $distance --episodes $episodes --seed $seed ${checkpoints[*]}\`"
  echo "on $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), $(date -u +%F). Evaluation seed $seed."
  echo "Each cell: detection probability / mean return / share of steps throttled. The random trigger fires"
  echo "with the probability the uncertainty trigger's share of steps gave for that checkpoint."
  echo
  echo "| checkpoint | policy alone | u_e > $u, turn-away (oracle) | at random, same rate, turn-away | radar nearer than $distance nmi, turn-away | u_e > $u, least-uncertain (observed only) | u_e > $u, hold |"
  echo "| --- | --- | --- | --- | --- | --- | --- |"
  for c in "${checkpoints[@]}"; do
    unthrottled=$(cell --checkpoint "$c")
    triggered=$(cell --checkpoint "$c" --throttle "$u" --fallback turn-away)
    rate=${triggered##* / }
    random=$(cell --checkpoint "$c" --throttle "$rate" --throttle-trigger random --fallback turn-away)
    near=$(cell --checkpoint "$c" --throttle "$distance" --throttle-trigger distance --fallback turn-away)
    least=$(cell --checkpoint "$c" --throttle "$u" --fallback least-uncertain)
    hold=$(cell --checkpoint "$c" --throttle "$u" --fallback hold)
    echo "| $c | $unthrottled | $triggered | $random | $near | $least | $hold |"
  done
} > "$out"
echo "throttle-controls: wrote $out"
