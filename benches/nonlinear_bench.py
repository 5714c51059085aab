"""Timing of the nonlinear stable inverse and of the nonlinear plan (issue:
plans that hold on the nonlinear robot), medians over repeats.

    python3 benches/nonlinear_bench.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import flexspace_rs as fs
from flexspace_rs.planning import PlannerOptions, plan


def median_time(f, repeat: int) -> tuple[float, object]:
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    robot = fs.Robot()
    y0, yf = np.radians([-45, 45]), np.radians([40, 140])
    zd = robot.zero_dynamics((y0 + yf) / 2)
    tr = fs.Trajectory.cycloidal(y0, yf, 12.24, 3)
    print(f"load average {os.getloadavg()[0]:.2f}")
    for nodes in (2001, 4001):
        dt, inv = median_time(lambda: fs.stable_inverse(robot, tr, method="nonlinear", nodes=nodes, zero_dynamics=zd), args.repeat)
        print(f"nonlinear inverse, cycloid at 12.24 s, {inv.t.size} nodes: {dt * 1e3:.1f} ms ({inv.iterations} iterations)")
    sc = fs.Scenario.paper()
    dt_lin, lin = median_time(lambda: plan(sc), args.repeat)
    opts = PlannerOptions(tf_guess=lin.tf)
    dt_nl, nl = median_time(lambda: plan(sc, inverse="nonlinear", options=opts, initial_coeffs=lin.coeffs), max(1, args.repeat // 2))
    print(f"linear plan: {dt_lin:.3f} s (tf* = {lin.tf:.4f} s)")
    print(f"nonlinear plan, started from the linear one: {dt_nl:.2f} s (tf* = {nl.tf:.4f} s), {dt_lin + dt_nl:.2f} s both")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
