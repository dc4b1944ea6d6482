#!/usr/bin/env python3
"""How long an actor started before its servers takes to store its first chunk
once they listen.

    scripts/reconnect-delay.py build/bin/desac [--outage 20] [--runs 1]

Starts `desac actor` on two free loopback ports, waits --outage seconds, then
starts `desac replay` and `desac learner` (a tiny DESAC) there, and prints the
seconds from both "listening" lines to the replay's first inserted transition.
Every process is stopped at the end.
"""
import argparse
import os
import subprocess
import tempfile
import time

from local_processes import free_port, status, stop_all, tiny_config, wait_for


def one_run(desac, outage, work):
    replay, learner = f"127.0.0.1:{free_port()}", f"127.0.0.1:{free_port()}"
    config = tiny_config(work)
    logs = {name: os.path.join(work, name + ".log") for name in ("actor", "replay", "learner")}

    def start(name, args):
        with open(logs[name], "w") as log:
            return subprocess.Popen([desac, *args], stdout=log, stderr=subprocess.STDOUT)

    processes = [start("actor", ["actor", "--replay", replay, "--learner", learner, "--envs", "4"])]
    try:
        time.sleep(outage)  # the outage whose length the reconnect wait should not grow with
        processes.append(start("replay", ["replay", "--listen", replay]))
        processes.append(start("learner", ["learner", "--listen", learner, "--replay", replay, "--config", config,
                                           "--out", os.path.join(work, "run")]))
        wait_for(lambda: all("listening on" in open(logs[n]).read() for n in ("replay", "learner")),
                 "the servers to listen", script="reconnect-delay")
        listening = time.monotonic()

        def stored():
            s = status(desac, "--replay", replay)
            return s is not None and s["inserted"] > 0
        wait_for(stored, "the first stored chunk", script="reconnect-delay")
        return time.monotonic() - listening
    finally:
        stop_all(processes)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("desac")
    p.add_argument("--outage", type=float, default=20.0, help="seconds the actor waits for its servers")
    p.add_argument("--runs", type=int, default=1)
    args = p.parse_args()
    for run in range(args.runs):
        with tempfile.TemporaryDirectory() as work:
            seconds = one_run(args.desac, args.outage, work)
        print(f"run {run + 1}: outage {args.outage:g} s, first chunk stored {seconds:.2f} s after the servers listened")


if __name__ == "__main__":
    main()
