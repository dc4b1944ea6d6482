#!/usr/bin/env python3
"""The Python actor's own cost per vector step: env steps per second of
desac.Actor driving desac.RadarVecEnv and a NumPy Pendulum-v1, and of the
C++ `desac actor` on the built-in radar, each at K = 16 against a running
replay and learner (the learner held before its first update, so it takes
no core), with each environment's step alone timed in the same run. Prints a
Markdown table.

    PYTHONPATH=build/python python3 bench/python_actor_bench.py [--build build] [--seconds 5]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

import desac

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "python", "tests"))
from test_actor import NumpyPendulum  # noqa: E402  (the test's own environment)

K = 16


class Service:
    """A replay that never lets the learner sample (min size above what a run
    inserts) and a learner of `env` waiting on it."""

    def __init__(self, desac_bin, env, directory):
        self.logs = directory
        cap = "2000000"
        self.procs = [self._start(desac_bin, "replay", ["replay", "--env", env, "--listen", "127.0.0.1:0",
                                                        "--capacity", cap, "--min-size", cap,
                                                        "--samples-per-insert", "0"])]
        self.replay = self._address("replay")
        self.procs.append(self._start(desac_bin, "learner", ["learner", "--env", env, "--algo", "sac", "--listen",
                                                             "127.0.0.1:0", "--replay", self.replay, "--out",
                                                             directory + "/run-" + env]))
        self.learner = self._address("learner")

    def _start(self, desac_bin, name, args):
        return subprocess.Popen([desac_bin, *args], stdout=open(f"{self.logs}/{name}.log", "w"),
                                stderr=subprocess.STDOUT)

    def _address(self, name):
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            m = re.search(r"listening on (127\.0\.0\.1:\d+)", open(f"{self.logs}/{name}.log").read())
            if m:
                return m.group(1)
            time.sleep(0.05)
        raise RuntimeError(open(f"{self.logs}/{name}.log").read())

    def inserted(self):
        return desac.replay_info(self.replay)["inserted"]

    def stop(self):
        for p in reversed(self.procs):
            p.terminate()
            p.wait(timeout=30)


def actor_rate(service, run, stop, seconds):
    """Env steps per second stored by the replay while `run` acts, after a 1 s warm-up."""
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    time.sleep(1.0)
    before, start = service.inserted(), time.perf_counter()
    time.sleep(seconds)
    rate = (service.inserted() - before) / (time.perf_counter() - start)
    stop()
    thread.join(timeout=60)
    return rate


def python_actor_rate(service, env, seconds):
    actor = desac.Actor(env, replay=service.replay, learner=service.learner, chunk=1024)
    return actor_rate(service, actor.run, actor.stop, seconds)


def cpp_actor_rate(service, desac_bin, seconds, directory):
    proc = []

    def run():
        proc.append(subprocess.Popen([desac_bin, "actor", "--replay", service.replay, "--learner", service.learner,
                                      "--envs", str(K), "--chunk", "1024", "--id", "1"],
                                     stdout=open(directory + "/cpp-actor.log", "w"), stderr=subprocess.STDOUT))
        proc[0].wait()

    return actor_rate(service, run, lambda: proc[0].terminate(), seconds)


def env_alone(env, seconds):
    """Seconds per vector step of the environment itself, with random actions in its bounds."""
    env.reset(seed=1)
    low, high = env.single_action_space.low, env.single_action_space.high
    actions = np.random.default_rng(1).uniform(low, high, (K, low.size)).astype(np.float32)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions)
        steps += 1
    return (time.perf_counter() - start) / steps


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    desac_bin = os.path.join(args.build, "bin", "desac")
    rows = []
    with tempfile.TemporaryDirectory() as directory:
        for env_name, make, label in (("radar", lambda: desac.RadarVecEnv(num_envs=K, seed=1), "desac.RadarVecEnv"),
                                      ("pendulum", lambda: NumpyPendulum(K, seed=1), "NumPy Pendulum-v1")):
            service = Service(desac_bin, env_name, directory)
            try:
                alone = env_alone(make(), args.seconds)
                rate = python_actor_rate(service, make(), args.seconds)
                rows.append((f"`desac.Actor` + {label}", rate, alone))
                if env_name == "radar":
                    rows.append(("`desac actor` (C++, built-in radar)", cpp_actor_rate(service, desac_bin,
                                                                                     args.seconds, directory), None))
            finally:
                service.stop()
    print(f"| actor, K = {K} | env steps/s | us per vector step | of which the environment's step | the actor's own |")
    print("| --- | --- | --- | --- | --- |")
    for label, rate, alone in rows:
        per_step = K / rate * 1e6
        env_us = "-" if alone is None else f"{alone * 1e6:.1f}"
        own = "-" if alone is None else f"{per_step - alone * 1e6:.1f}"
        print(f"| {label} | {rate:,.0f} | {per_step:.1f} | {env_us} | {own} |")


if __name__ == "__main__":
    main()
