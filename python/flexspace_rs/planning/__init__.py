"""Optimal trajectory planning (paper Sec. 3; MODEL.md Sec. 7).

The pipeline, one module each:

- :mod:`.signals`: the :class:`~.signals.InverseProvider` protocol and what providers share.
- :mod:`.provider`, :mod:`.nonlinear_provider`: the planner's window on the stable inverse.
- :mod:`.splines`: the spline family's knots, its smooth start, knot insertion.
- :mod:`.components`: the bounded components (q, u, v, v') in one table.
- :mod:`.grid`: dense grids, their 4x refinement, peaks between samples.
- :mod:`.fixed_tf`: the problem at one tf: affine maps, peaks, working set.
- :mod:`.programs`: the convex subproblems: the minimax LPs by the core (``src/lp.rs``,
  clarabel as its fallback), the energy SOCPs by clarabel.
- :mod:`.scp`: the sequential convex loop at fixed tf.
- :mod:`.search`: the searches over tf.
- :mod:`.result`, :mod:`.plan`: ``plan(scenario) -> Plan``.
- :mod:`.continuation`: ``plan_family_sweep``: growing family sizes, warm-started;
  ``plan_best``: the fastest plan the nonlinear robot can fly (nested spline sizes).
"""

from .continuation import BestPlan, FamilyStep, FamilySweep, lift_coeffs, plan_best, plan_family_sweep
from . import plan as plan_module  # noqa: F401 (the module, for robustness.py: its name `plan` is the function here)
from .plan import PlannerOptions, energy_cost, plan, station_floor
from .provider import inverse_provider
from .result import BOUND_TOL, ActiveConstraint, Plan, TfEvaluation, Verification
from .scp import LoopOptions

__all__ = [
    "BOUND_TOL",
    "ActiveConstraint",
    "BestPlan",
    "FamilyStep",
    "FamilySweep",
    "LoopOptions",
    "Plan",
    "PlannerOptions",
    "TfEvaluation",
    "Verification",
    "energy_cost",
    "inverse_provider",
    "lift_coeffs",
    "plan",
    "plan_best",
    "plan_family_sweep",
    "station_floor",
]
