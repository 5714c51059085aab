"""``flexspace plan`` and ``flexspace scenario``: the main job (the fastest
plan the nonlinear robot can fly, next to the paper's method), one family and
inverse on request, and scenario files printed or checked."""

from __future__ import annotations

import argparse
import os
import sys
import time

from .common import DESCRIPTION, EXIT_OK, add_output_options, progress_printer, publish, say, staging

_DEFAULT_SPLINE_SIZE = 10
#: The family of ``flexspace plan --causal`` on the paper's case when no family or size is given: 30 quintic
#: B-splines on graded knots, nonlinear inverse (README "Causal plans": 10.124 s, every bound held, ~40 s at rest).
_DEFAULT_CAUSAL = ("spline", 30)
#: Default --budget [s] (planning.continuation.BEST_BUDGET; not imported here to keep --help fast).
_BEST_BUDGET = 90.0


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
  flexspace plan --causal                 every motion inside [0, tf] (30 graded splines, nonlinear inverse), beside the non-causal plan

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


def add_parsers(sub) -> None:  # noqa: ANN001
    pl = sub.add_parser("plan", help="plan a maneuver and write the report", description=DESCRIPTION,
                        epilog=_PLAN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    pl.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                    help="scenario file (default: the paper's case, `flexspace scenario --paper`)")
    add_output_options(pl, "plan-out", figures="skip the PNG figures (report.md and JSON still written)")
    pl.add_argument("--family", choices=("harmonic", "spline"),
                    help="output family: the paper's harmonics (5) or clamped quintic B-splines (default: the scenario's, harmonic)")
    pl.add_argument("--size", type=int, metavar="N",
                    help=f"basis functions per tip angle (default: the scenario's, 3; {_DEFAULT_SPLINE_SIZE} when switching to splines)")
    pl.add_argument("--harmonics", type=int, metavar="N", help="alias of --size for the harmonic family")
    pl.add_argument("--causal", action="store_true",
                    help="a causal plan: every motion inside [0, tf] (at rest at 0 and from tf on, no pre- or "
                         "post-actuation); needs a family larger than the paper's 3 harmonics. On the paper's case with no "
                         f"--family/--size: {_DEFAULT_CAUSAL[1]} {_DEFAULT_CAUSAL[0]}s on graded knots, nonlinear inverse. "
                         "The same scenario is also planned non-causally and its tf* and whole actuation window are shown beside it")
    pl.add_argument("--knot-grading", type=float, metavar="A",
                    help="spline knots: 0 uniform, 1 Chebyshev-Lobatto (densest at both ends), in between a blend "
                         "(default: the scenario's; absent there, uniform, and graded for causal plans)")
    pl.add_argument("--json", metavar="FILE", help="where to write every number as JSON (default: DIR/plan.json)")
    pl.add_argument("--pd", nargs=2, type=float, metavar=("KP", "KD"),
                    help="PD gains of Table 2 [N m/rad, N m s/rad] (default: 400 300)")
    pl.add_argument("--check-pd", nargs=2, type=float, metavar=("KP", "KD"), default=(0.0, 0.0),
                    help="light PD added to u* in the nonlinear check (default: 0 0, pure feed-forward)")
    pl.add_argument("--search", choices=("brent", "bisection"), default="brent",
                    help="how the tf bracket is shrunk to 1e-3 s (default: brent)")
    pl.add_argument("--spacing", type=float, default=0.01, metavar="S",
                    help="dense-grid spacing [s] for the bounds (default: 0.01; peaks are refined between samples)")
    pl.add_argument("--inverse", choices=("linear", "nonlinear", "both"),
                    help="linear: the paper's closed-form inverse of the linearized zero dynamics; "
                         "nonlinear: the exact inverse of the nonlinear zero dynamics, so that the bounds hold "
                         "on the nonlinear robot (slower); both: plan with each and compare them side by side. "
                         "Default: with --family/--size, nonlinear; with a scenario file, linear (nonlinear if it has an [uncertainty] set); with neither, "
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


def cmd_scenario(args) -> int:  # noqa: ANN001
    from ..scenario import Scenario

    s = Scenario.paper() if args.paper else Scenario.load(args.file)
    if args.causal:
        s = s.replace(causal=True)
    sys.stdout.write(s.to_toml())
    return EXIT_OK



def _family_of(s, args):  # noqa: ANN001, ANN202
    """The scenario with --family / --size / --harmonics applied."""
    from ..errors import InvalidParameterError

    if args.causal and args.scenario is None and args.family is None and args.size is None and args.harmonics is None:
        return s.replace(family=_DEFAULT_CAUSAL[0], n_harmonics=_DEFAULT_CAUSAL[1])  # the paper's 3 harmonics cannot be causal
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
    overrides = (args.family, args.size, args.harmonics, args.inverse, True if args.causal else None, args.knot_grading)
    if args.best:
        if any(x is not None for x in overrides):
            from ..errors import InvalidParameterError

            raise InvalidParameterError("--best picks the family, size and inverse itself: drop --family/--size/--harmonics/--inverse"
                                        "/--causal/--knot-grading")
        return True
    return args.scenario is None and all(x is None for x in overrides)


def cmd_plan(args) -> int:  # noqa: ANN001
    from .._validate import as_float
    from ..errors import InvalidParameterError
    from ..planning import PlannerOptions
    from ..scenario import Scenario

    for opt, gains in (("--pd", args.pd), ("--check-pd", args.check_pd)):  # now, not after planning
        for name, g in zip(("KP", "KD"), gains or ()):
            as_float(f"{opt} {name}", g, nonnegative=True)
    s = Scenario.paper() if args.scenario is None else Scenario.load(args.scenario)
    best = _best_mode(args)
    if not best:
        if args.inverse is None:
            # A scenario file alone keeps the paper's linear inverse, unless it declares an uncertainty set:
            # robust plans need the nonlinear one (robustness.py says why).
            paper_like = args.scenario is not None and args.family is None and args.size is None and args.harmonics is None
            args.inverse = "linear" if paper_like and s.uncertainty is None else "nonlinear"
        s = _family_of(s, args)
        if args.causal:
            s = s.replace(causal=True)
        if args.knot_grading is not None:
            s = s.replace(knot_grading=args.knot_grading)
    if args.budget is not None and not (args.budget > 0 and args.budget < float("inf")):
        raise InvalidParameterError(f"--budget must be a positive number of seconds, got {args.budget}")
    options = PlannerOptions(search=args.search, spacing=args.spacing)
    with staging(args) as (out, stage):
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



def _write_outputs(args, stage: str, out: str, st, extra_json=(), figures=(), headline: str | None = None,  # noqa: ANN001
                   non_causal=None) -> list[str]:  # noqa: ANN001
    """plan.json, report.md and the figures of study ``st`` (plus extra JSON
    files (name, study) and figure writers), staged, then moved to --out.
    With a headline (the main job), plan.json keeps it and names the first
    extra file as the paper's plan, for ``flexspace show``. With ``non_causal``
    (a causal study's twin), report.md leads with the two side by side."""
    from .. import report

    json_path = args.json or os.path.join(stage, "plan.json")
    paths: list[str] = []

    paper_plan = extra_json[0][0] if headline is not None and extra_json else None

    def write() -> None:
        report.write_json(json_path, st, args.spacing, headline, paper_plan)
        paths.extend(report.write_report(stage, st, figures=not args.no_figures, headline=headline, non_causal=non_causal,
                                         extra=figures))
        for name, other in extra_json:
            report.write_json(os.path.join(stage, name), other, args.spacing)
            paths.append(os.path.join(stage, name))

    publish(write, stage, out, "plan")
    return paths


def _best_into(args, s, options, out: str, stage: str) -> int:  # noqa: ANN001
    """The fastest plan the nonlinear robot can fly, next to the paper's method."""
    from .. import compare, report
    from ..planning import plan, plan_best

    t0 = time.perf_counter()
    kp, kd = args.pd if args.pd else (compare.PD_KP, compare.PD_KD)
    source = "the paper's case" if args.scenario is None else args.scenario
    budget = _BEST_BUDGET if args.budget is None else args.budget
    say(f"flexspace: the paper's method on {source} (3 harmonics, linear inverse) ...", args.quiet)
    paper_sc = s.replace(family="harmonic", n_harmonics=3)
    paper = compare.study(plan(paper_sc, options=options), kp, kd, args.check_pd[0], args.check_pd[1])
    say(f"flexspace: tf* = {paper.plan.tf:.4f} s; now the fastest plan that holds on the nonlinear robot "
         f"(quintic B-splines, nonlinear inverse, sizes grown within {budget:g} s) ...", args.quiet)

    def show(step) -> None:  # noqa: ANN001
        say(f"  {step.size} splines: tf* = {step.tf:.4f} s in {step.wall_time:.1f} s ({step.evaluations} tf evaluations)",
             args.quiet)

    found = plan_best(s, budget=budget, options=options, progress=show)
    best = compare.study(found.plan, kp, kd, args.check_pd[0], args.check_pd[1])
    head = report.headline_text(best, paper, found)
    sys.stdout.write(head + "\n" + report.summary_text(best) + "\nThe paper's method in full:\n" + report.summary_text(paper))
    paths = _write_outputs(args, stage, out, best, extra_json=(("plan_paper.json", paper),),
                           figures=(lambda d: report.write_inverse_comparison(d, paper, best),), headline=head)
    shown = args.json or os.path.join(args.out, "plan.json")
    say(f"flexspace: wrote {shown} and {len(paths)} files in {args.out} ({time.perf_counter() - t0:.1f} s in all)", args.quiet)
    return EXIT_OK


def _plan_into(args, s, options, out: str, stage: str) -> int:  # noqa: ANN001
    from .. import compare, report
    from ..planning import plan

    t0 = time.perf_counter()
    source = "the paper's case" if args.scenario is None else args.scenario
    say(f"flexspace: planning {source} ({s.family} family, n = {s.n_harmonics}) ...", args.quiet)
    kp, kd = args.pd if args.pd else (compare.PD_KP, compare.PD_KD)
    studies = {}
    for inverse in (("linear", "nonlinear") if args.inverse == "both" else (args.inverse,)):
        say(f"flexspace: planning with the {inverse} inverse ...", args.quiet)
        p = plan(s, options=options, progress=progress_printer(args.quiet), inverse=inverse)
        say(f"flexspace: tf* = {p.tf:.4f} s in {p.wall_time:.2f} s; comparing (cycloid, Table 2, nonlinear check) ...", args.quiet)
        studies[inverse] = compare.study(p, kp, kd, args.check_pd[0], args.check_pd[1])
    st = studies[args.inverse] if args.inverse != "both" else studies["linear"]
    text = report.summary_text(st)
    extra, figs = (), ()
    if args.inverse == "both":
        text += report.inverse_comparison_text(studies["linear"], studies["nonlinear"])
        extra = (("plan_nonlinear.json", studies["nonlinear"]),)
        figs = (lambda d: report.write_inverse_comparison(d, studies["linear"], studies["nonlinear"]),)
    head = twin = None
    if s.causal and args.inverse != "both":  # issue 14: beside it, the same scenario non-causally
        say(f"flexspace: the same scenario non-causally ({args.inverse} inverse), for its tf* and actuation window ...",
            args.quiet)
        twin = plan(s.replace(causal=False), options=options, inverse=args.inverse)
        head = report.causal_headline_text(st, twin)
        text = head + "\n" + text
    sys.stdout.write(text)
    paths = _write_outputs(args, stage, out, st, extra_json=extra, figures=figs, headline=head, non_causal=twin)
    shown = args.json or os.path.join(args.out, "plan.json")
    say(f"flexspace: wrote {shown} and {len(paths)} files in {args.out} ({time.perf_counter() - t0:.1f} s in all)", args.quiet)
    return EXIT_OK

