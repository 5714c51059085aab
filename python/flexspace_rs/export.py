"""Torque tables for a flight computer: what ``flexspace export`` writes.

:func:`torque_table` samples a plan's whole actuation window (pre-actuation,
the maneuver, post-actuation) at a chosen rate, with the error of linear
interpolation between its rows measured; :func:`write_table` writes it as CSV
or NPZ, atomically; :func:`read_csv_table` reads a CSV one back.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_choice, as_float
from .errors import InvalidParameterError
from .io import write_atomic
from .planning.result import Plan
from .scenario import write_text_atomic

#: Most rows a torque table may have (about 60 MB of CSV).
MAX_TABLE_ROWS = 500_000

#: Export formats.
TABLE_FORMATS = ("csv", "npz")

#: The columns of a torque table: name, unit, what it holds.
TABLE_COLUMNS = (
    ("t", "s", "time (0: start of the maneuver; negative: pre-actuation)"),
    ("u1", "N m", "joint torque u*_1"),
    ("u2", "N m", "joint torque u*_2"),
    ("theta1", "rad", "joint angle theta*_1"),
    ("theta2", "rad", "joint angle theta*_2"),
    ("dtheta1", "rad/s", "joint rate dtheta*_1"),
    ("dtheta2", "rad/s", "joint rate dtheta*_2"),
    ("y_d1", "rad", "desired tip angle y_d,1"),
    ("y_d2", "rad", "desired tip angle y_d,2"),
)



@dataclass(frozen=True)
class TorqueTable:
    """A plan's whole actuation window sampled for a flight computer.

    Attributes:
        t: (m,) row times [s], uniform at ``rate`` from the start of pre-actuation
            to the first row at or after the end of post-actuation.
        values: (m, 9) the columns of TABLE_COLUMNS (t first).
        rate: rows per second [Hz].
        interpolation_error: (8,) per column after t, the largest error of
            linear interpolation between rows (units of each column),
            measured against the inverse at every interval's midpoint and at 64
            points inside the worst intervals and those that hold 0 and tf.
        flight_tip_deviation: (2,) [rad], flight_q_deviation: (2 n_modes,) [m]:
            the table's torque flown on the nonlinear model against the plan's
            own flight (see :func:`_flight_check`).
        tf: [s]; horizon: (t_start, t_end) [s]; inverse: "linear" or "nonlinear".
        header: the header lines (scenario, tf, interpolation, errors, columns).
    """

    t: np.ndarray
    values: np.ndarray
    rate: float
    interpolation_error: np.ndarray
    flight_tip_deviation: np.ndarray
    flight_q_deviation: np.ndarray
    tf: float
    horizon: tuple[float, float]
    inverse: str
    header: tuple[str, ...]


def table_rows(plan: Plan, rate: float) -> int:
    """The number of rows of a table of ``plan`` at ``rate`` [Hz] (pre + maneuver + post)."""
    t0, t1 = plan.inverse.horizon
    return int(math.ceil((t1 - t0) * rate - 1e-9)) + 1


def _columns(inv: Any) -> np.ndarray:
    return np.column_stack([inv.t, inv.u, inv.theta, inv.dpsi[:, 3:5], inv.y_d])


def _sampled(prov: Any, c: np.ndarray, t: np.ndarray, chunk: int = 20_000) -> np.ndarray:
    """The table's columns at times t, in chunks (the inverse holds ~20 arrays per time)."""
    return np.vstack([_columns(prov.inverse(c, t[i:i + chunk])) for i in range(0, t.size, chunk)])


def _interpolation_error(prov: Any, c: np.ndarray, t: np.ndarray, values: np.ndarray, kinks: tuple[float, ...],
                         worst: int = 8, probes: int = 64) -> np.ndarray:
    """(8,) the largest error of linear interpolation between the rows, per column after t.

    Measured against the inverse: at every interval's midpoint (where it is
    largest for a smooth column, h^2/8 |f''|), then at ``probes`` points inside
    the ``worst`` intervals of each column and the intervals holding the kinks,
    and at the kinks themselves.
    """
    mid = 0.5 * (t[:-1] + t[1:])
    mid_err = np.abs(0.5 * (values[:-1, 1:] + values[1:, 1:]) - _sampled(prov, c, mid)[:, 1:])
    pick = set(np.argsort(mid_err, axis=0)[-worst:].ravel().tolist())
    pick |= {int(np.searchsorted(t, mark)) - 1 for mark in kinks}
    pick = sorted(k for k in pick if 0 <= k < t.size - 1)
    frac = np.arange(1, probes + 1) / (probes + 1)
    fine = (t[pick][:, None] + (t[1] - t[0]) * frac[None, :]).ravel()  # the rows are uniform
    fine = np.concatenate([fine, [m for m in kinks if t[0] < m < t[-1]]])  # a cusp's error is largest on it
    exact = _sampled(prov, c, fine)
    interp = np.column_stack([np.interp(fine, t, values[:, j]) for j in range(1, values.shape[1])])
    return np.maximum(mid_err.max(axis=0), np.abs(interp - exact[:, 1:]).max(axis=0))


def _flight_check(plan: Plan, t: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The table's torque (linear interpolation) flown open loop on the nonlinear
    model (1) against the flight of the plan's own torque (:func:`nonlinear_check`),
    both from the inverse's state at the window's start: max |y - y_A| (2,) [rad]
    and max |q - q_A| (2 n_modes,) [m]."""
    from .compare import nonlinear_check
    from .planning.provider import model_of
    from .robot import FeedforwardTorque

    own = nonlinear_check(plan)
    a, ref = own.simulation, own.reference
    robot, _ = model_of(plan.scenario)
    b = robot.simulate(a.t, ref.psi[0], ref.dpsi[0], controller=FeedforwardTorque(t, u))
    return np.abs(b.y - a.y).max(axis=0), np.abs(b.q - a.q).max(axis=0)


def torque_table(plan: Plan, rate: float) -> TorqueTable:
    """Sample ``plan`` at ``rate`` [Hz] over its whole window and measure the
    error of linear interpolation between the rows.

    Raises:
        InvalidParameterError: rate <= 0, or so high that the table would have
            more than MAX_TABLE_ROWS rows (the message gives the highest rate).
    """
    from .compare import _is_paper_case
    from .planning.provider import inverse_provider

    if not isinstance(plan, Plan):
        raise InvalidParameterError(f"plan must be a flexspace_rs.Plan, got {type(plan).__name__}")
    rate = as_float("rate", rate, positive=True)
    t0, t1 = plan.inverse.horizon
    rows = table_rows(plan, rate)
    if rows > MAX_TABLE_ROWS:
        raise InvalidParameterError(
            f"rate {rate:g} Hz gives {rows} rows over the {t1 - t0:.3f} s window, more than the cap of {MAX_TABLE_ROWS}; "
            f"the highest rate is {(MAX_TABLE_ROWS - 1) / (t1 - t0):.6g} Hz"
        )
    method = plan.inverse.method
    prov = inverse_provider(plan.scenario, plan.tf, method)
    c = plan.coeffs.ravel()
    t = t0 + np.arange(rows) / rate
    values = _sampled(prov, c, t)
    err = _interpolation_error(prov, c, t, values, (0.0, plan.tf))
    tip_dev, q_dev = _flight_check(plan, t, values[:, 1:3])
    sc = plan.scenario
    name = "the paper's case (MODEL.md Sec. 7)" if _is_paper_case(sc) else "a scenario of its own (below)"
    deg = 180 / math.pi
    header = [
        "flexspace torque table (flexspace_rs.export.torque_table)",
        f"scenario: {name}: y0 = ({sc.y0[0] * deg:.6g}, {sc.y0[1] * deg:.6g}) deg -> yf = ({sc.yf[0] * deg:.6g}, "
        f"{sc.yf[1] * deg:.6g}) deg, {sc.family} family n = {sc.n_harmonics}, {method} stable inverse",
        f"tf = {plan.tf:.12g} s; window {t0:.9g} .. {t1:.9g} s (pre-actuation {-t0:.6g} s, post-actuation {t1 - plan.tf:.6g} s)",
        f"rows: {rows}, uniform at {rate:g} Hz (every {1 / rate:.9g} s) from t = {t0:.9g} s; the last row is at or after the window's end",
        "interpolation: linear between rows; outside the rows hold the first / last row (the pre- and post-actuation tails have decayed to 1e-6 of their peaks there)",
        "error of linear interpolation at this rate (measured against the inverse at every interval's midpoint, "
        "then at 64 points inside each column's 8 worst intervals and those holding t = 0 and tf, and at 0 and tf):",
        "  " + ", ".join(f"{n} {e:.3g} {u}" for (n, u, _), e in zip(TABLE_COLUMNS[1:], err)),
        "flight check: u1, u2 interpolated linearly from these rows and flown open loop on the nonlinear model (1) from the "
        "inverse's state at the window's start stay within",
        f"  y1 {tip_dev[0]:.3g} rad, y2 {tip_dev[1]:.3g} rad, q {q_dev.max():.3g} m of the flight of the plan's own "
        "torque (flexspace_rs.nonlinear_check: the plan's torque tabulated finely, cubic interpolation; rk45, rtol 1e-8)",
        "columns: " + ", ".join(f"{n} [{u}] ({what})" for n, u, what in TABLE_COLUMNS),
        "scenario (TOML):",
    ] + ["  " + line for line in sc.to_toml().rstrip().splitlines()]
    return TorqueTable(t, values, rate, err, tip_dev, q_dev, plan.tf, (t0, t1), method, tuple(header))


def write_table(path: str | os.PathLike, table: TorqueTable, fmt: str) -> None:
    """Write a table as "csv" (header lines starting with '#', then a row of
    column names) or "npz" (arrays t, u, theta, dtheta, y_d, interpolation_error,
    and the header as a string array), atomically."""
    fmt = as_choice("format", fmt, TABLE_FORMATS)
    path = os.fspath(path)
    if fmt == "csv":
        lines = [f"# {h}" for h in table.header]
        lines.append(",".join(n for n, _, _ in TABLE_COLUMNS))
        lines += [",".join(repr(float(x)) for x in row) for row in table.values]
        write_text_atomic(path, "\n".join(lines) + "\n")
        return
    v = table.values

    def save(tmp: str) -> None:
        np.savez(tmp, t=v[:, 0], u=v[:, 1:3], theta=v[:, 3:5], dtheta=v[:, 5:7], y_d=v[:, 7:9],
                 interpolation_error=table.interpolation_error, columns=np.array([n for n, _, _ in TABLE_COLUMNS]),
                 units=np.array([u for _, u, _ in TABLE_COLUMNS]), header=np.array(table.header))

    write_atomic(path, save, ".npz")



def read_csv_table(path: str | os.PathLike) -> tuple[list[str], list[str], np.ndarray]:
    """(header lines, column names, (m, 9) values) of a CSV torque table."""
    with open(os.fspath(path), "r", encoding="utf-8") as f:
        lines = f.read().splitlines()
    header = [ln[2:] for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    names = body[0].split(",")
    return header, names, np.array([[float(x) for x in ln.split(",")] for ln in body[1:]])
