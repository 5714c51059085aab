"""The report's figures drawn on one core against two (report.figures.run_jobs),
in turn in one process, and whether the files are the same bytes.

    python3 benches/report_bench.py [--repeat 3]

Plans the main job's first size (``plan_best(Scenario.paper(), budget=1)``:
10 splines, nonlinear inverse) and the paper's plan once, then writes the
main job's report (``report.write_report`` with linear_vs_nonlinear.png) into
a fresh folder ``--repeat`` times each way, one core (no fork) and two in
turn. Prints each way's times [s], the median ratio of the pairs and the
files that differ between the two ways (none expected).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import flexspace_rs as fs
from flexspace_rs import compare, report
from flexspace_rs.planning import plan_best
from flexspace_rs.report import figures


def files(folder: str) -> dict[str, bytes]:
    out = {}
    for name in sorted(os.listdir(folder)):
        with open(os.path.join(folder, name), "rb") as f:
            out[name] = f.read()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    rep = max(1, ap.parse_args().repeat)
    best = compare.study(plan_best(fs.Scenario.paper(), budget=1).plan)
    paper = compare.study(fs.plan(fs.Scenario.paper()))
    safe = figures.fork_is_safe
    times: dict[str, list[float]] = {"one core": [], "two cores": []}
    written: dict[str, dict[str, bytes]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rep):
            for way, fork in (("one core", False), ("two cores", True)):
                figures.fork_is_safe = (lambda: False) if not fork else safe
                out = os.path.join(tmp, f"{way}-{r}")
                os.makedirs(out)
                t0 = time.perf_counter()
                report.write_report(out, best, headline="benchmark",
                                    extra=(lambda d: report.write_inverse_comparison(d, paper, best),))
                times[way].append(time.perf_counter() - t0)
                written[way] = files(out)
    figures.fork_is_safe = safe
    for way, ts in times.items():
        print(f"{way:<10s} {' '.join(f'{t:.2f}' for t in ts)} s (median {statistics.median(ts):.2f} s)")
    ratios = [a / b for a, b in zip(times["two cores"], times["one core"])]
    print(f"two / one core, median of pairs: {statistics.median(ratios):.3f}x")
    a, b = written["one core"], written["two cores"]
    differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    print(f"{len(a)} files; differing between the two ways: {', '.join(differ) or 'none'}")


if __name__ == "__main__":
    main()
