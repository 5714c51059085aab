"""Robust plans (issue 15, step (a)): bounds tightened until the plan, flown
closed loop with its tracking controller on a Monte Carlo sample of the
scenario's uncertainty set, holds every original bound.

The loop: plan the scenario with each bound scaled by a factor (1 at first,
and eps_u scaled by 1 - torque_margin from the start, the torque left to the
feedback); build the plan's tracking controller; fly the tuning sample; where
a component's worst peak / original bound exceeds the target 1 - safety, scale
its factor by target / peak; repeat until none does or the iterations run
out. Each plan warm-starts from the previous one. A station bound is never
tightened below the station's final displacement (the same for every
trajectory, :func:`~flexspace_rs.planning.plan.station_floor`); when only such
components are over, the loop stops unconverged and says so.

Not built: step (b) of the issue, corner models as constraints inside the
fixed-tf subproblems.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InvalidParameterError
from .flights import fly
from .planning import plan as plan_function
from .planning import plan_module
from .planning.plan import PlannerOptions, station_floor
from .planning.result import Plan
from .scenario import GROUPS, Scenario
from .tracking import EMPHASIS, tracking_controller

#: Tuning sample (its seed differs from the verdicts' held-out seeds in scripts/).
TUNING_SAMPLES = 24
TUNING_SEED = 1515
#: The worst tuned peak / bound a robust plan aims at (a margin for the models it was not tuned on).
SAFETY = 0.02
MAX_ITERATIONS = 5


@dataclass(frozen=True)
class RobustIteration:
    """One round of the loop: the factors planned with, the plan's tf [s] and its closed-loop Monte Carlo."""

    factors: dict[str, np.ndarray]
    tf: float
    worst_peaks: dict[str, np.ndarray]
    violations: int

    def to_dict(self) -> dict[str, Any]:
        return {"factors": {g: v.tolist() for g, v in self.factors.items()}, "tf": self.tf,
                "worst_peaks": {g: v.tolist() for g, v in self.worst_peaks.items()}, "violations": self.violations}


@dataclass(frozen=True)
class Robustness:
    """How a robust plan was made and what its tuning Monte Carlo found.

    Attributes:
        scenario: the original scenario (bounds as given, with its uncertainty).
        nominal_tf: tf* [s] of the plan for the nominal model alone.
        factors: group -> (k,) the bound scale the plan was made with.
        iterations: every round of the loop.
        samples, seed: the tuning sample; flights: its closed-loop Monte Carlo
            on the final plan (a :class:`flexspace_rs.flights.Flights`).
        feedback: a description of the tracking controller.
        converged: the last round had no component above 1 - safety.
    """

    scenario: Scenario
    nominal_tf: float
    factors: dict[str, np.ndarray]
    iterations: tuple[RobustIteration, ...]
    samples: int
    seed: int
    flights: Any
    feedback: str
    converged: bool

    def summary(self, tf: float) -> str:
        u = self.scenario.uncertainty
        lines = [
            f"Robust plan for: {u.describe()}",
            f"  feedback: {self.feedback}",
            f"  tf* = {tf:.4f} s, nominal plan {self.nominal_tf:.4f} s: +{100 * (tf / self.nominal_tf - 1):.2f}%",
            "  bound factors: " + ", ".join(f"{g} {np.round(v, 4).tolist()}" for g, v in self.factors.items()),
            f"  tuning Monte Carlo (seed {self.seed}): {self.flights.verdict()}",
            f"  {len(self.iterations)} rounds, {'converged' if self.converged else 'NOT converged (iterations ran out)'}",
        ]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict[str, Any]:
        return {"uncertainty": self.scenario.uncertainty.to_dict(), "nominal_tf": self.nominal_tf,
                "factors": {g: v.tolist() for g, v in self.factors.items()}, "samples": self.samples, "seed": self.seed,
                "feedback": self.feedback, "converged": self.converged, "tuning": self.flights.to_dict(),
                "iterations": [it.to_dict() for it in self.iterations]}


@dataclass(frozen=True)
class RobustPlan(Plan):
    """A :class:`Plan` of the tightened scenario (its ``scenario``), with
    ``robustness``: the original scenario and the Monte Carlo that chose the
    tightening. Fly it with ``tracking_controller(plan)``."""

    robustness: Robustness | None = None

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d["robustness"] = None if self.robustness is None else self.robustness.to_dict()
        return d


def tightened(scenario: Scenario, factors: dict[str, np.ndarray]) -> Scenario:
    """The scenario without its uncertainty, each bound times its factor."""
    eps = scenario.bounds()
    return scenario.replace(uncertainty=None, **{f"eps_{g}": tuple(eps[g] * factors[g]) for g in GROUPS})


def robust_plan(scenario: Scenario, *, samples: int = TUNING_SAMPLES, seed: int = TUNING_SEED, safety: float = SAFETY,
                max_iterations: int = MAX_ITERATIONS, **plan_kwargs: Any) -> RobustPlan:
    """The robust plan of a scenario with an uncertainty (see the module doc).

    Args:
        scenario: a Scenario whose ``uncertainty`` is set.
        samples, seed: the tuning sample of ``scenario.uncertainty``.
        safety: the tuned worst peak aims at 1 - safety of each bound.
        max_iterations: rounds of the loop at most.
        **plan_kwargs: passed to :func:`flexspace_rs.plan` (options, inverse, progress, ...).
    """
    if not isinstance(scenario, Scenario) or scenario.uncertainty is None:
        raise InvalidParameterError("scenario must be a flexspace_rs.Scenario with an uncertainty")
    if not 0.0 <= safety < 0.5:
        raise InvalidParameterError(f"safety must be in [0, 0.5), got {safety!r}")
    unc = scenario.uncertainty
    robots = unc.sample(samples, seed, scenario.robot)
    bounds = scenario.bounds()
    nominal = plan_function(scenario.replace(uncertainty=None), **plan_kwargs)
    factors = {g: np.ones_like(bounds[g]) for g in GROUPS}
    factors["u"] = factors["u"] * (1.0 - unc.torque_margin)
    target = 1.0 - safety
    floor = np.minimum(1.0, (1.0 + 1e-3) * np.abs(station_floor(scenario)) / bounds["v"])
    iterations: list[RobustIteration] = []
    current: Plan = nominal
    flights = None
    converged = False
    options = plan_kwargs.pop("options", None) or PlannerOptions()
    plan_kwargs.pop("initial_coeffs", None)
    plan_kwargs.pop("initial_bracket", None)
    for _ in range(max_iterations):
        sc = tightened(scenario, factors)
        opt = dataclasses.replace(options, tf_guess=current.tf * 1.02)
        current = plan_function(sc, options=opt, initial_coeffs=current.coeffs, **plan_kwargs)
        flights = fly(current, robots, tracking_controller(current), bounds=bounds)
        worst = {g: v.max(axis=0) for g, v in flights.group_peaks().items()}
        iterations.append(RobustIteration({g: v.copy() for g, v in factors.items()}, current.tf, worst, flights.violations))
        over = {g: worst[g] > target for g in GROUPS}
        if not any(o.any() for o in over.values()):
            converged = True
            break
        new = {g: np.where(over[g], factors[g] * target / worst[g], factors[g]) for g in GROUPS}
        # No tighter than the station's final displacement, which every trajectory reaches.
        new["v"] = np.maximum(new["v"], floor)
        if all(np.array_equal(new[g], factors[g]) for g in GROUPS):
            break  # only floored components are over: tightening cannot help
        factors = new
    feedback = f"time-varying LQR about the plan (tracking_controller, weights {EMPHASIS}), full-state measurement"
    rob = Robustness(scenario, nominal.tf, iterations[-1].factors, tuple(iterations), samples, seed, flights, feedback,
                     converged)
    fields = {f.name: getattr(current, f.name) for f in dataclasses.fields(Plan)}
    return RobustPlan(**fields, robustness=rob)


# plan() hands a scenario with an uncertainty to the robust planner registered
# here (the planner cannot import this module: it sits above planning/).
plan_module.ROBUST_PLANNER = robust_plan
