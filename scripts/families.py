"""tf* of the paper's case against the size of the output family: the paper's
harmonics (5) and clamped quintic B-splines, planned by continuation in the
size (each plan warm-started from the previous one), next to the
family-independent motion-time limit of the linear model.

    python3 scripts/families.py [--no-nonlinear] [--out docs/families_tf.png]

Prints a table per family (tf*, tf*/limit, wall time, SCP iterations,
verification) and draws tf* against size with reference lines: the
linear-model limit (flexspace_rs.limits.motion_time_limit, ~10.67 s), the
paper's 12.24 s and the direct-collocation causal optimum 9.95 s on the full
nonlinear model (reported by an independent study).
"""

from __future__ import annotations

import argparse

import flexspace_rs as fs
from flexspace_rs.planning import plan_family_sweep

HARMONICS = (1, 3, 5, 8)
SPLINES = (8, 10, 14, 20)
NONLINEAR_SPLINES = (8, 10)
PAPER_TF = 12.24
COLLOCATION_TF = 9.95


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/families_tf.png")
    ap.add_argument("--no-nonlinear", action="store_true", help="skip the nonlinear-inverse spline plans")
    args = ap.parse_args()

    paper = fs.Scenario.paper()
    sweeps = [
        plan_family_sweep(paper, HARMONICS, family="harmonic"),
        plan_family_sweep(paper, SPLINES, family="spline"),
    ]
    if not args.no_nonlinear:
        try:
            sweeps.append(plan_family_sweep(paper, NONLINEAR_SPLINES, "nonlinear", family="spline"))
        except fs.FlexspaceError as e:
            # Known limitation: a convex step may ask the nonlinear inverse for a
            # trajectory it cannot follow, and the loop does not yet reject such steps.
            print(f"nonlinear-inverse spline sweep failed: {type(e).__name__}: {e}\n")
    for sw in sweeps:
        print(sw.table())
        print()
    limit = sweeps[0].limit.limit

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(7.0, 4.4), dpi=130)
    style = {
        ("harmonic", "linear"): dict(marker="o", color="C0", label="harmonics (5), linear inverse"),
        ("spline", "linear"): dict(marker="s", color="C1", label="quintic B-splines, linear inverse"),
        ("spline", "nonlinear"): dict(marker="^", color="C2", ls="--", label="quintic B-splines, nonlinear inverse"),
    }
    for sw in sweeps:
        ax.plot(sw.sizes, sw.tf, **style[(sw.family, sw.inverse)])
        for s in sw.steps:
            ax.annotate(f"{s.tf:.2f}", (s.size, s.tf), textcoords="offset points", xytext=(4, 5), fontsize=7,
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
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
