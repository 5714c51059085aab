"""Desired output families, linear in their coefficients c (n, 2), rest to rest
as linear equality constraints on c. Evaluated in the Rust core.

- "harmonic", the paper's (5): ``y_d,k = y0_k + dy_k [s - sum_i c_ik sin(2 pi i s) / (2 pi i)]``,
  s = t / tf, every column of c summing to 1.
- "spline": ``y_d,k = y0_k + dy_k sum_j c_jk B_j(s)`` with the n clamped quintic
  B-splines on [0, 1] (n >= 7); rest to rest fixes c[0:3] = 0 and c[-3:] = 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from . import _core
from ._validate import as_array, as_choice, as_float, as_int, as_pair
from .errors import InvalidParameterError

#: Tolerance of a trajectory's rest-to-rest equalities: each column sum
#: (harmonics) or fixed entry (splines) of its coefficients.
REST_TO_REST_TOL = 1e-9
#: The same for a planner's starting coefficients, which are then projected
#: onto the equalities exactly (a guess from a neighbour's plan may be rounded).
GUESS_TOL = 1e-6
FAMILIES = ("harmonic", "spline")
#: Smallest spline family: 6 coefficients per output are fixed by rest to rest.
MIN_SPLINE_SIZE = 7


def rest_to_rest_constraints(family: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) with ``A @ c.ravel() = b`` exactly the family's rest-to-rest conditions
    (c.ravel() index 2 i + k for c[i, k])."""
    rows, b = [], []
    if family == "harmonic":
        for k in range(2):
            r = np.zeros(2 * n)
            r[k::2] = 1.0
            rows.append(r)
            b.append(1.0)
    else:
        for j, v in ((0, 0.0), (1, 0.0), (2, 0.0), (n - 3, 1.0), (n - 2, 1.0), (n - 1, 1.0)):
            for k in range(2):
                r = np.zeros(2 * n)
                r[2 * j + k] = 1.0
                rows.append(r)
                b.append(v)
    return np.array(rows), np.array(b)


def check_rest_to_rest(family: str, c: np.ndarray, tol: float = REST_TO_REST_TOL, name: str = "coeffs") -> None:
    """The rest-to-rest rule: raise an InvalidParameterError naming the first
    entry of ``c`` (n, 2) that misses the family's equalities by more than
    ``tol`` (each column summing to 1 of (5); a spline's first three
    coefficients 0 and its last three 1)."""
    if family == "harmonic":
        sums = c.sum(axis=0)
        for k in range(2):
            if abs(sums[k] - 1.0) > tol:
                raise InvalidParameterError(
                    f"{name}[:, {k}] must sum to 1 (so that the output starts and ends at rest), got a sum of {sums[k]:.12g}"
                )
        return
    A, b = rest_to_rest_constraints(family, c.shape[0])
    bad = np.flatnonzero(np.abs(A @ c.ravel() - b) > tol)
    if bad.size:
        j, k = divmod(int(np.flatnonzero(A[bad[0]])[0]), 2)
        raise InvalidParameterError(
            f"{name}[{j}, {k}] must be {b[bad[0]]:g} (a spline's first three coefficients are 0 and its last three 1, "
            f"so that the output starts and ends at rest), got {c[j, k]:.12g}"
        )


def spline_greville(n: int) -> np.ndarray:
    """Greville abscissae of the n clamped quintic B-splines: the coefficients of
    the identity s -> s, a natural starting point (n,)."""
    spans = n - 5
    knots = np.concatenate([np.zeros(6), np.arange(1, spans) / spans, np.ones(6)])
    return np.array([knots[j + 1 : j + 6].mean() for j in range(n)])


class Maneuver:
    """What a :class:`Trajectory` and a :class:`~flexspace_rs.scenario.Scenario`
    say alike about their rest-to-rest maneuver from ``y0`` to ``yf``, given
    their ``size`` (basis functions per output)."""

    @property
    def n_harmonics(self) -> int:
        """The old name of ``size`` (it counts B-splines too)."""
        return self.size

    @property
    def delta(self) -> np.ndarray:
        """yf - y0 [rad], (2,)."""
        return np.subtract(self.yf, self.y0)


@dataclass(frozen=True, eq=False)
class Trajectory(Maneuver):
    """A rest-to-rest maneuver of the tip angles from y0 to yf in tf seconds.

    Args:
        y0, yf: (2,) start and end tip angles [rad].
        tf: maneuver time [s], > 0.
        coeffs: (n, 2) coefficients (row i: basis function i, column k: output k).
            "harmonic": each column sums to 1. "spline": n >= 7, rows 0-2 are 0
            and the last three rows 1.
        family: "harmonic" (the paper's (5), default) or "spline".
    """

    y0: tuple[float, float]
    yf: tuple[float, float]
    tf: float
    coeffs: np.ndarray
    family: str = "harmonic"

    def __post_init__(self) -> None:
        object.__setattr__(self, "y0", as_pair("y0", self.y0))
        object.__setattr__(self, "yf", as_pair("yf", self.yf))
        object.__setattr__(self, "tf", as_float("tf", self.tf, positive=True))
        as_choice("family", self.family, FAMILIES)
        c = as_array("coeffs", self.coeffs, (None, 2))
        if c.shape[0] == 0:
            raise InvalidParameterError("coeffs must have shape (n, 2) with n >= 1, got (0, 2)")
        if self.family == "spline" and c.shape[0] < MIN_SPLINE_SIZE:
            raise InvalidParameterError(f"a spline trajectory needs n >= {MIN_SPLINE_SIZE} coefficients per output, got n = {c.shape[0]}")
        check_rest_to_rest(self.family, c)
        c.setflags(write=False)
        object.__setattr__(self, "coeffs", c)

    @classmethod
    def cycloidal(cls, y0: Sequence[float], yf: Sequence[float], tf: float, n_harmonics: int = 1) -> "Trajectory":
        """The cycloid c = (1, 0, ..., 0): the paper's "heuristic sinusoidal acceleration profile"."""
        n = as_int("n_harmonics", n_harmonics, 1, 10_000)
        c = np.zeros((n, 2))
        c[0] = 1.0
        return cls(y0, yf, tf, c)

    @classmethod
    def spline(cls, y0: Sequence[float], yf: Sequence[float], tf: float, size: int) -> "Trajectory":
        """A spline trajectory of ``size`` basis functions, its coefficients the
        Greville abscissae (a smooth ramp) with the rest-to-rest entries fixed."""
        n = as_int("size", size, MIN_SPLINE_SIZE, 400)
        g = spline_greville(n)
        g[:3], g[-3:] = 0.0, 1.0
        return cls(y0, yf, tf, np.column_stack([g, g]), family="spline")

    @property
    def size(self) -> int:
        """Number of coefficients per output."""
        return self.coeffs.shape[0]

    def constraints(self) -> tuple[np.ndarray, np.ndarray]:
        """The family's rest-to-rest conditions ``A @ c.ravel() = b``."""
        return rest_to_rest_constraints(self.family, self.size)

    def sample(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_d, dy_d, ddy_d) at times t [s], each (m, 2); constant outside [0, tf]."""
        t = as_array("t", np.atleast_1d(t), (None,))
        return _core.trajectory_samples(self.y0, self.yf, self.tf, self.coeffs, t, self.family)

    def y_d(self, t: Any) -> np.ndarray:
        """Desired tip angles [rad], (m, 2)."""
        return self.sample(t)[0]

    def dy_d(self, t: Any) -> np.ndarray:
        """Desired tip rates [rad/s], (m, 2)."""
        return self.sample(t)[1]

    def ddy_d(self, t: Any) -> np.ndarray:
        """Desired tip accelerations [rad/s^2], (m, 2)."""
        return self.sample(t)[2]

    def with_tf(self, tf: float) -> "Trajectory":
        return Trajectory(self.y0, self.yf, tf, self.coeffs, self.family)

    def with_coeffs(self, coeffs: Any) -> "Trajectory":
        return Trajectory(self.y0, self.yf, self.tf, coeffs, self.family)
