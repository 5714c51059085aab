"""Cost of one nonlinear stable inverse with tangents as the nonlinear planner
calls it (issue 13, "Speed"), side by side for several builds of the core.

The paper's scenario with spline families, the planner's grid (1,201 nodes)
and its constraint-free directions, warm-started from the converged solve,
at the coefficients of docs/families.json: the nonlinear 20-spline plan
(tf* = 9.764 s) and the linearized 40-spline plan (tf 10.711 s, moved up by
0.25 s steps until the nonlinear iteration converges there). Each build is
a directory holding the `flexspace_rs` package with its compiled core; the
builds run interleaved, one subprocess per measurement, and the table shows
the medians.

    PYTHONPATH=$PWD/python python3 benches/nonlinear_tangent_bench.py \
        --build before=/path/to/old/python --build after=$PWD/python [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

ONE = r"""
import json, sys, time
import numpy as np
import flexspace_rs as fs
from flexspace_rs.errors import ConvergenceError
from flexspace_rs.planning.nonlinear_provider import NonlinearInverse
size, tf, coeffs, repeat = json.loads(sys.argv[1])
sc = fs.Scenario.paper(family="spline", n_harmonics=size)
c = np.reshape(np.asarray(coeffs, dtype=float), -1)
for k in range(8):
    prov = NonlinearInverse(sc, tf + 0.25 * k)
    try:
        base = prov._solve(c)
        break
    except ConvergenceError:
        continue
ts = []
for _ in range(repeat):
    t0 = time.perf_counter()
    tan = prov._tangent(c, base)
    ts.append(time.perf_counter() - t0)
print(json.dumps({"tf": prov.tf, "p": prov._dirs.shape[1], "nodes": int(tan.inv.t.size),
                  "times": ts, "steps": int(tan.inv.tangent_iterations)}))
"""


def cases() -> list[tuple[str, int, float, list]]:
    with open(ROOT / "docs" / "families.json") as f:
        sweeps = json.load(f)["sweeps"]
    step = {(s["family"], s["inverse"], st["size"]): st for s in sweeps for st in s["steps"]}
    out = []
    for label, key in (("nonlinear plan", ("spline", "nonlinear", 20)), ("linearized plan", ("spline", "linear", 40))):
        st = step[key]
        out.append((label, key[2], st["tf_s"], st["coeffs"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", action="append", required=True, help="NAME=DIR, DIR holding the flexspace_rs package")
    ap.add_argument("--repeat", type=int, default=3, help="calls per measurement (the median is kept)")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds over the builds")
    args = ap.parse_args()
    builds = [b.split("=", 1) for b in args.build]
    print(f"load average {os.getloadavg()[0]:.2f}")
    rows = []
    for label, size, tf, coeffs in cases():
        times: dict[str, list[float]] = {name: [] for name, _ in builds}
        info = {}
        for _ in range(args.rounds):
            for name, path in builds:
                env = dict(os.environ, PYTHONPATH=path)
                res = subprocess.run(
                    [sys.executable, "-c", ONE, json.dumps([size, tf, coeffs, args.repeat])],
                    env=env, capture_output=True, text=True, check=True,
                )
                r = json.loads(res.stdout.strip().splitlines()[-1])
                times[name] += r["times"]
                info[name] = r
        rows.append((label, size, info, {k: statistics.median(v) for k, v in times.items()}))
    names = [n for n, _ in builds]
    print("| splines | point | tf [s] | directions | " + " | ".join(f"{n} [s]" for n in names)
          + f" | {names[0]} / {names[-1]} | GMRES steps (most) |")
    print("|---:|---|---:|---:|" + "---:|" * len(names) + "---:|---:|")
    for label, size, info, med in rows:
        r = info[names[-1]]
        print(f"| {size} | {label} | {r['tf']:.3f} | {r['p']} | " + " | ".join(f"{med[n]:.3f}" for n in names)
              + f" | {med[names[0]] / med[names[-1]]:.2f} | {r['steps']} |")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
