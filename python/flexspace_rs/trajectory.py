"""Desired output families, linear in their coefficients c (n, 2), rest to rest
as linear equality constraints on c. Evaluated in the Rust core.

- "harmonic", the paper's (5): ``y_d,k = y0_k + dy_k [s - sum_i c_ik sin(2 pi i s) / (2 pi i)]``,
  s = t / tf, every column of c summing to 1.
- "spline": ``y_d,k = y0_k + dy_k sum_j c_jk B_j(s)`` with the n clamped quintic
  B-splines on [0, 1] (n >= 7); rest to rest fixes c[0:3] = 0 and c[-3:] = 1.
  Their interior knots are uniform (``knot_grading`` 0, the default) or graded
  toward both ends (:func:`spline_knots`).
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


#: Spline degree (``SPLINE_DEGREE`` of ``src/family/spline.rs``).
SPLINE_DEGREE = 5


def graded_knot(x: np.ndarray, grading: float) -> np.ndarray:
    """The knot at uniform position x in [0, 1] for a grading a in [0, 1]:
    ``(1 - a) x + a (1 - cos(pi x)) / 2``, from uniform (a = 0) to the
    Chebyshev-Lobatto points (a = 1, densest at both ends); as ``graded_knot``
    of ``src/family/spline.rs``. The same map for every size keeps the families
    nested (the knots of S spans are among those of k S spans)."""
    x = np.asarray(x, dtype=float)
    return (1.0 - grading) * x + grading * 0.5 * (1.0 - np.cos(np.pi * x))


def spline_knots(n: int, grading: float = 0.0) -> np.ndarray:
    """(n + 6,) the clamped knot vector of the n quintic B-splines on [0, 1]:
    0 (x6), g(1/S), ..., g((S-1)/S), 1 (x6), S = n - 5 spans, g = :func:`graded_knot`."""
    spans = n - SPLINE_DEGREE
    return np.concatenate([np.zeros(SPLINE_DEGREE + 1), graded_knot(np.arange(1, spans) / spans, grading),
                           np.ones(SPLINE_DEGREE + 1)])


def core_family(family: str, grading: float = 0.0) -> str:
    """The family as the core names it: "harmonic", "spline" (uniform knots) or
    "spline:graded=a" (``OutputFamily::new`` of ``src/family/mod.rs``)."""
    return f"spline:graded={grading!r}" if family == "spline" and grading != 0.0 else family


def check_knot_grading(family: str, grading: Any, name: str = "knot_grading") -> float:
    """The knot grading as a float in [0, 1] (InvalidParameterError naming ``name``
    otherwise, or when it is nonzero for the harmonic family, which has no knots)."""
    a = as_float(name, grading)
    if not 0.0 <= a <= 1.0:
        raise InvalidParameterError(f"{name} must be in [0, 1] (0: uniform knots, 1: Chebyshev-Lobatto), got {a!r}")
    if a != 0.0 and family != "spline":
        raise InvalidParameterError(f"{name} is for the spline family (the {family} family has no knots), got {a!r}")
    return a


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


def spline_greville(n: int, grading: float = 0.0) -> np.ndarray:
    """Greville abscissae of the n clamped quintic B-splines: the coefficients of
    the identity s -> s, a natural starting point (n,)."""
    knots = spline_knots(n, grading)
    return np.array([knots[j + 1 : j + SPLINE_DEGREE + 1].mean() for j in range(n)])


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
        knot_grading: the spline knots' grading in [0, 1] (:func:`spline_knots`):
            0 uniform (default), 1 Chebyshev-Lobatto; 0 for harmonics.
    """

    y0: tuple[float, float]
    yf: tuple[float, float]
    tf: float
    coeffs: np.ndarray
    family: str = "harmonic"
    knot_grading: float = 0.0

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
        object.__setattr__(self, "knot_grading", check_knot_grading(self.family, self.knot_grading))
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
    def spline(cls, y0: Sequence[float], yf: Sequence[float], tf: float, size: int,
               knot_grading: float = 0.0) -> "Trajectory":
        """A spline trajectory of ``size`` basis functions, its coefficients the
        Greville abscissae (a smooth ramp) with the rest-to-rest entries fixed."""
        n = as_int("size", size, MIN_SPLINE_SIZE, 400)
        g = spline_greville(n, check_knot_grading("spline", knot_grading))
        g[:3], g[-3:] = 0.0, 1.0
        return cls(y0, yf, tf, np.column_stack([g, g]), family="spline", knot_grading=knot_grading)

    @property
    def size(self) -> int:
        """Number of coefficients per output."""
        return self.coeffs.shape[0]

    @property
    def core_family(self) -> str:
        """The family and its knots as the core takes them (:func:`core_family`)."""
        return core_family(self.family, self.knot_grading)

    def constraints(self) -> tuple[np.ndarray, np.ndarray]:
        """The family's rest-to-rest conditions ``A @ c.ravel() = b``."""
        return rest_to_rest_constraints(self.family, self.size)

    def sample(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_d, dy_d, ddy_d) at times t [s], each (m, 2); constant outside [0, tf]."""
        t = as_array("t", np.atleast_1d(t), (None,))
        return _core.trajectory_samples(self.y0, self.yf, self.tf, self.coeffs, t, self.core_family)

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
        return Trajectory(self.y0, self.yf, tf, self.coeffs, self.family, self.knot_grading)

    def with_coeffs(self, coeffs: Any) -> "Trajectory":
        return Trajectory(self.y0, self.yf, self.tf, coeffs, self.family, self.knot_grading)
