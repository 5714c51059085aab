"""What every ``flexspace`` subcommand shares: exit codes, progress lines, the
output-folder options, and the staging folder that is moved onto --out only
when a command's outputs are complete. No numerics here."""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
from typing import Callable, Iterator

EXIT_OK, EXIT_INTERNAL, EXIT_BAD = 0, 1, 2


DESCRIPTION = """\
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


def add_output_options(p: argparse.ArgumentParser, default_out: str, figures: str = "skip the PNG figures",
                       force: str = "replace the contents of an existing, non-empty --out folder") -> None:
    """--out DIR (default ``default_out``), --no-figures, --force and --quiet, with the subcommand's own help texts."""
    p.add_argument("--out", default=default_out, metavar="DIR", help=f"output folder (default: {default_out})")
    p.add_argument("--no-figures", action="store_true", help=figures)
    p.add_argument("--force", action="store_true", help=force)
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def progress_printer(quiet: bool):
    if quiet:
        return None

    def show(ev) -> None:  # noqa: ANN001 (a TfEvaluation)
        state = "feasible  " if ev.feasible else "infeasible"
        extra = f"  J_e = {ev.J_e:.5g}" if ev.phase == "weighted" else ""
        print(f"  [{ev.phase:>9s}] tf = {ev.tf:9.5f} s  peak/bound = {ev.r:8.5f}  {state}  "
              f"active {ev.active:<16s}{extra}  ({ev.iterations} it, {ev.wall_time * 1e3:.0f} ms)", file=sys.stderr)

    return show


def say(msg: str, quiet: bool = False) -> None:
    if not quiet:
        print(msg, file=sys.stderr)



@contextlib.contextmanager
def staging(args) -> Iterator[tuple[str, str]]:  # noqa: ANN001
    """(--out checked and absolute, a fresh staging folder beside it), the
    staging folder removed on the way out (moved onto --out by then if the
    command finished); refuses a dangerous --out (flexspace_rs.output_folder),
    a non-empty one without --force, and one that is not a folder."""
    from ..errors import InvalidParameterError
    from ..output_folder import check_out_dir, make_stage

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


def publish(write: Callable[[], None], stage: str, out: str, command: str) -> None:
    """write() into the staging folder, mark it as ``command``'s and move it onto --out."""
    from ..errors import InvalidParameterError
    from ..output_folder import mark, replace_folder

    try:
        write()
        mark(stage, command, os.listdir(stage))
        replace_folder(stage, out)
    except OSError as e:
        raise InvalidParameterError(f"cannot write the outputs: {e}") from None

