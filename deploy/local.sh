#!/usr/bin/env bash
# Runs the distributed service on this host, on loopback: one replay server,
# one learner and M actors, each its own process.
#
#   deploy/local.sh up [--actors M] [--algo desac|sac] [--preset fast|paper] [--seed S] [--tls]
#                      [--envs K] [--run-dir DIR] [--replay-arg ARG]... [--actor-arg ARG]...
#                      [-- EXTRA LEARNER FLAGS...]
#   deploy/local.sh status [--run-dir DIR] [--json]
#   deploy/local.sh down [--run-dir DIR]
#
# `up` prints the replay's and the learner's addresses (127.0.0.1:PORT) and
# writes pids, logs and the addresses under the run directory (default
# runs/local); the learner's checkpoints and metrics go to DIR/learner/.
# `down` sends SIGTERM to every process (actors first) and waits for each;
# whatever is still there after 30 s gets SIGKILL. DESAC=path picks the binary.
# Every call carries a shared token: `up` makes DIR/token (readable by you
# only) unless it exists, and every process (and `status`) reads it. With
# --tls, every call is also encrypted and both ends show certificates (mTLS):
# `up` makes a throwaway CA and one certificate under DIR/tls
# (deploy/make-tls.sh) unless they exist.
set -euo pipefail
cd "$(dirname "$0")/.."

desac=${DESAC:-build/bin/desac}
actor_binary=$(dirname "$desac")/desac-actor    # `desac actor` without LibTorch
replay_binary=$(dirname "$desac")/desac-replay  # `desac replay` without LibTorch
command=${1:-}
[ $# -gt 0 ] && shift
actors=2 algo=desac preset=fast seed=1 envs=16 run_dir=runs/local json= tls=0
learner_extra=() replay_extra=() actor_extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --actors) actors=$2; shift 2 ;;
    --algo) algo=$2; shift 2 ;;
    --preset) preset=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --envs) envs=$2; shift 2 ;;
    --run-dir) run_dir=$2; shift 2 ;;
    --json) json=--json; shift ;;
    --tls) tls=1; shift ;;
    --replay-arg) replay_extra+=("$2"); shift 2 ;;
    --actor-arg) actor_extra+=("$2"); shift 2 ;;
    --) shift; learner_extra=("$@"); break ;;
    *) echo "local.sh: unknown argument '$1' (see the comment at the top of deploy/local.sh)" >&2; exit 2 ;;
  esac
done
token=$run_dir/token
# Sets flags=(...): a client's, or a server's, for this run's token and TLS files.
security_flags() {  # client|server
  flags=(--token-file "$token")
  if [ -f "$run_dir/tls/enabled" ]; then
    flags+=(--tls-ca "$run_dir/tls/ca.pem" --tls-cert "$run_dir/tls/cert.pem" --tls-key "$run_dir/tls/key.pem")
    if [ "$1" = server ]; then flags+=(--mtls); fi
  fi
}

# Waits until a server's log names the address it bound; prints it.
address_of() {  # log pid
  for _ in $(seq 300); do
    if a=$(grep -o -m1 'listening on 127\.0\.0\.1:[0-9]*' "$1" 2>/dev/null); then echo "${a#listening on }"; return; fi
    running "$2" || { echo "local.sh: $(basename "$1" .log) exited; see $1" >&2; tail -n 3 "$1" >&2; return 1; }
    sleep 0.1
  done
  echo "local.sh: no address in $1 after 30 s" >&2
  return 1
}

start() {  # name command...
  local name=$1; shift
  "$@" > "$run_dir/logs/$name.log" 2>&1 &
  echo $! > "$run_dir/pids/$name.pid"
}

# Whether a pid runs (a zombie whose parent has not reaped it does not count).
running() { [ -r "/proc/$1/stat" ] && [ "$(cut -d' ' -f3 "/proc/$1/stat" 2>/dev/null)" != Z ]; }
alive() { [ -f "$1" ] && running "$(cat "$1")"; }

# SIGTERM to every process of the run (actors first, so that nothing is left
# writing to a stopped replay), SIGKILL to whatever is there 30 s later.
stop_all() {
  for group in "actor*" learner replay; do
    pids=()
    for p in "$run_dir"/pids/$group.pid; do
      [ -f "$p" ] && alive "$p" && { pids+=("$(cat "$p")"); kill -TERM "$(cat "$p")"; }
    done
    # One 30 s grace period for the whole group; a process that is gone by
    # the time SIGKILL would be sent (kill fails) did stop in time.
    deadline=$((SECONDS + 30))
    for pid in "${pids[@]}"; do
      while running "$pid" && [ "$SECONDS" -lt "$deadline" ]; do sleep 0.1; done
      if running "$pid" && kill -KILL "$pid" 2>/dev/null; then
        echo "local.sh: pid $pid ignored SIGTERM for 30 s; SIGKILL" >&2
      fi
    done
  done
  rm -f "$run_dir"/pids/*.pid
}

case "$command" in
  up)
    [ -x "$desac" ] || { echo "local.sh: no binary at $desac (run scripts/build.sh)" >&2; exit 1; }
    if compgen -G "$run_dir/pids/*.pid" > /dev/null; then
      for p in "$run_dir"/pids/*.pid; do
        if alive "$p"; then echo "local.sh: $run_dir is running ($(basename "$p" .pid)); use down first" >&2; exit 1; fi
      done
    fi
    rm -rf "$run_dir/pids" "$run_dir/logs"
    mkdir -p "$run_dir/pids" "$run_dir/logs"
    # A process that fails to start stops the ones started before it.
    trap 'echo "local.sh: up failed; stopping what it started" >&2; stop_all' EXIT
    if [ ! -s "$token" ]; then
      (umask 077; od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > "$token")
    fi
    rm -f "$run_dir/tls/enabled"
    if [ "$tls" = 1 ]; then
      deploy/make-tls.sh "$run_dir/tls"
      touch "$run_dir/tls/enabled"
    fi
    security_flags server; server_flags=("${flags[@]}")
    security_flags client; client_flags=("${flags[@]}")
    start replay "$replay_binary" --listen 127.0.0.1:0 --preset "$preset" --seed "$seed" "${server_flags[@]}" \
      "${replay_extra[@]}"
    replay=$(address_of "$run_dir/logs/replay.log" "$(cat "$run_dir/pids/replay.pid")")
    start learner "$desac" learner --listen 127.0.0.1:0 --replay "$replay" --algo "$algo" --preset "$preset" \
      --seed "$seed" --out "$run_dir/learner" "${server_flags[@]}" "${learner_extra[@]}"
    learner=$(address_of "$run_dir/logs/learner.log" "$(cat "$run_dir/pids/learner.pid")")
    for ((i = 0; i < actors; i++)); do
      start "actor$i" "$actor_binary" --replay "$replay" --learner "$learner" --id "$i" --envs "$envs" --seed "$seed" \
        "${client_flags[@]}" "${actor_extra[@]}"
    done
    trap - EXIT
    echo "replay=$replay" > "$run_dir/addresses"
    echo "learner=$learner" >> "$run_dir/addresses"
    echo "replay  $replay"
    echo "learner $learner"
    echo "$actors actor(s); logs and pids in $run_dir; deploy/local.sh status --run-dir $run_dir"
    ;;
  status)
    [ -f "$run_dir/addresses" ] || { echo "local.sh: nothing started in $run_dir" >&2; exit 1; }
    learner=$(sed -n 's/^learner=//p' "$run_dir/addresses")
    if [ -z "$json" ]; then
      for p in "$run_dir"/pids/*.pid; do
        printf '%-10s pid %-8s %s\n' "$(basename "$p" .pid)" "$(cat "$p")" "$(alive "$p" && echo running || echo stopped)"
      done
    fi
    security_flags client
    "$desac" status --learner "$learner" "${flags[@]}" $json
    ;;
  down)
    compgen -G "$run_dir/pids/*.pid" > /dev/null || { echo "local.sh: nothing started in $run_dir"; exit 0; }
    stop_all
    echo "local.sh: stopped everything in $run_dir"
    ;;
  *)
    echo "usage: deploy/local.sh up|status|down [flags] (see the comment at the top of deploy/local.sh)" >&2
    exit 2
    ;;
esac
