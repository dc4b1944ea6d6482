#!/usr/bin/env bash
# Reproduces the SAC / DESAC comparison: twin-critic SAC, the paper's SAC (one
# critic, no min) and DESAC trained with the same preset, seeds and budget,
# each run's last checkpoint and best.pt (chosen by the periodic evaluations)
# evaluated on --episodes episodes at detection scale 9, per seed and pooled
# over seeds, beside the paper's Table 1, with the figures.
# Writes docs/results/reproduction.md (or --out) and docs/figures/*.png.
#
#   scripts/reproduce.sh [--seeds "1 2 3"] [--preset fast|fast-paper-lr|paper] [--episodes 1000]
#                        [--ablations] [--jobs 2] [--train-only] [--out docs/results/reproduction.md]
#
# DESAC=path/to/desac runs another copy of the binary (so a rebuild cannot
# replace it under running jobs) and skips the install and build steps.
# --train-only trains (or reuses) the runs and writes nothing else.
#
# Runs go to runs/NAME (a run whose eval.json exists is reused, so an
# interrupted reproduction continues). --jobs single-threaded runs at a time
# (default: one per core). --ablations adds DESAC with beta 1.0 and 0.4, with w_e = w_a = 0,
# and with N = 5, for every seed.
set -euo pipefail
cd "$(dirname "$0")/.."

seeds="1 2 3" preset=fast episodes=1000 ablations=0 jobs=$(nproc) out=docs/results/reproduction.md train_only=0
while [ $# -gt 0 ]; do
  case "$1" in
    --seeds) seeds=$2; shift 2 ;;
    --preset) preset=$2; shift 2 ;;
    --episodes) episodes=$2; shift 2 ;;
    --ablations) ablations=1; shift ;;
    --jobs) jobs=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --train-only) train_only=1; shift ;;
    *) echo "reproduce.sh: unknown argument '$1' (see the comment at the top)" >&2; exit 2 ;;
  esac
done

if [ -z "${DESAC:-}" ]; then
  scripts/install-deps.sh
  scripts/build.sh
fi
desac=${DESAC:-build/bin/desac}
# Evaluation episodes that neither training (EnvSeed(seed, actor, env)), the
# periodic evaluations (seed + 2,000,000) nor the runs' own eval.json
# (seed + 1,000,000) used.
eval_seed=3000000
mkdir -p runs docs/results docs/figures

# name|flags, one variant per line.
variants="sac|--algo sac
sac1|--algo sac --critics 1
desac|--algo desac"
if [ "$ablations" = 1 ]; then
  variants="$variants
desac-beta1.0|--algo desac --beta 1.0
desac-beta0.4|--algo desac --beta 0.4
desac-w0|--algo desac --epistemic-weight 0 --aleatoric-weight 0
desac-n5|--algo desac --critics 5"
fi

train() {  # name flags seed
  local dir="runs/$1-$preset-seed$3"
  if [ -f "$dir/eval.json" ]; then echo "reproduce: reusing $dir"; return; fi
  echo "reproduce: training $dir"
  rm -f "$dir.failed"
  # shellcheck disable=SC2086
  /usr/bin/time -f "%e" -o "$dir.seconds" "$desac" train $2 --preset "$preset" --seed "$3" \
    --threads 1 --out "$dir" > "$dir.log" 2>&1 || { touch "$dir.failed"; echo "reproduce: $dir failed, see $dir.log" >&2; }
}

while IFS='|' read -r name flags; do
  for seed in $seeds; do
    train "$name" "$flags" "$seed" &
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  done
done <<< "$variants"
wait
if compgen -G "runs/*-$preset-seed*.failed" > /dev/null; then
  echo "reproduce: some runs failed (runs/*.failed); rerun to retry them" >&2
  exit 1
fi
[ "$train_only" = 1 ] && exit 0

{
  echo "# Reproduction: preset $preset, seeds $seeds, $episodes evaluation episodes at detection scale 9"
  echo
  echo "Made by \`scripts/reproduce.sh --seeds \"$seeds\" --preset $preset --episodes $episodes$( [ "$ablations" = 1 ] && echo ' --ablations') --out $out\`"
  echo "on $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), $(date -u +%F)."
  echo
  echo "The paper's Table 1:"
  echo
  echo "| | SAC | DESAC |"
  echo "| --- | --- | --- |"
  echo "| Min return | 2.665e-5 | 1.455e-5 |"
  echo "| Mean return | 76.286 | 88.082 |"
  echo "| Max return | 101.312 | 101.311 |"
  echo "| Variance | 1907.600 | 1163.115 |"
  echo "| Detection probability | 0.247 | 0.130 |"
  while IFS='|' read -r name flags; do
    args=()
    for seed in $seeds; do args+=(--checkpoint "runs/$name-$preset-seed$seed/checkpoint.pt"); done
    echo
    echo "## $name ($flags): per seed and pooled"
    echo
    "$desac" eval "${args[@]}" --pool --episodes "$episodes" --seed "$eval_seed" --detection-scale 9 --threads "$(nproc)" \
      | tail -n +3
    best=()
    for seed in $seeds; do
      f="runs/$name-$preset-seed$seed/best.pt"
      [ -f "$f" ] && best+=(--checkpoint "$f")
    done
    if [ ${#best[@]} -gt 0 ]; then
      echo
      echo "best.pt of each seed (the periodic evaluation's choice, on the same evaluation episodes):"
      echo
      "$desac" eval "${best[@]}" --pool --episodes "$episodes" --seed "$eval_seed" --detection-scale 9 --threads "$(nproc)" \
        | tail -n +3
    fi
    echo
    echo -n "Wall-clock of training + evaluation, per seed (s):"
    for seed in $seeds; do
      f="runs/$name-$preset-seed$seed.seconds"
      echo -n " $( [ -f "$f" ] && cat "$f" || echo '(reused run, not timed here)')"
    done
    echo
  done <<< "$variants"
} > "$out"

first=${seeds%% *}
"$desac" plot trajectories --checkpoint "runs/sac-$preset-seed$first/checkpoint.pt" \
  --checkpoint "runs/desac-$preset-seed$first/checkpoint.pt" --out docs/figures/trajectories.png
"$desac" plot uncertainty --checkpoint "runs/desac-$preset-seed$first/checkpoint.pt" \
  --out docs/figures/uncertainty.png
"$desac" plot curves --metrics "runs/sac-$preset-seed$first/metrics.jsonl" --label SAC \
  --metrics "runs/desac-$preset-seed$first/metrics.jsonl" --label DESAC --out docs/figures/curves.png
echo "reproduce: wrote $out and docs/figures/"
