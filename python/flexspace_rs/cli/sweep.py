"""``flexspace sweep``: every point of a sweep planned (locally or on Dask),
appended to its table as it finishes, resumable, with its figures."""

from __future__ import annotations

import argparse
import os
import sys

from .common import EXIT_OK, add_output_options, say


def add_parser(sub) -> None:  # noqa: ANN001
    from ..sweeps import FORMAT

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
    add_output_options(sw, "sweep-out", figures="skip the PNG figures (the CSV is still written)",
                       force="plan every point again (default: resume, keep finished points)")
    sw.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: every core; 1: in this process)")
    sw.add_argument("--dask", metavar="ADDRESS", help="plan on the Dask scheduler at ADDRESS (needs flexspace_rs[distributed])")
    sw.add_argument("--max-points", type=int, help=argparse.SUPPRESS)  # plan at most N points (tests of resuming)


def cmd_sweep(args) -> int:  # noqa: ANN001
    from .. import sweeps as sweep
    from ..report import sweeps as sweep_report
    from ..errors import InvalidParameterError
    from ..output_folder import check_out_dir
    from ..studies import ProgressBar, dask_executor

    spec = sweep.load_spec(args.sweep)
    check_out_dir(args.out)  # before anything is planned (run_sweep checks again, as out_dir)
    for opt, v in (("--workers", args.workers), ("--max-points", args.max_points)):
        if v is not None and v < 1:
            raise InvalidParameterError(f"{opt} must be >= 1, got {v}")
    executor, client = dask_executor(args.dask) if args.dask else (None, None)
    shape = " x ".join(str(n) for n in spec.shape)
    where = f"Dask at {args.dask}" if args.dask else f"{args.workers or os.cpu_count()} local worker(s)"
    say(f"flexspace: sweep {spec.name!r}, {shape} points, on {where}, into {args.out} ...", args.quiet)
    try:
        result = sweep.run_sweep(spec, args.out, executor=executor, workers=args.workers, force=args.force,
                                 max_points=args.max_points, progress=None if args.quiet else ProgressBar(label="points"))
    except KeyboardInterrupt:
        say(f"flexspace: finished points are in {os.path.join(args.out, sweep.CSV_NAME)}; "
             "run the same command again to plan the rest", False)
        raise
    finally:
        if client is not None:
            client.close()
    sys.stdout.write(sweep_report.summary_text(result))
    written = [] if args.no_figures else sweep_report.write_figures(args.out, result)
    files = [result.csv_path] + [os.path.join(args.out, f.name) for f in written]
    say(f"flexspace: wrote {', '.join(files)}", args.quiet)
    return EXIT_OK
