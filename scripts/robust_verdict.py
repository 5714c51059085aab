"""Issue 15's verdict: the paper's 3-harmonic case planned nominal and robust
(EI +-10%, tip masses +-10%, zeta in [0, 0.02], 3 modes per link in the truth
model), robust by step (a) (bounds tightened from a closed-loop Monte Carlo)
and by step (b) (corner models' closed-loop peaks as constraints), each flown
on held-out sampled nonlinear models open loop and with its tracking
controller. Writes docs/robust_verdict.json and docs/robust_verdict.png (the
step (b) plan with feedback).

    PYTHONPATH=python python3 scripts/robust_verdict.py [--samples 200] [--seed 2026]
"""

import argparse
import json
import pathlib
import time

import flexspace_rs as fs
from flexspace_rs.robustness import TUNING_SEED, robust_plan

ROOT = pathlib.Path(__file__).resolve().parents[1]
TARGET = fs.Uncertainty(EI=0.1, tip_mass=0.1, zeta=(0.0, 0.02), truth_modes=3)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    assert args.seed != TUNING_SEED, "the verdict's models must not be the tuning models"
    sc = fs.Scenario.paper(uncertainty=TARGET)
    plans, planning = {}, {}
    for name, method in (("robust (a)", "tightened"), ("robust (b)", "corners")):
        t0 = time.perf_counter()
        plans[name] = robust_plan(sc, method=method, inverse="nonlinear")
        planning[name] = time.perf_counter() - t0
        print(plans[name].robustness.summary(plans[name].tf) + f"  planned in {planning[name]:.1f} s\n", flush=True)
    t0 = time.perf_counter()
    plans = {"nominal": fs.plan(sc.replace(uncertainty=None), inverse="nonlinear"), **plans}
    planning["nominal"] = time.perf_counter() - t0
    models = TARGET.sample(args.samples, args.seed, sc.robot)
    rows = {}
    for name, p in plans.items():
        t1 = time.perf_counter()
        ctrl = fs.tracking_controller(p)
        controller_seconds = time.perf_counter() - t1
        for feedback, law in (("open loop", None), ("with feedback", ctrl)):
            t1 = time.perf_counter()
            flights = fs.fly(p, models, law, bounds=sc.bounds())
            seconds = time.perf_counter() - t1
            rows[f"{name}, {feedback}"] = dict(flights.to_dict(), tf=p.tf, fly_seconds=seconds,
                                               planning_seconds=planning[name], controller_seconds=controller_seconds)
            print(f"{name:10s} tf {p.tf:.4f} s  {feedback:14s} {flights.verdict()}  ({seconds:.2f} s)", flush=True)
            if name == "robust (b)" and law is not None:
                last = (p, flights, law)
    out = {"uncertainty": TARGET.to_dict(), "samples": args.samples, "seed": args.seed, "tuning_seed": TUNING_SEED,
           "planning_seconds": planning, "robustness": {k: plans[k].robustness.to_dict() for k in ("robust (a)", "robust (b)")},
           "rows": rows}
    (ROOT / "docs" / "robust_verdict.json").write_text(json.dumps(out, indent=1) + "\n")
    from flexspace_rs.report.flights import flights_figure

    flights_figure(*last, ROOT / "docs" / "robust_verdict.png")


if __name__ == "__main__":
    main()
