"""200 closed-loop flights (issue 15's speed target: <= 10 s on this machine):
the paper's 3-harmonic nonlinear plan with its tracking LQR, flown by
fs.fly on 200 models of issue 15's set (EI and tip masses +-10%, zeta in
[0, 0.02], 3 modes per link), on a thread per core and on one thread; and the
open loop for comparison. Medians of --repeats runs.

    PYTHONPATH=python python3 benches/flights_bench.py [--repeats 3]
"""

import argparse
import os
from concurrent.futures import ThreadPoolExecutor

import flexspace_rs as fs
from nonlinear_bench import median_time as timed  # benches/ is the script's folder


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    unc = fs.Uncertainty(EI=0.1, tip_mass=0.1, zeta=(0.0, 0.02), truth_modes=3)
    p = fs.plan(fs.Scenario.paper(), inverse="nonlinear")
    t_ctrl, ctrl = timed(lambda: fs.tracking_controller(p), 1)
    models = unc.sample(200, 7)
    rows = [("tracking_controller (linearization + Riccati sweep)", t_ctrl, f"{ctrl.t.size} grid nodes")]
    t, fl = timed(lambda: fs.fly(p, models, ctrl), args.repeats)
    rows.append(("fly: 200 closed-loop flights, a thread per core", t, fl.verdict()))
    with ThreadPoolExecutor(1) as one:
        t1, _ = timed(lambda: fs.fly(p, models, ctrl, executor=one), args.repeats)
    rows.append(("fly: 200 closed-loop flights, one thread", t1, f"ratio one thread / per core = {t1 / t:.2f}x"))
    t, fl = timed(lambda: fs.fly(p, models), args.repeats)
    rows.append(("fly: 200 open-loop flights, a thread per core", t, fl.verdict()))
    print(f"Command: `python3 benches/flights_bench.py --repeats {args.repeats}`; {os.cpu_count()} cores, "
          f"load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after")
    print("\n| what | median | note |\n|---|---:|---|")
    for what, sec, note in rows:
        print(f"| {what} | {sec:.2f} s | {note} |")


if __name__ == "__main__":
    main()
