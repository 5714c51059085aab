"""Causal against non-causal minimum time (issue 14, README "Causal plans").

For each (inverse, family, size): the causal plan (every motion inside [0, tf])
and the non-causal one of the same family, their tf*, the non-causal
actuation window (pre + tf + post), and for the nonlinear inverse both flown
causally on the simulated nonlinear robot (from rest at 0, zero torque after
tf; the non-causal torque truncated to [0, tf]): the residual vibration over
the 5 s after tf. One row per line, printed as each finishes.

    PYTHONPATH=python python3 scripts/causal_plans.py                  # every row of the README
    PYTHONPATH=python python3 scripts/causal_plans.py linear:spline:20 nonlinear:spline:40
    PYTHONPATH=python python3 scripts/causal_plans.py linear:spline:20:0.5   # knot grading 0.5 (causal plan only)

A fourth field is the spline knots' grading of the causal plan (``Scenario.knot_grading``;
absent: the causal default); the non-causal plan beside it keeps uniform knots.
"""

from __future__ import annotations

import sys
import time

import flexspace_rs as fs

ROWS = ["linear:harmonic:6", "linear:harmonic:8", "linear:harmonic:12", "linear:spline:11:0", "linear:spline:11:1",
        "linear:spline:20:0", "linear:spline:20:1", "linear:spline:40:0", "linear:spline:40:1", "nonlinear:harmonic:6",
        "nonlinear:spline:20:0", "nonlinear:spline:20:1", "nonlinear:spline:30:1", "nonlinear:spline:40:0"]


def row(inverse: str, family: str, n: int, grading: float | None = None) -> str:
    sc = fs.Scenario.paper(family=family, n_harmonics=n)
    t0 = time.perf_counter()
    causal = fs.plan(sc.replace(causal=True, knot_grading=grading), inverse=inverse)
    t_causal = time.perf_counter() - t0
    t0 = time.perf_counter()
    plain = fs.plan(sc, inverse=inverse)
    t_plain = time.perf_counter() - t0
    window = plain.inverse.horizon[1] - plain.inverse.horizon[0]
    cells = [inverse, family, str(n), f"{causal.scenario.grading:g}", f"{causal.tf:.4f}", f"{causal.verification.fine_max_ratio:.6f}",
             f"{t_causal:.0f}", f"{plain.tf:.4f}", f"{window:.4f}", f"{t_plain:.0f}"]
    if inverse == "nonlinear":
        a, b = fs.causal_flight(causal), fs.causal_flight(plain)
        cells += [f"{a.residual_q:.2e}", f"{max(float(v.max()) for v in a.peaks.values()):.6f}", f"{b.residual_q:.3f}"]
    else:
        cells += ["", "", ""]
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str]) -> None:
    print("| inverse | family | n | knot grading | causal tf* [s] | its peak/bound (4x grid) | planned in [s] | non-causal tf* [s] "
          "| non-causal actuation window [s] | planned in [s] | causal: residual max abs(q)/eps_q after tf "
          "| causal: flown peak/bound on [0, tf] | non-causal truncated: residual max abs(q)/eps_q |")
    print("|---" * 13 + "|", flush=True)
    for spec in argv or ROWS:
        inverse, family, n, *grading = spec.split(":")
        print(row(inverse, family, int(n), float(grading[0]) if grading else None), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
