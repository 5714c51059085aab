"""Where the curve goes: tf* of the paper's case against the size of the
quintic B-spline family, with the nonlinear stable inverse, up to 45 splines
per tip angle.

    python3 scripts/size_curve.py [--sizes 10 15 20 25 30 35 40 45] [--out docs/size_curve]

Each size starts from the fastest smaller plan whose knots it holds (n - 5
divides n' - 5: knot insertion, the same trajectory), so tf* cannot increase
along those links. Every plan is verified on the planner's dense grid and on a
4x finer one, and flown open loop on the simulated nonlinear robot
(flexspace_rs.compare.nonlinear_check). For each plan it reports the active
bounds, and how much of the stable inverse's pre- and post-actuation it uses:
the stretch before t = 0 and after tf where some bounded signal is above
0.1% of its bound, next to tf* and the whole actuation window (pre-actuation
+ tf + post-actuation). Writes OUT.json and OUT.png.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import flexspace_rs as fs
from flexspace_rs.compare import nonlinear_check
from flexspace_rs.planning import plan_family_sweep
from flexspace_rs.planning.components import Components
from flexspace_rs.planning.splines import nested

COMMAND = "python3 scripts/size_curve.py"
#: A signal is "acting" in a tail when above this fraction of its bound.
ACTING = 1e-3
#: A bound is active when its peak is within this fraction of it.
ACTIVE = 1e-3


def used_tails(p) -> tuple[float, float]:
    """(pre, post) [s]: how long before 0 and after tf some bounded signal of the plan exceeds ACTING of its bound."""
    inv, sc = p.inverse, p.scenario
    eps = sc.bounds()
    t = inv.t
    # v (station position) ends at its momentum-forced value, not 0: measure its motion, dv, instead.
    R = np.max(np.hstack([np.abs(getattr(inv, g)) / eps[g] for g in ("q", "u", "dv")]), axis=1)
    before = t[(t < 0) & (R > ACTING)]
    after = t[(t > p.tf) & (R > ACTING)]
    return (float(-before.min()) if before.size else 0.0, float(after.max() - p.tf) if after.size else 0.0)


def _write(out: str, rows: list[dict], t0: float) -> None:
    d = {"command": COMMAND, "scenario": "Scenario.paper(), quintic B-splines, nonlinear inverse",
         "acting_fraction": ACTING, "active_within": ACTIVE, "total_wall_s": time.perf_counter() - t0, "plans": rows}
    with open(out + ".json", "w") as f:
        json.dump(d, f, indent=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 15, 20, 25, 30, 35, 40, 45])
    ap.add_argument("--out", default="docs/size_curve")
    ap.add_argument("--plot-only", action="store_true", help="redraw OUT.png from OUT.json (no planning)")
    args = ap.parse_args()
    if args.plot_only:
        with open(args.out + ".json") as f:
            _plot(args.out, json.load(f)["plans"])
        return
    paper = fs.Scenario.paper()
    rows = []
    t0 = time.perf_counter()

    def record(step) -> None:
        p = step.plan
        comps = Components.of(p.scenario)
        chk = nonlinear_check(p)
        pre_used, post_used = used_tails(p)
        pre, post = -p.inverse.horizon[0], p.inverse.horizon[1] - p.tf
        flat = lambda d: {comps.names[k]: float(d[comps.groups[k]][comps.index[k]]) for k in range(comps.size)}  # noqa: E731
        peaks, flown = flat(p.peaks), flat(chk.simulated)
        row = {
            "size": step.size, "tf_s": p.tf, "tf_bracket_s": list(p.tf_bracket) if p.tf_bracket else None,
            "wall_s": step.wall_time, "tf_evaluations": step.evaluations, "warm": step.warm,
            "start": (f"the {step.start_size}-spline plan" + (" (knot-inserted)" if nested(step.start_size, step.size) else
                      " (Greville lift)")) if step.start_size else "cold",
            "verified_dense_and_4x": bool(p.verification.passed),
            "dense_max_ratio": p.verification.max_ratio, "fine_max_ratio": p.verification.fine_max_ratio,
            "flown_max_ratio": max(flown.values()), "flown_holds": bool(chk.holds),
            "active_bounds": [k for k, v in peaks.items() if v >= 1 - ACTIVE],
            "pre_actuation_s": pre, "post_actuation_s": post, "window_s": pre + p.tf + post,
            "pre_actuation_used_s": pre_used, "post_actuation_used_s": post_used,
            "loop_stops": sorted({e.status for e in p.history}),
            "coeffs": p.coeffs.tolist(),
        }
        rows.append(row)
        _write(args.out, rows, t0)  # after every size: a long run leaves its numbers as it goes
        print(f"  n = {step.size:2d}: tf* = {p.tf:.4f} s ({step.wall_time:6.1f} s, {step.evaluations} tf evals, from "
              f"{row['start']}); verified {row['verified_dense_and_4x']}, flown max {row['flown_max_ratio']:.5f}; "
              f"active {', '.join(row['active_bounds'])}; pre/post used {pre_used:.3f} / {post_used:.3f} s of "
              f"{pre:.3f} / {post:.3f} s; window {row['window_s']:.3f} s", flush=True)

    plan_family_sweep(paper, args.sizes, "nonlinear", family="spline", progress=record)
    _plot(args.out, rows)
    print(f"wrote {args.out}.json and {args.out}.png ({time.perf_counter() - t0:.0f} s)")


def _plot(out: str, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["size"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(n, [r["tf_s"] for r in rows], "o-", label="tf* (nonlinear inverse)")
    ax[0].axhline(12.24, color="gray", ls=":", label="paper (3 harmonics, linear inverse): 12.24 s")
    ax[0].set_xlabel("splines per tip angle")
    ax[0].set_ylabel("tf* [s]")
    ax[0].grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[1].plot(n, [r["window_s"] for r in rows], "s-", label="whole actuation window (pre + tf* + post)")
    ax[1].plot(n, [r["tf_s"] + r["pre_actuation_used_s"] + r["post_actuation_used_s"] for r in rows], "^-",
               label=f"tf* + tails above {ACTING:g} of a bound")
    ax[1].plot(n, [r["tf_s"] for r in rows], "o-", label="tf*")
    ax[1].set_xlabel("splines per tip angle")
    ax[1].set_ylabel("[s]")
    ax[1].grid(alpha=0.3)
    ax[1].legend(fontsize=8)
    fig.suptitle(f"Paper's case, quintic B-splines, nonlinear inverse, every plan flown on the nonlinear robot\n{COMMAND}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out + ".png", dpi=110)


if __name__ == "__main__":
    main()
