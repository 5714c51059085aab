"""The ``flexspace`` command: argument parsing, progress, exit codes. No numerics here.

Exit codes: 0 a plan was made; 2 the scenario is infeasible, has zero
dynamics that stable inversion cannot handle (not hyperbolic), or the input is
bad (the message says which bound or which key, and why); 1 an unexpected
internal error (``--debug`` shows its traceback).

One module per subcommand: ``plan`` (plan, scenario), ``show`` (show,
export), ``fly``, ``sweep``; ``common`` holds what they share (exit codes,
progress, output options, the staging folder).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .._startup import EXIT_INTERRUPTED, release_startup_guard
from . import fly, plan, show, sweep
from .common import DESCRIPTION, EXIT_BAD, EXIT_INTERNAL, EXIT_OK

__all__ = ["EXIT_BAD", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_OK", "main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexspace", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    plan.add_parsers(sub)
    sweep.add_parser(sub)
    show.add_parsers(sub)
    fly.add_parser(sub)
    return p


_COMMANDS = {"plan": plan.cmd_plan, "scenario": plan.cmd_scenario, "sweep": sweep.cmd_sweep, "show": show.cmd_show,
             "export": show.cmd_export, "fly": fly.cmd_fly}


def _hides_an_interrupt(e: BaseException) -> bool:
    """Whether a Ctrl-C is behind e: an extension module whose import a
    SIGINT cut short re-raises the KeyboardInterrupt as ImportError
    ("initialization failed") from it (scipy.optimize's pybind11 modules,
    imported by the first plan's search, do)."""
    seen: set[int] = set()
    cur: BaseException | None = e
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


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
        from ..errors import FlexspaceError, InfeasibleError, InvalidParameterError, NotHyperbolicError

        try:
            return _COMMANDS[args.command](args)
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
        if _hides_an_interrupt(e):
            print("flexspace: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        if debug:
            raise
        print(f"flexspace: internal error ({type(e).__name__}): {e} (run with --debug for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL
