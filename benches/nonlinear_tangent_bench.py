"""Cost of one nonlinear stable inverse with tangents, as the nonlinear
planner calls it (issue 13, "Speed"): the paper's scenario with spline
families of 20 and 40 pieces at tf = 9.8 s, the planner's grid (1201 nodes)
and its constraint-free directions, warm-started from the converged solve.
Medians over repeats; run it with the .so of each commit to compare.

    PYTHONPATH=$PWD/python python3 benches/nonlinear_tangent_bench.py [--sizes 20 40] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import flexspace_rs as fs
from flexspace_rs.planning import plan
from flexspace_rs.planning.nonlinear_provider import NonlinearInverse


def median_time(f, repeat: int) -> tuple[float, object]:
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--tf", type=float, default=None, help="default: the linearized plan's tf*")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    for size in args.sizes:
        sc = fs.Scenario.paper(family="spline", n_harmonics=size)
        # A realistic point: the linearized plan's coefficients, at tf.
        lin = plan(sc)
        c = np.reshape(lin.coeffs, -1)
        tf = args.tf or lin.tf
        prov = NonlinearInverse(sc, tf)
        t0 = time.perf_counter()
        base = prov._solve(c)
        cold = time.perf_counter() - t0
        dt, tan = median_time(lambda: prov._tangent(c, base), args.repeat)
        p = prov._dirs.shape[1]
        print(
            f"{size} splines, tf {tf:.3f} s, {tan.inv.t.size} nodes, {p} directions: "
            f"solve {cold:.3f} s, solve with tangents {dt:.3f} s "
            f"({tan.inv.tangent_iterations} GMRES steps at most)"
        )
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
