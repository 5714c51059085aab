"""Wall time of one cold nonlinear spline plan (issue 13, "Speed"): the
paper's scenario with N splines per tip angle, planned with the nonlinear
inverse from nothing, with tf*, the process's CPU time (all threads), the
nonlinear solves it ran, the load average before and after and the time of
day (the machine is shared: report the load with every figure).

One build, one plan:

    PYTHONPATH=$PWD/python python3 benches/nonlinear_plan_bench.py 20

Builds side by side (each plan in a fresh process, the builds interleaved,
`--repeat` rounds), e.g. this tree against an older package with its core:

    python3 benches/nonlinear_plan_bench.py 20 40 --build after=$PWD/python \\
        --build before=/path/to/old/python --repeat 2

Under a load above the core count the wall time mostly measures the other
jobs; the CPU time is the steadier figure of the work done.
"""

import argparse
import json
import os
import subprocess
import sys
import time


def one_plan(size: int) -> dict:
    import flexspace_rs as fs
    from flexspace_rs.planning import nonlinear_provider

    counts = {"solves": 0, "tangent_solves": 0}
    init = nonlinear_provider.NonlinearInverse.__init__

    def counting_init(self, *a, **k):
        init(self, *a, **k)
        providers.append(self)

    providers: list = []
    nonlinear_provider.NonlinearInverse.__init__ = counting_init
    load0, t0, c0 = os.getloadavg()[0], time.perf_counter(), time.process_time()
    plan = fs.plan(fs.Scenario.paper(family="spline", n_harmonics=size), inverse="nonlinear")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    for p in providers:
        counts["solves"] += p.solves
        counts["tangent_solves"] += p.tangent_solves
    return dict(size=size, tf=plan.tf, wall=wall, cpu=cpu, load=(load0, os.getloadavg()[0]),
                utc=time.strftime("%H:%M", time.gmtime()), **counts)


def line(label: str, r: dict) -> str:
    return (f"{label:>10} N={r['size']:<3} tf*={r['tf']:.6f} wall={r['wall']:6.1f}s cpu={r['cpu']:6.1f}s "
            f"solves={r['solves']} (tangents {r['tangent_solves']}) load {r['load'][0]:.1f}-{r['load'][1]:.1f} {r['utc']} UTC")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sizes", nargs="*", type=int, default=[20], help="splines per tip angle (default 20)")
    ap.add_argument("--build", action="append", default=[], metavar="LABEL=PYTHONPATH",
                    help="a build to run (its package directory); repeat for side by side; default: the importable one")
    ap.add_argument("--repeat", type=int, default=1, help="rounds over the builds (default 1)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # one plan, as a child process
    args = ap.parse_args()
    if args.json:
        print(json.dumps(one_plan(args.sizes[0])))
        return
    if not args.build:
        for size in args.sizes:
            print(line("this build", one_plan(size)), flush=True)
        return
    builds = [b.split("=", 1) for b in args.build]
    results: dict[tuple[str, int], list[dict]] = {}
    for _ in range(args.repeat):
        for size in args.sizes:
            for label, path in builds:
                env = dict(os.environ, PYTHONPATH=path)
                out = subprocess.run([sys.executable, __file__, str(size), "--json"], env=env, check=True,
                                     capture_output=True, text=True).stdout
                r = json.loads(out.strip().splitlines()[-1])
                results.setdefault((label, size), []).append(r)
                print(line(label, r), flush=True)
    if len(builds) > 1:
        (first, _), *rest = builds
        for size in args.sizes:
            for label, _ in rest:
                a, b = results[(label, size)], results[(first, size)]
                ratio = lambda key: sorted(x[key] for x in a)[len(a) // 2] / sorted(x[key] for x in b)[len(b) // 2]
                print(f"N={size}: median {label} / {first}: wall {ratio('wall'):.2f}, cpu {ratio('cpu'):.2f}")


if __name__ == "__main__":
    main()
