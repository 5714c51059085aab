"""Ctrl-C while the ``flexspace`` command starts up.

The command's handlers (:func:`flexspace_rs.cli.main`) can only catch a
KeyboardInterrupt once ``main`` runs, but the console script first imports the
package (numpy, the Rust core, ...: a few tenths of a second). This module,
imported first by the package's ``__init__`` and using only the standard
library, installs a SIGINT handler for that window when the process is the
``flexspace`` command (the console script, or ``python -m flexspace_rs``):
it prints "flexspace: interrupted" and exits 130, the code ``main`` gives.
``main`` hands SIGINT back to Python's usual KeyboardInterrupt as it starts.
A library import of flexspace_rs is left alone.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

#: The exit code of an interrupted command (128 + SIGINT), as cli.main returns it.
EXIT_INTERRUPTED = 130


def _is_flexspace_command() -> bool:
    argv0 = os.path.basename(sys.argv[0]) if sys.argv else ""
    if argv0 in ("flexspace", "flexspace.exe", "flexspace-script.py"):  # the console script (not a user's flexspace.py)
        return True
    # ``python -m flexspace_rs``: while the package is imported, argv[0] is "-m".
    orig = list(getattr(sys, "orig_argv", []))
    if sys.argv[:1] != ["-m"]:
        return False
    for i, a in enumerate(orig):
        if a == "-m":
            return i + 1 < len(orig) and orig[i + 1].split(".")[0] == "flexspace_rs"
        if a.startswith("-m"):
            return a[2:].split(".")[0] == "flexspace_rs"
    return False


def _interrupted(signum, frame) -> None:  # noqa: ANN001
    os.write(2, b"flexspace: interrupted\n")
    os._exit(EXIT_INTERRUPTED)


def install_startup_guard() -> None:
    """Exit 130 quietly on SIGINT until :func:`release_startup_guard`, when
    this process is the flexspace command (else nothing)."""
    if (threading.current_thread() is threading.main_thread() and _is_flexspace_command()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        signal.signal(signal.SIGINT, _interrupted)


def release_startup_guard() -> None:
    """Ctrl-C raises KeyboardInterrupt again (cli.main catches it from here on)."""
    if signal.getsignal(signal.SIGINT) is _interrupted:
        signal.signal(signal.SIGINT, signal.default_int_handler)
