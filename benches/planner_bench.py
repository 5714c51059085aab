"""The planner's speed targets (issue: the fastest plan the robot can fly):
cold nonlinear spline plans of the paper's case and the default `flexspace plan`.

    python3 benches/planner_bench.py [--repeat 1] [--sizes 20 40] [--no-cli]

Prints, per case, the median wall time over ``--repeat`` runs, tf*, the number
of tf evaluations and fixed-tf iterations, and the nonlinear solves (values
and tangents) the plan needed; then the default `flexspace plan` (both plans,
comparisons, figures) end to end. Targets: 20 splines <= 10 s, 40 splines <=
30 s, the default command <= 60 s.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))

import flexspace_rs as fs  # noqa: E402
from nonlinear_bench import median_time  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--no-cli", action="store_true")
    args = ap.parse_args()
    print(f"{'case':<52s} {'wall [s]':>9s} {'tf* [s]':>9s} {'tf evals':>8s} {'SCP it':>7s}")
    for n in args.sizes:
        sc = fs.Scenario.paper(family="spline", n_harmonics=n)
        dt, p = median_time(lambda: fs.plan(sc, inverse="nonlinear"), args.repeat)
        print(f"{f'cold plan, {n} splines, nonlinear inverse':<52s} {dt:9.2f} {p.tf:9.4f} {len(p.history):8d} "
              f"{sum(e.iterations for e in p.history):7d}", flush=True)
    if not args.no_cli:
        from flexspace_rs.cli import main as cli

        with tempfile.TemporaryDirectory() as d:
            dt, code = median_time(lambda: cli(["plan", "--out", os.path.join(d, "o"), "--force", "--quiet"]), args.repeat)
        print(f"{'flexspace plan (default: best plan + the paper, figures)':<52s} {dt:9.2f}  exit {code}")


if __name__ == "__main__":
    main()
