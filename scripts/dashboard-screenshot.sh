#!/usr/bin/env bash
# The dashboard's picture in the docs: a fast-preset `desac train` watched in
# headless Chromium after SECONDS of training (default 150: past the first
# curriculum stage change and a few evaluations).
#
#   scripts/dashboard-screenshot.sh [SECONDS] [OUT.png]   (default docs/dashboard.png)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-150}
png=${2:-docs/dashboard.png}
work=$(mktemp -d)
trap 'kill "$train" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"' EXIT
build/bin/desac train --seed 1 --out "$work/fast-seed1" --dashboard-listen 127.0.0.1:0 >"$work/train.log" 2>&1 &
train=$!
sleep "$seconds"
port=$(grep -o 'dashboard on http://127.0.0.1:[0-9]*' "$work/train.log" | grep -o '[0-9]*$')
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking \
  --disable-component-update --disable-sync --user-data-dir="$work/profile" --window-size=1400,1250 \
  --hide-scrollbars --virtual-time-budget=4000 --screenshot="$png" "http://127.0.0.1:$port/" 2>/dev/null
echo "dashboard-screenshot: $png after ${seconds} s of training ($(grep -c . "$work/fast-seed1/metrics.jsonl") metrics rows)"
