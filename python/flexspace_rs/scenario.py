"""A planning problem (MODEL.md Sec. 7): the robot, the maneuver, the bounds and
the weights of the paper's cost tf + J_e (4), as one frozen, validated
dataclass, read from and written to TOML.

In Python every angle is in radians; in TOML every angle is in degrees and its
key says so (``y0_deg``, ``eps_th0_deg``). Reading uses :mod:`tomllib`;
writing is done by hand so that the library needs no TOML writer.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

from ._validate import as_array, as_choice, as_float, as_int, as_pair, to_float
from .errors import InvalidParameterError
from .params import RobotParams
from .trajectory import FAMILIES, MIN_SPLINE_SIZE, Maneuver, check_knot_grading
from .uncertainty import Uncertainty, check_uncertainty
from .zero_dynamics import REFERENCES, linearization_point

#: Largest spline family a scenario takes.
MAX_SPLINE_SIZE = 60
#: The sizes a scenario takes for each family: (smallest, largest).
FAMILY_SIZES = {"harmonic": (1, 12), "spline": (MIN_SPLINE_SIZE, MAX_SPLINE_SIZE)}

LinearizeAt = Union[str, tuple[float, float]]

#: The spline knots' grading of causal plans when ``Scenario.knot_grading`` is
#: None (non-causal plans: 0, uniform, MODEL.md), chosen by measurement
#: (README "Causal plans": the smallest family within 2% of the collocation).
CAUSAL_KNOT_GRADING = 1.0

#: Names of the bounded signal groups, in the order they are reported.
GROUPS = ("q", "u", "v", "dv")


def margins(ratios: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """group -> 1 - peak / bound for each component (negative: violated), from
    group -> peak / bound."""
    return {g: 1.0 - v for g, v in ratios.items()}


DEG = math.pi / 180.0


@dataclass(frozen=True)
class Scenario(Maneuver):
    """One optimal-motion-planning problem, SI units, angles in radians.

    Attributes:
        robot: the :class:`RobotParams` of the station and arm.
        y0, yf: (2,) tip angles at the start and the end of the maneuver [rad].
        eps_q: (2 n_modes,) bounds on the elastic coordinates q11, q12, q21, q22 [m].
        eps_u: (2,) bounds on the joint torques u1, u2 [N m].
        eps_v: (3,) bounds on the station x0 [m], y0 [m], th0 [rad].
        eps_dv: (3,) bounds on the station rates dx0 [m/s], dy0 [m/s], dth0 [rad/s].
        W_q: weight of int |q(t)|_2 dt in J_e (4) [1/(m s)], >= 0.
        W_u: weight of int |u(t)|_2 dt in J_e (4) [1/(N m s)], >= 0.
        family_size: number of basis functions per output of the trajectory
            family (also :attr:`size`): the harmonics n of (5), 1..12, or the
            B-splines of the "spline" family, 7..60. ``n_harmonics`` is its old
            name, still accepted as a keyword and in files, and readable.
        linearize_at: where the zero dynamics are linearized: "midpoint"
            (default), "start", "end" or a pair of tip angles [rad].
        torque: "nonlinear" (u* from the theta rows of (1)) or "linear" (of M_ref).
        family: the output family, linear in its coefficients: "harmonic" (the
            paper's (5), default) or "spline" (clamped quintic B-splines); see
            :mod:`flexspace_rs.trajectory`.
        uncertainty: None (plan for the model as given) or an
            :class:`Uncertainty`: the set of robots the plan must hold on
            (``plan(..., inverse="nonlinear")`` then returns a robust plan).
        causal: True: the whole motion lies in [0, tf] (the robot at rest in
            its initial equilibrium at t = 0 and in its final one at tf, zero
            torque outside): the stable inverse's pre- and post-actuation are
            removed by equalities on the coefficients
            (:mod:`flexspace_rs.planning.causal`), and bounds are checked on
            [0, tf]. False (default): the paper's non-causal stable inversion.
        knot_grading: the spline family's knots (:func:`~flexspace_rs.trajectory.spline_knots`):
            0 uniform, 1 Chebyshev-Lobatto (densest at both ends), in between a
            blend; None (default): uniform for non-causal plans (MODEL.md) and
            :data:`CAUSAL_KNOT_GRADING` for causal ones (:attr:`grading`).
            Harmonics have no knots (None or 0).

    Every bound holds component-wise at all times, pre- and post-actuation
    included (the paper's infinity norms).
    """

    robot: RobotParams
    y0: tuple[float, float]
    yf: tuple[float, float]
    eps_q: tuple[float, ...]
    eps_u: tuple[float, float]
    eps_v: tuple[float, float, float]
    eps_dv: tuple[float, float, float]
    W_q: float = 0.0
    W_u: float = 0.0
    family_size: int = 3
    linearize_at: LinearizeAt = "midpoint"
    torque: str = field(default="nonlinear")
    family: str = "harmonic"
    uncertainty: Uncertainty | None = None
    causal: bool = False
    knot_grading: float | None = None

    def __post_init__(self) -> None:
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        if not isinstance(self.robot, RobotParams):
            raise InvalidParameterError(f"robot must be a RobotParams, got {type(self.robot).__name__}")
        put("y0", as_pair("y0", self.y0))
        put("yf", as_pair("yf", self.yf))
        if self.y0 == self.yf:
            raise InvalidParameterError(f"yf must differ from y0 (a maneuver), got y0 = yf = {self.y0}")
        n_q = 2 * self.robot.n_modes
        put("eps_q", _positive_vector("eps_q", self.eps_q, n_q, f"one per elastic coordinate (2 * n_modes = {n_q})"))
        put("eps_u", _positive_vector("eps_u", self.eps_u, 2, "one per joint torque"))
        put("eps_v", _positive_vector("eps_v", self.eps_v, 3, "(x0, y0, th0)"))
        put("eps_dv", _positive_vector("eps_dv", self.eps_dv, 3, "(dx0, dy0, dth0)"))
        put("W_q", as_float("W_q", self.W_q, nonnegative=True))
        put("W_u", as_float("W_u", self.W_u, nonnegative=True))
        put("family", as_choice("family", self.family, FAMILIES))
        lo, hi = FAMILY_SIZES[self.family]
        put("family_size", as_int("family_size", self.family_size, lo, hi))
        if isinstance(self.linearize_at, str):
            as_choice("linearize_at", self.linearize_at, REFERENCES)
        else:
            put("linearize_at", as_pair("linearize_at", self.linearize_at))
        put("torque", as_choice("torque", self.torque, ("nonlinear", "linear")))
        check_uncertainty(self.uncertainty)
        if self.uncertainty is not None:
            self.uncertainty.check_model(self.robot)
        if not isinstance(self.causal, (bool, np.bool_)):
            raise InvalidParameterError(
                f"causal must be true or false (the whole motion inside [0, tf], or the paper's non-causal stable "
                f"inversion), got {self.causal!r}"[:200])
        put("causal", bool(self.causal))
        if self.knot_grading is not None:
            put("knot_grading", check_knot_grading(self.family, self.knot_grading))

    # ------------------------------------------------------------------ cases

    @classmethod
    def paper(cls, **changes: Any) -> "Scenario":
        """The paper's case (MODEL.md Sec. 7, paper Sec. 4), with optional changes."""
        s = cls(
            robot=RobotParams(),
            y0=(-45.0 * DEG, 45.0 * DEG),
            yf=(40.0 * DEG, 140.0 * DEG),
            eps_q=(0.06, 0.06, 0.06, 0.06),
            eps_u=(10.0, 6.0),
            eps_v=(0.042, 0.015, 0.046),
            eps_dv=(0.01, 0.003, 0.008),
        )
        return s.replace(**changes) if changes else s

    def replace(self, **changes: Any) -> "Scenario":
        """A copy with some fields changed (validated again); ``n_harmonics``
        is accepted for ``family_size``."""
        changes = _resolve_alias(changes)
        try:
            return dataclasses.replace(self, **changes[0])
        except InvalidParameterError as e:
            raise _aliased(e, changes[1]) from None

    # ------------------------------------------------------------ properties

    @property
    def weighted(self) -> bool:
        """True when J_e (4) is part of the cost (W_q > 0 or W_u > 0)."""
        return self.W_q > 0 or self.W_u > 0

    @property
    def size(self) -> int:
        """Number of basis functions per output of the trajectory family (= family_size)."""
        return self.family_size

    @property
    def grading(self) -> float:
        """The knot grading the plans use: ``knot_grading``, or when it is None 0
        (uniform) for non-causal plans and harmonics, :data:`CAUSAL_KNOT_GRADING`
        for causal spline plans."""
        if self.knot_grading is not None:
            return self.knot_grading
        return CAUSAL_KNOT_GRADING if self.causal and self.family == "spline" else 0.0

    def bounds(self) -> dict[str, np.ndarray]:
        """The bounds by group name ("q", "u", "v", "dv"), each a float array."""
        return {g: np.asarray(getattr(self, f"eps_{g}"), dtype=float) for g in GROUPS}

    def reference_output(self) -> tuple[float, float]:
        """The tip angles [rad] at which the zero dynamics are linearized."""
        return linearization_point(self.linearize_at, self.y0, self.yf)

    # ------------------------------------------------------------------ TOML

    def to_toml(self) -> str:
        """The scenario as a TOML document (angles in degrees, keys say the unit)."""
        return _to_toml(self)

    @classmethod
    def from_toml(cls, text: str, source: str = "<string>") -> "Scenario":
        """Parse a TOML document written like :meth:`to_toml` (see there for the keys).

        Raises:
            InvalidParameterError: bad TOML, an unknown or missing key, or a bad value;
                the message names the key (e.g. ``bounds.eps_u_Nm``).
        """
        return _from_toml(text, source)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Scenario":
        """Read a scenario from a TOML file."""
        try:
            with open(path, "rb") as f:
                raw = f.read()
        except OSError as e:
            raise InvalidParameterError(f"cannot read scenario file {os.fspath(path)!r}: {e.strerror}") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise InvalidParameterError(f"scenario file {os.fspath(path)!r} is not UTF-8: {e}") from None
        return _from_toml(text, os.fspath(path))

    def save(self, path: str | os.PathLike) -> None:
        """Write the scenario as TOML, atomically (temporary file + os.replace)."""
        write_text_atomic(path, self.to_toml())


def _resolve_alias(kw: dict[str, Any]) -> tuple[dict[str, Any], str | None]:
    """Keyword arguments with the old name n_harmonics turned into family_size,
    and the old name if it was used (errors then speak of it)."""
    if "n_harmonics" not in kw:
        return kw, None
    kw = dict(kw)
    size = kw.pop("n_harmonics")
    if "family_size" in kw and kw["family_size"] != size:
        raise InvalidParameterError(
            f"n_harmonics is the old name of family_size: give one, got n_harmonics={size!r} and family_size={kw['family_size']!r}")
    kw["family_size"] = size
    return kw, "n_harmonics"


def _aliased(e: InvalidParameterError, old: str | None) -> InvalidParameterError:
    """e, speaking of the name the caller used for family_size."""
    msg = str(e)
    return InvalidParameterError(old + msg[len("family_size"):]) if old and msg.startswith("family_size") else e


def _accept_n_harmonics(init: Any) -> Any:
    """Scenario's __init__ that also takes family_size's old name n_harmonics=."""

    @functools.wraps(init)
    def __init__(self: Scenario, *args: Any, **kw: Any) -> None:
        kw, old = _resolve_alias(kw)
        try:
            init(self, *args, **kw)
        except InvalidParameterError as e:
            raise _aliased(e, old) from None

    return __init__


Scenario.__init__ = _accept_n_harmonics(Scenario.__init__)  # type: ignore[method-assign]


def _positive_vector(name: str, x: Any, n: int, what: str) -> tuple[float, ...]:
    try:
        np.ndim(x)
    except ValueError:  # a ragged list
        raise InvalidParameterError(f"{name} must have {n} entries, {what}, got a ragged list {x!r}"[:300]) from None
    if np.ndim(x) != 1 or np.size(x) != n:
        got = f"shape {np.shape(x)}" if np.ndim(x) else repr(x)
        raise InvalidParameterError(f"{name} must have {n} entries, {what}, got {got}")
    a = as_array(name, x, (n,))
    for i, v in enumerate(a):
        as_float(f"{name}[{i}]", v, positive=True)
    return tuple(float(v) for v in a)


def default_file_mode() -> int:
    """0o666 less the process umask: the mode open() would give a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and os.replace."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.basename(path), dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# ---------------------------------------------------------------------- TOML


@dataclass(frozen=True)
class Key:
    """One key of a scenario file: the one place that says where a value lives,
    which entries of which :class:`Scenario` field it holds, and its units (the
    file's writer and reader, the sweeps' quantities and the reports use it).

    Attributes:
        table, key: the file's ``[table]`` and key (the key's name says the file's unit).
        field: the Scenario field; first: the first of its entries held here.
        entries: how many (0: a scalar; -1: one per elastic coordinate, 2 n_modes).
        factor: the file's value times factor is the field's (SI, radians).
        unit, si_unit: the unit in the file and in Python ("" for none).
        doc: what it holds (the file's comment); label: one entry's name, with
            {k} the entry (1-based), {q} the elastic coordinate, {v} the station coordinate.
        kind: "number", "integer", "text", "boolean" or "reference" (a name or tip angles).
        required: a file must give it.
    """

    table: str
    key: str
    field: str
    first: int
    entries: int
    factor: float
    unit: str
    si_unit: str
    doc: str
    label: str
    kind: str = "number"
    required: bool = False

    @property
    def name(self) -> str:
        """"table.key", as errors and sweeps name it."""
        return f"{self.table}.{self.key}"

    @property
    def comment(self) -> str:
        return f"{self.doc} [{self.unit}]" if self.unit else self.doc


#: Every key of a scenario file outside [robot] (whose keys are the RobotParams fields, SI).
KEYS = (
    Key("maneuver", "y0_deg", "y0", 0, 2, DEG, "deg", "rad", "tip angles (y1, y2) at the start", "initial tip angle y{k}", required=True),
    Key("maneuver", "yf_deg", "yf", 0, 2, DEG, "deg", "rad", "tip angles (y1, y2) at the end", "final tip angle y{k}", required=True),
    Key("bounds", "eps_q", "eps_q", 0, -1, 1.0, "m", "m", "elastic coordinates q11, q12, q21, q22", "bound on {q}", required=True),
    Key("bounds", "eps_u_Nm", "eps_u", 0, 2, 1.0, "N m", "N m", "joint torques u1, u2", "bound on torque u{k}", required=True),
    Key("bounds", "eps_v_m", "eps_v", 0, 2, 1.0, "m", "m", "station position x0, y0", "bound on station {v}", required=True),
    Key("bounds", "eps_th0_deg", "eps_v", 2, 0, DEG, "deg", "rad", "station angle th0", "bound on station th0", required=True),
    Key("bounds", "eps_dv_m_s", "eps_dv", 0, 2, 1.0, "m/s", "m/s", "station velocity dx0, dy0", "bound on station d{v}", required=True),
    Key("bounds", "eps_dth0_deg_s", "eps_dv", 2, 0, DEG, "deg/s", "rad/s", "station angular rate dth0", "bound on station dth0",
        required=True),
    Key("weights", "W_q", "W_q", 0, 0, 1.0, "1/(m s)", "1/(m s)", "weight of int |q|_2 dt in J_e", "weight W_q"),
    Key("weights", "W_u", "W_u", 0, 0, 1.0, "1/(N m s)", "1/(N m s)", "weight of int |u|_2 dt in J_e", "weight W_u"),
    Key("planner", "family", "family", 0, 0, 1.0, "", "", '"harmonic" (the paper\'s (5)) or "spline" (clamped quintic B-splines)',
        "output family", "text"),
    Key("planner", "family_size", "family_size", 0, 0, 1.0, "", "", "basis functions per tip angle in the trajectory family",
        "family size n", "integer"),
    Key("planner", "linearize_at", "linearize_at", 0, 2, DEG, "", "rad", '"midpoint", "start", "end" or [y1_deg, y2_deg]',
        "linearization tip angle y{k}", "reference"),
    Key("planner", "torque", "torque", 0, 0, 1.0, "", "", '"nonlinear" or "linear" torque of the stable inverse', "torque", "text"),
    Key("planner", "causal", "causal", 0, 0, 1.0, "", "", "true: every motion inside [0, tf] (no pre- or post-actuation)",
        "causal", "boolean"),
    Key("planner", "knot_grading", "knot_grading", 0, 0, 1.0, "", "",
        "spline knots: 0 uniform, 1 Chebyshev-Lobatto (densest at both ends); absent: uniform, causal plans graded",
        "knot grading"),
    # The optional [uncertainty] table: fields of Scenario.uncertainty (kind "uncertainty", not swept).
    Key("uncertainty", "EI", "EI", 0, 0, 1.0, "", "", "relative range r of link EI (factor uniform in [1-r, 1+r])",
        "EI range", "uncertainty"),
    Key("uncertainty", "density", "density", 0, 0, 1.0, "", "", "relative range of link density", "density range",
        "uncertainty"),
    Key("uncertainty", "tip_mass", "tip_mass", 0, 0, 1.0, "", "", "relative range of tip masses", "tip-mass range",
        "uncertainty"),
    Key("uncertainty", "hub_inertia", "hub_inertia", 0, 0, 1.0, "", "", "relative range of hub inertias",
        "hub-inertia range", "uncertainty"),
    Key("uncertainty", "zeta", "zeta", 0, 2, 1.0, "", "", "[lo, hi] range of the modal damping ratio", "zeta range",
        "uncertainty"),
    Key("uncertainty", "truth_modes", "truth_modes", 0, 0, 1.0, "", "", "modes per link of the truth models",
        "truth modes", "uncertainty"),
    Key("uncertainty", "torque_margin", "torque_margin", 0, 0, 1.0, "", "",
        "fraction of eps_u left to the feedback", "torque margin", "uncertainty"),
)
#: Old names still accepted for a key (in a file, as a sweep quantity, as a Scenario keyword): old -> new.
ALIASES = {"n_harmonics": "family_size"}

_ROBOT_DOCS = {
    "link_length": "l_k [m]",
    "link_density": "rho_k [kg/m]",
    "link_EI": "EI_k [N m^2]",
    "tip_mass": "m_ek [kg]: joint-2 housing, payload",
    "hub_inertia": "I_bk [kg m^2]",
    "station_mass": "m0 [kg]",
    "station_inertia": "I0 [kg m^2]",
    "mount_offset": "(d, h) [m]: joint 1 in the station frame",
    "n_modes": "assumed modes per link",
    "zeta": "modal damping ratio",
    "root_convention": '"chord" or "tangent" (MODEL.md Sec. 2)',
}

_TABLES: dict[str, dict[str, str]] = {"robot": _ROBOT_DOCS}
for _k in KEYS:
    _TABLES.setdefault(_k.table, {})[_k.key] = _k.comment
_BY_NAME = {k.key: k for k in KEYS}


def key_of(name: str) -> Key | None:
    """The :class:`Key` called ``name`` (a key of a file, or an alias), or None."""
    return _BY_NAME.get(ALIASES.get(name, name))


def field_entry(field: str, i: int, n_q: int) -> tuple[Key, int] | None:
    """The key that holds entry i of an array field and the entry's index in
    it (for eps_v[2]: eps_th0_deg, 0); None when no key does."""
    for k in KEYS:
        n = n_q if k.entries < 0 else max(k.entries, 1 if k.first else 0)  # eps_th0_deg: the one entry eps_v[2]
        if k.field == field and n and k.first <= i < k.first + n:
            return k, i - k.first
    return None


def field_unit(field: str, i: int, n_q: int) -> str:
    """The SI unit of entry i of a Scenario field ("m", "N m", "rad", ...)."""
    found = field_entry(field, i, n_q)
    return found[0].si_unit if found else ""


def _fmt_value(x: Any) -> str:
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    return "[" + ", ".join(_fmt_value(v) for v in x) + "]"


def _file_value(s: Scenario, k: Key) -> Any:
    """The value of key k of scenario s, in the file's unit."""
    x = getattr(s, k.field)
    if k.kind == "reference" and isinstance(x, str):
        return x
    if k.kind in ("text", "integer", "boolean"):
        return x
    if isinstance(x, tuple):
        part = x[k.first :] if k.entries < 0 else (x[k.first] if k.entries == 0 else x[k.first : k.first + k.entries])
    else:
        part = x
    to_file = (lambda v: math.degrees(v)) if k.factor == DEG else (lambda v: v / k.factor)
    return [to_file(v) for v in part] if isinstance(part, tuple) else to_file(part)


def _to_toml(s: Scenario) -> str:
    values = {"robot": s.robot.to_dict()}
    for k in KEYS:
        if k.kind == "uncertainty":
            x = None if s.uncertainty is None else getattr(s.uncertainty, k.field)
            if x is not None:
                values.setdefault(k.table, {})[k.key] = list(x) if isinstance(x, tuple) else x
            continue
        if getattr(s, k.field) is not None:  # knot_grading None: the default, no key
            values.setdefault(k.table, {})[k.key] = _file_value(s, k)
    lines = [
        "# flexspace_rs scenario: optimal motion planning of a flexible space robot.",
        "# SI units; every angle in degrees (its key ends in _deg or _deg_s).",
        "# Bounds hold component-wise at all times, pre- and post-actuation included.",
    ]
    for table, docs in _TABLES.items():
        if table not in values:  # [uncertainty] without one
            continue
        lines += ["", f"[{table}]"]
        rows = [(f"{k} = {_fmt_value(values[table][k])}", docs[k]) for k in docs if k in values[table]]
        width = max(len(r[0]) for r in rows)
        lines += [f"{r.ljust(width)}  # {d}" for r, d in rows]
    return "\n".join(lines) + "\n"


def _from_toml(text: str, source: str) -> Scenario:
    import tomllib

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InvalidParameterError(f"{source}: not valid TOML: {e}") from None
    for table, value in doc.items():
        if table not in _TABLES:
            raise InvalidParameterError(f"{source}: unknown table [{table}]; expected {', '.join(f'[{t}]' for t in _TABLES)}")
        if not isinstance(value, dict):
            raise InvalidParameterError(f"{source}: {table} must be a table [{table}], got {value!r}")
        for key in value:
            if key not in _TABLES[table] and not (table != "robot" and key_of(key) and key_of(key).table == table):
                raise InvalidParameterError(
                    f"{source}: unknown key {table}.{key}; [{table}] takes {', '.join(_TABLES[table])}"
                )
        for old, new in ALIASES.items():
            if old in value and new in value:
                raise InvalidParameterError(f"{source}: {table}.{old} is the old name of {table}.{new}: give one of them")
    for k in KEYS:
        if k.required and k.key not in doc.get(k.table, {}):
            raise InvalidParameterError(f"{source}: missing key {k.name} ({k.comment})")

    def number(key: str, x: Any, positive: bool = False) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise InvalidParameterError(f"{source}: {key} must be a number, got {x!r}")
        v = to_float(f"{source}: {key}", x)  # a 400-digit integer is refused here, not by an OverflowError
        if not math.isfinite(v):
            raise InvalidParameterError(f"{source}: {key} must be finite, got {x!r}")
        if positive and not v > 0:
            raise InvalidParameterError(f"{source}: {key} must be > 0, got {x!r}")
        return v

    def numbers(key: str, x: Any, n: int, positive: bool = False, hint: str = "") -> list[float]:
        if not isinstance(x, list) or len(x) != n:
            raise InvalidParameterError(f"{source}: {key} must be an array of {n} numbers{hint}, got {x!r}")
        return [number(f"{key}[{i}]", v, positive) for i, v in enumerate(x)]

    robot = _robot_params(dict(doc.get("robot", {})), source)
    n_q = 2 * robot.n_modes
    fields: dict[str, Any] = {"robot": robot}
    used: dict[str, str] = {}  # field -> the file's name of the key that set it
    if "uncertainty" in doc:
        fields["uncertainty"] = _uncertainty(doc["uncertainty"], source)
    for k in KEYS:
        if k.kind == "uncertainty":
            continue
        table = doc.get(k.table, {})
        old = next((o for o, new in ALIASES.items() if new == k.key and o in table), None)
        name = k.name if old is None else f"{k.table}.{old}"
        if k.key not in table and old is None:
            continue
        x = table[k.key if old is None else old]
        used[k.field] = name
        if k.kind in ("text", "integer", "boolean") or (k.kind == "reference" and isinstance(x, str)):
            fields[k.field] = x
            continue
        positive = k.table == "bounds"
        if k.kind == "reference":
            fields[k.field] = tuple(v * k.factor for v in numbers(name, x, k.entries))
        elif k.entries == 0:
            v = number(name, x, positive) * k.factor
            if k.first:
                fields.setdefault(k.field, []).append(v)  # the last entry of an array field (eps_v[2])
            else:
                fields[k.field] = v
        else:
            n = n_q if k.entries < 0 else k.entries
            hint = f" (one per elastic coordinate, 2 * robot.n_modes = {n_q})" if k.entries < 0 else ""
            fields.setdefault(k.field, []).extend(v * k.factor for v in numbers(name, x, n, positive, hint))
    try:
        return Scenario(**fields)
    except InvalidParameterError as e:
        # Name the file's key, not the dataclass field.
        msg = str(e)
        for f, key in sorted(used.items(), key=lambda fk: -len(fk[0])):
            if msg.startswith(f):
                raise InvalidParameterError(f"{source}: {key}: {msg}") from None
        raise InvalidParameterError(f"{source}: {msg}") from None


def _uncertainty(table: dict[str, Any], source: str) -> Uncertainty:
    """The [uncertainty] table (its keys are the Uncertainty fields)."""
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    try:
        return Uncertainty(**kw)
    except InvalidParameterError as e:
        msg = str(e)
        key = next((k.key for k in KEYS if k.kind == "uncertainty" and msg.startswith(k.key)), None)
        raise InvalidParameterError(f"{source}: uncertainty.{key}: {msg}" if key else f"{source}: [uncertainty]: {msg}") from None


def _robot_params(kw: dict[str, Any], source: str) -> RobotParams:
    for k, v in kw.items():
        if isinstance(v, list):
            kw[k] = tuple(v)
    try:
        return RobotParams(**kw)
    except InvalidParameterError as e:
        msg = str(e)
        key = next((k for k in _ROBOT_DOCS if msg.startswith(k)), None)
        raise InvalidParameterError(f"{source}: robot.{key}: {msg}" if key else f"{source}: [robot]: {msg}") from None
