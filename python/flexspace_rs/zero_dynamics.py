"""The linearized zero dynamics at rest (MODEL.md Sec. 5, the paper's (6)-(10)),
computed in the Rust core: the matrices of (6)-(8), the hyperbolic split of A
into its stable and unstable invariant subspaces (10), and the tail lengths of
the pre- and post-actuation.

A stage of its own between the robot (:mod:`.robot`) and the stable inverse
(:mod:`.inversion`): it takes any :class:`flexspace_rs.Robot` through its core
handle, so that it imports neither of them.
"""

from __future__ import annotations

from typing import Any, Sequence, Union

import numpy as np

from . import _core
from ._validate import as_choice, as_float, as_pair
from .errors import InvalidParameterError

#: Relative decay of the pre/post-actuation tails at which the horizon is cut.
TAIL_DECAY = _core.TAIL_DECAY
#: |Re lambda| < HYPERBOLIC_TOL * |lambda|max makes the zero dynamics non-hyperbolic.
HYPERBOLIC_TOL = _core.HYPERBOLIC_TOL

LinearizeAt = Union[str, Sequence[float]]
#: The named references of the linearization.
REFERENCES = ("midpoint", "start", "end")


def robot_core(robot: Any) -> Any:
    """The core handle of a :class:`flexspace_rs.Robot`, or an InvalidParameterError naming ``robot``."""
    handle = getattr(robot, "_core", None)
    if not isinstance(handle, _core.Robot):
        raise InvalidParameterError(f"robot must be a flexspace_rs.Robot, got {type(robot).__name__}")
    return handle


def linearization_point(linearize_at: LinearizeAt, y0: Sequence[float], yf: Sequence[float]) -> tuple[float, float]:
    """The tip angles [rad] at which to linearize a maneuver from y0 to yf:
    "midpoint" (default), "start", "end", or a pair of tip angles [rad]."""
    if isinstance(linearize_at, str):
        choice = as_choice("linearize_at", linearize_at, REFERENCES)
        a, b = np.asarray(y0, dtype=float), np.asarray(yf, dtype=float)
        y = {"midpoint": (a + b) / 2, "start": a, "end": b}[choice]
        return float(y[0]), float(y[1])
    return as_pair("linearize_at", linearize_at)


class ZeroDynamics:
    """The linearized zero dynamics at rest at tip angles ``y_ref`` [rad].

    Attributes (numpy arrays): the matrices of (6)-(8) ``M_v1, M_q1, M_y1,
    M_v2, M_q2, M_q3, M_q4, M_y2``, ``T_y``, ``G`` (theta = T_y y - G q),
    ``N``, ``E``, ``A`` and ``B_z`` of (8), the real orthonormal invariant
    bases ``X_s``, ``X_u`` and ``J_s``, ``J_u``, ``B_s``, ``B_u`` of (10), and
    the station maps ``S_q``, ``S_y`` (v = S_q q + S_y (y_d - y_d(0))).

    Raises:
        NotHyperbolicError: an eigenvalue of A lies on the imaginary axis.
    """

    def __init__(self, robot: Any, y_ref: Sequence[float]) -> None:
        handle = robot_core(robot)
        self.robot = robot
        self.y_ref = as_pair("y_ref", y_ref)
        self._core = handle.zero_dynamics(list(self.y_ref))
        for name, m in self._core.matrices().items():
            m.setflags(write=False)
            setattr(self, name, m)
        ev = self._core.eigenvalues()
        self.eigenvalues = ev[:, 0] + 1j * ev[:, 1]
        self.psi_ref = self._core.psi_ref

    @property
    def n_stable(self) -> int:
        return int(np.sum(self.eigenvalues.real < 0))

    @property
    def n_unstable(self) -> int:
        return int(np.sum(self.eigenvalues.real > 0))

    def tail_lengths(self, decay: float = TAIL_DECAY) -> tuple[float, float]:
        """(t_pre, t_post) [s]: where ||exp(-J_u t)|| and ||exp(J_s t)|| fall below ``decay``."""
        decay = as_float("decay", decay)
        if not 1e-300 <= decay < 1:
            raise InvalidParameterError(f"decay must be in [1e-300, 1), got {decay}")
        return self._core.tail_lengths(decay)

    def __repr__(self) -> str:
        return f"ZeroDynamics(y_ref={self.y_ref}, {self.n_stable} stable / {self.n_unstable} unstable)"
