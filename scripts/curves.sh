#!/usr/bin/env bash
# The learning-curve study of docs/results/PLAN.md ("Safety while training"):
# DESAC, one-critic SAC and twin SAC on seeds 21-30, a checkpoint kept every
# 2,500 updates, each flown on the same 1,000 fresh episodes, deterministic
# and stochastic.
#
#   scripts/curves.sh run [--jobs 1] [--only "default turn1.5"]  # train, then fly every kept checkpoint
#   scripts/curves.sh collect   # docs/results/curves/SETTING.json: every run's per-checkpoint values
#   scripts/curves.sh report    # the plan's endpoints of each collected setting (desac endpoint):
#                               # SETTING.endpoints.{md,json} and SETTING.png beside it
#
# Runs go to runs/curves/SETTING/ARM-seedS, in seed order with the three arms
# of a seed one after the other (a stop leaves balanced arms); a run whose
# curve.json exists is reused, an interrupted one continues from its
# checkpoint. DESAC=path/to/desac runs another copy of the binary (the study
# runs on one recorded commit: copy build/bin/desac before rebuilding).
# The body is one block, read whole before it runs.
{
set -euo pipefail
cd "$(dirname "$0")/.."
desac=${DESAC:-build/bin/desac}

settings="default|
turn1.5|--turn-rate-deg 1.5"
arms="desac|--algo desac
sac1|--algo sac --critics 1
sac|--algo sac"
seeds="21 22 23 24 25 26 27 28 29 30"
eval_seed=10000000 episodes=1000 scale=9

flags_of() { grep "^$1|" <<< "$2" | cut -d'|' -f2-; }

# Trains one run, then flies each kept checkpoint both ways into curve.json.
run_one() {  # setting arm seed
  local dir="runs/curves/$1/$2-seed$3"
  if [ -f "$dir/curve.json" ]; then echo "curves: reusing $dir"; return; fi
  mkdir -p "$(dirname "$dir")"
  echo "curves: training $dir"
  # shellcheck disable=SC2046
  /usr/bin/time -f "%e" -o "$dir.seconds" "$desac" train $(flags_of "$2" "$arms") $(flags_of "$1" "$settings") \
    --preset fast --seed "$3" --threads 1 --checkpoint-every 2500 --keep-checkpoints \
    --out "$dir" --resume-if-exists >> "$dir.log" 2>&1 ||
    { touch "$dir.failed"; echo "curves: $dir failed, see $dir.log" >&2; return; }
  local args=()
  for f in "$dir"/checkpoints/update-*.pt; do args+=(--checkpoint "$f"); done
  for mode in deterministic stochastic; do
    local extra=()
    [ "$mode" = stochastic ] && extra=(--stochastic)
    "$desac" eval "${args[@]}" "${extra[@]}" --json --episodes "$episodes" --seed "$eval_seed" \
      --detection-scale "$scale" --threads 1 > "$dir/curve-$mode.json"
  done
  jq -n --slurpfile d "$dir/curve-deterministic.json" --slurpfile s "$dir/curve-stochastic.json" \
    '[$d[0], $s[0]] | map(if type == "array" then . else [.] end) |
     [.[0], .[1]] as [$det, $sto] | [range($det | length)] | map(
       {update: ($det[.].checkpoint | capture("update-(?<u>[0-9]+)\\.pt$").u | tonumber),
        deterministic: ($det[.] | {detection_probability, return_mean, timeout_rate}),
        stochastic: ($sto[.] | {detection_probability, return_mean, timeout_rate})})' > "$dir/curve.json"
}

mode=${1:-}
[ $# -gt 0 ] && shift
case "$mode" in
  run)
    jobs=1 only=$(cut -d'|' -f1 <<< "$settings" | tr '\n' ' ')
    while [ $# -gt 0 ]; do
      case "$1" in
        --jobs) jobs=$2; shift 2 ;;
        --only) only=$2; shift 2 ;;
        *) echo "curves.sh run: unknown argument '$1'" >&2; exit 2 ;;
      esac
    done
    for setting in $only; do
      grep -q "^$setting|" <<< "$settings" || { echo "curves.sh: no setting '$setting'" >&2; exit 2; }
      for seed in $seeds; do
        for arm in $(cut -d'|' -f1 <<< "$arms"); do
          run_one "$setting" "$arm" "$seed" &
          while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
        done
      done
    done
    wait
    ;;
  collect)
    mkdir -p docs/results/curves
    while IFS='|' read -r setting _; do
      files=(runs/curves/"$setting"/*-seed*/curve.json)
      [ -f "${files[0]}" ] || continue
      for f in "${files[@]}"; do
        run=$(basename "$(dirname "$f")")
        jq -c --arg arm "${run%-seed*}" --argjson seed "${run##*-seed}" \
          --slurpfile config "$(dirname "$f")/config.json" \
          '{arm: $arm, seed: $seed, provenance: $config[0].provenance, checkpoints: .}' "$f"
      done | jq -s 'sort_by(.arm, .seed)' > "docs/results/curves/$setting.json"
      echo "curves: wrote docs/results/curves/$setting.json (${#files[@]} runs)"
    done <<< "$settings"
    ;;
  report)
    # The plan's endpoints: detection over updates 25,000-50,000 deterministic
    # (primary in the default setting) and stochastic, the return over the same
    # window, the last checkpoint's detection.
    endpoints="deterministic detection|--policy deterministic --measure detection_probability
stochastic detection|--policy stochastic --measure detection_probability
deterministic return|--policy deterministic --measure return_mean
last checkpoint's deterministic detection|--policy deterministic --measure detection_probability --from 50000"
    for file in docs/results/curves/*.json; do
      case "$file" in *.endpoints.json) continue ;; esac
      setting=$(basename "$file" .json) out=docs/results/curves/$setting
      "$desac" endpoint "$file" --figure "$out.png" > /dev/null
      {
        echo "# Learning-curve endpoints: $setting setting"
        echo
        echo "Written by \`scripts/curves.sh report\` from \`$file\` (docs/results/PLAN.md, Plan 2)."
        while IFS='|' read -r name flags; do
          echo
          echo "## $name"
          echo
          # shellcheck disable=SC2086
          "$desac" endpoint "$file" $flags | tail -n +3
        done <<< "$endpoints"
      } > "$out.endpoints.md"
      while IFS='|' read -r name flags; do
        # shellcheck disable=SC2086
        "$desac" endpoint "$file" $flags --json | jq -c --arg name "$name" '{endpoint: $name} + .'
      done <<< "$endpoints" | jq -s . > "$out.endpoints.json"
      echo "curves: wrote $out.endpoints.md, $out.endpoints.json and $out.png"
    done
    ;;
  *)
    sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
    ;;
esac
exit 0
}
