"""Where the 16-scenario sweep's speed-up on 2 processes goes (issue 17's
throughput target, BENCHMARKS.md): each cost that separates ``plan_many`` on 2
local processes from half the serial time, measured on its own.

    python3 benches/sweep_overheads.py [--repeat 5]

Prints, medians of ``--repeat``:

- the fixed cost of 2 processes: ``plan_many`` of 16 plans that end at once
  (the sweep's infeasible point, ~1 ms each) on 1 process, on its own 2
  (this process and a forked child, ``flexspace_rs._forked_team``), and on a
  fresh ProcessPoolExecutor of 2 (``local_executor(2)``, plan_many's own
  before: forks, the pool's threads and queues, the workers' exit), and this
  process's fork and a child's exit alone;
- a fresh worker's first plan: the paper's plan in a child forked from this
  (warm) process, first and second time, with the child's minor page faults
  in the first (copy-on-write of the parent's heap), and what one fault costs
  here (a page first written in a child, copied; a fresh page, zero-filled);
- two plans side by side: the paper's plan in two forked children at once
  against one alone, and the same for a CPU-bound pure-Python loop (how much
  of a second core the machine gives this work in these minutes);
- the sweep: 1 process, 2 processes (plan_many's own), their ratio, and the
  sum of its plans' times in the processes against the serial sum.
"""

from __future__ import annotations

import argparse
import mmap
import os
import resource
import statistics
import time

import flexspace_rs as fs
from flexspace_rs.studies import local_executor, plan_many
from flexspace_rs.sweeps.spec import load_spec
from planner_bench import _spin as spin  # the same CPU-bound loop as its machine row

SWEEP = os.path.join(os.path.dirname(__file__), "..", "examples", "sweep_targets.toml")
PAGES = 2048


def in_children(work, n: int = 1) -> list[list[float]]:  # noqa: ANN001
    """work() (a list of floats) in n children forked at once; their results."""
    kids = []
    for _ in range(n):
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            try:
                os.write(w, " ".join(repr(float(x)) for x in work()).encode())
            finally:
                os._exit(0)
        os.close(w)
        kids.append((pid, r))
    out = []
    for pid, r in kids:
        chunks = []
        while chunk := os.read(r, 4096):
            chunks.append(chunk)
        os.close(r)
        os.waitpid(pid, 0)
        out.append([float(x) for x in b"".join(chunks).split()])
    return out


def fork_and_exit() -> tuple[float, float]:
    """[s] of os.fork() here, and of a child's exit (waited for)."""
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    t1 = time.perf_counter()
    os.waitpid(pid, 0)
    return t1 - t0, time.perf_counter() - t1


def timed_plan(sc) -> float:  # noqa: ANN001
    t0 = time.perf_counter()
    fs.plan(sc)
    return time.perf_counter() - t0


def minflt() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def first_plans(sc) -> list[float]:  # noqa: ANN001
    """In a fresh child: first plan [s], second plan [s], minor faults of the first."""
    f0 = minflt()
    a = timed_plan(sc)
    f1 = minflt()
    return [a, timed_plan(sc), f1 - f0]


def touch(m: mmap.mmap) -> float:
    """[us] per page to write one byte into each page of m."""
    t0 = time.perf_counter()
    for i in range(0, PAGES * mmap.PAGESIZE, mmap.PAGESIZE):
        m[i] = 1
    return (time.perf_counter() - t0) / PAGES * 1e6


def fault_costs() -> list[float]:
    """[us] per page: written first in a child (copied), and fresh there (zero-filled)."""
    shared = mmap.mmap(-1, PAGES * mmap.PAGESIZE)
    touch(shared)  # the parent's pages
    return in_children(lambda: [touch(shared), touch(mmap.mmap(-1, PAGES * mmap.PAGESIZE))])[0]


def side_by_side(work) -> float:  # noqa: ANN001
    """Two copies of work() (-> [s]) side by side in two children, against one alone: the slowdown."""
    alone = in_children(lambda: [work()])[0][0]
    both = in_children(lambda: [work()], 2)
    return statistics.mean(b[0] for b in both) / alone


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    rep = max(1, ap.parse_args().repeat)
    med = statistics.median
    paper = fs.Scenario.paper()
    scen = [pt.scenario for pt in load_spec(SWEEP).points()]
    fs.plan(paper)
    plan_many(scen, workers=1, progress=False)  # every scenario's model built here, as a sweep's parent has
    cheap = [scen[-1]] * len(scen)  # the sweep's infeasible point: refused after ~1 ms
    def on_a_fresh_pool() -> None:
        with local_executor(2) as ex:
            plan_many(cheap, executor=ex, progress=False)

    runs = {"1": lambda: plan_many(cheap, workers=1, progress=False),
            "2": lambda: plan_many(cheap, workers=2, progress=False), "pool": on_a_fresh_pool}
    null = {k: [] for k in runs}
    forks, exits = [], []
    for _ in range(rep):
        for k, run in runs.items():
            t0 = time.perf_counter()
            run()
            null[k].append(time.perf_counter() - t0)
        f, e = fork_and_exit()
        forks.append(f)
        exits.append(e)
    print(f"fixed cost: {len(cheap)} ~1 ms plans by plan_many on 1 process / its own 2 / a fresh pool of 2: "
          f"{1e3 * med(null['1']):.1f} / {1e3 * med(null['2']):.1f} / {1e3 * med(null['pool']):.1f} ms; "
          f"this process's fork {1e3 * med(forks):.2f} ms, a child's exit {1e3 * med(exits):.2f} ms", flush=True)
    firsts = [in_children(lambda: first_plans(paper))[0] for _ in range(rep)]
    costs = [fault_costs() for _ in range(rep)]
    print(f"a fresh worker's paper plan, first / second: {1e3 * med(f[0] for f in firsts):.1f} / "
          f"{1e3 * med(f[1] for f in firsts):.1f} ms, the first with {med(f[2] for f in firsts):.0f} minor page faults; "
          f"a page fault here: {med(c[0] for c in costs):.2f} us copied, {med(c[1] for c in costs):.2f} us zero-filled",
          flush=True)
    plans = [side_by_side(lambda: sum(timed_plan(paper) for _ in range(5))) for _ in range(rep)]
    loops = [side_by_side(spin) for _ in range(rep)]
    print(f"side by side / alone, 2 children: 5 paper plans {med(plans):.3f} ({' '.join(f'{x:.3f}' for x in plans)}), "
          f"a pure-Python loop {med(loops):.3f} ({' '.join(f'{x:.3f}' for x in loops)})", flush=True)
    walls = {1: [], 2: []}
    sums = {1: [], 2: []}
    for _ in range(rep):
        for w in (1, 2):
            t0 = time.perf_counter()
            out = plan_many(scen, workers=w, progress=False)
            walls[w].append(time.perf_counter() - t0)
            sums[w].append(sum(o.wall_time for o in out))
    ratios = [a / b for a, b in zip(walls[1], walls[2])]
    print(f"the sweep ({len(scen)} plans): 1 / 2 processes {1e3 * med(walls[1]):.0f} / {1e3 * med(walls[2]):.0f} ms, "
          f"ratio {med(ratios):.2f}x ({' '.join(f'{r:.2f}' for r in ratios)}); the plans' own times summed "
          f"{1e3 * med(sums[1]):.0f} ms serial, {1e3 * med(sums[2]):.0f} ms on 2 processes "
          f"(half: {0.5e3 * med(sums[2]):.0f} ms)", flush=True)


if __name__ == "__main__":
    main()
