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

Step (b), the scenario approach (``robust_plan(..., method="corners")``): a
few corner models of the set (:func:`corner_models`: the vertices of the box
of relative ranges at both ends of the damping range, plus the worst models
of the tuning Monte Carlo) are flown closed loop on the current plan, and
their peaks enter the fixed-tf subproblems as constraints (the planner's hook
``LoopOptions.extra_rows``, filled by :class:`CornerRows`). Corner model k's
closed-loop signal is linearized in the coefficients as

    x_k(t; c) ~ x_k(t; c0) + G(t; c) (c - c0),   i.e.   x_k(t; c) = x*(t; c) + d_k(t),

with d_k = x_k(.; c0) - x*(.; c0) the corner's deviation from the plan c0 it
was flown on, held fixed, and G the NOMINAL model's tangent (which the
planner has): an approximation of the corner's own sensitivity, not its
exact tangent. The outer loop flies the corners again on each new plan,
re-measures d_k, and re-plans until the corners' closed-loop peaks and the
tuning Monte Carlo hold every original bound (the approximation is checked
by those flights, not assumed). W = 0 (minimum-time) scenarios only. A
station component whose final displacement, forced by momentum conservation
on a corner model, lies beyond its bound cannot be met by any plan: the
corner's row then aims at that displacement, and the loop reports that it
did not converge (the set is not robustly feasible there).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from .compare import flight_reference
from .errors import InvalidParameterError
from .flights import FLIGHT_RTOL, fly, fly_one, measured_signals
from .params import RobotParams
from .planning import plan as plan_function
from .planning import plan_module
from .planning.grid import local_peaks
from .planning.plan import PlannerOptions, station_floor
from .planning.result import Plan
from .scenario import GROUPS, Scenario
from .tracking import EMPHASIS, tracking_controller
from .uncertainty import PARAM_OF, RELATIVE, Uncertainty

#: Tuning sample (its seed differs from the verdicts' held-out seeds in scripts/).
TUNING_SAMPLES = 24
TUNING_SEED = 1515
#: The worst tuned peak / bound a robust plan aims at (a margin for the models it was not tuned on).
SAFETY = 0.02
MAX_ITERATIONS = 5
#: The robust planners: step (a) of issue 15 and step (b).
METHODS = ("tightened", "corners")
#: Step (b): the tuning Monte Carlo's worst models added to the box's corners.
WORST_TUNING_MODELS = 4
#: Step (b): at most this many box vertices (beyond, each range moves both links together).
MAX_VERTICES = 64


@dataclass(frozen=True)
class RobustIteration:
    """One round of the loop: the factors planned with, the plan's tf [s] and its closed-loop Monte Carlo."""

    factors: dict[str, np.ndarray]
    tf: float
    worst_peaks: dict[str, np.ndarray]
    violations: int
    corner_worst: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"factors": {g: v.tolist() for g, v in self.factors.items()}, "tf": self.tf,
                "worst_peaks": {g: v.tolist() for g, v in self.worst_peaks.items()}, "violations": self.violations,
                "corner_worst": self.corner_worst}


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
        converged: (a) the last round had no component above 1 - safety;
            (b) the corners and the tuning Monte Carlo held every bound.
        method: "tightened" (step (a)) or "corners" (step (b)).
        corners: (b) the corner models the plan was constrained on.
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
    method: str = "tightened"
    corners: tuple[RobotParams, ...] = ()

    def summary(self, tf: float) -> str:
        u = self.scenario.uncertainty
        how = {"tightened": "bounds tightened from a closed-loop Monte Carlo (issue 15, step (a))",
               "corners": f"{len(self.corners)} corner models' closed-loop peaks as constraints (issue 15, step (b))"}
        lines = [
            f"Robust plan for: {u.describe()}",
            f"  method: {how[self.method]}",
            f"  feedback: {self.feedback}",
            f"  tf* = {tf:.4f} s, nominal plan {self.nominal_tf:.4f} s: +{100 * (tf / self.nominal_tf - 1):.2f}%",
            "  bound factors: " + ", ".join(f"{g} {np.round(v, 4).tolist()}" for g, v in self.factors.items()),
            f"  tuning Monte Carlo (seed {self.seed}): {self.flights.verdict()}",
            f"  {len(self.iterations)} rounds, {'converged' if self.converged else 'NOT converged (iterations ran out)'}",
        ]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, "uncertainty": self.scenario.uncertainty.to_dict(),
                "design_bounds": {f"eps_{g}": v.tolist() for g, v in self.scenario.bounds().items()},
                "nominal_tf": self.nominal_tf, "factors": {g: v.tolist() for g, v in self.factors.items()},
                "samples": self.samples, "seed": self.seed, "feedback": self.feedback, "emphasis": dict(EMPHASIS),
                "converged": self.converged, "tuning": self.flights.to_dict(),
                "iterations": [it.to_dict() for it in self.iterations],
                "corners": [c.to_dict() for c in self.corners]}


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
                max_iterations: int = MAX_ITERATIONS, method: str = "tightened", **plan_kwargs: Any) -> RobustPlan:
    """The robust plan of a scenario with an uncertainty (see the module doc).

    Args:
        scenario: a Scenario whose ``uncertainty`` is set.
        samples, seed: the tuning sample of ``scenario.uncertainty``.
        safety: the tuned worst peak aims at 1 - safety of each bound.
        max_iterations: rounds of the loop at most.
        method: "tightened" (step (a), the default) or "corners" (step (b)).
        **plan_kwargs: passed to :func:`flexspace_rs.plan` (options, inverse, progress, ...).
    """
    if not isinstance(scenario, Scenario) or scenario.uncertainty is None:
        raise InvalidParameterError("scenario must be a flexspace_rs.Scenario with an uncertainty")
    if not 0.0 <= safety < 0.5:
        raise InvalidParameterError(f"safety must be in [0, 0.5), got {safety!r}")
    if method not in METHODS:
        raise InvalidParameterError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}"[:200])
    _check_inverse(plan_kwargs.get("inverse", "linear"))
    if method == "corners":
        return _corner_plan(scenario, samples, seed, safety, max_iterations, **plan_kwargs)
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


def _check_inverse(inverse: Any) -> None:
    """Refuse the linear inverse, saying why and what to use.

    Why the robust loop cannot converge with it: the linear inverse's u* and
    psi* are not a motion of the nonlinear robot (1), so its plan breaks its
    bounds on the nominal model itself, even closed loop. Measured on the
    paper's 3-harmonic plan (tf 12.053 s), flown on the nominal model: q11 at
    2.45 of its bound open loop and 1.37 with the tracking LQR, th0 at 1.027.
    Tightening eps_q alone to 0.73 brings q11 to 0.98 (at tf 14.12 s, +17%)
    but th0 stays at 1.016: the station's final rotation on the nonlinear
    robot is not the linear model's, and eps_th0 cannot be tightened, since it
    sits 5% above the final rotation the linear model forces
    (:func:`~flexspace_rs.planning.plan.station_floor`; 10% tighter bounds
    are infeasible at every tf). So the loop stops unconverged whatever the
    set. The nonlinear inverse's plan is a motion of (1) (its nominal flight
    reproduces it), which is what the margins are measured against."""
    if inverse != "nonlinear":
        raise InvalidParameterError(
            f"inverse must be 'nonlinear' for a scenario with an uncertainty (a robust plan), got {inverse!r}: the "
            "linear inverse's plan already breaks its bounds on the nominal nonlinear robot, with feedback too "
            "(the paper's case: q11 at 1.37 and the station's th0 at 1.03 of their bounds, th0 at its momentum "
            "floor), so no tightening converges; use "
            "plan(scenario, inverse='nonlinear') (flexspace plan --inverse nonlinear)"[:500])


def corner_models(unc: Uncertainty, nominal: RobotParams) -> list[RobotParams]:
    """The vertices of the uncertainty set's box about ``nominal``: every
    relative range at both ends, each link (or hub) on its own (the links
    together when that gives more than MAX_VERTICES), at both ends of the
    damping range; each with the truth model's modes."""
    axes: list[tuple[str, int | None]] = []  # (range name, link index or None for both)
    ranged = [name for name in RELATIVE if getattr(unc, name) > 0]
    zetas = [nominal.zeta] if unc.zeta is None else sorted(set(unc.zeta))
    per_link = 2 ** (2 * len(ranged)) * len(zetas) <= MAX_VERTICES
    for name in ranged:
        axes.extend([(name, 0), (name, 1)] if per_link else [(name, None)])
    modes = nominal.n_modes if unc.truth_modes is None else unc.truth_modes
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(axes)):
        changes: dict[str, Any] = {"n_modes": modes}
        for (name, link), sign in zip(axes, signs):
            key = PARAM_OF[name]
            base = list(changes.get(key, getattr(nominal, key)))
            for k in ((0, 1) if link is None else (link,)):
                base[k] = getattr(nominal, key)[k] * (1.0 + sign * getattr(unc, name))
            changes[key] = tuple(float(b) for b in base)
        out.extend(nominal.replace(**changes, zeta=z) for z in zetas)
    return out


def _flown_signals(plan: Plan, robots: list[RobotParams], controller: Any) -> tuple[Any, list[dict[str, np.ndarray]]]:
    """(the flight reference, per model group -> (M, k) its closed-loop signals on the reference's grid)."""
    import concurrent.futures as cf
    import os

    ref = flight_reference(plan)
    bounds = plan.scenario.bounds()
    args = (plan.scenario.robot, ref.t, ref.psi[0], ref.dpsi[0], ref.y_d, controller, bounds, FLIGHT_RTOL, True)
    with cf.ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        sims = [sim for _, sim in pool.map(lambda r: fly_one(r, *args), robots)]
    return ref, [measured_signals(sim, plan.scenario.robot) for sim in sims]


@dataclass(frozen=True)
class CornerOffsets:
    """The corner models' closed-loop deviations from the plan they were flown on.

    Attributes:
        t: (M,) the plan's flight-reference times [s]; tf: that plan's tf [s].
        offsets: (K, M, n) x_k(t) - x*(t) per corner model k, in the
            planner's component order (:class:`~flexspace_rs.planning.components.Components`).
        eps: (n,) the original bounds; targets: (K, n) corner k's component j
            aims at targets[k, j] * eps[j]: the target 1 - safety, or for a
            station component the corner's own final displacement (times
            1.001) when that is larger: momentum conservation forces it on
            every trajectory of that model (as the station floor of step (a)).
    """

    t: np.ndarray
    tf: float
    offsets: np.ndarray
    eps: np.ndarray
    targets: np.ndarray

    @classmethod
    def measure(cls, plan: Plan, corners: list[RobotParams], controller: Any, bounds: dict[str, np.ndarray],
                target: float) -> tuple["CornerOffsets", np.ndarray]:
        """The offsets of ``corners`` flown closed loop on ``plan``, and (K,) each corner's worst peak / bound."""
        ref, flown = _flown_signals(plan, corners, controller)
        planned = {"q": ref.psi[:, 5:], "u": ref.u, "v": ref.psi[:, :3], "dv": ref.dpsi[:, :3]}
        stack = lambda d: np.hstack([d[g] for g in GROUPS])  # noqa: E731 (Components' order)
        eps = np.concatenate([bounds[g] for g in GROUPS])
        nominal = stack(planned)
        signals = np.array([stack(f) for f in flown])
        worst = (np.abs(signals) / eps).max(axis=(1, 2))
        targets = np.full((len(corners), eps.size), float(target))
        v = np.concatenate([np.full(bounds[g].size, g == "v") for g in GROUPS])  # the station's pose
        targets[:, v] = np.maximum(target, 1.001 * np.abs(signals[:, -1, v]) / eps[v])
        return cls(ref.t, float(plan.tf), signals - nominal[None], eps, targets), worst

    def rows_for(self, prob: Any) -> "CornerRows":
        """The planner's hook (``LoopOptions.extra_rows``): the corner rows of one fixed-tf problem."""
        return CornerRows(prob, self)


class CornerRows:
    """The corner constraints of one fixed-tf problem ``prob``:
    |x*(t_i; c) + d_k(t_i)| <= target eps on its dense grid, for every corner
    k, with the nominal tangent (see the module doc). A plan at another tf
    takes the offsets at the same time from the start (pre-actuation), the
    same fraction of [0, tf], and the same time after tf (post-actuation)."""

    def __init__(self, prob: Any, corners: CornerOffsets) -> None:
        t = prob.grid
        tf, tf0 = prob.tf, corners.tf
        t0 = np.where(t <= 0.0, t, np.where(t >= tf, t - tf + tf0, t * tf0 / tf))
        K, _, n = corners.offsets.shape
        self.prob = prob
        self.offsets = np.empty((K, t.size, n))
        for k in range(K):
            for j in range(n):
                self.offsets[k, :, j] = np.interp(t0, corners.t, corners.offsets[k, :, j])
        self.scale = 1.0 / (corners.eps[None] * corners.targets)  # (K, n): x -> ratio of the target
        self.n = n

    def _ratios(self, X_aff: np.ndarray, X_other: np.ndarray) -> np.ndarray:
        prob = self.prob
        X = np.zeros((prob.grid.size, self.n))
        X[:, prob.affine_cols], X[:, prob.other_cols] = X_aff, X_other
        return (X[None] + self.offsets) * self.scale[:, None, :]

    def ratio(self, c: np.ndarray, X_aff: np.ndarray, X_other: np.ndarray) -> float:
        return float(np.abs(self._ratios(X_aff, X_other)).max())

    def rows(self, c: np.ndarray, X_aff: np.ndarray, X_other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows at every local peak of a corner's |ratio| above 0.7 of the
        worst, with a neighbour each side: h the corner's ratio at c, G the
        nominal tangent of x at c over target eps."""
        prob = self.prob
        H = self._ratios(X_aff, X_other)
        floor = 0.7 * float(np.abs(H).max())
        m = prob.grid.size
        ks, idx, col = [], [], []
        for k in range(H.shape[0]):
            for j in range(self.n):
                pk = local_peaks(H[k, :, j], floor)
                if pk.size:
                    around = np.unique(np.clip(pk[:, None] + np.arange(-1, 2)[None, :], 0, m - 1))
                    ks.append(np.full(around.size, k))
                    idx.append(around)
                    col.append(np.full(around.size, j))
        if not idx:
            return np.zeros(0), np.zeros((0, prob.p))
        ks, idx, col = np.concatenate(ks), np.concatenate(idx), np.concatenate(col)
        # The nominal tangent at each (sample, component), once per pair.
        pairs, inv = np.unique(np.stack([idx, col], axis=1), axis=0, return_inverse=True)
        inv = inv.ravel()
        pi, pc = pairs[:, 0], pairs[:, 1]
        G = np.zeros((pairs.shape[0], prob.p))
        exact = prob.affine[pc] | (prob.model_dense(c) is not None)  # affine maps, or the model made at c
        if np.any(exact):
            G[exact] = prob.dense_rows(c, pi[exact], pc[exact])[2]
        if np.any(~exact):
            G[~exact] = prob.rows_at(c, prob.grid[pi[~exact]], pc[~exact])[1]
        G = G[inv] * (prob.comps.eps[col] * self.scale[ks, col])[:, None]  # over the problem's eps -> the target's
        return H[ks, idx, col], G


def _corner_plan(scenario: Scenario, samples: int, seed: int, safety: float, max_iterations: int,
                 **plan_kwargs: Any) -> RobustPlan:
    """Step (b): plan with the corner models' closed-loop peaks as constraints (module doc)."""

    if scenario.weighted:
        raise InvalidParameterError("method='corners' plans minimum-time scenarios (W_q = W_u = 0); use "
                                    "method='tightened' for a weighted one")
    unc = scenario.uncertainty
    bounds = scenario.bounds()
    tuning = unc.sample(samples, seed, scenario.robot)
    options = plan_kwargs.pop("options", None) or PlannerOptions()
    plan_kwargs.pop("initial_coeffs", None)
    plan_kwargs.pop("initial_bracket", None)
    nominal = plan_function(scenario.replace(uncertainty=None), options=options, **plan_kwargs)
    factors = {g: np.ones_like(bounds[g]) for g in GROUPS}
    factors["u"] = factors["u"] * (1.0 - unc.torque_margin)
    base = tightened(scenario, factors)  # the torque reserve of the feedback, as in step (a)
    target = 1.0 - safety
    corners = corner_models(unc, scenario.robot)
    current = plan_function(base, options=dataclasses.replace(options, tf_guess=nominal.tf), initial_coeffs=nominal.coeffs,
                            **plan_kwargs)
    iterations: list[RobustIteration] = []
    converged = False
    flights = None
    for it in range(max_iterations):
        ctrl = tracking_controller(current)
        flights = fly(current, tuning, ctrl, bounds=bounds)
        if it == 0:  # the tuning sample's worst models join the box's corners
            corners += [flights.flights[i].params for i in np.argsort(flights.worst)[::-1][:WORST_TUNING_MODELS]]
        offsets, corner_worst = CornerOffsets.measure(current, corners, ctrl, bounds, target)
        worst = {g: v.max(axis=0) for g, v in flights.group_peaks().items()}
        iterations.append(RobustIteration({g: v.copy() for g, v in factors.items()}, current.tf, worst,
                                          flights.violations, float(corner_worst.max())))
        if max(float(corner_worst.max()), float(flights.worst.max())) <= 1.0:
            converged = True
            break
        if it == max_iterations - 1:
            break
        loop = dataclasses.replace(options.loop, extra_rows=offsets.rows_for)
        opt = dataclasses.replace(options, tf_guess=current.tf, loop=loop)
        current = plan_function(base, options=opt, initial_coeffs=current.coeffs, **plan_kwargs)
    feedback = f"time-varying LQR about the plan (tracking_controller, weights {EMPHASIS}), full-state measurement"
    rob = Robustness(scenario, nominal.tf, factors, tuple(iterations), samples, seed, flights, feedback, converged,
                     method="corners", corners=tuple(corners))
    fields = {f.name: getattr(current, f.name) for f in dataclasses.fields(Plan)}
    return RobustPlan(**fields, robustness=rob)


# plan() hands a scenario with an uncertainty to the robust planner registered
# here (the planner cannot import this module: it sits above planning/).
plan_module.ROBUST_PLANNER = robust_plan
