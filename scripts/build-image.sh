#!/usr/bin/env bash
# Builds deploy/Dockerfile into the image `desac` and smoke-tests it: with
# docker where a daemon answers, otherwise with buildah, which needs neither a
# daemon nor a registry (its debian:12 base is made once with debootstrap).
#
#   scripts/build-image.sh [--tag NAME] [--no-smoke]
#
# The smoke test runs, inside the image: desac --version, desac env, and a
# replay, a learner (300 updates) and an actor on 127.0.0.1 until the learner
# is done. Then load the image where it will run (README, "In containers").
set -euo pipefail
cd "$(dirname "$0")/.."

tag=desac smoke=1
while [ $# -gt 0 ]; do
  case "$1" in
    --tag) tag=$2; shift 2 ;;
    --no-smoke) smoke=0; shift ;;
    *) echo "build-image.sh: unknown argument '$1' (see the comment at the top)" >&2; exit 2 ;;
  esac
done

# The whole service in one container, on its loopback.
read -r -d '' smoke_script <<'SH' || true
set -e
desac --version
desac env --episodes 20 > /dev/null
cd /tmp
desac replay --listen 127.0.0.1:50051 --preset fast --min-size 256 --samples-per-insert 32 > replay.log 2>&1 &
replay=$!
desac learner --listen 127.0.0.1:50052 --replay 127.0.0.1:50051 --updates 300 --eval-episodes 10 \
  --out /tmp/run > learner.log 2>&1 &
learner=$!
desac-actor --replay 127.0.0.1:50051 --learner 127.0.0.1:50052 --envs 8 > actor.log 2>&1 &
actor=$!
if ! wait "$learner"; then cat replay.log learner.log actor.log; exit 1; fi
wait "$actor"
kill -TERM "$replay" && wait "$replay"
test -s /tmp/run/checkpoint.pt && test -s /tmp/run/eval.json
echo "smoke: replay, learner and actor trained 300 updates in the image"
SH

if command -v docker >/dev/null 2>&1 && docker info >/dev/null 2>&1; then
  docker build -f deploy/Dockerfile -t "$tag" .
  if [ "$smoke" = 1 ]; then docker run --rm --entrypoint sh "$tag" -c "$smoke_script"; fi
  docker image ls "$tag"
  exit 0
fi

echo "build-image: no docker daemon; building with buildah"
missing=()
for tool in buildah debootstrap; do command -v "$tool" >/dev/null 2>&1 || missing+=("$tool"); done
if [ ${#missing[@]} -gt 0 ]; then
  [ "$(id -u)" -eq 0 ] || { echo "build-image: install ${missing[*]} (as root) first" >&2; exit 1; }
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
if ! buildah inspect --type image debian:12 >/dev/null 2>&1; then
  echo "build-image: making the debian:12 base with debootstrap (once)"
  root=$(mktemp -d)
  trap 'rm -rf "$root"' EXIT
  debootstrap --variant=minbase bookworm "$root" http://deb.debian.org/debian >/dev/null
  base=$(buildah from scratch)
  buildah copy "$base" "$root" / >/dev/null
  buildah commit --rm "$base" debian:12 >/dev/null
fi
buildah bud --pull=never --isolation chroot -f deploy/Dockerfile -t "$tag" .
if [ "$smoke" = 1 ]; then
  ctr=$(buildah from --pull=never "$tag")
  buildah run --isolation chroot "$ctr" -- sh -c "$smoke_script" || { buildah rm "$ctr" >/dev/null; exit 1; }
  buildah rm "$ctr" >/dev/null
fi
buildah images "$tag"
