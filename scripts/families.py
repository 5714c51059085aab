"""tf* of the paper's case against the size of the output family: the paper's
harmonics (5) and clamped quintic B-splines, each with the linear and with the
nonlinear stable inverse, planned by continuation in the size (each plan
warm-started from the previous one), next to the family-independent
motion-time limit of the linear model.

    python3 scripts/families.py [--no-nonlinear] [--out docs/families_tf.png]

Prints a table per family and inverse (tf*, tf*/limit, wall time, SCP
iterations, tf evaluations, verification on the dense and the 4x grid, and for
the nonlinear plans the largest bound ratio when flown on the simulated
nonlinear robot) and draws tf* and the planner's wall time against size, with
reference lines: the linear-model limit (flexspace_rs.limits.motion_time_limit,
~10.67 s), the paper's 12.24 s and the direct-collocation causal optimum 9.95 s
on the full nonlinear model (reported by an independent study).
"""

from __future__ import annotations

import argparse

import flexspace_rs as fs
from flexspace_rs.compare import flown_peak
from flexspace_rs.planning import plan_family_sweep

HARMONICS = (1, 3, 5, 8, 12)
SPLINES = (8, 10, 14, 20, 30, 40)
NONLINEAR_HARMONICS = (3, 5, 8)
NONLINEAR_SPLINES = (10, 14, 20)
PAPER_TF = 12.24
COLLOCATION_TF = 9.95


def _progress(step) -> None:
    flown = "" if step.flown_peak is None else f", flown on the nonlinear robot at {step.flown_peak:.4f}"
    print(f"  {step.plan.scenario.family} n = {step.size}: tf* = {step.tf:.4f} s in {step.wall_time:.1f} s{flown}", flush=True)


def _write_json(path: str, sweeps) -> None:
    import json

    out = {
        "limit_s": sweeps[0].limit.limit,
        "sweeps": [
            {
                "family": sw.family, "inverse": sw.inverse,
                "steps": [
                    {"size": s.size, "tf_s": s.tf, "wall_s": s.wall_time, "scp_iterations": s.iterations,
                     "tf_evaluations": s.evaluations, "verified": s.verified, "warm": s.warm,
                     "flown_peak": s.flown_peak, "coeffs": s.plan.coeffs.tolist()}
                    for s in sw.steps
                ],
            }
            for sw in sweeps
        ],
    }
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/families_tf.png")
    ap.add_argument("--json", default="docs/families.json", help="every plan's numbers (and coefficients) as JSON")
    ap.add_argument("--no-nonlinear", action="store_true", help="skip the nonlinear-inverse spline plans")
    args = ap.parse_args()

    paper = fs.Scenario.paper()
    sweeps = [
        plan_family_sweep(paper, HARMONICS, family="harmonic", progress=_progress),
        plan_family_sweep(paper, SPLINES, family="spline", progress=_progress),
    ]
    if not args.no_nonlinear:
        sweeps.append(plan_family_sweep(paper, NONLINEAR_HARMONICS, "nonlinear", family="harmonic", progress=_progress,
                                        fly=flown_peak))
        sweeps.append(plan_family_sweep(paper, NONLINEAR_SPLINES, "nonlinear", family="spline", progress=_progress,
                                        fly=flown_peak))
    for sw in sweeps:
        print(sw.table())
        print()
    limit = sweeps[0].limit.limit
    _write_json(args.json, sweeps)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, (ax, ax_cost) = plt.subplots(1, 2, figsize=(11.5, 4.6), dpi=130, gridspec_kw=dict(width_ratios=[1.6, 1]))
    style = {
        ("harmonic", "linear"): dict(marker="o", color="C0", label="harmonics (5), linear inverse"),
        ("spline", "linear"): dict(marker="s", color="C1", label="quintic B-splines, linear inverse"),
        ("harmonic", "nonlinear"): dict(marker="v", color="C5", ls="--", label="harmonics (5), nonlinear inverse"),
        ("spline", "nonlinear"): dict(marker="^", color="C2", ls="--", label="quintic B-splines, nonlinear inverse"),
    }
    for sw in sweeps:
        ax.plot(sw.sizes, sw.tf, **style[(sw.family, sw.inverse)])
        ax_cost.plot([2 * n for n in sw.sizes], [s.wall_time for s in sw.steps], **style[(sw.family, sw.inverse)])
        for s in sw.steps:
            below = sw.inverse == "nonlinear" and sw.family == "harmonic"
            ax.annotate(f"{s.tf:.2f}", (s.size, s.tf), textcoords="offset points", xytext=(4, -11 if below else 5), fontsize=7,
                        color=style[(sw.family, sw.inverse)]["color"])
    refs = [
        (PAPER_TF, "paper, n = 3: 12.24 s", "k", ":"),
        (limit, f"motion-time limit, linear model: {limit:.2f} s", "C3", "-."),
        (COLLOCATION_TF, "direct collocation, causal, nonlinear model: 9.95 s", "C4", "--"),
    ]
    for y, label, color, ls in refs:
        ax.axhline(y, color=color, ls=ls, lw=1.0, label=label)
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_xlabel("family size n (basis functions per tip angle)")
    ax.set_ylabel("tf* [s]")
    ax.set_title("Minimum maneuver time of the paper's case against the family size")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper right")
    ax_cost.set_yscale("log")
    ax_cost.set_xlabel("coefficients 2 n")
    ax_cost.set_ylabel("planner wall time per size [s] (warm started)")
    ax_cost.set_title("Planner cost against the family size")
    ax_cost.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
