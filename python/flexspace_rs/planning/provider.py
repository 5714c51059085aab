"""The planner's one window on the stable inverse.

The planner never calls :func:`flexspace_rs.stable_inverse` itself: it asks
:func:`inverse_provider` for an object that, at one final time tf, maps the
coefficients c of the trajectory family (5) to the bounded signals q, u, v, v'
(and their derivatives with respect to c) at any times: an
:class:`~.signals.InverseProvider`. Either the paper's closed-form inverse of
the linearized zero dynamics (:class:`LinearizedInverse`, MODEL.md Sec. 6), for
which q, v and v' are exactly affine in c at fixed tf (13)-(14) and only u (15)
is nonlinear, or the exact inverse of the nonlinear zero dynamics
(:class:`~.nonlinear_provider.NonlinearInverse`, nothing affine). The module
graph runs one way: signals <- nonlinear_provider <- provider.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from .. import _core
from ..errors import InvalidParameterError
from ..inversion import StableInverse, stable_inverse
from ..scenario import GROUPS, Scenario
from ..trajectory import Trajectory, core_family
from .causal import causal
from .nonlinear_provider import NonlinearInverse
from .signals import InverseProvider, Signals, scenario_model, family_constraints, family_trajectory, model_of

__all__ = ["INVERSES", "InverseProvider", "LinearizedInverse", "Signals", "family_constraints", "family_trajectory",
           "inverse_provider", "model_of"]

#: The inverses a provider can be built on.
INVERSES = ("linear", "nonlinear")


class LinearizedInverse:
    """The closed-form stable inverse (11)-(15) at one final time tf.

    Attributes:
        tf: maneuver time [s].
        horizon: (t_start, t_end) [s]: -t_pre and tf + t_post, where the pre-
            and post-actuation tails have decayed to 1e-6 of their peak.
        tail_modes: (unstable, stable) eigenvalues of A (8): the modes of the
            pre-actuation tail (t < 0) and of the post-actuation tail (t > tf).
        n_harmonics: basis functions per output of the scenario's family;
            coefficient arrays are (n, 2), flattened 2 n.
        family: the output family ("harmonic" or "spline").
        constraints: (A, b), the family's rest-to-rest equalities A c.ravel() = b.
        affine_groups: the groups that are exactly affine in c at this tf.
    """

    affine_groups = frozenset({"q", "v", "dv"})

    def __init__(self, scenario: Scenario, tf: float) -> None:
        self.scenario = scenario
        self.tf = float(tf)
        self._m = scenario_model(scenario)
        self.robot = self._m.robot
        self.zero_dynamics = self._m.zero_dynamics
        self.horizon = (-self._m.t_pre, self.tf + self._m.t_post)
        ev = self.zero_dynamics.eigenvalues
        self.tail_modes = (ev[ev.real > 0], ev[ev.real < 0])
        self.n_harmonics = scenario.n_harmonics
        self.family = scenario.family
        self.constraints = family_constraints(scenario)

    def trajectory(self, c: np.ndarray) -> Trajectory:
        """The trajectory of the scenario's family with coefficients c (n, 2) at this tf."""
        return family_trajectory(self.scenario, self.tf, c)

    def signals(
        self, c: np.ndarray, t: np.ndarray, derivatives: bool = False, groups: Iterable[str] = GROUPS
    ) -> Signals:
        """q, u, v, v' at times t (m,) [s] for coefficients c (n, 2) or (2 n,).

        Asking only for affine groups skips the nonlinear torque (cheaper).
        """
        groups = tuple(groups)
        need_u = "u" in groups
        torque = self.scenario.torque if need_u else "linear"
        inv = stable_inverse(
            self.robot, self.trajectory(c), t=t, torque=torque, derivatives=derivatives, zero_dynamics=self.zero_dynamics
        )
        values = {g: getattr(inv, g) for g in groups}
        jac = {}
        if derivatives:
            names = {"q": "dq_dc", "u": "du_dc", "v": "dv_dc", "dv": "ddv_dc"}
            jac = {g: getattr(inv, names[g]) for g in groups}
        return Signals(t=inv.t, values=values, jacobians=jac)

    def stacked(self, c: np.ndarray, t: np.ndarray, derivatives: bool, groups: tuple[str, ...]):
        """(values (m, k), jacobian (m, k, p) or None) of ``groups`` at times t,
        side by side in table order (:meth:`Components.stack` of :meth:`signals`),
        in one core call that returns nothing else (``src/survey.rs``)."""
        groups = tuple(g for g in GROUPS if g in groups)
        torque = self.scenario.torque if "u" in groups else "linear"
        sc = self.scenario
        return _core.planner_signals(
            self.robot._core, self.zero_dynamics._core, list(sc.y0), list(sc.yf), self.tf,
            np.reshape(np.asarray(c, dtype=float), (self.n_harmonics, 2)), core_family(self.family, sc.grading), torque,
            np.asarray(t, dtype=float), list(groups), bool(derivatives),
        )

    def survey(self, c: np.ndarray, grid: np.ndarray, X: np.ndarray, groups: tuple[str, ...], comp_groups: list[str],
               comp_index: np.ndarray, eps: np.ndarray, floor: float | None, rounds: int, derivatives: bool) -> dict:
        """The core's survey (``src/survey.rs``) of components (comp_groups,
        comp_index, eps) with dense values X (m, k) on ``grid``, refined on this
        inverse at c exactly as :meth:`signals` of ``groups`` evaluates them."""
        torque = self.scenario.torque if "u" in groups else "linear"
        sc = self.scenario  # the family member is checked by the core (c comes from the planner, on A c = b)
        return _core.planner_survey(
            self.robot._core, self.zero_dynamics._core, list(sc.y0), list(sc.yf), self.tf,
            np.reshape(np.asarray(c, dtype=float), (self.n_harmonics, 2)), core_family(self.family, sc.grading), torque, grid, X,
            comp_groups if isinstance(comp_groups, list) else list(comp_groups),
            comp_index if isinstance(comp_index, list) else [int(i) for i in comp_index],
            eps if isinstance(eps, list) else [float(e) for e in eps], floor, rounds, derivatives,
        )

    def round(self, c: np.ndarray, grid: np.ndarray, x_ref: np.ndarray, jac: np.ndarray, dc: np.ndarray, level: float,
              comp_groups: list[str], comp_index: list[int], eps: list[float], floor: float | None, rounds: int) -> dict:
        """One exchange round in the core (``src/survey.rs``, ``exchange_round``):
        the affine components' dense values x_ref + jac dc at c, their grid
        samples at or above ``level``, or (none) their survey refined on this
        inverse at c with derivatives."""
        sc = self.scenario
        return _core.planner_round(
            self.robot._core, self.zero_dynamics._core, list(sc.y0), list(sc.yf), self.tf,
            np.reshape(np.asarray(c, dtype=float), (self.n_harmonics, 2)), core_family(self.family, sc.grading), "linear",
            grid, x_ref, jac, dc, float(level), comp_groups, comp_index, eps, floor, rounds,
        )

    def inverse(self, c: np.ndarray, t: np.ndarray) -> StableInverse:
        """The full stable inverse of coefficients c at times t (for results and figures)."""
        return stable_inverse(
            self.robot, self.trajectory(c), t=t, torque=self.scenario.torque, zero_dynamics=self.zero_dynamics
        )


def inverse_provider(scenario: Scenario, tf: float, inverse: str = "linear") -> InverseProvider:
    """The stable inverse of ``scenario`` at final time tf [s], as the planner uses it.

    Args:
        inverse: "linear", the paper's closed-form inverse of the zero dynamics
            linearized at ``scenario.linearize_at``, or "nonlinear", the exact
            bounded solution of the nonlinear zero dynamics
            (:class:`~flexspace_rs.planning.nonlinear_provider.NonlinearInverse`).
    """
    if inverse not in INVERSES:
        raise InvalidParameterError(
            f"inverse must be one of {', '.join(repr(i) for i in INVERSES)} (the closed-form stable inverse of the "
            f"linearized zero dynamics, or the exact inverse of the nonlinear ones), got {inverse!r}"
        )
    prov = NonlinearInverse(scenario, tf) if inverse == "nonlinear" else LinearizedInverse(scenario, tf)
    return causal(prov)  # Scenario.causal: every motion inside [0, tf] (issue 14)


