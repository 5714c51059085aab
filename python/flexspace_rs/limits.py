"""How fast any output family can possibly go with the linear zero dynamics.

At rest before and after the maneuver, the zero dynamics (8) give
``N q'' + M_q3 q' + M_q4 q = -E y_d''``. Their static gain from the output to
q is ``G = -M_q4^-1 E``: away from the fast transients, ``q`` follows
``G y_d''`` filtered by the (fast, |lambda| >= 10 /s here) zero dynamics, so the
elastic coordinate j is, to leading order, a quantity whose second integral
must travel ``|(G dy)_j|`` while it stays within ``eps_q,j``. A signal bounded
by ``eps`` whose double integral covers ``D`` rest to rest needs at least
``2 sqrt(D / eps)`` of time (bang-bang), so no family can plan faster than

    T_j = 2 sqrt(|(G dy)_j| / eps_q,j)

for each bounded mode j; the pre- and post-actuation tails give back only a
little of it. The bound counts the duration of motion including the tails, so a
plan's tf may sit slightly below it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ._validate import as_array, as_pair
from .errors import InvalidParameterError


@dataclass(frozen=True)
class MotionTimeLimit:
    """Attributes:
        per_mode: (2 n_modes,) T_j [s] for each elastic coordinate.
        limit: max_j T_j [s].
        mode: the index of the binding coordinate (0 = q11).
        static_gain: (2 n_modes,) G dy [-].
    """

    per_mode: np.ndarray
    limit: float
    mode: int
    static_gain: np.ndarray


def motion_time_limit(zero_dynamics: Any, y0: Sequence[float], yf: Sequence[float], eps_q: Sequence[float]) -> MotionTimeLimit:
    """The family-independent lower bound on the maneuver time of the linear
    zero dynamics ``zero_dynamics`` (see the module doc).

    Args:
        zero_dynamics: a :class:`flexspace_rs.ZeroDynamics`.
        y0, yf: (2,) start and end tip angles [rad].
        eps_q: (2 n_modes,) bounds on q, > 0.
    """
    y0, yf = np.array(as_pair("y0", y0)), np.array(as_pair("yf", yf))
    nq = zero_dynamics.N.shape[0]
    eps = as_array("eps_q", eps_q, (nq,))
    if np.any(eps <= 0):
        raise InvalidParameterError(f"eps_q must be > 0, got {eps}")
    gain = -np.linalg.solve(zero_dynamics.M_q4, zero_dynamics.E) @ (yf - y0)
    per_mode = 2.0 * np.sqrt(np.abs(gain) / eps)
    mode = int(np.argmax(per_mode))
    return MotionTimeLimit(per_mode=per_mode, limit=float(per_mode[mode]), mode=mode, static_gain=gain)
