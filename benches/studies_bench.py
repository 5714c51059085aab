"""Throughput of plan_many (plans per second) on 1 and 2 local workers, with and
without warm starts, on the 4 x 4 target sweep of examples/sweep_targets.toml.

    python3 benches/studies_bench.py [--workers 1 2] [--repeat 2] [--rounds 2]

Each configuration plans the sweep's points (in its serpentine order, repeated
--repeat times) --rounds times and keeps the fastest round; the wall time
includes starting the worker processes. Prints a markdown table for
BENCHMARKS.md ("Studies"): plans per second of wall time, CPU time per plan
(measured in the worker: what a plan costs whatever else the machine runs),
tf evaluations and SCP iterations per plan, and the largest difference in tf*
from the cold serial run.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import time

import numpy as np

import flexspace_rs as fs
from flexspace_rs import sweeps as sweep

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run(scenarios, workers: int, warm: bool, rounds: int):
    best = None
    for _ in range(rounds):
        t0 = time.perf_counter()
        out = fs.plan_many(scenarios, workers=workers, warm_start=warm, progress=False)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, out)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples" / "sweep_targets.toml"))
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=1, help="plan the points this many times per round")
    ap.add_argument("--rounds", type=int, default=2, help="rounds per configuration (the fastest is kept)")
    args = ap.parse_args()
    spec = sweep.load_spec(args.spec)
    points = spec.points()
    scenarios = [points[k].scenario for k in spec.order()] * args.repeat
    fs.plan(fs.Scenario.paper())  # imports and caches out of the timing
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# {len(scenarios)} plans ({spec.name}, {' x '.join(map(str, spec.shape))}, x{args.repeat}); "
          f"{os.cpu_count()} cores, load {load:.1f}; Python {platform.python_version()}, {platform.machine()}",
          file=sys.stderr)
    rows, reference = [], None
    for workers in args.workers:
        for warm in (False, True):
            wall, out = run(scenarios, workers, warm, args.rounds)
            ok = [o for o in out if o.ok]
            tf = np.array([o.plan.tf if o.ok else np.nan for o in out])
            if reference is None:
                reference = tf
            rows.append((workers, warm, len(out), len(ok), wall, len(out) / wall, np.mean([o.cpu_time for o in ok]),
                         np.mean([o.plan.evaluations for o in ok]), np.mean([o.plan.iterations for o in ok]),
                         float(np.nanmax(np.abs(tf - reference)))))
            print(f"  workers {workers} warm {warm}: {len(out) / wall:.2f} plans/s", file=sys.stderr)
    print("| workers | warm starts | plans (planned) | wall [s] | plans/s | CPU s / plan | tf evaluations / plan | SCP iterations / plan | max abs tf* - cold serial [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for w, warm, n, n_ok, wall, rate, cpu, ev, it, d in rows:
        print(f"| {w} | {'yes' if warm else 'no'} | {n} ({n_ok}) | {wall:.2f} | {rate:.2f} | {cpu:.3f} | {ev:.2f} | {it:.1f} | {d:.1e} |")


if __name__ == "__main__":  # the worker processes import this file: keep the work under the guard
    main()
