"""Sweeps: the minimum time (and its active constraint, margins, energy) over a
grid of one or two swept quantities of a base scenario, planned with
:func:`flexspace_rs.plan_many` (warm-started along the grid), written as a CSV
table one row per point as each finishes, and resumed after an interruption
without planning the finished points again. Figures: :mod:`.sweep_report`.
The command is ``flexspace sweep SWEEP.toml``.

SWEEP.toml format
-----------------
A base scenario, optional fixed changes to it, and one or two axes::

    base = "paper"                 # "paper" (default) or a scenario TOML file,
                                   # relative to this file (`flexspace scenario --paper`)
    name = "targets"               # optional: figure titles

    [set]                          # optional fixed changes, same names as axes
    "weights.W_u" = 0.001

    [[axis]]                       # the first axis (x of the heat map)
    quantity = "maneuver.yf_deg[0]"
    start = 25.0                   # num values from start to stop, both included
    stop = 40.0
    num = 4
    # scale = "log"                # geometric spacing (start, stop > 0)

    [[axis]]                       # an optional second axis (its y)
    quantity = "maneuver.yf_deg[1]"
    values = [110.0, 125.0, 140.0, 155.0]     # or the values themselves

    [planner]                      # optional
    warm_start = true              # neighbours start from each other's plans
    spacing = 0.01                 # and any PlannerOptions field: tf_tol,
                                   # tf_max, search, max_evaluations, ...

Quantities are named like the keys of a scenario file, in its units, as
"table.key" with "[i]" for one entry of an array (the table may be left out):
maneuver.y0_deg[i], maneuver.yf_deg[i] [deg]; bounds.eps_q[i] [m],
bounds.eps_u_Nm[i] [N m], bounds.eps_v_m[i] [m], bounds.eps_th0_deg [deg],
bounds.eps_dv_m_s[i] [m/s], bounds.eps_dth0_deg_s [deg/s]; weights.W_q,
weights.W_u; planner.n_harmonics; robot.<field> or robot.<field>[i] for the
numbers of [robot] (not n_modes). The Scenario's own fields in SI units and
radians are accepted too: y0[i], yf[i], eps_q[i], eps_u[i], eps_v[i],
eps_dv[i].

Outputs in the output folder: sweep.csv (one row per point: the swept values,
status, tf*, J_e, the active constraint, margins per group and per component,
verification, tf evaluations, runtime, the coefficients), sweep.toml (a copy
of the spec), the figures and the marker .flexspace-output (the folder must
be new, empty or flexspace's: see flexspace_rs.output_folder). At most
MAX_POINTS = 100,000 points. Statuses: "optimal", "evaluation_limit",
"infeasible", "invalid" and "failed" (the planner's answer or another of the
library's errors; kept on resume), "error" (anything else, e.g. a lost
worker; planned again on resume).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import math
import os
import re
import tomllib
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ._validate import to_float
from .errors import InvalidParameterError
from .output_folder import check_out_dir, mark
from .params import RobotParams
from .planning import PlannerOptions
from .planning.components import Components
from .scenario import GROUPS, Scenario, write_text_atomic
from .studies import Outcome, PlanFailure, plan_many

#: The format section of the module doc (``flexspace sweep --help`` shows it).
FORMAT = __doc__[__doc__.index("SWEEP.toml format"):]

DEG = math.pi / 180.0
CSV_NAME, SPEC_NAME = "sweep.csv", "sweep.toml"
#: Most points of a sweep (the product of its axes' lengths). Each point is a
#: validated Scenario before anything is planned (about 0.5 ms and a few kB
#: each) and a plan of about a second: 100,000 points are already a day of
#: planning on 2 cores. A larger grid is refused before any scenario is built.
MAX_POINTS = 100_000
FINAL = ("optimal", "evaluation_limit", "infeasible", "invalid", "failed")


# -------------------------------------------------------------- quantities

# file key -> (table, Scenario field, first entry, entries (0: a scalar), factor to SI, unit, what)
_KEYS: dict[str, tuple[str, str, int, int, float, str, str]] = {
    "y0_deg": ("maneuver", "y0", 0, 2, DEG, "deg", "initial tip angle y{k}"),
    "yf_deg": ("maneuver", "yf", 0, 2, DEG, "deg", "final tip angle y{k}"),
    "eps_q": ("bounds", "eps_q", 0, -1, 1.0, "m", "bound on {q}"),
    "eps_u_Nm": ("bounds", "eps_u", 0, 2, 1.0, "N m", "bound on torque u{k}"),
    "eps_v_m": ("bounds", "eps_v", 0, 2, 1.0, "m", "bound on station {v}"),
    "eps_th0_deg": ("bounds", "eps_v", 2, 0, DEG, "deg", "bound on station th0"),
    "eps_dv_m_s": ("bounds", "eps_dv", 0, 2, 1.0, "m/s", "bound on station d{v}"),
    "eps_dth0_deg_s": ("bounds", "eps_dv", 2, 0, DEG, "deg/s", "bound on station dth0"),
    "W_q": ("weights", "W_q", 0, 0, 1.0, "1/(m s)", "weight W_q"),
    "W_u": ("weights", "W_u", 0, 0, 1.0, "1/(N m s)", "weight W_u"),
    "n_harmonics": ("planner", "n_harmonics", 0, 0, 1.0, "", "harmonics n"),
}
# Scenario field (SI, radians) -> (entries, unit, what)
_FIELDS = {
    "y0": (2, "rad", "initial tip angle y{k}"), "yf": (2, "rad", "final tip angle y{k}"),
    "eps_q": (-1, "m", "bound on {q}"), "eps_u": (2, "N m", "bound on torque u{k}"),
    "eps_v": (3, "m, m, rad", "bound on station {v}"), "eps_dv": (3, "m/s, m/s, rad/s", "bound on station d{v}"),
}
_STATION = ("x0", "y0", "th0")
_NAME = re.compile(r"^(?:(\w+)\.)?(\w+)(?:\[(\d+)\])?$")


@dataclass(frozen=True)
class Quantity:
    """A swept quantity of a scenario.

    Attributes:
        name: canonical name, e.g. "maneuver.yf_deg[0]" (the CSV column).
        label: axis label with the unit, e.g. "final tip angle y1, yf_deg[0] [deg]".
        field: the Scenario field it changes ("robot" for robot parameters).
        index: entry of that field (None: a scalar); factor: value * factor is SI.
        integer: the values must be integers (n_harmonics).
    """

    name: str
    label: str
    field: str
    index: int | None
    factor: float = 1.0
    integer: bool = False
    robot_field: str = ""

    def apply(self, s: Scenario, value: float) -> Scenario:
        """A copy of ``s`` with this quantity set to ``value`` (in this quantity's unit)."""
        x: Any = int(value) if self.integer else float(value) * self.factor
        if self.field == "robot":
            old = getattr(s.robot, self.robot_field)
            new = x if self.index is None else _put(old, self.index, x)
            return s.replace(robot=s.robot.replace(**{self.robot_field: new}))
        old = getattr(s, self.field)
        return s.replace(**{self.field: x if self.index is None else _put(old, self.index, x)})

    @property
    def is_weight(self) -> bool:
        return self.field in ("W_q", "W_u")


def _put(t: tuple, i: int, x: Any) -> tuple:
    return tuple(x if k == i else v for k, v in enumerate(t))


def quantity(name: Any, base: Scenario, where: str = "quantity") -> Quantity:
    """Parse a quantity name (see the module doc) against a base scenario."""
    if not isinstance(name, str) or not _NAME.match(name.strip()):
        raise InvalidParameterError(f"{where} must be a name like \"maneuver.yf_deg[0]\" or \"weights.W_u\", got {name!r}")
    table, key, idx = _NAME.match(name.strip()).groups()
    k = None if idx is None else int(idx)
    n_q = 2 * base.robot.n_modes

    def entries(n: int, full: str) -> None:
        if n == 0 and k is not None:
            raise InvalidParameterError(f"{where}: {full} is a number, not an array: drop the [{k}]")
        if n != 0 and k is None:
            raise InvalidParameterError(f"{where}: {full} has {n} entries: name one, e.g. {full}[0]")
        if n != 0 and k >= n:
            raise InvalidParameterError(f"{where}: {full}[{k}] is out of range: {full} has {n} entries (0..{n - 1})")

    def what(text: str) -> str:
        q = Components.of(base).names[k] if k is not None and k < n_q else ""
        return text.format(k="" if k is None else k + 1, q=q, v=_STATION[k] if k is not None and k < 3 else "")

    if table == "robot" or (table is None and key in RobotParams.__dataclass_fields__):
        if key not in RobotParams.__dataclass_fields__ or key in ("n_modes", "root_convention"):
            numeric = [f for f in RobotParams.__dataclass_fields__ if f not in ("n_modes", "root_convention")]
            raise InvalidParameterError(f"{where}: unknown robot quantity {key!r}; sweepable: {', '.join(numeric)}")
        value = getattr(base.robot, key)
        entries(len(value) if isinstance(value, tuple) else 0, f"robot.{key}")
        full = f"robot.{key}" + ("" if k is None else f"[{k}]")
        return Quantity(full, full, "robot", k, robot_field=key)
    if key in _KEYS and table in (None, _KEYS[key][0]):
        t, field, first, n, factor, unit, text = _KEYS[key]
        full = f"{t}.{key}"
        entries(n_q if n < 0 else n, full)
        index = None if n == 0 and first == 0 else first + (k or 0)
        name = full + ("" if k is None else f"[{k}]")
        shown = what(text)
        label = (shown if key in shown else f"{shown}, {key}{'' if k is None else f'[{k}]'}") + (f" [{unit}]" if unit else "")
        return Quantity(name, label, field, index, factor, integer=key == "n_harmonics")
    if key in _FIELDS and table is None:
        n, unit, text = _FIELDS[key]
        entries(n_q if n < 0 else n, key)
        unit = unit.split(", ")[k] if ", " in unit else unit
        return Quantity(f"{key}[{k}]", f"{what(text)}, {key}[{k}] [{unit}]", key, k)
    known = ", ".join([f"{v[0]}.{q}" for q, v in _KEYS.items()] + list(_FIELDS) + ["robot.<field>"])
    raise InvalidParameterError(f"{where}: unknown quantity {name!r}; known: {known}")


# ------------------------------------------------------------------- spec


@dataclass(frozen=True)
class Axis:
    """A swept quantity, its values (in the quantity's unit) and their spacing
    ("linear", "log", or "values" when listed)."""

    quantity: Quantity
    values: tuple[float, ...]
    scale: str = "values"


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its row-major index, grid position, values and scenario."""

    index: int
    grid: tuple[int, ...]
    values: tuple[float, ...]
    scenario: Scenario


@dataclass(frozen=True)
class SweepSpec:
    """A parsed SWEEP.toml (see the module doc).

    Attributes:
        base: the base scenario (with [set] applied); axes: one or two.
        options: the :class:`PlannerOptions`; warm_start: plan neighbours from each other.
        name: for titles; source: where it came from; text: the file's text.
    """

    base: Scenario
    axes: tuple[Axis, ...]
    options: PlannerOptions
    warm_start: bool = True
    name: str = "sweep"
    source: str = "<string>"
    text: str = ""

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        """The number of points (the product of the axes' lengths)."""
        return math.prod(self.shape)

    def points(self) -> list[Point]:
        """Every point, row-major (the first axis varies slowest); validated.
        Refused past :data:`MAX_POINTS` before any scenario is built."""
        if self.size > MAX_POINTS:
            raise InvalidParameterError(_too_many(self.shape, f"{self.source}: axis"))
        if "_points" in self.__dict__:  # built once: parse_spec, read_table and run_sweep all need them
            return list(self.__dict__["_points"])
        pts = []
        for grid in np.ndindex(*self.shape):
            values = tuple(a.values[g] for a, g in zip(self.axes, grid))
            s = self.base
            for a, v in zip(self.axes, values):
                try:
                    s = a.quantity.apply(s, v)
                except InvalidParameterError as e:
                    raise InvalidParameterError(f"{self.source}: {a.quantity.name} = {v:g}: {e}") from None
            pts.append(Point(len(pts), tuple(int(g) for g in grid), values, s))
        object.__setattr__(self, "_points", tuple(pts))  # frozen: not a field, not compared
        return pts

    def order(self) -> list[int]:
        """Point indices in planning order: a serpentine through the grid, so
        that consecutive points are neighbours (warm starts)."""
        if len(self.shape) == 1:
            return list(range(self.shape[0]))
        n1, n2 = self.shape
        return [i * n2 + (j if i % 2 == 0 else n2 - 1 - j) for i in range(n1) for j in range(n2)]

    def fingerprint(self) -> str:
        """What decides the results (base, axes, planner options; not warm_start)."""
        parts = [self.base.to_toml(), repr(dataclasses.asdict(self.options))]
        parts += [f"{a.quantity.name}={[repr(v) for v in a.values]}" for a in self.axes]
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


_TOP = ("base", "name", "set", "axis", "planner")
_AXIS = ("quantity", "values", "start", "stop", "num", "scale")


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read a SWEEP.toml file (errors name the file and the offending key)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            text = f.read().decode("utf-8")
    except OSError as e:
        raise InvalidParameterError(f"cannot read sweep file {path!r}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise InvalidParameterError(f"sweep file {path!r} is not UTF-8: {e}") from None
    return parse_spec(text, path, os.path.dirname(os.path.abspath(path)))


def parse_spec(text: str, source: str = "<string>", folder: str = ".") -> SweepSpec:
    """Parse the text of a SWEEP.toml; ``folder`` resolves a relative ``base`` file."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InvalidParameterError(f"{source}: not valid TOML: {e}") from None
    bad = [k for k in doc if k not in _TOP]
    if bad:
        raise InvalidParameterError(f"{source}: unknown key {bad[0]!r}; a sweep file takes {', '.join(_TOP)}")
    base = _base(doc.get("base", "paper"), source, folder)
    fixed = doc.get("set", {})
    if not isinstance(fixed, dict):
        raise InvalidParameterError(f"{source}: set must be a table [set] of quantity = value, got {fixed!r}")
    for name, v in fixed.items():
        q = quantity(name, base, f"{source}: set.{name}")
        _number(v, f"{source}: set.{name}", q.integer)
        try:
            base = q.apply(base, v)
        except InvalidParameterError as e:
            raise InvalidParameterError(f"{source}: set.{name} = {v!r}: {e}") from None
    axes_doc = doc.get("axis")
    if not isinstance(axes_doc, list) or not 1 <= len(axes_doc) <= 2 or not all(isinstance(a, dict) for a in axes_doc):
        raise InvalidParameterError(f"{source}: a sweep needs one or two [[axis]] tables, got {0 if axes_doc is None else axes_doc!r}")
    axes = tuple(_axis(a, base, f"{source}: axis[{i}]") for i, a in enumerate(axes_doc))
    if len(axes) == 2 and axes[0].quantity.name == axes[1].quantity.name:
        raise InvalidParameterError(f"{source}: axis[1].quantity: both axes sweep {axes[0].quantity.name}")
    if math.prod(len(a.values) for a in axes) > MAX_POINTS:
        where = f"{source}: " + " x ".join(f"axis[{i}]" + (".num" if a.scale != "values" else ".values") for i, a in enumerate(axes))
        raise InvalidParameterError(_too_many(tuple(len(a.values) for a in axes), where))
    options, warm = _planner(doc.get("planner", {}), f"{source}: planner")
    name = doc.get("name", os.path.splitext(os.path.basename(source))[0] if source != "<string>" else "sweep")
    if not isinstance(name, str) or not name:
        raise InvalidParameterError(f"{source}: name must be a non-empty string, got {name!r}")
    spec = SweepSpec(base, axes, options, warm, name, source, text)
    spec.points()  # every point must make a valid scenario: say which does not, now
    return spec


def _too_many(shape: tuple[int, ...], where: str) -> str:
    n = math.prod(shape)
    return (f"{where}: the sweep has {' x '.join(f'{k:,}' for k in shape)} = {n:,} points, more than the cap of "
            f"{MAX_POINTS:,} (flexspace_rs.sweep.MAX_POINTS): sweep fewer values")


def _base(b: Any, source: str, folder: str) -> Scenario:
    if b == "paper":
        return Scenario.paper()
    if not isinstance(b, str):
        raise InvalidParameterError(f"{source}: base must be \"paper\" or a scenario file name, got {b!r}")
    path = b if os.path.isabs(b) else os.path.join(folder, b)
    try:
        return Scenario.load(path)
    except InvalidParameterError as e:
        raise InvalidParameterError(f"{source}: base: {e}") from None


def _number(v: Any, where: str, integer: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(to_float(where, v)):
        raise InvalidParameterError(f"{where} must be a finite number, got {v!r}")
    if integer and v != int(v):
        raise InvalidParameterError(f"{where} must be an integer, got {v!r}")
    return float(v)


def _axis(a: dict[str, Any], base: Scenario, where: str) -> Axis:
    bad = [k for k in a if k not in _AXIS]
    if bad:
        raise InvalidParameterError(f"{where}.{bad[0]}: unknown key; an axis takes {', '.join(_AXIS)}")
    if "quantity" not in a:
        raise InvalidParameterError(f"{where}.quantity: missing (e.g. quantity = \"maneuver.yf_deg[0]\")")
    q = quantity(a["quantity"], base, f"{where}.quantity")
    ranged = [k for k in ("start", "stop", "num", "scale") if k in a]
    scale = "values"
    if "values" in a:
        if ranged:
            raise InvalidParameterError(f"{where}.{ranged[0]}: give either values or start, stop, num, not both")
        vs = a["values"]
        if not isinstance(vs, list) or not vs:
            raise InvalidParameterError(f"{where}.values must be a non-empty array of numbers, got {vs!r}")
        values = [_number(v, f"{where}.values[{i}]", q.integer) for i, v in enumerate(vs)]
    else:
        missing = [k for k in ("start", "stop", "num") if k not in a]
        if missing:
            raise InvalidParameterError(f"{where}.{missing[0]}: missing; give values = [...] or start, stop and num")
        start, stop = _number(a["start"], f"{where}.start"), _number(a["stop"], f"{where}.stop")
        num = a["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= 10_000:
            raise InvalidParameterError(f"{where}.num must be an integer from 1 to 10000, got {num!r}")
        scale = a.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise InvalidParameterError(f"{where}.scale must be \"linear\" or \"log\", got {scale!r}")
        if scale == "log" and not (start > 0 and stop > 0):
            raise InvalidParameterError(f"{where}.start, stop must be > 0 with scale = \"log\", got {start:g}, {stop:g}")
        values = list((np.geomspace if scale == "log" else np.linspace)(start, stop, num))
        if q.integer:
            if any(abs(v - round(v)) > 1e-9 for v in values):
                raise InvalidParameterError(f"{where}: {q.name} takes integers; start, stop, num give {values}")
            values = [float(round(v)) for v in values]
    if len(set(values)) != len(values):
        raise InvalidParameterError(f"{where}.values: repeated value in {values}")
    return Axis(q, tuple(float(v) for v in values), scale)


def _planner(p: Any, where: str) -> tuple[PlannerOptions, bool]:
    if not isinstance(p, dict):
        raise InvalidParameterError(f"{where} must be a table [planner], got {p!r}")
    fields = [f for f in PlannerOptions.__dataclass_fields__ if f != "loop"]
    kw = dict(p)
    warm = kw.pop("warm_start", True)
    if not isinstance(warm, bool):
        raise InvalidParameterError(f"{where}.warm_start must be true or false, got {warm!r}")
    for k in kw:
        if k not in fields:
            raise InvalidParameterError(f"{where}.{k}: unknown key; [planner] takes warm_start, {', '.join(fields)}")
    try:
        return PlannerOptions(**kw), warm
    except InvalidParameterError as e:
        raise InvalidParameterError(f"{where}: {e}") from None


# ------------------------------------------------------------------- table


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
        margins = {g: 1.0 - v for g, v in p.peaks.items()}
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


# --------------------------------------------------------------------- run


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
    that many this run (the rest stays for the next). Figures: :func:`sweep_report.write_figures`."""
    import time

    from .sweep_report import PARETO_FIGURE, TF_FIGURE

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
    if max_points is not None:
        todo = todo[:max_points]
    reused = len(done)
    seeds = _seeds(spec, done, todo) if spec.warm_start else None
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
                      workers=workers, warm_start=spec.warm_start, seeds=seeds, on_outcome=finished,
                      options=spec.options)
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
