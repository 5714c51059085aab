"""Wall time of one cold nonlinear spline plan (issue 13, "Speed"): the
paper's scenario with N splines per tip angle, planned with the nonlinear
inverse from nothing, with tf*, the load average before and after and the
time of day (the machine is shared: report the load with every figure).
Run it once per build, e.g. one after the other:

    PYTHONPATH=$PWD/python python3 benches/nonlinear_plan_bench.py 20 after
    PYTHONPATH=/path/to/old/python python3 benches/nonlinear_plan_bench.py 20 before
"""

import argparse
import os
import time

import flexspace_rs as fs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("size", nargs="?", type=int, default=20, help="splines per tip angle (default 20)")
    ap.add_argument("label", nargs="?", default="this build", help="the build's name in the output line")
    args = ap.parse_args()
    size, label = args.size, args.label
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    plan = fs.plan(fs.Scenario.paper(family="spline", n_harmonics=size), inverse="nonlinear")
    wall = time.perf_counter() - t0
    print(f"{label} N={size} tf*={plan.tf:.6f} wall={wall:.1f}s load {load0:.1f}-{os.getloadavg()[0]:.1f} "
          f"{time.strftime('%H:%M', time.gmtime())} UTC", flush=True)


if __name__ == "__main__":
    main()
