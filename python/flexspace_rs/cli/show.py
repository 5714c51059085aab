"""``flexspace show`` and ``flexspace export``: a written plan file's report
rendered again, and its torque and joint table for a flight computer."""

from __future__ import annotations

import argparse
import os
import sys

from .common import EXIT_OK, add_output_options, publish, say, staging

_SHOW_EPILOG = """\
examples:
  flexspace plan --out plan-out && flexspace show plan-out/plan.json --out again
                       the same report (summary, figures, robot animation), not planned again

The plan file's scenario, tf, coefficients and inverse are read back
(docs/plan-schema.md) and the stable inverse is recomputed from them; its
peaks must equal the file's. exit codes: 0 written, 2 bad input (another
version, a missing or wrongly typed field, a truncated file), 1 internal error.
"""



def add_parsers(sub) -> None:  # noqa: ANN001
    from ..export import MAX_TABLE_ROWS, TABLE_FORMATS

    sh = sub.add_parser("show", help="write the report of a plan file again, without planning",
                        description="Re-render the full report of a written plan (summary, figures, animation).",
                        epilog=_SHOW_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sh.add_argument("plan", metavar="PLAN.json", help="a plan file written by `flexspace plan`")
    add_output_options(sh, "show-out", figures="skip the figures (report.md and JSON still written)")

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



def cmd_show(args) -> int:  # noqa: ANN001
    from .. import compare, report
    from ..io import load_plan_file

    say(f"flexspace: reading {args.plan} and recomputing its inverse ...", args.quiet)
    pf = load_plan_file(args.plan)
    with staging(args) as (out, stage):
        (kp, kd), (ckp, ckd) = pf.pd_gains, pf.check_gains
        say(f"flexspace: tf* = {pf.plan.tf:.4f} s ({pf.plan.inverse.method} inverse); comparing (cycloid, Table 2, "
             "nonlinear check) ...", args.quiet)
        st = compare.study(pf.plan, kp, kd, ckp, ckd)
        paper = None
        if pf.paper_plan:  # the main job's plan: its headline and the paper's method beside it
            pp = load_plan_file(pf.paper_plan)
            paper = compare.study(pp.plan, *pp.pd_gains, *pp.check_gains)
            sys.stdout.write(pf.headline + "\n" + report.summary_text(st) + "\nThe paper's method in full:\n"
                             + report.summary_text(paper))
        else:  # a causal plan's headline (its non-causal twin beside it), if it has one
            sys.stdout.write((pf.headline + "\n" if pf.headline else "") + report.summary_text(st))
        paths: list = []
        paper_name = os.path.basename(pf.paper_plan) if paper is not None else None

        def write() -> None:
            report.write_json(os.path.join(stage, "plan.json"), st, pf.spacing, pf.headline or None, paper_name)
            paths.extend(report.write_report(stage, st, figures=not args.no_figures, headline=pf.headline or None))
            if paper is not None:
                report.write_json(os.path.join(stage, paper_name), paper, pp.spacing)
                if not args.no_figures:
                    paths.append(report.write_inverse_comparison(stage, paper, st))

        publish(write, stage, out, "show")
    say(f"flexspace: wrote {len(paths) + 1} files in {args.out}", args.quiet)
    return EXIT_OK


def cmd_export(args) -> int:  # noqa: ANN001
    from .._validate import as_choice
    from ..errors import InvalidParameterError
    from ..export import TABLE_FORMATS, torque_table, write_table
    from ..io import load_plan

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
    say(f"flexspace: wrote {out}: {table.t.size} rows at {table.rate:g} Hz over {table.horizon[0]:.3f} .. "
         f"{table.horizon[1]:.3f} s", args.quiet)
    for line in table.header[5:9]:
        say(f"  {line.strip()}", args.quiet)
    return EXIT_OK

