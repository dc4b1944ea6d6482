#!/usr/bin/env bash
# The study of docs/results/PLAN.md: find the radar setting where the
# one-critic SAC is detected as often as the paper's SAC (the sweep), then
# compare DESAC with both SACs there on ten fresh seeds (the primary comparison).
#
#   scripts/regime.sh sweep   [--jobs 2] [--only "hidden t160 ..."]  # train the sweep's runs
#   scripts/regime.sh sweep-report                                    # docs/results/regime-sweep.md
#   scripts/regime.sh primary SETTING [--jobs 2] [--only "desac sac1 sac"]
#   scripts/regime.sh primary-report SETTING                          # docs/results/regime-primary.{md,json}
#   scripts/regime.sh select        # the setting PLAN.md's rule picks from regime-sweep.json
#   scripts/regime.sh then-primary  # sweep-report, select, then primary there
#
# Runs go to runs/regime/SETTING/ARM-seedS; a run whose eval.json exists is
# reused and an interrupted one continues from its checkpoint, so a command
# can be rerun after a stop. DESAC=path/to/desac runs another copy of the
# binary (so a rebuild cannot replace it under running jobs).
# The body is one block, read whole before it runs.
{
set -euo pipefail
cd "$(dirname "$0")/.."
desac=${DESAC:-build/bin/desac}

# The settings of the sweep, in PLAN.md's order: name|flags.
settings="hidden|--hide-radar-distance
t160|--time-limit 160
turn3|--turn-rate-deg 3
turn2|--turn-rate-deg 2
turn1.5|--turn-rate-deg 1.5
turn1|--turn-rate-deg 1
default|
turn0.5|--turn-rate-deg 0.5
turn0.35|--turn-rate-deg 0.35"
arms="sac1|--algo sac --critics 1
sac|--algo sac
desac|--algo desac"
sweep_seeds="1 2 3 4 5" primary_seeds="11 12 13 14 15 16 17 18 19 20"
sweep_eval_seed=7000000 primary_eval_seed=8000000 episodes=1000 scale=9

flags_of() { grep "^$1|" <<< "$2" | cut -d'|' -f2-; }

train() {  # setting arm seed
  local dir="runs/regime/$1/$2-seed$3"
  if [ -f "$dir/eval.json" ]; then echo "regime: reusing $dir"; return; fi
  mkdir -p "$(dirname "$dir")"
  echo "regime: training $dir"
  # shellcheck disable=SC2046
  /usr/bin/time -f "%e" -o "$dir.seconds" "$desac" train $(flags_of "$2" "$arms") $(flags_of "$1" "$settings") \
    --preset fast --seed "$3" --threads 1 --out "$dir" --resume-if-exists >> "$dir.log" 2>&1 ||
    { touch "$dir.failed"; echo "regime: $dir failed, see $dir.log" >&2; }
}

run_all() {  # jobs "setting arm seed" lines
  local jobs=$1
  while read -r setting arm seed; do
    [ -n "$setting" ] || continue
    train "$setting" "$arm" "$seed" &
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  done <<< "$2"
  wait
}

checkpoints() {  # setting arm seeds file
  for s in $3; do echo "runs/regime/$1/$2-seed$s/$4"; done
}

# --jobs N and --only "LIST" of the training modes, into $jobs and $only.
parse_run_flags() {  # mode args...
  local mode=$1; shift
  while [ $# -gt 0 ]; do
    case "$1" in
      --jobs) jobs=$2; shift 2 ;;
      --only) only=$2; shift 2 ;;
      *) echo "regime.sh $mode: unknown argument '$1'" >&2; exit 2 ;;
    esac
  done
}

mode=${1:-}
[ $# -gt 0 ] && shift
case "$mode" in
  sweep)
    jobs=2 only=$(cut -d'|' -f1 <<< "$settings" | tr '\n' ' ')
    parse_run_flags sweep "$@"
    list=""
    for setting in $only; do
      grep -q "^$setting|" <<< "$settings" || { echo "regime.sh: no setting '$setting'" >&2; exit 2; }
      for seed in $sweep_seeds; do list+="$setting sac1 $seed"$'\n'; done
    done
    run_all "$jobs" "$list"
    ;;
  sweep-report)
    out=docs/results/regime-sweep.md
    {
      echo "# The regime sweep: one-critic SAC, fast preset, five seeds a setting"
      echo
      echo "Made by \`scripts/regime.sh sweep-report\` on $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), $(date -u +%F)."
      echo "Last checkpoints, $episodes episodes each at detection scale $scale in the setting trained in,"
      echo "evaluation seed $sweep_eval_seed (unseen by training). The plan: docs/results/PLAN.md."
      echo
      echo "[" > "${out%.md}.json"
      echo "| setting | flags | detection per seed | mean over seeds | pooled [95% Wilson] | timeout rate, pooled | mean closest approach (nmi), pooled | closest < 6 / 6.5 / 7 nmi | training s per run |"
      echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
      while IFS='|' read -r setting flags; do
        args=() secs=()
        for s in $sweep_seeds; do
          f="runs/regime/$setting/sac1-seed$s/checkpoint.pt"
          [ -f "runs/regime/$setting/sac1-seed$s/eval.json" ] && args+=(--checkpoint "$f")
          [ -f "runs/regime/$setting/sac1-seed$s.seconds" ] && secs+=("$(cat "runs/regime/$setting/sac1-seed$s.seconds")")
        done
        if [ ${#args[@]} -eq 0 ]; then echo "| $setting | \`$flags\` | not run | | | | | | |"; continue; fi
        "$desac" eval "${args[@]}" --pool --json --episodes "$episodes" --seed "$sweep_eval_seed" \
          --detection-scale "$scale" --threads "$(nproc)" > "runs/regime/$setting.eval.json"
        jq -c --arg s "$setting" '(if type == "array" then . else [.] end) | map(select(.checkpoint != "pooled")) |
          {setting: $s, seeds: length, detection_per_seed: map(.detection_probability),
           detection_mean: (map(.detection_probability) | add / length)}' "runs/regime/$setting.eval.json" |
          sed 's/$/,/' >> "${out%.md}.json"
        jq -r --arg s "$setting" --arg f "$flags" --arg t "${secs[*]}" '
            (if type == "array" then . else [.] end) as $all | ($all | map(select(.checkpoint != "pooled"))) as $seeds | ($all | map(select(.checkpoint == "pooled"))[0] // $seeds[0]) as $p |
            "| \($s) | `\($f)` | \($seeds | map(.detection_probability * 1000 | round / 1000 | tostring) | join(", ")) | \($seeds | map(.detection_probability) | add / length * 1000 | round / 1000) | \($p.detection_probability * 1000 | round / 1000) [\($p.detection_ci95[0] * 1000 | round / 1000), \($p.detection_ci95[1] * 1000 | round / 1000)] | \($p.timeout_rate * 1000 | round / 1000) | \($p.closest_approach.mean * 100 | round / 100) | \($p.closest_approach.share_below["6"] * 1000 | round / 1000) / \($p.closest_approach.share_below["6.5"] * 1000 | round / 1000) / \($p.closest_approach.share_below["7"] * 1000 | round / 1000) | \($t) |"' "runs/regime/$setting.eval.json"
      done <<< "$settings"
    } > "$out"
    sed -i '$ s/,$//' "${out%.md}.json"
    echo "]" >> "${out%.md}.json"
    echo "regime: wrote $out and ${out%.md}.json"
    ;;
  select)
    # PLAN.md: of the settings with five seeds, the one whose mean lies in
    # [0.15, 0.35], nearest 0.247 if several; else the nearest 0.247 of all.
    jq -r 'map(select(.seeds == 5)) | (map(select(.detection_mean >= 0.15 and .detection_mean <= 0.35)) as $in |
      (if ($in | length) > 0 then $in else . end) | min_by((.detection_mean - 0.247) | fabs) | .setting)' \
      docs/results/regime-sweep.json
    ;;
  then-primary)
    # A checkout without the sweep's runs keeps the committed sweep (and its choice).
    if [ "$(ls runs/regime/*/sac1-seed[1-5]/eval.json 2>/dev/null | wc -l)" -ge "$(( $(wc -l <<< "$settings") * 5 ))" ]; then
      "$0" sweep-report
    fi
    setting=$("$0" select)
    echo "regime: the primary comparison runs in setting $setting"
    "$0" primary "$setting" "$@"
    ;;
  primary)
    setting=${1:?"regime.sh primary SETTING"}; shift
    grep -q "^$setting|" <<< "$settings" || { echo "regime.sh: no setting '$setting'" >&2; exit 2; }
    jobs=2 only="desac sac1 sac"
    parse_run_flags primary "$@"
    list=""
    for seed in $primary_seeds; do
      for arm in $only; do list+="$setting $arm $seed"$'\n'; done
    done
    run_all "$jobs" "$list"
    ;;
  primary-report)
    setting=${1:?"regime.sh primary-report SETTING"}
    out=docs/results/regime-primary.md json=docs/results/regime-primary.json
    rm -f "$json.part"
    {
      echo "# The primary comparison in setting $setting: DESAC against both SACs, ten seeds each"
      echo
      echo "Made by \`scripts/regime.sh primary-report $setting\` on $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), $(date -u +%F)."
      echo "The plan it answers: docs/results/PLAN.md. Seeds $primary_seeds; $episodes episodes per checkpoint at"
      echo "detection scale $scale, evaluation seed $primary_eval_seed (unseen by training)."
      # The per-seed values of each table also as JSON, beside the Markdown.
      three_arms() {  # file, then compare's extra flags
        local file=$1
        shift
        # shellcheck disable=SC2046
        "$desac" compare --arm DESAC $(checkpoints "$setting" desac "$primary_seeds" "$file") \
          --arm "one-critic SAC" $(checkpoints "$setting" sac1 "$primary_seeds" "$file") \
          --arm "twin SAC" $(checkpoints "$setting" sac "$primary_seeds" "$file") \
          --against DESAC --episodes "$episodes" --seed "$primary_eval_seed" --detection-scale "$scale" \
          --threads "$(nproc)" "$@"
      }
      for table in "checkpoint.pt|the primary endpoint|" "best.pt|exploratory|" \
                   "checkpoint.pt|exploratory: the stochastic policy|--stochastic"; do
        IFS='|' read -r file what flags <<< "$table"
        echo
        echo "## $file of each seed ($what)"
        echo
        # shellcheck disable=SC2086
        three_arms "$file" $flags
        # shellcheck disable=SC2086
        three_arms "$file" $flags --json | jq -c --arg table "$file ($what)" '{table: $table} + .' >> "$json.part"
      done
      echo
      echo "## Twin against one-critic SAC, last checkpoints (exploratory)"
      echo
      # shellcheck disable=SC2046
      "$desac" compare --arm "one-critic SAC" $(checkpoints "$setting" sac1 "$primary_seeds" checkpoint.pt) \
        --arm "twin SAC" $(checkpoints "$setting" sac "$primary_seeds" checkpoint.pt) \
        --episodes "$episodes" --seed "$primary_eval_seed" --detection-scale "$scale" --threads "$(nproc)"
      echo
      echo -n "Training wall-clock per run (s):"
      for arm in desac sac1 sac; do
        echo -n " $arm"
        for s in $primary_seeds; do
          f="runs/regime/$setting/$arm-seed$s.seconds"
          echo -n " $( [ -f "$f" ] && cat "$f" || echo -)"
        done
        echo -n ";"
      done
      echo
    } > "$out"
    jq -s . "$json.part" > "$json" && rm "$json.part"
    echo "regime: wrote $out and $json"
    ;;
  *)
    echo "regime.sh: expected sweep, sweep-report, primary SETTING or primary-report SETTING (see the comment at the top)" >&2
    exit 2
    ;;
esac
exit 0
}
