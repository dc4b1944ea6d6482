#!/usr/bin/env bash
# Reproduces the SAC / DESAC comparison: twin-critic SAC, the paper's SAC (one
# critic, no min) and DESAC trained with the same preset, seeds and budget,
# each run's last checkpoint and best.pt (chosen by the periodic evaluations)
# evaluated on --episodes episodes at the final detection scale, per seed and
# pooled over seeds, beside the paper's Table 1, with seed-level comparisons
# (`desac compare`) and the figures.
# Writes docs/results/reproduction.md (or --out) and docs/figures/*.png.
#
#   scripts/reproduce.sh [--seeds "1 2 3"] [--preset fast|fast-paper-lr|paper] [--scale 9]
#                        [--episodes 1000] [--ablations] [--critics-study] [--intrinsic-study] [--jobs 2]
#                        [--train-only] [--only "desac sac1"] [--threads 1]
#                        [--out docs/results/reproduction.md]
#
# --scale S trains with the preset's curriculum ending at detection scale S
# (1 -> 4 -> S) and evaluates there; runs other than S = 9 are named
# runs/NAME-PRESET-sS-seedN. Figures: docs/figures/*.png for the fast preset
# at S = 9, else docs/figures/PRESET[-sS]-*.png.
#
# DESAC=path/to/desac runs another copy of the binary (so a rebuild cannot
# replace it under running jobs) and skips the install and build steps.
# --train-only trains (or reuses) the runs and writes nothing else.
#
# Runs go to runs/NAME (a run whose eval.json exists is reused, and an
# interrupted one continues from its checkpoint). --jobs runs at a time (default: one per
# core), each with --threads learner threads (default 1; --jobs 1 --threads 2 gives one
# run both cores). --only, with --train-only, trains only the named arms (sac, sac1, desac, ...).
# --ablations adds DESAC with beta 1.0 and 0.4, with w_e = w_a = 0, and with N = 5, for
# every seed. --critics-study adds DESAC with N = 1, 3, 5 and 10 critics
# (the preset's N = 2 is the desac arm; N = 1 has no epistemic term). --intrinsic-study adds DESAC
# with u_e, u_a at (s, a) from the online critics (desac-sa) and with them masked on terminal
# transitions (desac-mask).
# The body is one block, read whole before it runs, so editing this file
# while a reproduction runs cannot change what it does.
{
set -euo pipefail
cd "$(dirname "$0")/.."

seeds="1 2 3" preset=fast scale=9 episodes=1000 ablations=0 critics_study=0 intrinsic_study=0 jobs=$(nproc) out=docs/results/reproduction.md train_only=0
only="" threads=1
while [ $# -gt 0 ]; do
  case "$1" in
    --seeds) seeds=$2; shift 2 ;;
    --preset) preset=$2; shift 2 ;;
    --scale) scale=$2; shift 2 ;;
    --episodes) episodes=$2; shift 2 ;;
    --ablations) ablations=1; shift ;;
    --critics-study) critics_study=1; shift ;;
    --intrinsic-study) intrinsic_study=1; shift ;;
    --jobs) jobs=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --train-only) train_only=1; shift ;;
    --only) only=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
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
tag="" figures=docs/figures/ curriculum_flags=()
[ "$preset" = fast ] || figures="docs/figures/$preset-"
if [ "$scale" != 9 ]; then
  tag="-s$scale" figures="docs/figures/$preset-s$scale-"
  case "$preset" in
    paper) curriculum_flags=(--curriculum "1@0,4@200000,$scale@400000") ;;
    *) curriculum_flags=(--curriculum "1@0,4@12500,$scale@25000") ;;
  esac
fi
run_dir() { echo "runs/$1-$preset$tag-seed$2"; }  # name seed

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
if [ "$critics_study" = 1 ]; then
  for n in 1 3 5 10; do
    grep -q "^desac-n$n|" <<< "$variants" || variants="$variants
desac-n$n|--algo desac --critics $n"
  done
fi

if [ "$intrinsic_study" = 1 ]; then
  variants="$variants
desac-sa|--algo desac --intrinsic-at current
desac-mask|--algo desac --mask-intrinsic-on-terminal"
fi

train() {  # name flags seed
  local dir
  dir=$(run_dir "$1" "$3")
  if [ -f "$dir/eval.json" ]; then echo "reproduce: reusing $dir"; return; fi
  echo "reproduce: training $dir"
  rm -f "$dir.failed"
  # shellcheck disable=SC2086
  /usr/bin/time -f "%e" -o "$dir.seconds" "$desac" train $2 --preset "$preset" --seed "$3" \
    "${curriculum_flags[@]}" --threads "$threads" --out "$dir" --resume-if-exists >> "$dir.log" 2>&1 || { touch "$dir.failed"; echo "reproduce: $dir failed, see $dir.log" >&2; }
}

if [ -n "$only" ]; then
  [ "$train_only" = 1 ] || { echo "reproduce.sh: --only needs --train-only (the report compares every arm)" >&2; exit 2; }
  for name in $only; do
    grep -q "^$name|" <<< "$variants" || { echo "reproduce.sh: --only: no arm '$name' (arms: $(cut -d'|' -f1 <<< "$variants" | tr '\n' ' '))" >&2; exit 2; }
  done
fi

while IFS='|' read -r name flags; do
  [ -z "$only" ] || [[ " $only " == *" $name "* ]] || continue
  for seed in $seeds; do
    train "$name" "$flags" "$seed" &
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  done
done <<< "$variants"
wait
if compgen -G "runs/*-$preset$tag-seed*.failed" > /dev/null; then
  echo "reproduce: some runs failed (runs/*.failed); rerun to retry them" >&2
  exit 1
fi
[ "$train_only" = 1 ] && exit 0

{
  echo "# Reproduction: preset $preset, seeds $seeds, $episodes evaluation episodes at detection scale $scale"
  echo
  echo "Made by \`scripts/reproduce.sh --seeds \"$seeds\" --preset $preset --scale $scale --episodes $episodes$( [ "$ablations" = 1 ] && echo ' --ablations')$( [ "$critics_study" = 1 ] && echo ' --critics-study')$( [ "$intrinsic_study" = 1 ] && echo ' --intrinsic-study') --out $out\`"
  echo "on $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), $(date -u +%F)."
  echo "Evaluation episodes: seed $eval_seed, unseen by training and by the periodic evaluations."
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
    for seed in $seeds; do args+=(--checkpoint "$(run_dir "$name" "$seed")/checkpoint.pt"); done
    echo
    echo "## $name ($flags): per seed and pooled"
    echo
    "$desac" eval "${args[@]}" --pool --episodes "$episodes" --seed "$eval_seed" --detection-scale "$scale" --threads "$(nproc)" \
      | tail -n +3
    best=()
    for seed in $seeds; do
      f="$(run_dir "$name" "$seed")/best.pt"
      [ -f "$f" ] && best+=(--checkpoint "$f")
    done
    if [ ${#best[@]} -gt 0 ]; then
      echo
      echo "best.pt of each seed (the periodic evaluation's choice, on the same evaluation episodes):"
      echo
      "$desac" eval "${best[@]}" --pool --episodes "$episodes" --seed "$eval_seed" --detection-scale "$scale" --threads "$(nproc)" \
        | tail -n +3
    fi
    echo
    echo -n "Wall-clock of training + evaluation, per seed (s):"
    for seed in $seeds; do
      f="$(run_dir "$name" "$seed").seconds"
      echo -n " $( [ -f "$f" ] && cat "$f" || echo '(reused run, not timed here)')"
    done
    echo
  done <<< "$variants"

  # Seed-level comparisons: DESAC against each SAC, last checkpoints and best.pt.
  for other in "sac|SAC (twin critics)" "sac1|SAC (one critic, the paper's)"; do
    IFS='|' read -r name label <<< "$other"
    for file in checkpoint.pt best.pt; do
      a=() b=()
      for seed in $seeds; do
        a+=("$(run_dir "$name" "$seed")/$file")
        b+=("$(run_dir desac "$seed")/$file")
      done
      echo
      echo "## DESAC against $label, $file of each seed"
      echo
      "$desac" compare --arm "$label" "${a[@]}" --arm DESAC "${b[@]}" \
        --episodes "$episodes" --seed "$eval_seed" --detection-scale "$scale" --threads "$(nproc)"
    done
  done
} > "$out"

first=${seeds%% *}
"$desac" plot trajectories --checkpoint "$(run_dir sac "$first")/checkpoint.pt" \
  --checkpoint "$(run_dir desac "$first")/checkpoint.pt" --contour-scale "$scale" --out "${figures}trajectories.png"
"$desac" plot uncertainty --checkpoint "$(run_dir desac "$first")/checkpoint.pt" \
  --contour-scale "$scale" --out "${figures}uncertainty.png"
"$desac" plot curves --metrics "$(run_dir sac "$first")/metrics.jsonl" --label SAC \
  --metrics "$(run_dir sac1 "$first")/metrics.jsonl" --label "SAC, one critic" \
  --metrics "$(run_dir desac "$first")/metrics.jsonl" --label DESAC --out "${figures}curves.png"
echo "reproduce: wrote $out and ${figures}*.png"
exit 0
}
