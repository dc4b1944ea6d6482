"""What the measurement scripts share: free loopback ports, waits with a
deadline, the tiny learner config, and `desac status` as JSON."""
import json
import os
import socket
import subprocess
import sys
import time


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(ready, what, seconds=120, script="desac"):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if ready():
            return
        time.sleep(0.02)
    sys.exit(f"{script}: timed out waiting for {what}")


def tiny_config(work, **options):
    """A tiny DESAC's --config file in `work` (the tests' size), with `options` over it."""
    config = {"warmup_steps": 256, "log_every": 50, "push_every": 20,
              "learner": {"batch_size": 32, "quantiles": 8, "target_quantiles": 8, "hidden": 16}}
    config.update(options)
    path = os.path.join(work, "config.json")
    with open(path, "w") as f:
        json.dump(config, f)
    return path


def status(desac, *args):
    """`desac status ARGS --json` as a dict; None if it failed."""
    answer = subprocess.run([desac, "status", *args, "--json"], capture_output=True, text=True)
    return json.loads(answer.stdout) if answer.returncode == 0 else None


def stop_all(processes):
    """SIGTERM to each, last started first, and wait for it."""
    for p in reversed(processes):
        p.terminate()
        p.wait(timeout=60)
