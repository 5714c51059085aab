"""Wall time of one cold nonlinear spline plan (issue 13, "Speed"): the
paper's scenario with N splines per tip angle, planned with the nonlinear
inverse from nothing, with tf*, the load average before and after and the
time of day (the machine is shared: report the load with every figure).
Run it once per build, e.g. one after the other:

    PYTHONPATH=$PWD/python python3 benches/nonlinear_plan_bench.py 20 after
    PYTHONPATH=/path/to/old/python python3 benches/nonlinear_plan_bench.py 20 before
"""

import os
import sys
import time

import flexspace_rs as fs


def main() -> None:
    size = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    label = sys.argv[2] if len(sys.argv) > 2 else "this build"
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    plan = fs.plan(fs.Scenario.paper(family="spline", n_harmonics=size), inverse="nonlinear")
    wall = time.perf_counter() - t0
    print(f"{label} N={size} tf*={plan.tf:.6f} wall={wall:.1f}s load {load0:.1f}-{os.getloadavg()[0]:.1f} "
          f"{time.strftime('%H:%M', time.gmtime())} UTC", flush=True)


if __name__ == "__main__":
    main()
