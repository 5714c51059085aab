"""What every inverse provider gives the planner, and what they share.

- :class:`InverseProvider`: the protocol of the planner's window on the stable
  inverse at one tf (implemented by :class:`~.provider.LinearizedInverse` and
  :class:`~.nonlinear_provider.NonlinearInverse`, made by
  :func:`~.provider.inverse_provider`).
- :class:`Signals`: the bounded signals q, u, v, v' at some times, with their
  derivatives in the coefficients.
- the robot and zero dynamics of a scenario (cached) and its family's
  trajectory and rest-to-rest equalities.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Iterable, Protocol

import numpy as np

from ..inversion import StableInverse, ZeroDynamics
from ..robot import Robot
from ..scenario import GROUPS, Scenario
from ..trajectory import Trajectory, rest_to_rest_constraints


@dataclass(frozen=True)
class Signals:
    """The bounded signals at times ``t`` for one coefficient set.

    Attributes:
        t: (m,) times [s].
        values: group name -> (m, k) array: "q" (m, 2 n_modes) [m], "u" (m, 2)
            [N m], "v" (m, 3) [m, m, rad], "dv" (m, 3) [m/s, m/s, rad/s].
        jacobians: group name -> (m, k, 2 n) derivative with respect to
            c.ravel() (index 2 i + k for c[i, k]), or empty without derivatives.
    """

    t: np.ndarray
    values: dict[str, np.ndarray]
    jacobians: dict[str, np.ndarray]


class _Model:
    """What does not depend on tf: the robot, its zero dynamics and tail lengths."""

    def __init__(self, scenario: Scenario) -> None:
        self.robot = Robot(scenario.robot)
        self.zero_dynamics = ZeroDynamics(self.robot, scenario.reference_output())
        self.t_pre, self.t_post = self.zero_dynamics.tail_lengths()


@functools.lru_cache(maxsize=8)
def scenario_model(scenario: Scenario) -> _Model:
    return _Model(scenario)


class InverseProvider(Protocol):
    """The stable inverse of one scenario at one final time tf, as the planner uses it.

    Attributes:
        tf: maneuver time [s].
        horizon: (t_start, t_end) [s]: pre-actuation start, post-actuation end.
        n_harmonics: basis functions per output; coefficients are (n, 2), flattened 2 n.
        family: the output family ("harmonic" or "spline").
        constraints: (A, b), the family's rest-to-rest equalities A c.ravel() = b.
        affine_groups: the groups exactly affine in c at this tf (their values at
            any c follow from one evaluation with derivatives).
    """

    tf: float
    horizon: tuple[float, float]
    n_harmonics: int
    family: str
    constraints: tuple[np.ndarray, np.ndarray]
    affine_groups: frozenset

    def trajectory(self, c: np.ndarray) -> Trajectory:
        """The family's trajectory with coefficients c at this tf."""
        ...

    def signals(self, c: np.ndarray, t: np.ndarray, derivatives: bool = False, groups: Iterable[str] = GROUPS) -> Signals:
        """q, u, v, v' at times t for coefficients c (with d/dc when asked)."""
        ...

    def inverse(self, c: np.ndarray, t: np.ndarray) -> StableInverse:
        """The full stable inverse of c at times t (results and figures)."""
        ...


def family_constraints(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(A, b): the rest-to-rest equalities A c.ravel() = b of the scenario's family."""
    return rest_to_rest_constraints(scenario.family, scenario.n_harmonics)


def family_trajectory(scenario: Scenario, tf: float, c: np.ndarray) -> Trajectory:
    """The trajectory of the scenario's family with coefficients c ((n, 2) or (2 n,)) at tf [s]."""
    return Trajectory(scenario.y0, scenario.yf, tf, np.reshape(c, (scenario.n_harmonics, 2)), scenario.family,
                      scenario.grading)


def model_of(scenario: Scenario) -> tuple[Robot, ZeroDynamics]:
    """The (cached) robot and zero dynamics of a scenario."""
    m = scenario_model(scenario)
    return m.robot, m.zero_dynamics
