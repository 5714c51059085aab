"""What every report figure shares: matplotlib (imported lazily, Agg backend),
the atomic PNG write, the loop that writes a list of figures, and the jobs
that draw them on two cores."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from .._forked_team import fork_is_safe, run_together
from ..scenario import default_file_mode


@dataclass(frozen=True)
class Figure:
    """A written figure: its file name and what it shows."""

    name: str
    title: str


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (imported on first use only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig: Any, path: str) -> None:
    """Write fig to path as PNG through a temporary file in the same folder (no half file)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def run_jobs(jobs: Sequence[Callable[[], Any]]) -> list[Any]:
    """Each job's result, in order. Where a fork is safe (Linux, no other
    thread here) and there are two cores, this process and one child forked
    from it each take the next job (:func:`flexspace_rs._forked_team.run_together`):
    the figures are independent, each written atomically by its job. A
    failed job's exception is raised here: the first by index, once both
    processes are done (one after the other, at once)."""
    if len(jobs) < 2 or (os.cpu_count() or 1) < 2 or not fork_is_safe():
        return [job() for job in jobs]
    pyplot()  # imported once, before the fork, for both
    answers: list[Any] = [None] * len(jobs)

    def work(i: int, _seed: Any) -> tuple:
        try:
            return jobs[i](), None
        except Exception as e:  # noqa: BLE001 (raised below, in this process)
            return None, e

    def deliver(i: int, _warm: bool, answer: Any) -> None:
        answers[i] = answer

    run_together(2, [None] * len(jobs), None, 1, work, deliver)
    for a in answers:
        if isinstance(a, BaseException):  # the child drawing it was lost
            raise a
        if a[1] is not None:
            raise a[1]
    return [a[0] for a in answers]


def write_pngs(plt: Any, out_dir: str, makers: Sequence[tuple[str, str, Callable[[], Any]]]) -> list[Figure]:
    """Make and write each (file name, title, maker) into out_dir, closing each
    figure; returns what was written."""
    written = []
    for name, title, make in makers:
        fig = make()
        try:
            save_png(fig, os.path.join(out_dir, name))
        finally:
            plt.close(fig)
        written.append(Figure(name, title))
    return written
