#!/usr/bin/env python3
"""Environment steps per second from Python: desac.RadarVecEnv against the same
environment written in NumPy (docs/ENV.md's step, vectorised over K lanes) and
against the C++ kernel's own figure (desac_bench_env's BM_VecEnvStep, run here),
all at K = 1024 on one core, in one run. Prints a Markdown table.

    PYTHONPATH=build/python python3 bench/python_env_bench.py [--build build] [--seconds 3]
"""

import argparse
import json
import os
import subprocess
import time

import numpy as np

import desac


class NumpyRadarVecEnv:
    """docs/ENV.md's environment in NumPy, K lanes, same-step autoreset."""

    def __init__(self, k, seed, detection_scale=9.0):
        self.k, self.scale = k, detection_scale
        self.rng = np.random.default_rng(seed)
        self.x, self.y = np.full(k, 45.0, np.float32), np.zeros(k, np.float32)
        self.psi = self.rng.uniform(-np.pi, np.pi, k).astype(np.float32)
        self.t = np.zeros(k, np.int32)

    def observations(self):
        d = np.hypot(self.x - 20.0, self.y)
        return np.stack([self.x / 45, self.y / 45, np.sin(self.psi), np.cos(self.psi), d / 45], axis=1)

    def step(self, actions):
        a = np.clip(actions, -1.0, 1.0)
        self.psi = (self.psi + a * np.float32(np.pi / 30) + np.pi) % (2 * np.pi) - np.pi
        self.x += np.sin(self.psi) / 3
        self.y += np.cos(self.psi) / 3
        self.t += 1
        reward = 0.05 * np.exp(-self.x * self.x / 100)
        target = self.x <= 0
        reward[target] += 100
        p_d = np.exp(-((self.x - 20) ** 2 + self.y ** 2) / self.scale)
        detected = ~target & (self.rng.random(self.k) < p_d)
        terminated = target | detected
        truncated = ~terminated & (self.t >= 500)
        done = terminated | truncated
        n = int(done.sum())
        if n:
            self.x[done], self.y[done], self.t[done] = 45.0, 0.0, 0
            self.psi[done] = self.rng.uniform(-np.pi, np.pi, n)
        return self.observations(), reward, terminated, truncated, {}


def steps_per_second(env, actions, seconds):
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(100):
            env.step(actions)
        steps += 100
    return steps * len(actions) / (time.perf_counter() - start)


def cpp_steps_per_second(build):
    out = subprocess.run([os.path.join(build, "bin", "desac_bench_env"), "--benchmark_filter=BM_VecEnvStep/1024$",
                          "--benchmark_format=json", "--benchmark_min_time=1"], check=True, capture_output=True,
                         text=True)
    run = json.loads(out.stdout)["benchmarks"][0]
    return run["items_per_second"] if "items_per_second" in run else 1024 / (run["real_time"] * 1e-9)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    k = 1024
    actions = np.random.default_rng(0).uniform(-1, 1, k).astype(np.float32)
    env = desac.RadarVecEnv(num_envs=k, seed=1)
    env.reset()
    python = steps_per_second(env, actions, args.seconds)
    numpy_rate = steps_per_second(NumpyRadarVecEnv(k, 1), actions, args.seconds)
    cpp = cpp_steps_per_second(args.build)
    print(f"| K = {k}, one core | env steps/s | vs NumPy |")
    print("| --- | --- | --- |")
    print(f"| C++ `VecEnv::Step` (desac_bench_env) | {cpp / 1e6:.1f} M | {cpp / numpy_rate:.1f}x |")
    print(f"| Python `desac.RadarVecEnv.step` | {python / 1e6:.1f} M | {python / numpy_rate:.1f}x |")
    print(f"| NumPy version of the same env | {numpy_rate / 1e6:.2f} M | 1.0x |")


if __name__ == "__main__":
    main()
