#!/usr/bin/env bash
# The cross-scale grid: the best.pt of every fast-preset run trained to one
# final detection scale (9, 16, 25), flown against each other scale, DESAC
# against each SAC at the seed level (`desac compare`). Needs the runs of
#   scripts/reproduce.sh [--scale 16|25] --seeds "1 2 3 4 5" --train-only
# Writes docs/results/cross-scale.md (or --out).
#
#   scripts/cross-scale.sh [--seeds "1 2 3 4 5"] [--episodes 1000] [--out docs/results/cross-scale.md]
#
# DESAC=path picks the binary (default build/bin/desac).
set -euo pipefail
cd "$(dirname "$0")/.."

seeds="1 2 3 4 5" episodes=1000 out=docs/results/cross-scale.md
while [ $# -gt 0 ]; do
  case "$1" in
    --seeds) seeds=$2; shift 2 ;;
    --episodes) episodes=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) echo "cross-scale.sh: unknown argument '$1' (see the comment at the top)" >&2; exit 2 ;;
  esac
done
desac=${DESAC:-build/bin/desac}
eval_seed=3000000  # as scripts/reproduce.sh: unseen by training and the periodic evaluations
run_dir() {  # name trained-scale seed
  if [ "$2" = 9 ]; then echo "runs/$1-fast-seed$3"; else echo "runs/$1-fast-s$2-seed$3"; fi
}

{
  echo "# The cross-scale grid: trained at one radar width, flown at the others"
  echo
  echo "Made by \`scripts/cross-scale.sh --seeds \"$seeds\" --episodes $episodes --out $out\` on $(nproc) cores"
  echo "($(lscpu | sed -n 's/^Model name: *//p')), $(date -u +%F). Every run's best.pt, $episodes episodes per"
  echo "checkpoint at the flown scale, evaluation seed $eval_seed; runs of \`scripts/reproduce.sh [--scale S]\`."
  for trained in 9 16 25; do
    for flown in 9 16 25; do
      [ "$trained" = "$flown" ] && continue
      for other in "sac|SAC (twin critics)" "sac1|SAC (one critic)"; do
        IFS='|' read -r name label <<< "$other"
        a=() b=()
        for seed in $seeds; do
          a+=("$(run_dir "$name" "$trained" "$seed")/best.pt")
          b+=("$(run_dir desac "$trained" "$seed")/best.pt")
        done
        echo
        echo "## Trained at $trained, flown at $flown: $label against DESAC"
        echo
        "$desac" compare --arm "$label" "${a[@]}" --arm DESAC "${b[@]}" \
          --episodes "$episodes" --seed "$eval_seed" --detection-scale "$flown" --threads "$(nproc)"
      done
    done
  done
} > "$out"
echo "cross-scale: wrote $out"
