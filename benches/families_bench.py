"""Planner cost against the size of the output family (issue: richer output
families), and the nonlinear inverse's derivatives: exact tangents against the
forward differences of warm-started solves they replaced, side by side.

    python3 benches/families_bench.py [--repeat N]

1. Cold plans of the paper's case with the linear inverse (no warm start, no
   continuation), clamped quintic B-splines of 15, 20 and 25 basis functions
   per output (30, 40, 50 coefficients) and the paper's harmonics for n = 8, 12:
   median wall time, tf*, SCP iterations, convex subproblems.
2. The derivatives of the nonlinear inverse along the constraint-free
   directions, at the nonlinear spline plans of docs/families.json (written
   by scripts/families.py): ``stable_inverse(..., directions=N)`` (one linear
   solve per direction, warm base) against one warm-started nonlinear solve per
   direction at tol 1e-9 (forward differences, step 1e-4, what
   planning/nonlinear_provider.py did before), interleaved; the ratio is
   differences / tangents. The tangents are also ~1e-8 accurate where the
   differences carry a ~1e-4 truncation error.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics

import numpy as np

import flexspace_rs as fs
from flexspace_rs.planning import plan, plan_family_sweep
from flexspace_rs.planning.nonlinear_provider import constraint_free_directions
from flexspace_rs.planning.provider import model_of
from nonlinear_bench import median_time  # benches/ is on sys.path when run as a script

ROOT = pathlib.Path(__file__).resolve().parent.parent


def planner_cost(repeat: int) -> None:
    paper = fs.Scenario.paper()
    print("cold linear-inverse plans of the paper's case")
    print(f"{'family':>9} {'n':>3} {'coeffs':>6} {'tf* [s]':>9} {'wall [s]':>9} {'SCP it':>7} {'subproblems':>11}")
    for family, n in (("spline", 15), ("spline", 20), ("spline", 25), ("harmonic", 8), ("harmonic", 12)):
        sc = paper.replace(family=family, n_harmonics=n)
        dt, p = median_time(lambda: plan(sc), repeat)
        its = sum(e.iterations for e in p.history)
        subs = sum(e.subproblems for e in p.history)
        print(f"{family:>9} {n:>3} {2 * n:>6} {p.tf:>9.4f} {dt:>9.2f} {its:>7d} {subs:>11d}")
    # Continuation: the larger family started from the smaller one's plan.
    for small, n in ((20, 25),):
        dt, sw = median_time(lambda: plan_family_sweep(paper, [small, n], family="spline"), repeat)
        st = sw.steps[-1]
        print(f"{'spline':>9} {n:>3} {2 * n:>6} {st.tf:>9.4f} {st.wall_time:>9.2f} {st.iterations:>7d} {'':>11}"
              f"  (warm from n = {small}; both sizes {dt:.2f} s)")


def jacobians(repeat: int) -> None:
    sc = fs.Scenario.paper()
    robot, zd = model_of(sc)
    print("\nnonlinear inverse derivatives along the constraint-free directions at the nonlinear spline plans, 1201 nodes")
    print(f"{'n':>3} {'tf* [s]':>8} {'dirs':>4} {'tangents [s]':>12} {'differences [s]':>15} {'ratio':>6} {'tangent steps':>13}")
    with open(ROOT / "docs" / "families.json") as f:
        sweeps = json.load(f)["sweeps"]
    plans = [st for sw in sweeps if sw["family"] == "spline" and sw["inverse"] == "nonlinear" for st in sw["steps"]]
    for st in plans:
        n = st["size"]
        traj = fs.Trajectory(sc.y0, sc.yf, st["tf_s"], np.array(st["coeffs"]), family="spline")
        N = constraint_free_directions(n, "spline")
        base = fs.stable_inverse(robot, traj, method="nonlinear", nodes=1201, zero_dynamics=zd)
        warm = base.warm_start()
        c = traj.coeffs.ravel()

        def tangents():
            return fs.stable_inverse(robot, traj, method="nonlinear", nodes=1201, zero_dynamics=zd, warm_start=warm, directions=N)

        def differences():
            return [
                fs.stable_inverse(robot, traj.with_coeffs((c + 1e-4 * d).reshape(-1, 2)), method="nonlinear", nodes=1201,
                                  zero_dynamics=zd, warm_start=warm, tol=1e-9)
                for d in N.T
            ]

        t_tan, t_fd, steps = [], [], 0
        for _ in range(repeat):
            dt, inv = median_time(tangents, 1)
            t_tan.append(dt)
            steps = inv.tangent_iterations
            t_fd.append(median_time(differences, 1)[0])
        a, b = statistics.median(t_tan), statistics.median(t_fd)
        print(f"{n:>3} {traj.tf:>8.4f} {N.shape[1]:>4} {a:>12.3f} {b:>15.3f} {b / a:>6.2f} {steps:>13d}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    planner_cost(args.repeat)
    jacobians(args.repeat)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
