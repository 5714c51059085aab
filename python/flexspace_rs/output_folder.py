"""Output folders: the one check every writer of a folder (``flexspace plan
--out``, ``flexspace sweep --out``, :func:`flexspace_rs.sweeps.run_sweep`)
makes before it writes, creates or replaces anything, and the marker file by
which flexspace recognizes its own folders.

The rule (README, Errors): an output folder is refused, with ``--force`` or
without, when it is

- empty text or only blanks (an unset shell variable: ``--out "$DIR"``);
- a filesystem root (``/``), the home folder or any folder above it;
- the current folder (``.``) or any folder above it;
- an existing file;
- an existing folder that holds anything flexspace did not write there.

flexspace recognizes what it wrote by the marker file :data:`MARKER` that it
writes into every output folder: its first line says what it is, every
further line names one file flexspace writes there. A folder without the
marker is flexspace's only when it is empty. Leftovers of an interrupted
atomic write (``.tmp-*``) count as flexspace's.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from typing import Any, Iterable

from .errors import InvalidParameterError

#: The marker file flexspace writes into each of its output folders.
MARKER = ".flexspace-output"
_HEADER = "flexspace output folder, written by `flexspace {command}`; the files flexspace writes here:"
_TEMP_PREFIX = ".tmp-"  # scenario.write_text_atomic's temporary files
_SHOWN = 5  # foreign entries named in the message


def _is_inside(path: str, folder: str) -> bool:
    """``path`` is ``folder`` or lies below it (both real, absolute)."""
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def check_out_dir(path: Any, option: str = "--out") -> str:
    """The absolute path of ``path`` if flexspace may write (and replace) an
    output folder there; otherwise InvalidParameterError naming ``option``,
    the folder and what makes it dangerous (see the module doc)."""
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidParameterError(f"{option} must be a folder name, got {path!r}")
    text = os.fspath(path)
    if not isinstance(text, str) or "\0" in text:
        raise InvalidParameterError(f"{option} must be a folder name (a str without NUL), got {text!r}")
    if not text.strip():
        raise InvalidParameterError(
            f"{option} is empty ({text!r}): refusing to write into the current folder (an unset shell variable?); "
            "name a new folder, e.g. --out plan-out")
    try:
        cwd = os.path.realpath(os.getcwd())
    except OSError:  # the current folder was removed: nothing of it to protect
        if not os.path.isabs(text):
            raise InvalidParameterError(f"{option} {text!r} is relative to a current folder that no longer exists") from None
        cwd = None
    real = os.path.realpath(text)
    home = os.path.realpath(os.path.expanduser("~"))
    why = None
    if os.path.dirname(real) == real:
        why = "a filesystem root"
    elif _is_inside(home, real):
        why = "the home folder" if real == home else "a folder above the home folder"
    elif cwd is not None and _is_inside(cwd, real):
        why = "the current folder" if real == cwd else "a folder above the current folder"
    if why is not None:
        raise InvalidParameterError(
            f"{option} {text!r} is {why} ({real}): flexspace replaces the contents of its output folder, so it "
            "refuses this one, with --force or without; name a new folder, e.g. --out plan-out")
    if os.path.lexists(text) and not os.path.isdir(text):
        raise InvalidParameterError(f"{option}: {text!r} exists and is not a folder")
    foreign = foreign_entries(text)
    if foreign:
        shown = ", ".join(repr(n) for n in foreign[:_SHOWN]) + (f" and {len(foreign) - _SHOWN} more" if len(foreign) > _SHOWN else "")
        raise InvalidParameterError(
            f"{option}: the folder {text!r} holds {shown}, not written by flexspace (no {MARKER} lists "
            f"{'it' if len(foreign) == 1 else 'them'}): flexspace refuses to write there, with --force or without; "
            "choose another --out, or move those files away")
    return os.path.abspath(text)


def owned_names(folder: str) -> set[str] | None:
    """The file names the marker of ``folder`` lists (None: no marker)."""
    try:
        with open(os.path.join(folder, MARKER), encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    if not lines or not lines[0].startswith(_HEADER.split("`")[0]):
        return None
    return {n for n in lines[1:] if n}


def foreign_entries(folder: str) -> list[str]:
    """The entries of ``folder`` (sorted) that flexspace did not write: every
    entry when it has no marker; none when it does not exist or is empty."""
    try:
        names = sorted(os.listdir(folder))
    except FileNotFoundError:
        return []
    except OSError as e:
        raise InvalidParameterError(f"--out: cannot read folder {folder!r}: {e.strerror}") from None
    owned = owned_names(folder) or set()
    return [n for n in names if n != MARKER and n not in owned and not n.startswith(_TEMP_PREFIX)]


def mark(folder: str, command: str, names: Iterable[str]) -> None:
    """Write (or extend) the marker of ``folder``: ``names`` are files that
    ``flexspace command`` writes there."""
    listed = sorted((owned_names(folder) or set()) | {os.path.basename(n) for n in names} - {MARKER})
    with open(os.path.join(folder, MARKER), "w", encoding="utf-8") as f:
        f.write(_HEADER.format(command=command) + "\n" + "".join(n + "\n" for n in listed))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_stage(out: str) -> str:
    """A new, empty staging folder beside ``out`` (absolute), with the mode a
    plain ``mkdir`` would give (the umask's, not mkdtemp's 0700), to be moved
    into place by :func:`replace_folder` once complete."""
    parent = os.path.dirname(out)
    os.makedirs(parent, exist_ok=True)
    stage = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.partial-", dir=parent)
    os.chmod(stage, 0o777 & ~_umask())
    return stage


def replace_folder(stage: str, out: str) -> None:
    """Move the finished staging folder to ``out``, replacing a previous one
    (which :func:`check_out_dir` has shown to be flexspace's)."""
    old = None
    if os.path.exists(out):
        old = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.old-", dir=os.path.dirname(out))
        os.rmdir(old)
        os.rename(out, old)
    os.rename(stage, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
