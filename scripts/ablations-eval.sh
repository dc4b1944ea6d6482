#!/usr/bin/env bash
# The ablation table (docs/RESULTS.md, "Ablations"): each DESAC variant's last
# checkpoints of seeds 1-3 (the runs of `scripts/reproduce.sh --seeds "1 2 3"
# --ablations`) on 1,000 common episodes at detection scale 9, per seed and
# pooled. The evaluation seed (default 9,400,000) is one no training run and
# no other study uses. Writes docs/results/ablations.md.
#
#   scripts/ablations-eval.sh [EVAL_SEED] [VARIANTS]
set -euo pipefail
cd "$(dirname "$0")/.."
eval_seed=${1:-9400000}
variants=${2:-desac desac-beta1.0 desac-beta0.4 desac-w0}
seeds="1 2 3" episodes=1000
desac=${DESAC:-build/bin/desac}
# The committed runs (RUNS=runs for ones reproduce.sh just wrote).
runs=${RUNS:-runs/studies}
out=docs/results/ablations.md
{
  echo "# Ablations: fast preset, seeds $seeds, $episodes episodes each at detection scale 9, evaluation seed $eval_seed"
  echo
  echo "Made by \`scripts/ablations-eval.sh $eval_seed \"$variants\"\` on $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), $(date -u +%F)."
  echo
  echo "| variant | seed 1 | seed 2 | seed 3 | pooled detection [95% Wilson] | pooled mean return | variance |"
  echo "| --- | --- | --- | --- | --- | --- | --- |"
  for v in $variants; do
    args=()
    for s in $seeds; do args+=(--checkpoint "$runs/$v-fast-seed$s/checkpoint.pt"); done
    "$desac" eval "${args[@]}" --pool --episodes "$episodes" --seed "$eval_seed" --detection-scale 9 \
      --threads "$(nproc)" --json |
      jq -r --arg v "$v" 'def r3: . * 1000 | round / 1000;
        "| \($v) | " + ([.[:-1][] | .detection_probability | r3 | tostring] | join(" | ")) +
        " | \(.[-1].detection_probability | r3) [\(.[-1].detection_ci95[0] | r3), \(.[-1].detection_ci95[1] | r3)]" +
        " | \(.[-1].return_mean * 100 | round / 100) | \(.[-1].return_variance * 10 | round / 10) |"'
  done
} > "$out"
echo "ablations-eval: wrote $out"
