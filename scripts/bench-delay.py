#!/usr/bin/env python3
"""Throughput of the service when its network is slow: one actor and one
learner reaching the replay through fault proxies that delay each byte.

    scripts/bench-delay.py build/bin/desac build/bin/desac-fault-proxy [--delays 0,10,50] [--seconds 15] [--prefetch 4]

For each one-way delay: `desac replay` (no rate limiter, so inserts are not
held back by sampling), a tiny `desac learner` and one `desac actor` (16
environments), each client through its own `desac-fault-proxy --delay-ms D`
(the learner with `--prefetch`);
after a 5 s warm-up, the replay's inserted transitions per second and the
learner's updates per second over --seconds, from `desac status`. Prints a
Markdown table; every process is stopped at the end.
"""
import argparse
import os
import subprocess
import tempfile
import time

from local_processes import status, stop_all, tiny_config, wait_for


def listening(log):
    with open(log) as f:
        for line in f:
            if "listening on " in line:
                return line.split("listening on ", 1)[1].split()[0].rstrip(";")
    return None


def one_delay(desac, proxy, delay_ms, seconds, prefetch, work):
    processes = []

    def start(name, command):
        log = os.path.join(work, f"{name}-{delay_ms}.log")
        with open(log, "w") as out:
            processes.append(subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT))
        address = []
        wait_for(lambda: address.append(listening(log)) or address[-1] is not None, f"{name} to listen",
                 script="bench-delay")
        return address[-1]

    try:
        replay = start("replay", [desac, "replay", "--listen", "127.0.0.1:0", "--samples-per-insert", "0"])
        for_learner = start("proxy-learner", [proxy, "--target", replay, "--delay-ms", str(delay_ms)])
        for_actor = start("proxy-actor", [proxy, "--target", replay, "--delay-ms", str(delay_ms)])
        learner = start("learner", [desac, "learner", "--listen", "127.0.0.1:0", "--replay", for_learner,
                                    "--config", tiny_config(work, updates=100000000), "--out",
                                    os.path.join(work, f"run-{delay_ms}"), "--prefetch", str(prefetch)])
        start_actor = [desac, "actor", "--replay", for_actor, "--learner", learner, "--envs", "16"]
        with open(os.path.join(work, f"actor-{delay_ms}.log"), "w") as out:
            processes.append(subprocess.Popen(start_actor, stdout=out, stderr=subprocess.STDOUT))
        time.sleep(5)  # warm-up: the first weights, the replay past the learner's minimum size

        def sample():
            r, l = status(desac, "--replay", replay), status(desac, "--learner", learner)
            return time.monotonic(), r["inserted"], l["updates"]
        t0, inserted0, updates0 = sample()
        time.sleep(seconds)
        t1, inserted1, updates1 = sample()
        return (inserted1 - inserted0) / (t1 - t0), (updates1 - updates0) / (t1 - t0)
    finally:
        stop_all(processes)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("desac")
    p.add_argument("proxy", help="desac-fault-proxy (built with the tests, in build/bin)")
    p.add_argument("--delays", default="0,10,50", help="one-way delays in ms, comma-separated")
    p.add_argument("--seconds", type=float, default=15.0)
    p.add_argument("--prefetch", type=int, default=4, help="the learner's --prefetch")
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for delay in [int(d) for d in args.delays.split(",")]:
            rows.append((delay, *one_delay(args.desac, args.proxy, delay, args.seconds, args.prefetch, work)))
    base_insert, base_update = rows[0][1], rows[0][2]
    print("| one-way delay (ms) | transitions inserted / s | vs first row | learner updates / s | vs first row |")
    print("| --- | --- | --- | --- | --- |")
    for delay, inserts, updates in rows:
        print(f"| {delay} | {inserts:,.0f} | {inserts / base_insert:.2f} | {updates:,.0f} | {updates / base_update:.2f} |")


if __name__ == "__main__":
    main()
