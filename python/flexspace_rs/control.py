"""Joint-torque laws u of B u in (1), evaluated inside the Rust simulation:
a tabulated feed-forward torque (the stable inverse's u*), a joint PD on a
joint-angle reference, and their sums. :meth:`flexspace_rs.Robot.simulate`
flies them; nothing here integrates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_array, as_choice, as_pair
from .errors import InvalidParameterError


class Controller:
    """A joint-torque law evaluated inside the Rust simulation. Add laws with ``+``."""

    def _parts(self) -> list[tuple]:
        raise NotImplementedError

    def __add__(self, other: "Controller") -> "Controller":
        if not isinstance(other, Controller):
            return NotImplemented
        return SumController(tuple(self._parts_list()) + tuple(other._parts_list()))

    def _parts_list(self) -> list["Controller"]:
        return [self]


@dataclass(frozen=True, eq=False)
class FeedforwardTorque(Controller):
    """A tabulated torque, interpolated, held at its end values outside ``t``.

    Args:
        t: (m,) strictly increasing times [s].
        u: (m, 2) joint torques [N m].
        interpolation: "linear" (2nd order) or "cubic" (4-sample Lagrange, 4th order).
        breaks: for "cubic", sample times where u has a kink (the stable
            inverse's torque has them at 0 and tf); stencils never cross them.
    """

    t: np.ndarray
    u: np.ndarray
    interpolation: str = "linear"
    breaks: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        t = as_array("t", self.t, (None,))
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "u", as_array("u", self.u, (t.size, 2)))
        check_increasing("t", t)
        as_choice("interpolation", self.interpolation, ("linear", "cubic"))
        raw = () if self.breaks is None else self.breaks
        breaks = tuple(float(b) for b in as_array("breaks", raw if isinstance(raw, (list, tuple, np.ndarray)) else [raw], (None,)))
        if breaks and self.interpolation != "cubic":
            raise InvalidParameterError("breaks are for interpolation='cubic'")
        object.__setattr__(self, "breaks", breaks)

    def _parts(self) -> list[tuple]:
        if self.interpolation == "cubic":
            return [("feedforward", self.t, self.u, list(self.breaks))]
        return [("feedforward", self.t, self.u)]


@dataclass(frozen=True, eq=False)
class JointPD(Controller):
    """``u = kp (theta_ref(t) - theta) + kd (dtheta_ref(t) - dtheta)`` on the joint angles.

    Args:
        kp: proportional gain [N m/rad], a number or one per joint, >= 0.
        kd: derivative gain [N m s/rad], a number or one per joint, >= 0.
        t: (m,) times of the reference [s].
        theta_ref: (m, 2) joint-angle reference [rad].
        dtheta_ref: (m, 2) joint-rate reference [rad/s].
    """

    kp: Any
    kd: Any
    t: np.ndarray
    theta_ref: np.ndarray
    dtheta_ref: np.ndarray

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            v = getattr(self, name)
            v = (v, v) if np.ndim(v) == 0 else v
            object.__setattr__(self, name, as_pair(name, v, nonnegative=True))
        t = as_array("t", self.t, (None,))
        check_increasing("t", t)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "theta_ref", as_array("theta_ref", self.theta_ref, (t.size, 2)))
        object.__setattr__(self, "dtheta_ref", as_array("dtheta_ref", self.dtheta_ref, (t.size, 2)))

    def _parts(self) -> list[tuple]:
        ref = np.hstack([self.theta_ref, self.dtheta_ref])
        return [("pd", self.kp, self.kd, self.t, np.ascontiguousarray(ref))]


@dataclass(frozen=True, eq=False)
class SumController(Controller):
    """The sum of several torque laws."""

    terms: tuple[Controller, ...]

    def _parts_list(self) -> list[Controller]:
        return list(self.terms)

    def _parts(self) -> list[tuple]:
        return [p for c in self.terms for p in c._parts()]


def check_controller(controller: Any) -> None:
    if controller is not None and not isinstance(controller, Controller):
        raise InvalidParameterError(f"controller must be a FeedforwardTorque, JointPD, their sum or None, got {type(controller).__name__}")


def check_increasing(name: str, t: np.ndarray) -> None:
    if t.size == 0:
        raise InvalidParameterError(f"{name} must have at least one time, got an empty array")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        i = int(np.argmin(np.diff(t) > 0))
        raise InvalidParameterError(f"{name} must be strictly increasing, got t[{i + 1}] = {t[i + 1]} after t[{i}] = {t[i]}")
