#!/usr/bin/env bash
# Pendulum-v1 held against published results (docs/results/pendulum.md):
# twin-critic SAC and DESAC, the pendulum preset (20,000 env steps), five seeds
# each, then every last checkpoint flown on 100 common episodes whose seeds no
# training run used.
#
#   scripts/pendulum.sh train [--jobs 2]   # runs/pendulum/ALGO-seedS
#   scripts/pendulum.sh report             # docs/results/pendulum.{md,json}
#
# A run whose eval.json exists is reused; an interrupted one continues from
# its checkpoint. DESAC=path/to/desac runs another copy of the binary.
# The body is one block, read whole before it runs.
{
set -euo pipefail
cd "$(dirname "$0")/.."
desac=${DESAC:-build/bin/desac}
algos="sac desac" seeds="1 2 3 4 5"
eval_seed=5000000 episodes=100

train() {  # algo seed
  local dir="runs/pendulum/$1-seed$2"
  if [ -f "$dir/eval.json" ]; then echo "pendulum: reusing $dir"; return; fi
  mkdir -p runs/pendulum
  echo "pendulum: training $dir"
  /usr/bin/time -f "%e" -o "$dir.seconds" "$desac" train --env pendulum --algo "$1" --seed "$2" --threads 1 \
    --out "$dir" --resume-if-exists >> "$dir.log" 2>&1 ||
    { touch "$dir.failed"; echo "pendulum: $dir failed, see $dir.log" >&2; }
}

case "${1:-}" in
  train)
    jobs=1
    [ "${2:-}" = "--jobs" ] && jobs=$3
    for algo in $algos; do
      for s in $seeds; do
        train "$algo" "$s" &
        while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
      done
    done
    wait
    ;;
  report)
    args=()
    for algo in $algos; do
      args+=(--arm "$algo")
      for s in $seeds; do args+=("runs/pendulum/$algo-seed$s/checkpoint.pt"); done
    done
    out=docs/results/pendulum
    "$desac" compare "${args[@]}" --episodes "$episodes" --seed "$eval_seed" --threads "$(nproc)" --json > "$out.json"
    {
      echo "# Pendulum-v1: SAC and DESAC against rl-baselines3-zoo"
      echo
      echo "Produced by \`scripts/pendulum.sh report\` from the runs of \`scripts/pendulum.sh train\`"
      echo "(\`desac train --env pendulum --algo ALGO --seed S\`, the \`pendulum\` preset: 20,000 updates, one per env"
      echo "step). Each seed's last checkpoint flies $episodes deterministic episodes, evaluation seed $eval_seed"
      echo "(episodes no training run used)."
      echo
      echo "Training seconds per run (one thread, \`/usr/bin/time\`):"
      echo
      echo "| algo | $(tr ' ' '\n' <<< "$seeds" | sed 's/^/seed /' | paste -sd'|' | sed 's/|/ | /g') |"
      echo "| --- |$(for _ in $seeds; do printf ' --- |'; done)"
      for algo in $algos; do
        echo "| $algo |$(for s in $seeds; do printf ' %s |' "$(cat "runs/pendulum/$algo-seed$s.seconds" 2>/dev/null || echo -)"; done)"
      done
      echo
      echo "rl-baselines3-zoo's benchmark.md at the same budget (one run each, 20k steps): SAC -157.0 +- 88.7,"
      echo "TD3 -151.9, DDPG -152.1 (mean +- standard deviation over its evaluation episodes)."
      echo
      "$desac" compare "${args[@]}" --episodes "$episodes" --seed "$eval_seed" --threads "$(nproc)"
    } > "$out.md"
    echo "pendulum: wrote $out.md and $out.json"
    ;;
  *)
    sed -n '2,11p' "$0" >&2
    exit 2
    ;;
esac
exit
}
