"""The price of robustness (issue 15): tf* of the robust plans of the paper's
3-harmonic case (nonlinear inverse, tracking LQR), step (a) (tightened bounds)
and step (b) (corner models as constraints), against the size r of the
uncertainty: EI and tip masses +-r (uniform), zeta in [0, 0.02], 3 modes per
link in the truth model, for r = 0, 2.5, 5, 10%. Each plan is then flown
closed loop on held-out models. Writes docs/price_of_robustness.json and
docs/price_of_robustness.png.

    PYTHONPATH=python python3 scripts/price_of_robustness.py [--samples 50]
"""

import argparse
import json
import pathlib
import time

import flexspace_rs as fs
from flexspace_rs.robustness import METHODS, robust_plan

ROOT = pathlib.Path(__file__).resolve().parents[1]
SIZES = (0.0, 0.025, 0.05, 0.10)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=50, help="held-out models per size")
    ap.add_argument("--seed", type=int, default=99)
    args = ap.parse_args()
    rows = []
    for method in METHODS:
        for r in SIZES:
            unc = fs.Uncertainty(EI=r, tip_mass=r, zeta=(0.0, 0.02), truth_modes=3)
            t0 = time.perf_counter()
            p = robust_plan(fs.Scenario.paper(uncertainty=unc), method=method, inverse="nonlinear")
            seconds = time.perf_counter() - t0
            held = fs.fly(p, unc.sample(args.samples, args.seed), fs.tracking_controller(p),
                          bounds=fs.Scenario.paper().bounds())
            rob = p.robustness
            rows.append({"method": method, "size": r, "tf": p.tf, "nominal_tf": rob.nominal_tf,
                         "increase": p.tf / rob.nominal_tf - 1, "rounds": len(rob.iterations),
                         "converged": rob.converged, "planning_seconds": seconds, "corners": len(rob.corners),
                         "factors": {g: v.tolist() for g, v in rob.factors.items()},
                         "held_out": {"samples": args.samples, "seed": args.seed, "violations": held.violations,
                                      "worst_peak": float(held.worst.max())}})
            print(f"{method:9s} r = {100 * r:4.1f}%  tf* = {p.tf:.4f} s (+{100 * rows[-1]['increase']:.2f}%)  "
                  f"{seconds:.0f} s  held out: {held.verdict()}", flush=True)
    (ROOT / "docs" / "price_of_robustness.json").write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    from flexspace_rs.report.flights import price_figure

    price_figure(rows, ROOT / "docs" / "price_of_robustness.png")


if __name__ == "__main__":
    main()
