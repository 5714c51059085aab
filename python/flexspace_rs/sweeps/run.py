"""Running a sweep: plan the points not yet in the table, append each row as
it finishes, and resume after an interruption without planning finished
points again."""

from __future__ import annotations

import csv
import os
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..errors import InvalidParameterError
from ..output_folder import check_out_dir, mark
from ..scenario import write_text_atomic
from ..studies import Outcome, plan_many
from .spec import SweepSpec
from .table import CSV_NAME, PARETO_FIGURE, SPEC_NAME, TF_FIGURE, Finished, columns, read_table, row_of, write_table


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        spec: the sweep; finished: point -> :class:`Finished` (all points so far).
        planned: points planned in this run; reused: finished points found on disk.
        complete: every point is finished. csv_path: the table. wall_time: [s] of this run.
    """

    spec: SweepSpec
    finished: dict[int, Finished]
    planned: int
    reused: int
    complete: bool
    csv_path: str
    wall_time: float

    @property
    def failed(self) -> int:
        return sum(not f.ok for f in self.finished.values())


def run_sweep(
    spec: SweepSpec,
    out_dir: str,
    *,
    executor: Any = None,
    workers: int | None = None,
    force: bool = False,
    max_points: int | None = None,
    progress: Callable[[int, int, Outcome], None] | bool | None = None,
) -> SweepResult:
    """Plan the points of ``spec`` not yet in ``out_dir``/sweep.csv, appending each
    finished row as it completes (flushed), so that an interrupted sweep loses at
    most the points in flight. ``force`` starts over; ``max_points`` plans at most
    that many this run (the rest stays for the next). Figures:
    :func:`flexspace_rs.report.sweeps.write_figures`."""
    t0 = time.perf_counter()
    check_out_dir(out_dir, "out_dir")  # never into "", ".", ~ or a folder of other files
    points = spec.points()  # refuses a grid past MAX_POINTS
    try:
        os.makedirs(out_dir, exist_ok=True)
        mark(out_dir, "sweep", (CSV_NAME, SPEC_NAME, TF_FIGURE, PARETO_FIGURE))
    except OSError as e:
        raise InvalidParameterError(f"--out: cannot create folder {out_dir!r}: {e.strerror}") from None
    csv_path, spec_path = os.path.join(out_dir, CSV_NAME), os.path.join(out_dir, SPEC_NAME)
    if force:
        for p in (csv_path, spec_path):
            if os.path.exists(p):
                os.unlink(p)
    elif os.path.exists(csv_path):
        if _fingerprint_of(spec_path) != spec.fingerprint():
            raise InvalidParameterError(
                f"{out_dir} holds another sweep's results ({CSV_NAME} of a different base, axes or planner options): "
                f"use --force to replace them, or another --out")
    done, dropped = read_table(spec, csv_path)
    if dropped or not os.path.exists(csv_path):
        write_table(spec, csv_path, [done[k].row for k in sorted(done)])
    write_text_atomic(spec_path, _spec_copy(spec))
    todo = [k for k in spec.order() if k not in done]
    if spec.warm_start and len(spec.shape) == 2:
        todo.sort()  # row by row: every point's parent (_grid_parents) comes before it
    if max_points is not None:
        todo = todo[:max_points]
    reused = len(done)
    seeds = _seeds(spec, done, todo) if spec.warm_start else None
    parents = _grid_parents(spec, todo) if spec.warm_start else None
    rows: dict[int, dict[str, str]] = {}
    with open(csv_path, "a", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns(spec), lineterminator="\n")

        first: list[tuple[int, dict[str, str]]] = []  # the first rows of this run, held until judged
        probe = min(CONFIG_PROBE, len(todo))

        def write(k: int, row: dict[str, str]) -> None:
            w.writerow(row)
            f.flush()
            rows[k] = row
            done[k] = Finished(k, row["status"], row)

        def finished(o: Outcome) -> None:
            k = todo[o.index]
            row = row_of(spec, points[k], o)
            if len(first) >= probe:  # judged already
                write(k, row)
                return
            first.append((k, row))
            if len(first) < probe:
                return
            if all(r["status"] in CONFIG_STATUSES for _, r in first):
                raise InvalidParameterError(_config_error(spec, first))
            for k_row in first:
                write(*k_row)

        if todo:
            plan_many([points[k].scenario for k in todo], executor, progress if progress is not None else False,
                      workers=workers, warm_start=spec.warm_start, parents=parents, seeds=seeds,
                      on_outcome=finished, options=spec.options)
    complete = len(done) == len(points)
    if complete and rows:
        write_table(spec, csv_path, [done[k].row for k in sorted(done)])  # in point order
    return SweepResult(spec, dict(sorted(done.items())), len(rows), reused, complete, csv_path, time.perf_counter() - t0)


#: Statuses of an error that is not the point's own answer (bad input, out of
#: memory, a bug): when the first CONFIG_PROBE points planned in a run all end
#: so, the sweep's configuration (base scenario, [planner]) is at fault and
#: would fail every point: the sweep stops instead of writing them all.
CONFIG_STATUSES, CONFIG_PROBE = ("invalid", "error"), 2


def _config_error(spec: SweepSpec, first: list[tuple[int, dict[str, str]]]) -> str:
    n = len(first)
    what = "the first point planned" if n == 1 else f"the first {n} points planned"
    return (f"{spec.source}: {what} failed with {first[0][1]['error']}: a problem of the sweep's base scenario or "
            f"[planner] options that would fail every point, so the sweep stops (nothing was written for "
            f"{'it' if n == 1 else 'them'}); fix it and run the same command again")


_FINGERPRINT = "# flexspace sweep fingerprint "


def _spec_copy(spec: SweepSpec) -> str:
    """The spec as run, under a first line with its fingerprint (what a resume checks)."""
    return (f"{_FINGERPRINT}{spec.fingerprint()} (base scenario, axes, planner options)\n"
            f"# a copy of {spec.source} as run\n" + spec.text)


def _fingerprint_of(path: str) -> str | None:
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline()
    except (OSError, UnicodeDecodeError):
        return None
    return first[len(_FINGERPRINT):].split()[0] if first.startswith(_FINGERPRINT) and first[len(_FINGERPRINT):].split() else None


def _grid_parents(spec: SweepSpec, todo: list[int]) -> list[int | None] | None:
    """The warm starts of a 2-D sweep as two trees (plan_many's ``parents``,
    positions in ``todo``, row by row): point (i, j) starts from its row
    neighbour (i, j - 1), a row's first point from the one above it (i - 1, 0),
    but (0, 0) and (n1 // 2, 0), the roots, start cold; each point is planned
    as soon as its parent is. A parent planned in an earlier run is None here
    (the point then starts from its nearest finished neighbour, ``_seeds``).
    Every other point starts from one a grid step away, two cores are busy
    from the start, and soon more points are ready than cores: one chain per
    core instead left a core idle whenever its chain ran slower. None for a
    1-D sweep (contiguous chains, one per core)."""
    if len(spec.shape) != 2:
        return None
    n1, n2 = spec.shape
    at = {k: p for p, k in enumerate(todo)}
    out: list[int | None] = []
    for k in todo:
        i, j = divmod(k, n2)
        # Two roots, (0, 0) and (n1 // 2, 0): two cores busy from the start.
        parent = k - 1 if j > 0 else (k - n2 if i not in (0, n1 // 2) else None)
        out.append(None if parent is None else at.get(parent))
    return out


def _seeds(spec: SweepSpec, done: dict[int, Finished], todo: list[int]) -> list[Finished | None]:
    """For each point to plan, the nearest finished point (grid distance) with a plan."""
    good = [f for f in done.values() if f.ok and f.tf_bracket is not None]
    if not good or not todo:
        return [None] * len(todo)
    shape = spec.shape
    grid = np.array([np.unravel_index(f.point, shape) for f in good], dtype=float).reshape(len(good), -1)
    out = []
    for k in todo:
        g = np.array(np.unravel_index(k, shape), dtype=float)
        d = np.abs(grid - g).sum(axis=1)
        out.append(good[int(np.argmin(d))])
    return out
