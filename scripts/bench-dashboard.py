#!/usr/bin/env python3
"""The learner's update rate with and without a browser watching the dashboard.

    scripts/bench-dashboard.py [--desac build/bin/desac] [--updates 10000] [--pairs 3] [--skip-seconds 10] [--poller]

Runs `desac train --updates U --dashboard-listen` in pairs, one watched and one
not, in alternating order. Watched by headless Chromium holding the page open
on the same machine (its own CPU time competes with the trainer's), or, with
--poller, by a small client making the page's requests (status and new rows
every second, the two figures every 10 s): the learner's cost of serving a
browser that runs elsewhere. the rate of a run is the updates between its first metrics
row after --skip-seconds of training (the browser is up and has drawn the page
by then) and its last, over the seconds between them. Prints each run, the mean ratio (watched /
unwatched) with a 95% t interval over the pairs, and a Markdown row for
docs/BENCHMARKS.md.

    scripts/bench-dashboard.py --serve-cost RUN_DIR [--seconds 60]

measures what serving a watching page costs in CPU time, which the paired
runs above cannot resolve below their run-to-run noise: `desac dashboard`
serves a copy of a finished run, the page's requests come for --seconds, and
the run's checkpoint is touched every 25 s (a fast-preset run writes one every
5,000 updates, about that often), so its figures are recomputed as a live
run's are; the answer is the dashboard process's CPU seconds per second
watched, and that over the 2 cores as the most the learner can lose.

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
import threading
import time

CHROMIUM = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# Two-sided 95% Student t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def poll_like_the_page(port, stop, run=""):
    """The page's requests: status and new rows every second, the figures every 10 s."""
    import urllib.request
    after, figures_at = 0, 0.0
    query = f"run={run}&" if run else ""
    while not stop.wait(1.0):
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/api/status?{query}").read()
            after = json.loads(urllib.request.urlopen(
                f"http://127.0.0.1:{port}/api/metrics?{query}after={after}").read())["total"]
            if time.monotonic() - figures_at >= 10:
                figures_at = time.monotonic()
                for figure in ("trajectories", "uncertainty"):
                    try:
                        urllib.request.urlopen(f"http://127.0.0.1:{port}/api/figures/{figure}?{query}").read()
                    except OSError:
                        pass  # none before the first checkpoint
        except OSError:
            return  # the run ended


def run(desac, updates, watched, work, index, skip_seconds, use_poller):
    out = os.path.join(work, f"run{index}")
    log_path = os.path.join(work, f"run{index}.log")
    with open(log_path, "w") as log:
        train = subprocess.Popen([desac, "train", "--seed", "1", "--updates", str(updates), "--eval-every", "0", "--eval-episodes", "10",
                                  "--out", out, "--dashboard-listen", "127.0.0.1:0"], stdout=log,
                                 stderr=subprocess.STDOUT)
        browser = poller = None
        if watched:
            port = None
            while port is None and train.poll() is None:
                m = re.search(r"dashboard on http://127\.0\.0\.1:(\d+)/", open(log_path).read())
                port = int(m.group(1)) if m else None
                time.sleep(0.05)
            if use_poller:
                stop = threading.Event()
                poller = threading.Thread(target=poll_like_the_page, args=(port, stop))
                poller.start()
            else:
                browser = subprocess.Popen([*CHROMIUM, f"--user-data-dir={work}/profile{index}",
                                            f"http://127.0.0.1:{port}/"], stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL)
        code = train.wait()
        if browser is not None:
            browser.terminate()
            browser.wait()
        if poller is not None:
            stop.set()
            poller.join()
    if code != 0:
        raise SystemExit(f"bench-dashboard: desac train exited {code}; see {log_path}")
    with open(os.path.join(out, "metrics.jsonl")) as f:
        rows = [json.loads(l) for l in f if '"kind"' not in l]
    first = next(r for r in rows if r["seconds"] >= skip_seconds)
    last = rows[-1]
    return (last["update"] - first["update"]) / (last["seconds"] - first["seconds"])


def cpu_seconds(pid):
    """User and system CPU time of a process, all its threads."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def serve_cost(desac, work, run_dir, seconds):
    runs = os.path.join(work, "served")
    shutil.copytree(run_dir, os.path.join(runs, "run"))
    checkpoint = os.path.join(runs, "run", "checkpoint.pt")
    served = subprocess.Popen([desac, "dashboard", "--runs", runs, "--listen", "127.0.0.1:0"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    port = int(re.search(r":(\d+)/", served.stdout.readline()).group(1))
    stop = threading.Event()
    start_cpu, started = cpu_seconds(served.pid), time.monotonic()
    poller = threading.Thread(target=poll_like_the_page, args=(port, stop, "run"))
    poller.start()
    touched = 0
    while time.monotonic() - started < seconds:
        time.sleep(0.5)
        if time.monotonic() - started >= 25 * (touched + 1):
            touched += 1
            os.utime(checkpoint)  # a new checkpoint: the figures are drawn again
    stop.set()
    poller.join()
    used = cpu_seconds(served.pid) - start_cpu
    elapsed = time.monotonic() - started
    served.terminate()
    served.wait()
    cores = os.cpu_count()
    print(f"serving a watching page: {used:.2f} CPU s in {elapsed:.0f} s ({1000 * used / elapsed:.1f} ms a second, "
          f"{touched + 1} figure recomputations), {100 * used / elapsed / cores:.2f}% of the {cores} cores")


def history(desac, work):
    import random
    import urllib.request
    rng = random.Random(1)
    baseline = None
    for every in (100_000, 1000, 100):  # the first, 10 rows, is the baseline: Chromium's own start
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
        body = urllib.request.urlopen(f"http://127.0.0.1:{port}/api/metrics?run=paper-1M-every{every}").read()
        answer_ms = 1000 * (time.monotonic() - started)
        started = time.monotonic()
        dom = subprocess.run([*CHROMIUM, f"--user-data-dir={work}/profile-history{every}", "--virtual-time-budget=1500",
                              "--dump-dom", f"http://127.0.0.1:{port}/"], capture_output=True, text=True).stdout
        wall_ms = 1000 * (time.monotonic() - started)
        served.terminate()
        served.wait()
        drawn = re.search(r'data-first-draw-ms="(\d+)"', dom)
        check = "drawn" if drawn and 'data-points="' in dom else "NOT drawn"
        if baseline is None:
            baseline = wall_ms
            print(f"baseline: Chromium loads a 10-row run's page in {wall_ms:.0f} ms (its own start included)")
            continue
        print(f"| 1M updates, a row every {every} ({rows} rows) | /api/metrics {answer_ms:.0f} ms, "
              f"{len(body) // 1024} KiB | page {check}, Chromium {wall_ms:.0f} ms, {wall_ms - baseline:+.0f} ms "
              f"against the 10-row page |")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--history", action="store_true", help="time the load of a 1M-update run's history instead")
    p.add_argument("--serve-cost", metavar="RUN_DIR", help="measure the CPU time of serving a watching page instead")
    p.add_argument("--seconds", type=float, default=60.0, help="how long --serve-cost watches")
    p.add_argument("--desac", default="build/bin/desac")
    p.add_argument("--updates", type=int, default=10000)
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--skip-seconds", type=float, default=10.0)
    p.add_argument("--poller", action="store_true", help="watch with the page's requests instead of a browser")
    args = p.parse_args()
    work = tempfile.mkdtemp(prefix="desac-bench-dashboard-")
    if args.serve_cost:
        serve_cost(args.desac, work, args.serve_cost, args.seconds)
        shutil.rmtree(work)
        return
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
            rates[watched] = run(args.desac, args.updates, watched, work, 2 * pair + k, args.skip_seconds, args.poller)
        ratios.append(rates[True] / rates[False])
        print(f"pair {pair + 1}: watched {rates[True]:.1f} upd/s, unwatched {rates[False]:.1f} upd/s, "
              f"ratio {ratios[-1]:.4f}")
    mean = statistics.mean(ratios)
    half = T95[len(ratios) - 1] * statistics.stdev(ratios) / math.sqrt(len(ratios)) if len(ratios) > 1 else math.nan
    print(f"watched / unwatched update rate: {mean:.4f} (95% t interval {mean - half:.4f} .. {mean + half:.4f}, "
          f"{len(ratios)} pairs of {args.updates} updates, {time.monotonic() - started:.0f} s)")
    watcher = "the page's requests" if args.poller else "headless Chromium on the same 2 cores"
    print(f"| learner update rate, watched by {watcher} / not watched | {mean:.3f} "
          f"[{mean - half:.3f}, {mean + half:.3f}] | {len(ratios)} pairs x {args.updates} updates |")
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
