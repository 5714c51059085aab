"""The desired output family (5): n harmonics per tip angle,
``y_d,k(t) = y0_k + dy_k [s - sum_i c_ik sin(2 pi i s) / (2 pi i)]``, s = t / tf,
with every column of c summing to 1 (rest to rest). Evaluated in the Rust core."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from . import _core
from ._validate import as_array, as_float, as_int, as_pair
from .errors import InvalidParameterError

#: Tolerance on each column sum of the coefficients.
COLUMN_SUM_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A rest-to-rest maneuver of the tip angles from y0 to yf in tf seconds.

    Args:
        y0, yf: (2,) start and end tip angles [rad].
        tf: maneuver time [s], > 0.
        coeffs: (n, 2) harmonic coefficients c_ik (harmonic i, output k);
            each column must sum to 1.
    """

    y0: tuple[float, float]
    yf: tuple[float, float]
    tf: float
    coeffs: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "y0", as_pair("y0", self.y0))
        object.__setattr__(self, "yf", as_pair("yf", self.yf))
        object.__setattr__(self, "tf", as_float("tf", self.tf, positive=True))
        c = as_array("coeffs", self.coeffs, (None, 2))
        if c.shape[0] == 0:
            raise InvalidParameterError("coeffs must have shape (n, 2) with n >= 1, got (0, 2)")
        sums = c.sum(axis=0)
        for k in range(2):
            if abs(sums[k] - 1.0) > COLUMN_SUM_TOL:
                raise InvalidParameterError(
                    f"coeffs[:, {k}] must sum to 1 (so that the output starts and ends at rest), got a sum of {sums[k]:.12g}"
                )
        c.setflags(write=False)
        object.__setattr__(self, "coeffs", c)

    @classmethod
    def cycloidal(cls, y0: Sequence[float], yf: Sequence[float], tf: float, n_harmonics: int = 1) -> "Trajectory":
        """The cycloid c = (1, 0, ..., 0): the paper's "heuristic sinusoidal acceleration profile"."""
        n = as_int("n_harmonics", n_harmonics, 1, 10_000)
        c = np.zeros((n, 2))
        c[0] = 1.0
        return cls(y0, yf, tf, c)

    @property
    def n_harmonics(self) -> int:
        return self.coeffs.shape[0]

    @property
    def delta(self) -> np.ndarray:
        """yf - y0 [rad], (2,)."""
        return np.subtract(self.yf, self.y0)

    def sample(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_d, dy_d, ddy_d) at times t [s], each (m, 2); constant outside [0, tf]."""
        t = as_array("t", np.atleast_1d(t), (None,))
        return _core.trajectory_samples(self.y0, self.yf, self.tf, self.coeffs, t)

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
        return Trajectory(self.y0, self.yf, tf, self.coeffs)

    def with_coeffs(self, coeffs: Any) -> "Trajectory":
        return Trajectory(self.y0, self.yf, self.tf, coeffs)
