"""A sweep's specification: the minimum time (and its active constraint,
margins, energy) over a grid of one or two swept quantities of a base
scenario. The quantities, SWEEP.toml's parser and the grid of points live
here; the CSV table in :mod:`.table`, the run (planned with
:func:`flexspace_rs.plan_many`, warm-started along the grid, resumed after an
interruption) in :mod:`.run`, the figures in :mod:`flexspace_rs.report.sweeps`.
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
weights.W_u; planner.family_size (or its old name planner.n_harmonics);
robot.<field> or robot.<field>[i] for the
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

import dataclasses
import hashlib
import math
import os
import re
import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import to_float
from ..errors import InvalidParameterError
from ..params import RobotParams
from ..planning import PlannerOptions
from ..planning.components import Components
from ..scenario import KEYS, Scenario, field_entry, key_of

#: The format section of the module doc (``flexspace sweep --help`` shows it).
FORMAT = __doc__[__doc__.index("SWEEP.toml format"):]


# -------------------------------------------------------------- quantities

# The quantities are the numeric keys of a scenario file (scenario.KEYS: its
# tables, fields and units) and the Scenario's array fields in SI units.
#: Most points of a sweep (the product of its axes' lengths). Each point is a
#: validated Scenario before anything is planned (about 0.5 ms and a few kB
#: each) and a plan of about a second: 100,000 points are already a day of
#: planning on 2 cores. A larger grid is refused before any scenario is built.
MAX_POINTS = 100_000
_SWEEPABLE = ("number", "integer")
_SI_FIELDS = tuple(dict.fromkeys(k.field for k in KEYS if k.kind in _SWEEPABLE and (k.entries != 0 or k.first)))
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
        integer: the values must be integers (family_size).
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
        """A weight of J_e (4): a key of the scenario file's [weights]."""
        k = key_of(self.field)
        return k is not None and k.table == "weights"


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
    file_key = key_of(key)
    if file_key is not None and file_key.kind in _SWEEPABLE and table in (None, file_key.table):
        full = file_key.name
        entries(n_q if file_key.entries < 0 else file_key.entries, full)
        index = None if file_key.entries == 0 and file_key.first == 0 else file_key.first + (k or 0)
        name = full + ("" if k is None else f"[{k}]")
        shown = what(file_key.label)
        label = shown if file_key.key in shown else f"{shown}, {file_key.key}{'' if k is None else f'[{k}]'}"
        label += f" [{file_key.unit}]" if file_key.unit else ""
        return Quantity(name, label, file_key.field, index, file_key.factor, integer=file_key.kind == "integer")
    if key in _SI_FIELDS and table is None:
        entries(len(getattr(base, key)), key)
        owner, _ = field_entry(key, k, n_q)
        return Quantity(f"{key}[{k}]", f"{what(owner.label)}, {key}[{k}] [{owner.si_unit}]", key, k)
    known = ", ".join([k.name for k in KEYS if k.kind in _SWEEPABLE] + list(_SI_FIELDS) + ["robot.<field>"])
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
        that consecutive points are neighbours (a 1-D sweep's warm-start
        chains; a warm-started 2-D sweep plans its points as two trees over
        the grid instead, ``run._grid_parents``)."""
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
            f"{MAX_POINTS:,} (flexspace_rs.sweeps.MAX_POINTS): sweep fewer values")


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
