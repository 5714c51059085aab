"""200 closed-loop flights (issue 15's speed target: <= 10 s on this machine):
the paper's 3-harmonic nonlinear plan with its tracking LQR, flown by
fs.fly on 200 models of issue 15's set (EI and tip masses +-10%, zeta in
[0, 0.02], 3 modes per link), on a thread per core and on one thread; and the
open loop for comparison. Medians of --repeats runs. Then where one flight's
time goes: integrator steps, right-hand sides and the time per right-hand
side, open and closed loop, at rtol 1e-7 (fs.fly's) and 1e-6, on the full
output grid and on every 10th node.

    PYTHONPATH=python python3 benches/flights_bench.py [--repeats 3]
"""

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import flexspace_rs as fs
from flexspace_rs.compare import flight_reference
from flexspace_rs.tracking import measured_index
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
    profile(p, ctrl, models[0])


def profile(p, ctrl, truth) -> None:
    """One flight of the model ``truth``, open and closed loop, by integrator tolerance and output grid."""
    ref = flight_reference(p)
    robot = fs.Robot(truth)
    nd = robot.n_dof
    y0 = np.zeros(2 * nd)
    y0[measured_index(p.scenario.robot, truth.n_modes).astype(int)] = np.concatenate([ref.psi[0], ref.dpsi[0]])
    print("\n| loop | rtol | output nodes | time | steps | right-hand sides | per right-hand side |\n|---|---:|---:|---:|---:|---:|---:|")
    for name, law in (("open", ctrl.feedforward), ("closed", ctrl.on(truth))):
        for rtol in (1e-7, 1e-6):
            for t in (ref.t, ref.t[::10]):
                times = []
                for _ in range(5):
                    t0 = time.perf_counter()
                    sim = robot.simulate(t, y0[:nd], y0[nd:], controller=law, rtol=rtol)
                    times.append(time.perf_counter() - t0)
                sec = float(np.median(times))
                print(f"| {name} | {rtol:g} | {t.size} | {1e3 * sec:.1f} ms | {sim.steps} | {sim.evaluations} | "
                      f"{1e6 * sec / sim.evaluations:.2f} us |")


if __name__ == "__main__":
    main()
