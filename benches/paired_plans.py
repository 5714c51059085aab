"""The paper's plan timed in alternating processes, this tree against another
build (the before/after figures of BENCHMARKS.md's "paired processes"):

    python3 benches/paired_plans.py /path/to/other/python [--pairs 3] [--plans 15]

Each process plans ``Scenario.paper()`` twice (warm-up) and then ``--plans``
times and prints its median; the two trees run in turn, ``--pairs`` times,
so that the machine's drift hits both alike. The other tree is any checkout
with its compiled core in ``python/flexspace_rs`` (e.g. ``git worktree add``
of an older commit, built with ``cargo build --release --features python``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

CHILD = """
import statistics, sys, time
import flexspace_rs as fs
p = fs.Scenario.paper()
fs.plan(p); fs.plan(p)
ts = []
for _ in range({plans}):
    t0 = time.perf_counter(); fs.plan(p); ts.append(time.perf_counter() - t0)
print(f"{{1e3 * statistics.median(ts):.2f}}")
"""


def median_ms(pythonpath: str, plans: int) -> float:
    env = {**os.environ, "PYTHONPATH": pythonpath}
    out = subprocess.run([sys.executable, "-c", CHILD.format(plans=plans)], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("other", help="the other tree's python/ folder (its flexspace_rs with its compiled core)")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--plans", type=int, default=15)
    args = ap.parse_args()
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python")
    if not os.path.isdir(os.path.join(args.other, "flexspace_rs")):
        ap.error(f"{args.other} holds no flexspace_rs package")
    for _ in range(args.pairs):
        other, this = median_ms(args.other, args.plans), median_ms(here, args.plans)
        print(f"paper plan, median of {args.plans}: other {other:.2f} ms, this tree {this:.2f} ms, "
              f"other / this {other / this:.3f}x", flush=True)


if __name__ == "__main__":
    main()
