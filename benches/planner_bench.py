"""The planner's speed targets (issue: the fastest plan the robot can fly):
cold nonlinear spline plans of the paper's case and the default `flexspace plan`.

    python3 benches/planner_bench.py [--repeat 1] [--sizes 20 40] [--no-cli]
    python3 benches/planner_bench.py --linear [--repeat 5] [--clarabel-lps]
    python3 benches/planner_bench.py --best

``--best`` prints the default job's size continuation alone
(``plan_best(Scenario.paper())``: 10, 15, 25, 45 nested splines, each from
the last): each size's wall time, tf*, tf evaluations and SCP iterations,
then the whole continuation's.

``--linear`` (issue 17, the linear inverse's planner) instead prints, with the
load average before each figure: the paper's plan (3 harmonics, verification
included) ours and driven by benches/baseline.py's inverse, interleaved, and
their ratio; the cold plan of 50 spline coefficients; the 16-scenario sweep of
examples/sweep_targets.toml by ``plan_many`` on 1 and 2 processes and their
ratio (``--repeat`` rounds, at least 3, each of 1 process, 2, and 2 on a fresh
ProcessPoolExecutor, plan_many's processes before; the median of the rounds'
ratios, each round's printed), the same for ``flexspace sweep`` of that file (its
warm starts, its table written), beside how much of a second core the machine gave in those minutes
(a CPU-bound loop alone against two side by side; an indication, itself noisy); and a profile of the paper's
plan (where its time goes). With
``--clarabel-lps`` also the paper's plan and the 50-coefficient plan with the
minimax LPs by clarabel against the core's LP (src/lp.rs), in the same run.

Prints, per case, the median wall time over ``--repeat`` runs, tf*, the number
of tf evaluations and fixed-tf iterations, and the nonlinear solves (values
and tangents) the plan needed; then the default `flexspace plan` (both plans,
comparisons, figures) end to end. Targets: 20 splines <= 10 s, 40 splines <=
30 s, the default command <= 60 s.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import statistics
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))

import flexspace_rs as fs  # noqa: E402
from nonlinear_bench import median_time  # noqa: E402


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def _clarabel_lps(paper, sc, repeat: int) -> None:
    """The paper's plan and the 50-coefficient plan with the minimax LPs solved
    by clarabel (the planner's LPs before src/lp.rs) against the core's LP,
    interleaved in this run."""
    from flexspace_rs.planning import programs

    times = {"core": [], "clarabel": []}
    plans = {}
    for _ in range(repeat):
        for name, solver in (("core", programs.lp_core), ("clarabel", programs.lp_clarabel)):
            programs.minimax_lp = solver
            try:
                t0 = time.perf_counter()
                plans[name] = fs.plan(paper)
                times[name].append(time.perf_counter() - t0)
            finally:
                programs.minimax_lp = programs.lp_core
    mc, mk = statistics.median(times["core"]), statistics.median(times["clarabel"])
    print(f"{'paper plan, LPs by the core / by clarabel [ms]':<52s} {1e3 * mc:9.1f} / {1e3 * mk:.1f}   "
          f"{mk / mc:.2f}x; tf* {plans['core'].tf:.9f} / {plans['clarabel'].tf:.9f} s; {_load()}", flush=True)
    for name, solver in (("core", programs.lp_core), ("clarabel", programs.lp_clarabel)):
        programs.minimax_lp = solver
        try:
            t0 = time.perf_counter()
            p = fs.plan(sc)
            dt = time.perf_counter() - t0
        finally:
            programs.minimax_lp = programs.lp_core
        print(f"{f'50 spline coefficients, LPs by {name} [s]':<52s} {dt:9.2f}   tf* = {p.tf:.9f} s, "
              f"{sum(e.subproblems for e in p.history)} LPs; {_load()}", flush=True)


def _spin(n: int = 2_000_000) -> float:
    """A fixed CPU-bound pure-Python loop; its wall time [s]."""
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t0


def machine_ceiling() -> float:
    """This machine's own speed-up of two processes over one on the same
    CPU-bound work (a loop alone, then two copies side by side: 2 x alone /
    side by side): how much of a second core the machine gives in these
    minutes. An indication, not a bound: one reading takes ~0.3 s, and on
    this VM the two cores' speeds change within seconds (single readings
    0.96-2.54x in one hour)."""
    alone = _spin()
    t0 = time.perf_counter()
    pids = []
    for _ in range(2):
        pid = os.fork()
        if pid == 0:  # the child: the same loop, then out without any clean-up
            _spin()
            os._exit(0)
        pids.append(pid)
    for pid in pids:
        os.waitpid(pid, 0)
    both = time.perf_counter() - t0
    return 2 * alone / both


def linear(repeat: int, clarabel_lps: bool = False) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("flexspace_bench", os.path.join(os.path.dirname(__file__), "bench.py"))
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # its dataclasses look their module up
    spec.loader.exec_module(bench)
    paper = fs.Scenario.paper()
    p = fs.plan(paper)  # warm: the scenario's model cached, as in benches/bench.py
    lps = sum(e.subproblems for e in p.history)
    print(f"paper plan: tf* = {p.tf:.9f} s, {len(p.history)} tf evaluations, {lps} LPs; {_load()}")
    ours, base = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fs.plan(paper)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        bench.baseline_plan(paper)
        base.append(time.perf_counter() - t0)
    mo, mb = statistics.median(ours), statistics.median(base)
    print(f"{'paper plan, ours [ms]':<52s} {1e3 * mo:9.1f}   (target <= 50 ms)")
    print(f"{'paper plan, driven by the baseline inverse [ms]':<52s} {1e3 * mb:9.1f}   ratio {mb / mo:.1f}x "
          f"(target >= 15x); {_load()}", flush=True)
    sc = paper.replace(family="spline", n_harmonics=25)
    dt, p = median_time(lambda: fs.plan(sc), max(1, repeat // 2))
    print(f"{'50 spline coefficients, linear, cold [s]':<52s} {dt:9.2f}   tf* = {p.tf:.9f} s, "
          f"{sum(e.subproblems for e in p.history)} LPs (target <= 1.5 s); {_load()}", flush=True)
    if clarabel_lps:
        _clarabel_lps(paper, sc, repeat)
    from flexspace_rs.studies import plan_many
    from flexspace_rs.sweeps.spec import load_spec

    scen = [pt.scenario for pt in load_spec(os.path.join(os.path.dirname(__file__), "..", "examples",
                                                         "sweep_targets.toml")).points()]
    # Rounds in turn: 1 process, 2 (plan_many's own: this process and one forked child), and 2 on a
    # fresh ProcessPoolExecutor (fs.local_executor(2), plan_many's own processes before the forked
    # team), the median of each one's ratio to the round's serial time: one pair's ratio moves by 0.2
    # with this machine's minute.
    from flexspace_rs.studies import local_executor

    def on_a_fresh_pool() -> None:
        with local_executor(2) as ex:
            plan_many(scen, executor=ex, progress=False)

    runs = {"1": lambda: plan_many(scen, workers=1, progress=False),
            "2": lambda: plan_many(scen, workers=2, progress=False), "pool": on_a_fresh_pool}
    walls, ceilings = {k: [] for k in runs}, []
    for _ in range(max(3, repeat)):
        ceilings.append(machine_ceiling())
        for k, run in runs.items():
            t0 = time.perf_counter()
            run()
            walls[k].append(time.perf_counter() - t0)
    ratios = {k: [a / b for a, b in zip(walls["1"], walls[k])] for k in ("2", "pool")}
    for k, what in (("1", "1 process"), ("2", "2 processes"), ("pool", "2 pool processes (before)")):
        print(f"{f'{len(scen)}-scenario sweep, {what}, median [s]':<52s} "
              f"{statistics.median(walls[k]):9.3f}   {_load()}", flush=True)
    print(f"{'sweep speed-up, 2 processes over 1 (median of rounds)':<52s} {statistics.median(ratios['2']):9.3f}x  "
          f"(target >= 1.8x); rounds {' '.join(f'{r:.3f}' for r in ratios['2'])}")
    print(f"{'  the same on a fresh process pool (before)':<52s} {statistics.median(ratios['pool']):9.3f}x  "
          f"rounds {' '.join(f'{r:.3f}' for r in ratios['pool'])}")
    print(f"{'  pool / plan_many own, wall time (median of rounds)':<52s} "
          f"{statistics.median(a / b for a, b in zip(walls['pool'], walls['2'])):9.3f}x", flush=True)
    # `flexspace sweep examples/sweep_targets.toml` as the CLI runs it (warm starts, sweep.csv written).
    from flexspace_rs.sweeps import run_sweep

    cli_ratios = []
    spec = load_spec(os.path.join(os.path.dirname(__file__), "..", "examples", "sweep_targets.toml"))
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(max(3, repeat)):
            w = {}
            for workers in (1, 2):
                t0 = time.perf_counter()
                run_sweep(spec, os.path.join(tmp, "out"), workers=workers, force=True, progress=False)
                w[workers] = time.perf_counter() - t0
            cli_ratios.append(w[1] / w[2])
    print(f"{'flexspace sweep (warm starts), 2 processes over 1':<52s} {statistics.median(cli_ratios):9.2f}x  "
          f"median of pairs {' '.join(f'{r:.2f}' for r in cli_ratios)}", flush=True)
    print(f"{'the machine: 2 CPU-bound loops over 1 (median)':<52s} {statistics.median(ceilings):9.2f}x  "
          f"(a second core's worth in these minutes, itself noisy); each {' '.join(f'{r:.2f}' for r in ceilings)}", flush=True)
    # The same with a pool started once and kept (fs.local_executor passed to plan_many), against the
    # serial sweep warm too: medians of 3, so that neither side pays its first plan's imports.
    serial, _ = median_time(lambda: plan_many(scen, workers=1, progress=False), 3)
    with local_executor(2) as ex:
        list(ex.map(abs, [1, 2]))  # the workers started before the timer
        pooled, _ = median_time(lambda: plan_many(scen, executor=ex, progress=False), 3)
    print(f"{'sweep, warm: 1 process / 2 kept processes [s]':<52s} {serial:9.2f} / {pooled:.2f}   "
          f"{serial / pooled:.2f}x  (target >= 1.8x); {_load()}", flush=True)
    prof = cProfile.Profile()
    prof.runcall(fs.plan, paper)
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(14)
    print("profile of the paper's plan (under cProfile, by own time):")
    lines = out.getvalue().splitlines()
    print("\n".join([ln for ln in lines[:6] if "function calls" in ln] + lines[6:]))


def best() -> None:
    from flexspace_rs.planning import plan_best

    print(f"{'case':<52s} {'wall [s]':>9s} {'tf* [s]':>18s} {'tf evals':>8s} {'SCP it':>7s}", flush=True)

    def show(step) -> None:  # noqa: ANN001
        start = "warm from the last" if step.warm else "cold"
        print(f"{f'plan_best, {step.size} splines ({start})':<52s} {step.wall_time:9.2f} "
              f"{step.tf!r:>18s} {step.evaluations:8d} {step.iterations:7d}", flush=True)

    found = plan_best(fs.Scenario.paper(), progress=show)
    print(f"{f'plan_best, the whole continuation (stopped: {found.stopped})':<52s} {found.wall_time:9.2f} {found.plan.tf!r:>18s}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--linear", action="store_true", help="the linear inverse's planner (issue 17)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--clarabel-lps", action="store_true",
                    help="with --linear: also the plans with clarabel's minimax LPs (the core LP's gain)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--no-cli", action="store_true")
    ap.add_argument("--best", action="store_true", help="the default job's size continuation alone, size by size")
    args = ap.parse_args()
    if args.best:
        return best()
    if args.linear:
        return linear(max(args.repeat, 1), args.clarabel_lps)
    print(f"{'case':<52s} {'wall [s]':>9s} {'tf* [s]':>9s} {'tf evals':>8s} {'SCP it':>7s}")
    for n in args.sizes:
        sc = fs.Scenario.paper(family="spline", n_harmonics=n)
        dt, p = median_time(lambda: fs.plan(sc, inverse="nonlinear"), args.repeat)
        print(f"{f'cold plan, {n} splines, nonlinear inverse':<52s} {dt:9.2f} {p.tf:9.4f} {len(p.history):8d} "
              f"{sum(e.iterations for e in p.history):7d}", flush=True)
    if not args.no_cli:
        from flexspace_rs.cli import main as cli

        with tempfile.TemporaryDirectory() as d:
            dt, code = median_time(lambda: cli(["plan", "--out", os.path.join(d, "o"), "--force", "--quiet"]), args.repeat)
        print(f"{'flexspace plan (default: best plan + the paper, figures)':<52s} {dt:9.2f}  exit {code}")


if __name__ == "__main__":
    main()
