"""What the planner returns: a :class:`Plan` with its status, its active
constraint, every bound's peak as a fraction of the bound, the verification on
a dense and a 4x finer grid, and the history of the tf search."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..inversion import StableInverse
from ..scenario import GROUPS, Scenario
from ..trajectory import Trajectory

#: A bound "holds" on a verification grid when every |x| / eps <= 1 + BOUND_TOL.
BOUND_TOL = 1e-6


def max_ratio(peaks: dict[str, np.ndarray]) -> float:
    """The largest peak / bound ratio of a group -> (k,) table of ratios."""
    return max(float(v.max()) for v in peaks.values())


class _PeakTable:
    """A result holding ``peaks``, a group -> (k,) table of peak / bound ratios."""

    peaks: dict[str, np.ndarray]

    @property
    def max_ratio(self) -> float:
        return max_ratio(self.peaks)


@dataclass(frozen=True)
class TfEvaluation:
    """One tf tried by the search.

    Attributes:
        tf: [s]. r: the smallest peak ratio reached (<= 1 is feasible).
        feasible: r <= 1. J_e: energy part of the cost (4) (0 when W = 0).
        objective: tf + J_e [s]. active: label of the component at r.
        status: what stopped the fixed-tf loop (see :class:`~.scp.LoopResult`).
        phase: "bracket", "warm", "brent", "bisection" or "weighted".
        iterations, subproblems: of the loop. wall_time: [s].
        start: where the loop started (e.g. the feasible plan at a larger tf, time-scaled).
    """

    tf: float
    r: float
    feasible: bool
    J_e: float
    objective: float
    active: str
    status: str
    phase: str
    iterations: int
    subproblems: int
    wall_time: float
    start: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class ActiveConstraint:
    """The bound a plan touches: group ("q", "u", "v", "dv"), index in the group,
    component name ("q11", "dth0", ...), label ("eps_q[0] (q11)"), the peak as a
    fraction of the bound, and its time [s]."""

    group: str
    index: int
    name: str
    label: str
    ratio: float
    time: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Verification(_PeakTable):
    """The plan checked on the planner's dense grid and on a grid 4x finer.

    Attributes:
        points, fine_points: samples of the two grids.
        peaks, fine_peaks: group -> (k,) max |x| / eps on each grid.
        passed: every ratio on both grids <= 1 + BOUND_TOL.
    """

    points: int
    fine_points: int
    peaks: dict[str, np.ndarray]
    fine_peaks: dict[str, np.ndarray]
    passed: bool

    @property
    def fine_max_ratio(self) -> float:
        return max_ratio(self.fine_peaks)

    def to_dict(self) -> dict[str, Any]:
        return {
            "points": self.points,
            "fine_points": self.fine_points,
            "peaks": {g: v.tolist() for g, v in self.peaks.items()},
            "fine_peaks": {g: v.tolist() for g, v in self.fine_peaks.items()},
            "max_ratio": self.max_ratio,
            "fine_max_ratio": self.fine_max_ratio,
            "passed": self.passed,
            "tolerance": BOUND_TOL,
        }


@dataclass(frozen=True)
class Plan(_PeakTable):
    """A planned maneuver.

    Attributes:
        scenario: the problem solved.
        tf: maneuver time [s]; coeffs: (n, 2) coefficients of (5).
        trajectory: the planned :class:`Trajectory`.
        inverse: its :class:`StableInverse` on the planner's dense grid
            (pre- and post-actuation included).
        status: what stopped the tf search: "optimal" (its bracket is
            narrower than ``tf_tol``) or "evaluation_limit"; what stopped each
            fixed-tf loop is in ``history`` (``TfEvaluation.status``).
        active: the bound the plan touches (its ratio is the plan's peak).
        peaks: group -> (k,) each component's peak |x| / eps (continuous
            maxima between grid samples included); margins are 1 - peaks.
        peak_times: group -> (k,) when each peaks [s].
        J_e: the energy term (4) [s] (0 when W_q = W_u = 0); objective: tf + J_e.
        tf_bracket: (infeasible, feasible) tf [s] at the end of the W = 0
            search (tf*_0 is the feasible end), or None if not bracketed below.
        history: every tf evaluated, in order.
        verification: the check on the dense and the 4x finer grid.
        wall_time: [s] of the whole planning.
    """

    scenario: Scenario
    tf: float
    coeffs: np.ndarray
    trajectory: Trajectory
    inverse: StableInverse
    status: str
    active: ActiveConstraint
    peaks: dict[str, np.ndarray]
    peak_times: dict[str, np.ndarray]
    J_e: float
    objective: float
    tf_bracket: tuple[float, float] | None
    history: tuple[TfEvaluation, ...]
    verification: Verification
    wall_time: float

    @property
    def margins(self) -> dict[str, np.ndarray]:
        """group -> (k,) 1 - peak / bound for each component (negative: violated)."""
        return {g: 1.0 - v for g, v in self.peaks.items()}

    def to_dict(self) -> dict[str, Any]:
        """Every number of the plan as plain Python (for JSON)."""
        return {
            "tf": self.tf,
            "coeffs": self.coeffs.tolist(),
            "status": self.status,
            "active": self.active.to_dict(),
            "peaks": {g: self.peaks[g].tolist() for g in GROUPS},
            "peak_times": {g: self.peak_times[g].tolist() for g in GROUPS},
            "margins": {g: self.margins[g].tolist() for g in GROUPS},
            "J_e": self.J_e,
            "objective": self.objective,
            "tf_bracket": list(self.tf_bracket) if self.tf_bracket else None,
            "horizon": list(self.inverse.horizon),
            "verification": self.verification.to_dict(),
            "history": [e.to_dict() for e in self.history],
            "evaluations": len(self.history),
            "wall_time": self.wall_time,
        }
