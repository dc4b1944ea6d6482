#!/usr/bin/env bash
# Throttling over training seeds: DESAC's five fast-preset seeds (the runs of
# `scripts/reproduce.sh --seeds "1 2 3 4 5"`) from the two starts where the
# unthrottled policies are detected, without throttling and with each fallback
# (hold, turn-away) at thresholds U = 1 and 0.3. Per seed detection and the
# pooled detection with its Wilson interval and mean return.
# Writes docs/results/throttle-seeds.md. The evaluation seed (default
# 9,200,000) is one no training run and no other study uses.
#
#   scripts/throttle-seeds.sh [EPISODES] [SEEDS] [EVAL_SEED]
set -euo pipefail
cd "$(dirname "$0")/.."
episodes=${1:-1000}
seeds=${2:-1 2 3 4 5}
eval_seed=${3:-9200000}
desac=${DESAC:-build/bin/desac}
[ -x "$desac" ] || scripts/build.sh
checkpoints=()
# The committed runs (RUNS=runs for ones `desac train --seed S` just wrote).
runs=${RUNS:-runs/studies}
for s in $seeds; do checkpoints+=(--checkpoint "$runs/desac-fast-seed$s/checkpoint.pt"); done
out=docs/results/throttle-seeds.md
{
  echo "# Throttling over DESAC's fast-preset seeds ($seeds), $episodes episodes per cell, detection scale 9"
  echo
  echo "Made by \`scripts/throttle-seeds.sh $episodes \"$seeds\" $eval_seed\`, $(date -u +%F), evaluation seed $eval_seed."
  echo "Per seed: detection probability. Pooled: detection [Wilson 95%], mean return, share of steps throttled."
  for start in "25 -8" "30 10"; do
    read -r x y <<< "$start"
    echo
    echo "## Start ($x, $y)"
    echo
    header="| throttling |" rule="| --- |"
    for s in $seeds; do header+=" seed $s |"; rule+=" --- |"; done
    echo "$header pooled detection | pooled return | throttled |"
    echo "$rule --- | --- | --- |"
    for config in "none" "hold 1" "turn-away 1" "hold 0.3" "turn-away 0.3"; do
      read -r fallback u <<< "$config"
      args=(eval "${checkpoints[@]}" --pool --episodes "$episodes" --seed "$eval_seed" --detection-scale 9 --threads "$(nproc)"
            --start-x "$x" --start-y "$y" --json)
      label="none"
      if [ "$fallback" != none ]; then args+=(--throttle "$u" --fallback "$fallback"); label="$fallback, U = $u"; fi
      "$desac" "${args[@]}" | jq -r --arg name "$label" '
        def r3: . * 1000 | round / 1000;
        "| \($name) | " + ([.[:-1][] | .detection_probability | r3 | tostring] | join(" | ")) +
        " | \(.[-1].detection_probability | r3) [\(.[-1].detection_ci95[0] | r3), \(.[-1].detection_ci95[1] | r3)]" +
        " | \(.[-1].return_mean * 10 | round / 10) | \((.[-1].throttled_share // 0) | r3) |"'
    done
  done
} > "$out"
echo "throttle-seeds: wrote $out"
