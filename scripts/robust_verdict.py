"""Issue 15's verdict: the paper's 3-harmonic case planned nominal and robust
(EI +-10%, tip masses +-10%, zeta in [0, 0.02], 3 modes per link in the truth
model), each flown on held-out sampled nonlinear models open loop and with its
tracking controller. Writes docs/robust_verdict.json and docs/robust_verdict.png.

    PYTHONPATH=python python3 scripts/robust_verdict.py [--samples 200] [--seed 2026]
"""

import argparse
import json
import pathlib
import time

import flexspace_rs as fs
from flexspace_rs.robustness import TUNING_SEED

ROOT = pathlib.Path(__file__).resolve().parents[1]
TARGET = fs.Uncertainty(EI=0.1, tip_mass=0.1, zeta=(0.0, 0.02), truth_modes=3)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    assert args.seed != TUNING_SEED, "the verdict's models must not be the tuning models"
    sc = fs.Scenario.paper(uncertainty=TARGET)
    t0 = time.perf_counter()
    robust = fs.plan(sc, inverse="nonlinear")
    t_robust = time.perf_counter() - t0
    print(robust.robustness.summary(robust.tf))
    nominal = fs.plan(sc.replace(uncertainty=None), inverse="nonlinear", initial_coeffs=robust.coeffs)
    models = TARGET.sample(args.samples, args.seed, sc.robot)
    rows = {}
    for name, p in (("nominal", nominal), ("robust", robust)):
        ctrl = fs.tracking_controller(p)
        for feedback, law in (("open loop", None), ("with feedback", ctrl)):
            t1 = time.perf_counter()
            flights = fs.fly(p, models, law, bounds=sc.bounds())
            rows[f"{name}, {feedback}"] = dict(flights.to_dict(), tf=p.tf, fly_seconds=time.perf_counter() - t1)
            print(f"{name:8s} tf {p.tf:.4f} s  {feedback:14s} {flights.verdict()}  ({time.perf_counter() - t1:.2f} s)")
            last = (p, flights)
    out = {"uncertainty": TARGET.to_dict(), "samples": args.samples, "seed": args.seed, "tuning_seed": TUNING_SEED,
           "robust_planning_seconds": t_robust, "robustness": robust.robustness.to_dict(), "rows": rows}
    (ROOT / "docs" / "robust_verdict.json").write_text(json.dumps(out, indent=1) + "\n")
    from flexspace_rs.report.flights import flights_figure

    flights_figure(last[0], last[1], law, ROOT / "docs" / "robust_verdict.png")


if __name__ == "__main__":
    main()
