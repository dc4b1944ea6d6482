#!/usr/bin/env python3
"""The learner's update rate with and without a browser watching the dashboard.

    scripts/bench-dashboard.py [--desac build/bin/desac] [--updates 10000] [--pairs 3] [--skip-seconds 10]

Runs `desac train --updates U --dashboard-listen` in pairs, one with headless
Chromium holding the page open (it polls once a second) and one without, in
alternating order; the rate of a run is the updates between its first metrics
row after --skip-seconds of training (the browser is up and has drawn the page
by then) and its last, over the seconds between them. Prints each run, the mean ratio (watched /
unwatched) with a 95% t interval over the pairs, and a Markdown row for
docs/BENCHMARKS.md.

    scripts/bench-dashboard.py --history

instead times the load of a long run's whole history: synthetic metrics.jsonl
files of the paper preset's 1M updates (a row every 1,000 updates, as the
preset logs, and every 100), served by `desac dashboard`; for each, the
/api/metrics answer's time and size and the page's first full draw in
headless Chromium (performance.now() when the curves first showed).
"""
import argparse
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import tempfile
import time

CHROMIUM = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# Two-sided 95% Student t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def run(desac, updates, watched, work, index, skip_seconds):
    out = os.path.join(work, f"run{index}")
    log_path = os.path.join(work, f"run{index}.log")
    with open(log_path, "w") as log:
        train = subprocess.Popen([desac, "train", "--seed", "1", "--updates", str(updates), "--eval-every", "0", "--eval-episodes", "10",
                                  "--out", out, "--dashboard-listen", "127.0.0.1:0"], stdout=log,
                                 stderr=subprocess.STDOUT)
        browser = None
        if watched:
            port = None
            while port is None and train.poll() is None:
                m = re.search(r"dashboard on http://127\.0\.0\.1:(\d+)/", open(log_path).read())
                port = int(m.group(1)) if m else None
                time.sleep(0.05)
            browser = subprocess.Popen([*CHROMIUM, f"--user-data-dir={work}/profile{index}",
                                        f"http://127.0.0.1:{port}/"], stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL)
        code = train.wait()
        if browser is not None:
            browser.terminate()
            browser.wait()
    if code != 0:
        raise SystemExit(f"bench-dashboard: desac train exited {code}; see {log_path}")
    with open(os.path.join(out, "metrics.jsonl")) as f:
        rows = [json.loads(l) for l in f if '"kind"' not in l]
    first = next(r for r in rows if r["seconds"] >= skip_seconds)
    last = rows[-1]
    return (last["update"] - first["update"]) / (last["seconds"] - first["seconds"])


def history(desac, work):
    import random
    import urllib.request
    rng = random.Random(1)
    for every in (1000, 100):
        runs = os.path.join(work, f"every{every}")
        run_dir = os.path.join(runs, f"paper-1M-every{every}")
        os.makedirs(run_dir)
        with open(os.path.join(run_dir, "metrics.jsonl"), "w") as f:
            for u in range(every, 1_000_001, every):
                row = {"update": u, "env_steps": 16 * u, "episodes": u // 30, "seconds": u / 150,
                       "updates_per_second": 150 + rng.random(), "env_steps_per_second": 600 + rng.random(),
                       "critic_loss": rng.random(), "actor_loss": -rng.random(), "alpha": 0.01 * rng.random(),
                       "epistemic_mean": rng.random(), "aleatoric_mean": rng.random(), "q_mean": rng.random(),
                       "log_pi_mean": -rng.random(), "update_ms": 6 + rng.random(), "policy_lag": 100 * rng.random(),
                       "recent_return_mean": 100 * rng.random(), "recent_detection_rate": rng.random(),
                       "detection_scale": 9.0, "curriculum_stage": 2 if u > 500_000 else (1 if u > 250_000 else 0)}
                f.write(json.dumps(row) + "\n")
                if u % 5000 == 0:
                    f.write(json.dumps({"kind": "eval", "update": u, "return_mean": 100 * rng.random(),
                                        "detection_rate": rng.random(), "episodes": 100}) + "\n")
        rows = sum(1 for _ in open(os.path.join(run_dir, "metrics.jsonl")))
        served = subprocess.Popen([desac, "dashboard", "--runs", runs, "--listen", "127.0.0.1:0"],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        port = int(re.search(r":(\d+)/", served.stdout.readline()).group(1))
        started = time.monotonic()
        body = urllib.request.urlopen(f"http://127.0.0.1:{port}/api/metrics?after=0").read()
        answer_ms = 1000 * (time.monotonic() - started)
        dom = subprocess.run([*CHROMIUM, f"--user-data-dir={work}/profile-history{every}", "--virtual-time-budget=10000",
                              "--dump-dom", f"http://127.0.0.1:{port}/"], capture_output=True, text=True).stdout
        served.terminate()
        served.wait()
        drawn = re.search(r'data-first-draw-ms="(\d+)"', dom)
        print(f"| 1M updates, a row every {every} ({rows} rows) | /api/metrics {answer_ms:.0f} ms, {len(body) // 1024} KiB "
              f"| page drawn {drawn.group(1) if drawn else '?'} ms after it began loading |")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--history", action="store_true", help="time the load of a 1M-update run's history instead")
    p.add_argument("--desac", default="build/bin/desac")
    p.add_argument("--updates", type=int, default=10000)
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--skip-seconds", type=float, default=10.0)
    args = p.parse_args()
    work = tempfile.mkdtemp(prefix="desac-bench-dashboard-")
    if args.history:
        history(args.desac, work)
        shutil.rmtree(work)
        return
    ratios = []
    started = time.monotonic()
    for pair in range(args.pairs):
        order = [True, False] if pair % 2 == 0 else [False, True]
        rates = {}
        for k, watched in enumerate(order):
            rates[watched] = run(args.desac, args.updates, watched, work, 2 * pair + k, args.skip_seconds)
        ratios.append(rates[True] / rates[False])
        print(f"pair {pair + 1}: watched {rates[True]:.1f} upd/s, unwatched {rates[False]:.1f} upd/s, "
              f"ratio {ratios[-1]:.4f}")
    mean = statistics.mean(ratios)
    half = T95[len(ratios) - 1] * statistics.stdev(ratios) / math.sqrt(len(ratios)) if len(ratios) > 1 else math.nan
    print(f"watched / unwatched update rate: {mean:.4f} (95% t interval {mean - half:.4f} .. {mean + half:.4f}, "
          f"{len(ratios)} pairs of {args.updates} updates, {time.monotonic() - started:.0f} s)")
    print(f"| learner update rate, a browser on the dashboard / none | {mean:.3f} "
          f"[{mean - half:.3f}, {mean + half:.3f}] | {len(ratios)} pairs x {args.updates} updates |")
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
