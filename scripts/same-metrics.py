#!/usr/bin/env python3
"""Whether two runs' metrics.jsonl rows agree in every value but wall-clock ones.

    scripts/same-metrics.py runs/a/metrics.jsonl runs/b/metrics.jsonl [--updates 2000]

Prints the differing keys per row and exits 1 if any row differs; the check
behind "a refactor changes no result" (same seed, same preset).
"""
import argparse
import json
import sys

TIMING = {"seconds", "updates_per_second", "env_steps_per_second", "update_ms", "eta_seconds"}


def rows(path, updates):
    with open(path) as f:
        return [r for r in map(json.loads, f) if r.get("update", 0) <= updates]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--updates", type=int, default=10**12, help="compare rows up to this update")
    args = p.parse_args()
    a, b = rows(args.a, args.updates), rows(args.b, args.updates)
    same = len(a) == len(b)
    if not same:
        print(f"{len(a)} rows against {len(b)}")
    for x, y in zip(a, b):
        keys = sorted(k for k in set(x) | set(y) if k not in TIMING and x.get(k) != y.get(k))
        if keys:
            same = False
            print(f"update {x.get('update')}: {', '.join(keys)} differ")
    print(f"{len(a)} rows: {'identical' if same else 'DIFFERENT'} (timing fields aside)")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
