"""The ``flexspace`` command: argument parsing, progress, exit codes. No numerics here.

Exit codes: 0 a plan was made; 2 the scenario is infeasible, has zero
dynamics that stable inversion cannot handle (not hyperbolic), or the input is
bad (the message says which bound or which key, and why); 1 an unexpected
internal error (``--debug`` shows its traceback).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import time
from typing import Callable, Iterator, Sequence

from ._startup import EXIT_INTERRUPTED, release_startup_guard

EXIT_OK, EXIT_INTERNAL, EXIT_BAD = 0, 1, 2

_DESCRIPTION = """\
Optimal motion planning of a flexible space robot by stable inversion.

A rigid station carries a planar arm of two flexible links. `flexspace plan`
finds the fastest maneuver of the tip angles (or, with weights W_q, W_u, the
one with the least tf + J_e) whose link vibration q, joint torques u and
station motion v, v' stay within bounds at all times, pre- and
post-actuation included; then it compares it with the heuristic cycloid, redoes
the paper's Table 2 and flies the plan on the nonlinear model.

With no options, `flexspace plan` gives the fastest maneuver of the paper's
case that holds every bound on the nonlinear robot (quintic B-splines and the
exact nonlinear inverse, the size grown by nested continuation within
--budget seconds), flown open loop on the simulated nonlinear robot, next to
the paper's own method (3 harmonics, linearized inverse) flown the same way.
"""

_PLAN_EPILOG = """\
examples:
  flexspace plan                          the paper's case: the fastest plan the robot can fly, and the paper's method
  flexspace plan --inverse linear --family harmonic --size 3   the paper's method alone (tf* about 12.05 s)
  flexspace plan --family spline --size 40 --inverse nonlinear   one family and size, nonlinear inverse
  flexspace plan my.toml --out results    a scenario from a TOML file
  flexspace plan --harmonics 5 --no-figures --json plan.json
  flexspace plan --family spline --size 14   the paper's case with 14 quintic B-splines per tip angle
  flexspace scenario --paper > my.toml    start a scenario file from the paper's
  flexspace plan --inverse both           the paper's plan next to one that holds on the nonlinear robot

units: SI (m, kg, s, N m); angles in radians in Python, in degrees in TOML
files (keys ending in _deg, _deg_s). Bounds are component-wise, |x(t)| <= eps.

outputs (in --out, default ./plan-out; an existing non-empty folder is kept
unless --force): report.md, PNG figures, plan.json (every number), written
into a staging folder and moved into place only when complete. --out is
refused, even with --force, when it is empty, ".", a folder above the current
one, "/", the home folder, or a folder holding files flexspace did not write
(its own folders carry the marker file .flexspace-output). Progress goes to stderr, the summary to stdout.
exit codes: 0 planned, 2 infeasible scenario, no plan found or bad input (the
message says why and what to try), 1 internal error.
"""

_SCENARIO_EPILOG = """\
examples:
  flexspace scenario --paper              print the paper's scenario as TOML
  flexspace scenario my.toml              check a scenario file, print it normalized
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexspace", description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    pl = sub.add_parser("plan", help="plan a maneuver and write the report", description=_DESCRIPTION,
                        epilog=_PLAN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    pl.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                    help="scenario file (default: the paper's case, `flexspace scenario --paper`)")
    pl.add_argument("--out", default="plan-out", metavar="DIR", help="output folder (default: plan-out)")
    pl.add_argument("--family", choices=("harmonic", "spline"),
                    help="output family: the paper's harmonics (5) or clamped quintic B-splines (default: the scenario's, harmonic)")
    pl.add_argument("--size", type=int, metavar="N",
                    help=f"basis functions per tip angle (default: the scenario's, 3; {_DEFAULT_SPLINE_SIZE} when switching to splines)")
    pl.add_argument("--harmonics", type=int, metavar="N", help="alias of --size for the harmonic family")
    pl.add_argument("--causal", action="store_true",
                    help="a causal plan: every motion inside [0, tf] (at rest at 0 and from tf on, no pre- or "
                         "post-actuation); needs a family larger than the paper's 3 harmonics (e.g. --family spline --size 20)")
    pl.add_argument("--json", metavar="FILE", help="where to write every number as JSON (default: DIR/plan.json)")
    pl.add_argument("--no-figures", action="store_true", help="skip the PNG figures (report.md and JSON still written)")
    pl.add_argument("--pd", nargs=2, type=float, metavar=("KP", "KD"),
                    help="PD gains of Table 2 [N m/rad, N m s/rad] (default: 400 300)")
    pl.add_argument("--check-pd", nargs=2, type=float, metavar=("KP", "KD"), default=(0.0, 0.0),
                    help="light PD added to u* in the nonlinear check (default: 0 0, pure feed-forward)")
    pl.add_argument("--search", choices=("brent", "bisection"), default="brent",
                    help="how the tf bracket is shrunk to 1e-3 s (default: brent)")
    pl.add_argument("--spacing", type=float, default=0.01, metavar="S",
                    help="dense-grid spacing [s] for the bounds (default: 0.01; peaks are refined between samples)")
    pl.add_argument("--quiet", action="store_true", help="no progress on stderr")
    pl.add_argument("--force", action="store_true", help="replace the contents of an existing, non-empty --out folder")
    pl.add_argument("--inverse", choices=("linear", "nonlinear", "both"),
                    help="linear: the paper's closed-form inverse of the linearized zero dynamics; "
                         "nonlinear: the exact inverse of the nonlinear zero dynamics, so that the bounds hold "
                         "on the nonlinear robot (slower); both: plan with each and compare them side by side. "
                         "Default: with --family/--size, nonlinear; with a scenario file, linear; with neither, "
                         "the fastest plan the robot can fly next to the paper's method")
    pl.add_argument("--best", action="store_true",
                    help="plan the fastest maneuver that holds on the nonlinear robot (nested spline continuation) "
                         "also for a scenario file, next to the paper's method on it (the default without a file)")
    pl.add_argument("--budget", type=float, default=None, metavar="S",
                    help=f"time budget [s] of the size continuation of the default / --best plan (default: "
                         f"{_BEST_BUDGET:g}); the first size is always planned")

    sc = sub.add_parser("scenario", help="print a scenario as TOML", epilog=_SCENARIO_EPILOG,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    g = sc.add_mutually_exclusive_group(required=True)
    g.add_argument("--paper", action="store_true", help="the paper's case (MODEL.md Sec. 7)")
    g.add_argument("file", nargs="?", metavar="SCENARIO.toml", help="a scenario file to check and print")
    sc.add_argument("--causal", action="store_true", help="print it with causal = true (every motion inside [0, tf])")
    _sweep_parser(sub)
    _show_parsers(sub)
    _fly_parser(sub)
    return p


_SHOW_EPILOG = """\
examples:
  flexspace plan --out plan-out && flexspace show plan-out/plan.json --out again
                       the same report (summary, figures, robot animation), not planned again

The plan file's scenario, tf, coefficients and inverse are read back
(docs/plan-schema.md) and the stable inverse is recomputed from them; its
peaks must equal the file's. exit codes: 0 written, 2 bad input (another
version, a missing or wrongly typed field, a truncated file), 1 internal error.
"""


def _show_parsers(sub) -> None:  # noqa: ANN001
    from .io import MAX_TABLE_ROWS, TABLE_FORMATS

    sh = sub.add_parser("show", help="write the report of a plan file again, without planning",
                        description="Re-render the full report of a written plan (summary, figures, animation).",
                        epilog=_SHOW_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sh.add_argument("plan", metavar="PLAN.json", help="a plan file written by `flexspace plan`")
    sh.add_argument("--out", default="show-out", metavar="DIR", help="output folder (default: show-out)")
    sh.add_argument("--no-figures", action="store_true", help="skip the figures (report.md and JSON still written)")
    sh.add_argument("--force", action="store_true", help="replace the contents of an existing, non-empty --out folder")
    sh.add_argument("--quiet", action="store_true", help="no progress on stderr")

    epilog = f"""\
examples:
  flexspace export plan-out/plan.json                       CSV at 100 Hz beside the plan file
  flexspace export plan-out/plan.json --format npz --rate 500 --out torques.npz

The table covers the whole actuation window (pre-actuation, the maneuver,
post-actuation) in rows uniform at --rate from the start of pre-actuation:
t [s], u1 u2 [N m], theta1 theta2 [rad], dtheta1 dtheta2 [rad/s],
y_d1 y_d2 [rad]. Its header names the scenario and tf, says to interpolate
linearly between rows and gives the error of that interpolation at the
chosen rate, column by column (measured against the inverse). At most
{MAX_TABLE_ROWS} rows. exit codes: 0 written, 2 bad input, 1 internal error.
"""
    ex = sub.add_parser("export", help="write a plan's torque and joint table for a flight computer (CSV or NPZ)",
                        description="Sample a plan file's maneuver as a time table.", epilog=epilog,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    ex.add_argument("plan", metavar="PLAN.json", help="a plan file written by `flexspace plan`")
    ex.add_argument("--format", default="csv", metavar="|".join(TABLE_FORMATS), help="csv (default) or npz")
    ex.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="rows per second (default: 100)")
    ex.add_argument("--out", metavar="FILE", help="where to write it (default: beside the plan, PLAN_table.csv / .npz)")
    ex.add_argument("--quiet", action="store_true", help="no progress on stderr")


_FLY_EPILOG = """\
examples:
  flexspace fly plan-out/plan.json --samples 200 --seed 7                open loop
  flexspace fly plan-out/plan.json --samples 200 --seed 7 --feedback lqr with the tracking controller

Each model is drawn from the uncertainty set (the plan's scenario's
[uncertainty] when it has one, else the options below, whose defaults are
issue 15's: EI and tip masses +-10%, zeta in [0, 0.02], 3 modes per link) and
flown on the nonlinear model (1) from the planned state at the start of
pre-actuation. --feedback lqr adds the time-varying LQR about the plan
(full-state measurement of the planning model's coordinates). Writes
DIR/flights.json (every model's peaks / bounds and tip error) and
DIR/flights.png. exit codes: 0 flown (violations are results), 2 bad input,
1 internal error.
"""


def _fly_parser(sub) -> None:  # noqa: ANN001
    fl = sub.add_parser("fly", help="fly a plan file on sampled nonlinear models (Monte Carlo), open or closed loop",
                        description="Monte Carlo flights of a plan on models drawn from an uncertainty set.",
                        epilog=_FLY_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    fl.add_argument("plan", metavar="PLAN.json", help="a plan file written by `flexspace plan`")
    fl.add_argument("--samples", type=int, default=50, metavar="N", help="models to fly (default: 50)")
    fl.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the sample (default: 0)")
    fl.add_argument("--feedback", choices=("none", "lqr"), default="none", help="none (u* open loop, default) or lqr")
    fl.add_argument("--EI", type=float, default=0.1, metavar="R", help="relative range of link EI (default: 0.1)")
    fl.add_argument("--density", type=float, default=0.0, metavar="R", help="relative range of link density (default: 0)")
    fl.add_argument("--tip-mass", type=float, default=0.1, metavar="R", help="relative range of tip masses (default: 0.1)")
    fl.add_argument("--hub-inertia", type=float, default=0.0, metavar="R", help="relative range of hub inertias (default: 0)")
    fl.add_argument("--zeta", type=float, nargs=2, default=(0.0, 0.02), metavar=("LO", "HI"),
                    help="range of the damping ratio (default: 0 0.02)")
    fl.add_argument("--truth-modes", type=int, default=3, metavar="N", help="modes per link of the models (default: 3)")
    fl.add_argument("--out", default="fly-out", metavar="DIR", help="output folder (default: fly-out)")
    fl.add_argument("--no-figures", action="store_true", help="skip the figure")
    fl.add_argument("--force", action="store_true", help="replace the contents of an existing, non-empty --out folder")
    fl.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _cmd_fly(args) -> int:  # noqa: ANN001
    import json

    from .errors import InvalidParameterError
    from .flights import fly
    from .io import load_plan
    from .scenario import write_text_atomic
    from .tracking import tracking_controller
    from .uncertainty import Uncertainty

    if args.samples < 1:
        raise InvalidParameterError(f"--samples must be at least 1, got {args.samples}")
    plan = load_plan(args.plan)
    unc = plan.scenario.uncertainty or Uncertainty(EI=args.EI, density=args.density, tip_mass=args.tip_mass,
                                                   hub_inertia=args.hub_inertia, zeta=tuple(args.zeta),
                                                   truth_modes=args.truth_modes)
    robots = unc.sample(args.samples, args.seed, plan.scenario.robot)
    with _staging(args) as (out, stage):
        law = None
        if args.feedback == "lqr":
            _say("flexspace: the tracking controller's Riccati sweep ...", args.quiet)
            law = tracking_controller(plan)
        _say(f"flexspace: flying {args.samples} models ({unc.describe()}) ...", args.quiet)
        flights = fly(plan, robots, law)
        print(f"tf* = {plan.tf:.4f} s; {flights.verdict()}")
        doc = {"plan": os.path.abspath(args.plan), "tf": plan.tf, "seed": args.seed, "uncertainty": unc.to_dict(),
               **flights.to_dict()}

        def write() -> None:
            write_text_atomic(os.path.join(stage, "flights.json"), json.dumps(doc, indent=1) + "\n")
            if not args.no_figures:
                from .report.flights import flights_figure

                flights_figure(plan, flights, law, os.path.join(stage, "flights.png"))

        _publish(write, stage, out, "fly")
    _say(f"flexspace: wrote {args.out}", args.quiet)
    return EXIT_OK


def _sweep_parser(sub) -> None:  # noqa: ANN001
    from .sweeps import FORMAT

    epilog = f"""\
examples:
  flexspace sweep examples/sweep_targets.toml --out sweep-targets
  flexspace sweep my_sweep.toml --workers 8        8 local processes (default: every core)
  flexspace sweep my_sweep.toml --dask tcp://scheduler:8786

Each finished point is appended to DIR/sweep.csv at once; run the same command
again after an interruption and only the missing points are planned (--force
starts over). Figures: DIR/sweep_tf.png (heat map or curve of tf*) and, when a
weight is swept, DIR/sweep_pareto.png. Progress and the time left go to stderr,
the summary to stdout. exit codes: 0 swept (points without a feasible tf are
results, not errors), 2 bad input, 1 internal error.

{FORMAT}"""
    sw = sub.add_parser("sweep", help="plan a grid of scenarios: tf* over one or two swept quantities",
                        description="Plan every point of a sweep (SWEEP.toml) and write its table and figures.",
                        epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    sw.add_argument("sweep", metavar="SWEEP.toml", help="the sweep: base scenario, one or two axes (format below)")
    sw.add_argument("--out", default="sweep-out", metavar="DIR", help="output folder (default: sweep-out)")
    sw.add_argument("--force", action="store_true", help="plan every point again (default: resume, keep finished points)")
    sw.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: every core; 1: in this process)")
    sw.add_argument("--dask", metavar="ADDRESS", help="plan on the Dask scheduler at ADDRESS (needs flexspace_rs[distributed])")
    sw.add_argument("--no-figures", action="store_true", help="skip the PNG figures (the CSV is still written)")
    sw.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sw.add_argument("--max-points", type=int, help=argparse.SUPPRESS)  # plan at most N points (tests of resuming)


def _progress(quiet: bool):
    if quiet:
        return None

    def show(ev) -> None:  # noqa: ANN001 (a TfEvaluation)
        state = "feasible  " if ev.feasible else "infeasible"
        extra = f"  J_e = {ev.J_e:.5g}" if ev.phase == "weighted" else ""
        print(f"  [{ev.phase:>9s}] tf = {ev.tf:9.5f} s  peak/bound = {ev.r:8.5f}  {state}  "
              f"active {ev.active:<16s}{extra}  ({ev.iterations} it, {ev.wall_time * 1e3:.0f} ms)", file=sys.stderr)

    return show


def _say(msg: str, quiet: bool = False) -> None:
    if not quiet:
        print(msg, file=sys.stderr)


def _cmd_scenario(args) -> int:  # noqa: ANN001
    from .scenario import Scenario

    s = Scenario.paper() if args.paper else Scenario.load(args.file)
    if args.causal:
        s = s.replace(causal=True)
    sys.stdout.write(s.to_toml())
    return EXIT_OK


#: Size of the spline family when --family spline switches a harmonic scenario without --size.
_DEFAULT_SPLINE_SIZE = 10
#: Default --budget [s] (planning.continuation.BEST_BUDGET; not imported here to keep --help fast).
_BEST_BUDGET = 40.0


def _family_of(s, args):  # noqa: ANN001, ANN202
    """The scenario with --family / --size / --harmonics applied."""
    from .errors import InvalidParameterError

    family = args.family or s.family
    size = args.size
    if args.harmonics is not None:
        if family != "harmonic":
            raise InvalidParameterError("--harmonics sets the size of the harmonic family; use --size N with --family spline")
        if size is not None and size != args.harmonics:
            raise InvalidParameterError(f"--harmonics {args.harmonics} and --size {size} disagree (--harmonics is an alias of --size)")
        size = args.harmonics
    if size is None:
        size = s.n_harmonics if family == s.family else (_DEFAULT_SPLINE_SIZE if family == "spline" else 3)
    if (family, size) == (s.family, s.n_harmonics):
        return s
    return s.replace(family=family, n_harmonics=size)


def _best_mode(args) -> bool:  # noqa: ANN001
    """Whether ``flexspace plan`` plans the fastest flyable maneuver next to the paper's method."""
    overrides = (args.family, args.size, args.harmonics, args.inverse, True if args.causal else None)
    if args.best:
        if any(x is not None for x in overrides):
            from .errors import InvalidParameterError

            raise InvalidParameterError("--best picks the family, size and inverse itself: drop --family/--size/--harmonics/--inverse"
                                        "/--causal")
        return True
    return args.scenario is None and all(x is None for x in overrides)


def _cmd_plan(args) -> int:  # noqa: ANN001
    from ._validate import as_float
    from .errors import InvalidParameterError
    from .planning import PlannerOptions
    from .scenario import Scenario

    for opt, gains in (("--pd", args.pd), ("--check-pd", args.check_pd)):  # now, not after planning
        for name, g in zip(("KP", "KD"), gains or ()):
            as_float(f"{opt} {name}", g, nonnegative=True)
    s = Scenario.paper() if args.scenario is None else Scenario.load(args.scenario)
    best = _best_mode(args)
    if not best:
        if args.inverse is None:
            args.inverse = "linear" if args.scenario is not None and args.family is None and args.size is None and args.harmonics is None else "nonlinear"
        s = _family_of(s, args)
        if args.causal:
            s = s.replace(causal=True)
    if args.budget is not None and not (args.budget > 0 and args.budget < float("inf")):
        raise InvalidParameterError(f"--budget must be a positive number of seconds, got {args.budget}")
    options = PlannerOptions(search=args.search, spacing=args.spacing)
    with _staging(args) as (out, stage):
        if args.json is not None:
            if not args.json.strip() or os.path.isdir(args.json):
                raise InvalidParameterError(f"--json must name a file, got {args.json!r}")
            if os.path.realpath(args.json).startswith(os.path.realpath(out) + os.sep):
                raise InvalidParameterError(
                    f"--json {args.json!r} lies inside --out, which is replaced as a whole at the end: "
                    "leave --json out (--out gets plan.json anyway) or name a file elsewhere")
        if best:
            return _best_into(args, s, options, out, stage)
        return _plan_into(args, s, options, out, stage)


@contextlib.contextmanager
def _staging(args) -> Iterator[tuple[str, str]]:  # noqa: ANN001
    """(--out checked and absolute, a fresh staging folder beside it), the
    staging folder removed on the way out (moved onto --out by then if the
    command finished); refuses a dangerous --out (flexspace_rs.output_folder),
    a non-empty one without --force, and one that is not a folder."""
    from .errors import InvalidParameterError
    from .output_folder import check_out_dir, make_stage

    out = check_out_dir(args.out)
    if os.path.isdir(out) and os.listdir(out) and not args.force:
        raise InvalidParameterError(
            f"--out: the folder {args.out!r} exists and is not empty; pass --force to replace its contents, or choose another --out"
        )
    try:
        # Everything is written into a staging folder beside --out and renamed
        # into place at the end: an interrupted run leaves no half report.
        stage = make_stage(out)
    except OSError as e:
        raise InvalidParameterError(f"--out: cannot create folder {args.out!r}: {e.strerror}") from None
    try:
        yield out, stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _publish(write: Callable[[], None], stage: str, out: str, command: str) -> None:
    """write() into the staging folder, mark it as ``command``'s and move it onto --out."""
    from .errors import InvalidParameterError
    from .output_folder import mark, replace_folder

    try:
        write()
        mark(stage, command, os.listdir(stage))
        replace_folder(stage, out)
    except OSError as e:
        raise InvalidParameterError(f"cannot write the outputs: {e}") from None


def _write_outputs(args, stage: str, out: str, st, extra_json=(), figures=(), headline: str | None = None) -> list[str]:  # noqa: ANN001
    """plan.json, report.md and the figures of study ``st`` (plus extra JSON
    files (name, study) and figure writers), staged, then moved to --out.
    With a headline (the main job), plan.json keeps it and names the first
    extra file as the paper's plan, for ``flexspace show``."""
    from . import report

    json_path = args.json or os.path.join(stage, "plan.json")
    paths: list[str] = []

    paper_plan = extra_json[0][0] if headline is not None and extra_json else None

    def write() -> None:
        report.write_json(json_path, st, args.spacing, headline, paper_plan)
        paths.extend(report.write_report(stage, st, figures=not args.no_figures, headline=headline))
        for name, other in extra_json:
            report.write_json(os.path.join(stage, name), other, args.spacing)
            paths.append(os.path.join(stage, name))
        if not args.no_figures:
            paths.extend(draw(stage) for draw in figures)

    _publish(write, stage, out, "plan")
    return paths


def _best_into(args, s, options, out: str, stage: str) -> int:  # noqa: ANN001
    """The fastest plan the nonlinear robot can fly, next to the paper's method."""
    from . import compare, report
    from .planning import plan, plan_best

    t0 = time.perf_counter()
    kp, kd = args.pd if args.pd else (compare.PD_KP, compare.PD_KD)
    source = "the paper's case" if args.scenario is None else args.scenario
    budget = _BEST_BUDGET if args.budget is None else args.budget
    _say(f"flexspace: the paper's method on {source} (3 harmonics, linear inverse) ...", args.quiet)
    paper_sc = s.replace(family="harmonic", n_harmonics=3)
    paper = compare.study(plan(paper_sc, options=options), kp, kd, args.check_pd[0], args.check_pd[1])
    _say(f"flexspace: tf* = {paper.plan.tf:.4f} s; now the fastest plan that holds on the nonlinear robot "
         f"(quintic B-splines, nonlinear inverse, sizes grown within {budget:g} s) ...", args.quiet)

    def show(step) -> None:  # noqa: ANN001
        _say(f"  {step.size} splines: tf* = {step.tf:.4f} s in {step.wall_time:.1f} s ({step.evaluations} tf evaluations)",
             args.quiet)

    found = plan_best(s, budget=budget, options=options, progress=show)
    best = compare.study(found.plan, kp, kd, args.check_pd[0], args.check_pd[1])
    head = report.headline_text(best, paper, found)
    sys.stdout.write(head + "\n" + report.summary_text(best) + "\nThe paper's method in full:\n" + report.summary_text(paper))
    paths = _write_outputs(args, stage, out, best, extra_json=(("plan_paper.json", paper),),
                           figures=(lambda d: report.write_inverse_comparison(d, paper, best),), headline=head)
    shown = args.json or os.path.join(args.out, "plan.json")
    _say(f"flexspace: wrote {shown} and {len(paths)} files in {args.out} ({time.perf_counter() - t0:.1f} s in all)", args.quiet)
    return EXIT_OK


def _plan_into(args, s, options, out: str, stage: str) -> int:  # noqa: ANN001
    from . import compare, report
    from .planning import plan

    t0 = time.perf_counter()
    source = "the paper's case" if args.scenario is None else args.scenario
    _say(f"flexspace: planning {source} ({s.family} family, n = {s.n_harmonics}) ...", args.quiet)
    kp, kd = args.pd if args.pd else (compare.PD_KP, compare.PD_KD)
    studies = {}
    for inverse in (("linear", "nonlinear") if args.inverse == "both" else (args.inverse,)):
        _say(f"flexspace: planning with the {inverse} inverse ...", args.quiet)
        p = plan(s, options=options, progress=_progress(args.quiet), inverse=inverse)
        _say(f"flexspace: tf* = {p.tf:.4f} s in {p.wall_time:.2f} s; comparing (cycloid, Table 2, nonlinear check) ...", args.quiet)
        studies[inverse] = compare.study(p, kp, kd, args.check_pd[0], args.check_pd[1])
    st = studies[args.inverse] if args.inverse != "both" else studies["linear"]
    text = report.summary_text(st)
    extra, figs = (), ()
    if args.inverse == "both":
        text += report.inverse_comparison_text(studies["linear"], studies["nonlinear"])
        extra = (("plan_nonlinear.json", studies["nonlinear"]),)
        figs = (lambda d: report.write_inverse_comparison(d, studies["linear"], studies["nonlinear"]),)
    sys.stdout.write(text)
    paths = _write_outputs(args, stage, out, st, extra_json=extra, figures=figs)
    shown = args.json or os.path.join(args.out, "plan.json")
    _say(f"flexspace: wrote {shown} and {len(paths)} files in {args.out} ({time.perf_counter() - t0:.1f} s in all)", args.quiet)
    return EXIT_OK


def _cmd_show(args) -> int:  # noqa: ANN001
    from . import compare, report
    from .io import load_plan_file

    _say(f"flexspace: reading {args.plan} and recomputing its inverse ...", args.quiet)
    pf = load_plan_file(args.plan)
    with _staging(args) as (out, stage):
        (kp, kd), (ckp, ckd) = pf.pd_gains, pf.check_gains
        _say(f"flexspace: tf* = {pf.plan.tf:.4f} s ({pf.plan.inverse.method} inverse); comparing (cycloid, Table 2, "
             "nonlinear check) ...", args.quiet)
        st = compare.study(pf.plan, kp, kd, ckp, ckd)
        paper = None
        if pf.paper_plan:  # the main job's plan: its headline and the paper's method beside it
            pp = load_plan_file(pf.paper_plan)
            paper = compare.study(pp.plan, *pp.pd_gains, *pp.check_gains)
            sys.stdout.write(pf.headline + "\n" + report.summary_text(st) + "\nThe paper's method in full:\n"
                             + report.summary_text(paper))
        else:
            sys.stdout.write(report.summary_text(st))
        paths: list = []
        paper_name = os.path.basename(pf.paper_plan) if paper is not None else None

        def write() -> None:
            report.write_json(os.path.join(stage, "plan.json"), st, pf.spacing, pf.headline or None, paper_name)
            paths.extend(report.write_report(stage, st, figures=not args.no_figures, headline=pf.headline or None))
            if paper is not None:
                report.write_json(os.path.join(stage, paper_name), paper, pp.spacing)
                if not args.no_figures:
                    paths.append(report.write_inverse_comparison(stage, paper, st))

        _publish(write, stage, out, "show")
    _say(f"flexspace: wrote {len(paths) + 1} files in {args.out}", args.quiet)
    return EXIT_OK


def _cmd_export(args) -> int:  # noqa: ANN001
    from ._validate import as_choice
    from .errors import InvalidParameterError
    from .io import TABLE_FORMATS, load_plan, torque_table, write_table

    fmt = as_choice("--format", args.format, TABLE_FORMATS)
    if not args.rate > 0:  # also NaN
        raise InvalidParameterError(f"--rate must be > 0 rows per second, got {args.rate}")
    out = args.out or f"{os.path.splitext(args.plan)[0]}_table.{fmt}"
    if os.path.isdir(out):
        raise InvalidParameterError(f"--out: {out!r} is a folder; give a file name")
    plan = load_plan(args.plan)
    table = torque_table(plan, args.rate)
    try:
        write_table(out, table, fmt)
    except OSError as e:
        raise InvalidParameterError(f"--out: cannot write {out!r}: {e.strerror or e}") from None
    _say(f"flexspace: wrote {out}: {table.t.size} rows at {table.rate:g} Hz over {table.horizon[0]:.3f} .. "
         f"{table.horizon[1]:.3f} s", args.quiet)
    for line in table.header[5:9]:
        _say(f"  {line.strip()}", args.quiet)
    return EXIT_OK


def _cmd_sweep(args) -> int:  # noqa: ANN001
    from . import sweeps as sweep
    from .report import sweeps as sweep_report
    from .errors import InvalidParameterError
    from .output_folder import check_out_dir
    from .studies import ProgressBar, dask_executor

    spec = sweep.load_spec(args.sweep)
    check_out_dir(args.out)  # before anything is planned (run_sweep checks again, as out_dir)
    for opt, v in (("--workers", args.workers), ("--max-points", args.max_points)):
        if v is not None and v < 1:
            raise InvalidParameterError(f"{opt} must be >= 1, got {v}")
    executor, client = dask_executor(args.dask) if args.dask else (None, None)
    shape = " x ".join(str(n) for n in spec.shape)
    where = f"Dask at {args.dask}" if args.dask else f"{args.workers or os.cpu_count()} local worker(s)"
    _say(f"flexspace: sweep {spec.name!r}, {shape} points, on {where}, into {args.out} ...", args.quiet)
    try:
        result = sweep.run_sweep(spec, args.out, executor=executor, workers=args.workers, force=args.force,
                                 max_points=args.max_points, progress=None if args.quiet else ProgressBar(label="points"))
    except KeyboardInterrupt:
        _say(f"flexspace: finished points are in {os.path.join(args.out, sweep.CSV_NAME)}; "
             "run the same command again to plan the rest", False)
        raise
    finally:
        if client is not None:
            client.close()
    sys.stdout.write(sweep_report.summary_text(result))
    written = [] if args.no_figures else sweep_report.write_figures(args.out, result)
    files = [result.csv_path] + [os.path.join(args.out, f.name) for f in written]
    _say(f"flexspace: wrote {', '.join(files)}", args.quiet)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``flexspace`` (and ``python -m flexspace_rs``).

    Everything, the parser and the imports included, runs inside the handlers:
    Ctrl-C at any moment exits 130 without a traceback (before this function
    runs, :mod:`flexspace_rs._startup` covers the package's own imports)."""
    debug = False
    try:
        release_startup_guard()
        args = _parser().parse_args(argv)
        debug = args.debug
        from .errors import FlexspaceError, InfeasibleError, InvalidParameterError, NotHyperbolicError

        try:
            return {"plan": _cmd_plan, "scenario": _cmd_scenario, "sweep": _cmd_sweep, "show": _cmd_show,
                    "export": _cmd_export, "fly": _cmd_fly}[args.command](args)
        except InfeasibleError as e:
            print(f"flexspace: infeasible scenario: {e}", file=sys.stderr)
            return EXIT_BAD
        except NotHyperbolicError as e:
            print(f"flexspace: this scenario cannot be planned by stable inversion: {e}", file=sys.stderr)
            return EXIT_BAD
        except InvalidParameterError as e:
            print(f"flexspace: bad input: {e}", file=sys.stderr)
            return EXIT_BAD
        except FlexspaceError as e:
            # Any other library error (e.g. a ConvergenceError): no plan was found,
            # for a reason the message states; never an "internal error".
            print(f"flexspace: no plan found ({type(e).__name__}): {e}\n  what to try: looser bounds or a larger tf_max in "
                  f"the scenario, a smaller --size, or the other --inverse", file=sys.stderr)
            return EXIT_BAD
    except KeyboardInterrupt:
        print("flexspace: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        # The input asked for more memory than there is (the caps of the README's
        # Errors table leave this to what they cannot foresee).
        print("flexspace: bad input: out of memory: the scenario, its options or the sweep ask for more memory than "
              "this machine has; try a coarser --spacing, fewer basis functions or fewer sweep points", file=sys.stderr)
        return EXIT_BAD
    except Exception as e:  # noqa: BLE001 (never a traceback unless --debug)
        if debug:
            raise
        print(f"flexspace: internal error ({type(e).__name__}): {e} (run with --debug for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL
