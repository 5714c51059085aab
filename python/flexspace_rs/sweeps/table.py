"""A sweep's table: one CSV row per finished point (every number at full
precision), read back on resume; what a row holds is in :func:`columns`."""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import InvalidParameterError
from ..planning.components import Components
from ..scenario import GROUPS, write_text_atomic
from ..studies import Outcome, PlanFailure
from .spec import Point, SweepSpec

CSV_NAME, SPEC_NAME = "sweep.csv", "sweep.toml"
#: The figures a sweep folder may hold (drawn by flexspace_rs.report.sweeps).
TF_FIGURE, PARETO_FIGURE = "sweep_tf.png", "sweep_pareto.png"
#: Statuses kept on resume ("error", anything unexpected, is planned again).
FINAL = ("optimal", "evaluation_limit", "infeasible", "invalid", "failed")


def columns(spec: SweepSpec) -> list[str]:
    """The CSV header of a sweep."""
    names = Components.of(spec.base).names
    grid = ["i", "j"][: len(spec.axes)]
    return (["point"] + grid + [a.quantity.name for a in spec.axes]
            + ["status", "tf", "J_e", "objective", "int_q", "int_u", "active", "active_ratio", "min_margin"]
            + [f"margin_{g}" for g in GROUPS] + [f"margin_{n}" for n in names]
            + ["verified", "evaluations", "iterations", "runtime_s", "warm", "tf_lo", "tf_hi", "coeffs", "error"])


def status_of(error: PlanFailure | None, plan_status: str = "") -> str:
    if error is None:
        return plan_status
    return {"InfeasibleError": "infeasible", "InvalidParameterError": "invalid"}.get(
        error.type, "failed" if error.deterministic else "error")


def row_of(spec: SweepSpec, point: Point, o: Outcome) -> dict[str, str]:
    """The CSV row of one finished point (every number at full precision)."""
    r: dict[str, Any] = {"point": point.index}
    for name, g in zip(("i", "j"), point.grid):
        r[name] = g
    for a, v in zip(spec.axes, point.values):
        r[a.quantity.name] = repr(v)
    p = o.plan
    r["status"] = status_of(o.error, p.status if p else "")
    r["runtime_s"] = f"{o.wall_time:.4f}"
    r["warm"] = int(o.warm)
    r["error"] = "" if o.error is None else str(o.error).replace("\n", " ")
    if p is not None:
        margins = p.margins
        flat = np.concatenate([margins[g] for g in GROUPS])
        r.update(tf=repr(p.tf), J_e=repr(p.J_e), objective=repr(p.objective), int_q=repr(p.int_q), int_u=repr(p.int_u),
                 active=p.active.name, active_ratio=repr(p.active.ratio), min_margin=repr(float(flat.min())),
                 verified=int(p.verified), evaluations=p.evaluations, iterations=p.iterations,
                 tf_lo=repr(p.tf_bracket[0]) if p.tf_bracket else "", tf_hi=repr(p.tf_bracket[1]) if p.tf_bracket else "",
                 coeffs=" ".join(repr(float(c)) for c in np.ravel(p.coeffs)))
        for g in GROUPS:
            r[f"margin_{g}"] = repr(float(margins[g].min()))
        for n, m in zip(Components.of(point.scenario).names, flat):
            r[f"margin_{n}"] = repr(float(m))
    return {c: str(r.get(c, "")) for c in columns(spec)}


@dataclass(frozen=True)
class Finished:
    """A finished point read back from the table: enough to plot it and warm-start from it."""

    point: int
    status: str
    row: dict[str, str]

    @property
    def ok(self) -> bool:
        return self.status in ("optimal", "evaluation_limit")

    def number(self, key: str) -> float:
        v = self.row.get(key, "")
        return float(v) if v not in ("", None) else math.nan

    @property
    def tf(self) -> float:
        return self.number("tf")

    @property
    def tf_bracket(self) -> tuple[float, float] | None:
        lo, hi = self.number("tf_lo"), self.number("tf_hi")
        return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) else None

    @property
    def coeffs(self) -> np.ndarray:
        c = np.array([float(x) for x in self.row.get("coeffs", "").split()])
        return c.reshape(-1, 2) if c.size % 2 == 0 else c


def read_table(spec: SweepSpec, path: str) -> tuple[dict[int, Finished], int]:
    """The finished points of ``path`` that belong to ``spec`` (point -> Finished),
    and how many lines were dropped (cut short, unreadable, another grid, "error")."""
    if not os.path.exists(path):
        return {}, 0
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        text = f.read()
    cols = columns(spec)
    pts = spec.points()
    done: dict[int, Finished] = {}
    dropped = 0 if text.endswith("\n") else 1  # cut short: rewrite before appending
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return {}, 1
    if header != cols:
        raise InvalidParameterError(f"{path} has other columns than this sweep's; use --force to start over or another --out")
    for fields in reader:
        try:
            if len(fields) != len(cols):
                raise ValueError
            row = dict(zip(cols, fields))
            k = int(row["point"])
            if not 0 <= k < len(pts) or any(float(row[a.quantity.name]) != v for a, v in zip(spec.axes, pts[k].values)):
                raise ValueError
            if row["status"] not in FINAL:
                raise ValueError
            if row["status"] in ("optimal", "evaluation_limit"):
                float(row["tf"])
            done[k] = Finished(k, row["status"], row)
        except (ValueError, KeyError):
            dropped += 1
    return done, dropped


def write_table(spec: SweepSpec, path: str, rows: Sequence[dict[str, str]]) -> None:
    """Write the whole table atomically (header + rows)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns(spec), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    write_text_atomic(path, buf.getvalue())
