#!/usr/bin/env bash
# Uncertainty throttling (ALGORITHM.md): sweeps the threshold U on u_e(s, pi(s))
# above which the fallback replaces the policy's action (hold: the heading;
# turn-away: from the radar at full rate), from the training start (45, 0) and
# from starts the agent never trained on.
# Writes docs/results/throttle.md (hold) or docs/results/throttle-turn-away.md.
# The evaluation seed (default 9,300,000) is one no training run used.
#
#   scripts/throttle-study.sh [CHECKPOINT] [EPISODES] [hold|turn-away] [EVAL_SEED]
set -euo pipefail
cd "$(dirname "$0")/.."
checkpoint=${1:-models/desac-fast-seed1.pt}
episodes=${2:-1000}
fallback=${3:-hold}
eval_seed=${4:-9300000}
desac=build/bin/desac
[ -x "$desac" ] || scripts/build.sh
out=docs/results/throttle.md
[ "$fallback" = hold ] || out=docs/results/throttle-$fallback.md
{
  echo "# Throttling study: $checkpoint, fallback $fallback, $episodes episodes per cell, detection scale 9"
  echo
  echo "Made by \`scripts/throttle-study.sh $checkpoint $episodes $fallback $eval_seed\`, $(date -u +%F), evaluation seed $eval_seed."
  echo "Each cell: detection probability / mean return / share of steps throttled."
  echo
  echo "| start (x, y) | no throttle | U = 1 | U = 0.3 | U = 0.1 | U = 0.03 |"
  echo "| --- | --- | --- | --- | --- | --- |"
  for start in "45 0" "45 15" "45 -15" "30 10" "60 0" "25 -8"; do
    read -r x y <<< "$start"
    row="| ($x, $y) |"
    for u in none 1 0.3 0.1 0.03; do
      args=(eval --checkpoint "$checkpoint" --episodes "$episodes" --seed "$eval_seed" --detection-scale 9 --threads "$(nproc)"
            --start-x "$x" --start-y "$y" --json)
      [ "$u" = none ] || args+=(--throttle "$u" --fallback "$fallback")
      json=$("$desac" "${args[@]}")
      row+=$(jq -r '" \(.detection_probability | . * 1000 | round / 1000) / \(.return_mean | . * 10 | round / 10) / \((.throttled_share // 0) | . * 1000 | round / 1000) |"' <<< "$json")
    done
    echo "$row"
  done
} > "$out"
echo "throttle-study: wrote $out"
