"""A planning problem (MODEL.md Sec. 7): the robot, the maneuver, the bounds and
the weights of the paper's cost tf + J_e (4), as one frozen, validated
dataclass, read from and written to TOML.

In Python every angle is in radians; in TOML every angle is in degrees and its
key says so (``y0_deg``, ``eps_th0_deg``). Reading uses :mod:`tomllib`;
writing is done by hand so that the library needs no TOML writer.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

from ._validate import as_array, as_choice, as_float, as_int, as_pair, to_float
from .errors import InvalidParameterError
from .params import RobotParams
from .trajectory import FAMILIES, MIN_SPLINE_SIZE

#: Largest spline family a scenario takes.
MAX_SPLINE_SIZE = 60

LinearizeAt = Union[str, tuple[float, float]]

#: Names of the bounded signal groups, in the order they are reported.
GROUPS = ("q", "u", "v", "dv")

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Scenario:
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
        n_harmonics: number of basis functions per output of the trajectory
            family (both families; also :attr:`size`): the harmonics n of (5),
            1..12, or the B-splines of the "spline" family, 7..60.
        linearize_at: where the zero dynamics are linearized: "midpoint"
            (default), "start", "end" or a pair of tip angles [rad].
        torque: "nonlinear" (u* from the theta rows of (1)) or "linear" (of M_ref).
        family: the output family, linear in its coefficients: "harmonic" (the
            paper's (5), default) or "spline" (clamped quintic B-splines); see
            :mod:`flexspace_rs.trajectory`.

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
    n_harmonics: int = 3
    linearize_at: LinearizeAt = "midpoint"
    torque: str = field(default="nonlinear")
    family: str = "harmonic"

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
        if self.family == "harmonic":
            put("n_harmonics", as_int("n_harmonics", self.n_harmonics, 1, 12))
        else:
            put("n_harmonics", as_int("n_harmonics", self.n_harmonics, MIN_SPLINE_SIZE, MAX_SPLINE_SIZE))
        if isinstance(self.linearize_at, str):
            as_choice("linearize_at", self.linearize_at, ("midpoint", "start", "end"))
        else:
            put("linearize_at", as_pair("linearize_at", self.linearize_at))
        put("torque", as_choice("torque", self.torque, ("nonlinear", "linear")))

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
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------ properties

    @property
    def weighted(self) -> bool:
        """True when J_e (4) is part of the cost (W_q > 0 or W_u > 0)."""
        return self.W_q > 0 or self.W_u > 0

    @property
    def size(self) -> int:
        """Number of basis functions per output of the trajectory family (= n_harmonics)."""
        return self.n_harmonics

    @property
    def delta(self) -> np.ndarray:
        """yf - y0 [rad], (2,)."""
        return np.subtract(self.yf, self.y0)

    def bounds(self) -> dict[str, np.ndarray]:
        """The bounds by group name ("q", "u", "v", "dv"), each a float array."""
        return {g: np.asarray(getattr(self, f"eps_{g}"), dtype=float) for g in GROUPS}

    def reference_output(self) -> tuple[float, float]:
        """The tip angles [rad] at which the zero dynamics are linearized."""
        if isinstance(self.linearize_at, str):
            y0, yf = np.asarray(self.y0), np.asarray(self.yf)
            y = {"midpoint": (y0 + yf) / 2, "start": y0, "end": yf}[self.linearize_at]
            return float(y[0]), float(y[1])
        return self.linearize_at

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

# The layout of a scenario file: table -> key -> (field, unit factor to SI, doc).
# A field "eps_v[:2]" means the first two entries of eps_v.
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

_MANEUVER = {
    "y0_deg": "tip angles (y1, y2) at the start [deg]",
    "yf_deg": "tip angles (y1, y2) at the end [deg]",
}

_BOUNDS = {
    "eps_q": "elastic coordinates q11, q12, q21, q22 [m]",
    "eps_u_Nm": "joint torques u1, u2 [N m]",
    "eps_v_m": "station position x0, y0 [m]",
    "eps_th0_deg": "station angle th0 [deg]",
    "eps_dv_m_s": "station velocity dx0, dy0 [m/s]",
    "eps_dth0_deg_s": "station angular rate dth0 [deg/s]",
}

_WEIGHTS = {
    "W_q": "weight of int |q|_2 dt in J_e [1/(m s)]",
    "W_u": "weight of int |u|_2 dt in J_e [1/(N m s)]",
}

_PLANNER = {
    "family": '"harmonic" (the paper\'s (5)) or "spline" (clamped quintic B-splines)',
    "n_harmonics": "basis functions per tip angle in the trajectory family",
    "linearize_at": '"midpoint", "start", "end" or [y1_deg, y2_deg]',
    "torque": '"nonlinear" or "linear" torque of the stable inverse',
}

_TABLES = {"robot": _ROBOT_DOCS, "maneuver": _MANEUVER, "bounds": _BOUNDS, "weights": _WEIGHTS, "planner": _PLANNER}
_REQUIRED = {"maneuver": tuple(_MANEUVER), "bounds": tuple(_BOUNDS)}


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


def _deg(x: Any) -> Any:
    return [math.degrees(v) for v in x] if isinstance(x, (tuple, list)) else math.degrees(x)


def _to_toml(s: Scenario) -> str:
    values = {
        "robot": s.robot.to_dict(),
        "maneuver": {"y0_deg": _deg(s.y0), "yf_deg": _deg(s.yf)},
        "bounds": {
            "eps_q": list(s.eps_q),
            "eps_u_Nm": list(s.eps_u),
            "eps_v_m": list(s.eps_v[:2]),
            "eps_th0_deg": _deg(s.eps_v[2]),
            "eps_dv_m_s": list(s.eps_dv[:2]),
            "eps_dth0_deg_s": _deg(s.eps_dv[2]),
        },
        "weights": {"W_q": s.W_q, "W_u": s.W_u},
        "planner": {
            "family": s.family,
            "n_harmonics": s.n_harmonics,
            "linearize_at": s.linearize_at if isinstance(s.linearize_at, str) else _deg(s.linearize_at),
            "torque": s.torque,
        },
    }
    lines = [
        "# flexspace_rs scenario: optimal motion planning of a flexible space robot.",
        "# SI units; every angle in degrees (its key ends in _deg or _deg_s).",
        "# Bounds hold component-wise at all times, pre- and post-actuation included.",
    ]
    for table, docs in _TABLES.items():
        lines += ["", f"[{table}]"]
        rows = [(f"{k} = {_fmt_value(values[table][k])}", docs[k]) for k in docs]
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
            if key not in _TABLES[table]:
                raise InvalidParameterError(
                    f"{source}: unknown key {table}.{key}; [{table}] takes {', '.join(_TABLES[table])}"
                )
    for table, keys in _REQUIRED.items():
        for key in keys:
            if key not in doc.get(table, {}):
                raise InvalidParameterError(f"{source}: missing key {table}.{key} ({_TABLES[table][key]})")

    def get(table: str, key: str, default: Any = None) -> Any:
        return doc.get(table, {}).get(key, default)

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
    b = doc["bounds"]
    fields = dict(
        robot=robot,
        y0=[v * DEG for v in numbers("maneuver.y0_deg", get("maneuver", "y0_deg"), 2)],
        yf=[v * DEG for v in numbers("maneuver.yf_deg", get("maneuver", "yf_deg"), 2)],
        eps_q=numbers("bounds.eps_q", b["eps_q"], 2 * robot.n_modes, positive=True,
                      hint=f" (one per elastic coordinate, 2 * robot.n_modes = {2 * robot.n_modes})"),
        eps_u=numbers("bounds.eps_u_Nm", b["eps_u_Nm"], 2, positive=True),
        eps_v=numbers("bounds.eps_v_m", b["eps_v_m"], 2, positive=True)
        + [number("bounds.eps_th0_deg", b["eps_th0_deg"], positive=True) * DEG],
        eps_dv=numbers("bounds.eps_dv_m_s", b["eps_dv_m_s"], 2, positive=True)
        + [number("bounds.eps_dth0_deg_s", b["eps_dth0_deg_s"], positive=True) * DEG],
        W_q=number("weights.W_q", get("weights", "W_q", 0.0)),
        W_u=number("weights.W_u", get("weights", "W_u", 0.0)),
        n_harmonics=get("planner", "n_harmonics", 3),
        family=get("planner", "family", "harmonic"),
        linearize_at=get("planner", "linearize_at", "midpoint"),
        torque=get("planner", "torque", "nonlinear"),
    )
    if not isinstance(fields["linearize_at"], str):
        fields["linearize_at"] = tuple(v * DEG for v in numbers("planner.linearize_at", fields["linearize_at"], 2))
    try:
        return Scenario(**fields)
    except InvalidParameterError as e:
        # Name the TOML key, not the dataclass field.
        msg = str(e)
        for f, key in _FIELD_KEYS.items():
            if msg.startswith(f):
                raise InvalidParameterError(f"{source}: {key}: {msg}") from None
        raise InvalidParameterError(f"{source}: {msg}") from None


_FIELD_KEYS = {
    "yf": "maneuver.yf_deg",
    "y0": "maneuver.y0_deg",
    "W_q": "weights.W_q",
    "W_u": "weights.W_u",
    "n_harmonics": "planner.n_harmonics",
    "family": "planner.family",
    "linearize_at": "planner.linearize_at",
    "torque": "planner.torque",
}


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
