"""Continuation in the size of the output family: plan a scenario for growing
family sizes, each plan warm-started from the previous one.

The family of size n' holds (for harmonics and nested splines exactly, for
other splines nearly) the plan of size n < n', so the previous plan is a good
start: its coefficients lifted to size n' and its tf bracket as the first guess
of the search (:func:`~flexspace_rs.planning.plan.plan`'s ``initial_coeffs``
and ``initial_bracket``). Where the lift is exact, the previous plan is
feasible at its tf* in the larger family too, so tf* cannot increase.

- harmonics: the coefficients padded with zero rows (the same trajectory).
- nested splines (n - 5 divides n' - 5): knot insertion (:func:`~.splines.embed`,
  the same trajectory).
- other splines: the previous normalized output sigma_k(s) = (y_k(s tf) - y0_k) / dy_k
  evaluated at the Greville abscissae of the n' B-splines (Schoenberg's
  variation-diminishing approximation, exact for the linear part), with the
  six rest-to-rest entries re-fixed to 0 and 1.

:func:`plan_best` is the continuation the main job runs: nested spline sizes
(the spans doubling: 10, 15, 25, 45 splines) with the nonlinear inverse until
tf* improves by less than 0.1% per doubling or a time budget is spent.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from .._validate import as_float, as_int
from ..errors import InvalidParameterError
from ..limits import MotionTimeLimit, motion_time_limit
from ..scenario import MAX_SPLINE_SIZE, Scenario
from ..trajectory import MIN_SPLINE_SIZE, spline_greville
from .plan import PlannerOptions, plan
from .result import Plan
from .signals import model_of
from .splines import embed, nested

#: A function flying a plan on the simulated nonlinear robot, returning its
#: largest |x| / eps there (e.g. :func:`flexspace_rs.compare.flown_peak`).
Fly = Callable[[Plan], float]


@dataclass(frozen=True)
class FamilyStep:
    """One size of a family sweep.

    Attributes:
        size: basis functions per output.
        tf: the plan's tf* [s].
        wall_time: [s] of this size's planning.
        iterations: SCP iterations over all tf evaluations of this size.
        evaluations: tf evaluations.
        verified: the plan holds every bound on the dense and the 4x grid.
        warm: whether it started from an earlier size's plan (``start_size``).
        plan: the :class:`Plan`.
        flown_peak: the largest |x| / eps of any bounded signal when the plan's
            torque is flown open loop on the simulated nonlinear robot (the
            sweep's ``fly``, e.g. :func:`flexspace_rs.compare.flown_peak`);
            every bound holds there when it is <= 1. None when not flown.
    """

    size: int
    tf: float
    wall_time: float
    iterations: int
    evaluations: int
    verified: bool
    warm: bool
    plan: Plan
    flown_peak: float | None = None
    start_size: int | None = None


@dataclass(frozen=True)
class FamilySweep:
    """The plans of one family for growing sizes.

    Attributes:
        family: "harmonic" or "spline"; inverse: "linear" or "nonlinear".
        steps: one :class:`FamilyStep` per size, in order.
        limit: the family-independent lower bound on the motion time of the
            linearized zero dynamics (:func:`flexspace_rs.limits.motion_time_limit`).
    """

    family: str
    inverse: str
    steps: tuple[FamilyStep, ...]
    limit: MotionTimeLimit

    @property
    def sizes(self) -> list[int]:
        return [s.size for s in self.steps]

    @property
    def tf(self) -> list[float]:
        return [s.tf for s in self.steps]

    def table(self) -> str:
        """A plain-text table of tf* against size, with the limit."""
        lim = self.limit.limit
        head = f"{self.family} family, {self.inverse} inverse; motion-time limit (linear model) {lim:.3f} s"
        flown = any(s.flown_peak is not None for s in self.steps)
        lines = [head, f"{'size':>5} {'coeffs':>6} {'tf* [s]':>9} {'tf*/limit':>9} {'wall [s]':>9} {'SCP it':>7} {'tf evals':>8} "
                       f"{'verified':>8} {'start':>5}" + (f" {'flown peak':>10}" if flown else "")]
        for s in self.steps:
            lines.append(
                f"{s.size:>5d} {2 * s.size:>6d} {s.tf:>9.4f} {s.tf / lim:>9.4f} {s.wall_time:>9.2f} {s.iterations:>7d} {s.evaluations:>8d} "
                f"{'yes' if s.verified else 'NO':>8} {'warm' if s.warm else 'cold':>5}"
                + (f" {s.flown_peak:>10.6f}" if s.flown_peak is not None else "")
            )
        return "\n".join(lines)


def lift_coeffs(prev: Plan, size: int) -> np.ndarray:
    """(size, 2) coefficients of the previous plan's family at the larger ``size``
    (see the module doc), satisfying the family's rest-to-rest equalities."""
    traj = prev.trajectory
    n = traj.size
    if size < n:
        raise InvalidParameterError(f"can only lift to a larger family, got size {size} < {n}")
    if size == n:
        return np.array(traj.coeffs)
    if traj.family == "harmonic":
        c = np.zeros((size, 2))
        c[:n] = traj.coeffs
        return c
    if nested(n, size):
        return embed(traj.coeffs, size, traj.knot_grading)
    s = spline_greville(size, traj.knot_grading)
    y = traj.y_d(s * traj.tf)
    c = (y - np.asarray(traj.y0)) / traj.delta
    c[:3], c[-3:] = 0.0, 1.0
    return c


def _sizes(fam: str, sizes: Iterable[int]) -> list[int]:
    lo, hi = (1, 12) if fam == "harmonic" else (MIN_SPLINE_SIZE, MAX_SPLINE_SIZE)
    try:
        ns = [as_int("sizes[]", n, lo, hi) for n in sizes]
    except TypeError:
        raise InvalidParameterError(f"sizes must be an iterable of integers, got {sizes!r}") from None
    if not ns:
        raise InvalidParameterError("sizes must not be empty")
    if any(b <= a for a, b in zip(ns, ns[1:])):
        raise InvalidParameterError(f"sizes must be strictly increasing, got {ns}")
    return ns


def _predecessor(steps: list[FamilyStep], n: int) -> Plan | None:
    """The plan to start size n from: the fastest earlier plan that the n-family
    holds exactly (harmonics: any smaller size; splines: nested knots), else the last one."""
    if not steps:
        return None
    exact = [s for s in steps if s.plan.scenario.family == "harmonic" or nested(s.size, n)]
    return min(exact, key=lambda s: s.tf).plan if exact else steps[-1].plan


def _step(sc: Scenario, prev: Plan | None, opt: PlannerOptions, inverse: str, fly: Fly | None) -> FamilyStep:
    """Plan one size, warm-started from the previous size's plan when given."""
    kw = {}
    t0 = time.perf_counter()
    if prev is not None:
        kw["initial_coeffs"] = lift_coeffs(prev, sc.n_harmonics)
        a, b = prev.tf_bracket if prev.tf_bracket is not None else (prev.tf, prev.tf)
        kw["initial_bracket"] = (max(opt.tf_min, a), min(opt.tf_max, b))
    p = plan(sc, options=opt, inverse=inverse, **kw)
    wall = time.perf_counter() - t0
    return FamilyStep(
        size=sc.n_harmonics, tf=p.tf, wall_time=wall, iterations=sum(e.iterations for e in p.history),
        evaluations=len(p.history), verified=bool(p.verification.passed), warm=prev is not None, plan=p,
        flown_peak=None if fly is None else float(fly(p)), start_size=None if prev is None else prev.scenario.n_harmonics,
    )


def plan_family_sweep(
    scenario: Scenario,
    sizes: Iterable[int],
    inverse: str = "linear",
    *,
    family: str | None = None,
    options: PlannerOptions | None = None,
    warm: bool = True,
    progress: Callable[[FamilyStep], None] | None = None,
    fly: Fly | None = None,
) -> FamilySweep:
    """Plan ``scenario`` for each family size in ``sizes`` (strictly increasing),
    each warm-started from an earlier plan (coefficients lifted by
    :func:`lift_coeffs`, its tf bracket as the first bracket): the fastest one
    the size holds exactly (any smaller harmonic size; a spline size with
    nested knots), so that tf* cannot increase from it, else the previous one.
    The first size is planned cold (:func:`plan` starts a nonlinear search itself).

    Args:
        scenario: the problem; its ``family`` unless ``family`` is given.
        sizes: basis functions per output, strictly increasing.
        inverse: "linear" or "nonlinear" (see :func:`plan`).
        options: the planner's options.
        warm: False plans every size from the cold start (for comparison).
        progress: called with each :class:`FamilyStep` as it is done.
        fly: flies each plan on the simulated nonlinear robot and returns its
            largest bound ratio there (``FamilyStep.flown_peak``), e.g.
            :func:`flexspace_rs.compare.flown_peak`.
    """
    if not isinstance(scenario, Scenario):
        raise InvalidParameterError(f"scenario must be a flexspace_rs.Scenario, got {type(scenario).__name__}")
    fam = scenario.family if family is None else family
    ns = _sizes(fam, sizes)
    opt = PlannerOptions() if options is None else options
    _, zd = model_of(scenario)
    limit = motion_time_limit(zd, scenario.y0, scenario.yf, scenario.eps_q)
    steps: list[FamilyStep] = []
    for n in ns:
        prev = _predecessor(steps, n) if warm else None
        step = _step(scenario.replace(family=fam, n_harmonics=n), prev, opt, inverse, fly)
        steps.append(step)
        if progress is not None:
            progress(step)
    return FamilySweep(family=fam, inverse=inverse, steps=tuple(steps), limit=limit)


#: The sizes :func:`plan_best` tries, in order: nested spline families (5, 10,
#: 20, 40 spans), each holding the previous one's plans exactly.
BEST_SIZES = (10, 15, 25, 45)
#: :func:`plan_best` stops when a doubling of the spans improves tf* by less than this fraction.
BEST_IMPROVEMENT = 1e-3
#: Default time budget of :func:`plan_best` [s]: far from where the default
#: job's decision flips, so that it plans the same sizes (10, 15, 25, 45) and
#: gives the same answer on any minute of this 2-core machine. After 25
#: splines the 45-spline step starts when elapsed + its estimate fits: 15.1 +
#: 29.0 = 44 s at the 2026-12-23 rest figures below, 11.4 + 21.9 = 33 s on a
#: fast minute (2026-12-23 22:35), ~66 s on a minute 1.5x slower than rest.
#: The former 40 s sat inside that range, so the job stopped at 25 splines
#: (9.6864 s) or went on to 45 (9.6122 s) with the minute. At 90 s it stops
#: at 25 only on a machine about twice as slow as this one at rest.
BEST_BUDGET = 90.0


@dataclass(frozen=True)
class BestPlan:
    """The fastest plan :func:`plan_best` found, and how it got there.

    Attributes:
        plan: the fastest plan (the last size planned).
        sweep: every size planned, in order (tf* non-increasing: nested families).
        stopped: why the continuation stopped: "converged" (the last doubling
            improved tf* by less than ``improvement``), "budget" (the next size
            would not fit in the time budget) or "largest size".
        wall_time: [s] of the whole continuation.
    """

    plan: Plan
    sweep: FamilySweep
    stopped: str
    wall_time: float


#: The growth exponent of :func:`_next_cost`. Measured on the paper's case at
#: rest (2026-12-17, each size warm-started from the last): 10, 15, 25, 45
#: splines took 3.8, 6.9, 11.1 and 51.0 s, exponents 0.7 (15 -> 25) and 2.1
#: (25 -> 45) in the free coefficients; after the core's LP and survey work
#: (2026-12-23) 2.45, 4.7, 7.9 and 28.9 s, exponents 0.7 and 1.8. 1.5 lies
#: between: the 25-spline step fits the default budget with seconds to spare
#: on either code (with 2, the 25-spline decision sat within 2 s of the budget).
COST_EXPONENT = 1.5
#: The estimate's reserve: the 45-spline step took 1.24x its 1.5-power
#: estimate (2026-12-23), so without it the default job started that step
#: with 23 s estimated and 25 left of its 40 s, and ran 4 s over the budget
#: (the whole command 44-56 s instead of ~30). With it, a step that starts
#: fits in what is left.
COST_RESERVE = 1.25


def _next_cost(last: FamilyStep, n: int) -> float:
    """[s] the expected wall time of size n after ``last``: its time scaled by
    the ratio of free coefficients to the power :data:`COST_EXPONENT` (the
    tangent solves grow with them, and so do the iterations), with the
    reserve :data:`COST_RESERVE`."""
    free = lambda m: max(m - 6, 1)  # noqa: E731 (six coefficients per output are fixed)
    return COST_RESERVE * last.wall_time * (free(n) / free(last.size)) ** COST_EXPONENT


def plan_best(
    scenario: Scenario,
    *,
    budget: float = BEST_BUDGET,
    improvement: float = BEST_IMPROVEMENT,
    sizes: Sequence[int] = BEST_SIZES,
    options: PlannerOptions | None = None,
    progress: Callable[[FamilyStep], None] | None = None,
    fly: Fly | None = None,
) -> BestPlan:
    """The fastest maneuver of ``scenario`` that holds every bound on the nonlinear robot.

    Plans the scenario with quintic B-splines and the nonlinear stable inverse
    for growing nested sizes (``sizes``: each size's knots hold the previous
    one's, so each plan starts from the previous one exactly and tf* never
    increases), until a size improves tf* by less than ``improvement`` (0.1%)
    or the next size would overrun ``budget`` seconds (estimated from the last
    size's time and the ratio of free coefficients, :func:`_next_cost`). The
    default budget is far from binding on the paper's case here, so the
    default answer does not depend on the machine's minute
    (:data:`BEST_BUDGET`). The scenario's own family and size are not used.

    Args:
        scenario: the problem, e.g. ``Scenario.paper()``.
        budget: [s] wall-time budget (the first size is always planned).
        improvement: relative tf* improvement per size below which it stops.
        sizes: nested spline sizes, strictly increasing.
        options, progress, fly: as for :func:`plan_family_sweep`.
    """
    if not isinstance(scenario, Scenario):
        raise InvalidParameterError(f"scenario must be a flexspace_rs.Scenario, got {type(scenario).__name__}")
    budget = as_float("budget", budget, positive=True)
    improvement = as_float("improvement", improvement, positive=True)
    ns = _sizes("spline", sizes)
    opt = PlannerOptions() if options is None else options
    t0 = time.perf_counter()
    _, zd = model_of(scenario)
    limit = motion_time_limit(zd, scenario.y0, scenario.yf, scenario.eps_q)
    steps: list[FamilyStep] = []
    stopped = "largest size"
    for n in ns:
        if steps:
            gain = (steps[-2].tf - steps[-1].tf) / steps[-2].tf if len(steps) > 1 else np.inf
            if gain < improvement:
                stopped = "converged"
                break
            if time.perf_counter() - t0 + _next_cost(steps[-1], n) > budget:
                stopped = "budget"
                break
        prev = steps[-1].plan if steps else None
        step = _step(scenario.replace(family="spline", n_harmonics=n), prev, opt, "nonlinear", fly)
        steps.append(step)
        if progress is not None:
            progress(step)
    else:
        if len(steps) > 1 and (steps[-2].tf - steps[-1].tf) / steps[-2].tf < improvement:
            stopped = "converged"
    sweep = FamilySweep(family="spline", inverse="nonlinear", steps=tuple(steps), limit=limit)
    best = min(steps, key=lambda s: s.tf)
    return BestPlan(plan=best.plan, sweep=sweep, stopped=stopped, wall_time=time.perf_counter() - t0)


__all__: Sequence[str] = ("BestPlan", "FamilyStep", "FamilySweep", "lift_coeffs", "plan_best", "plan_family_sweep")
