"""Continuation in the size of the output family: plan a scenario for growing
family sizes, each plan warm-started from the previous one.

The family of size n' holds (for harmonics exactly, for splines nearly) the
plan of size n < n', so the previous plan is a good start: its coefficients
lifted to size n' and its tf bracket as the first guess of the search
(:func:`~flexspace_rs.planning.plan.plan`'s ``initial_coeffs`` and
``initial_bracket``).

- harmonics: the coefficients padded with zero rows (the same trajectory).
- splines: the previous normalized output sigma_k(s) = (y_k(s tf) - y0_k) / dy_k
  evaluated at the Greville abscissae of the n' B-splines (Schoenberg's
  variation-diminishing approximation, exact for the linear part), with the
  six rest-to-rest entries re-fixed to 0 and 1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from .._validate import as_int
from ..errors import InvalidParameterError
from ..limits import MotionTimeLimit, motion_time_limit
from ..scenario import MAX_SPLINE_SIZE, Scenario
from ..trajectory import MIN_SPLINE_SIZE, spline_greville
from .plan import PlannerOptions, plan
from .provider import model_of
from .result import Plan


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
        warm: whether it started from the previous size's plan.
        plan: the :class:`Plan`.
        flown_peak: nonlinear-inverse plans only: the largest |x| / eps of any
            bounded signal when the plan's torque is flown open loop on the
            simulated nonlinear robot (:func:`flexspace_rs.compare.nonlinear_check`);
            every bound holds there when it is <= 1. None for linear plans.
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
    s = spline_greville(size)
    y = traj.y_d(s * traj.tf)
    c = (y - np.asarray(traj.y0)) / traj.delta
    c[:3], c[-3:] = 0.0, 1.0
    return c


def plan_family_sweep(
    scenario: Scenario,
    sizes: Iterable[int],
    inverse: str = "linear",
    *,
    family: str | None = None,
    options: PlannerOptions | None = None,
    warm: bool = True,
    progress: Callable[[FamilyStep], None] | None = None,
) -> FamilySweep:
    """Plan ``scenario`` for each family size in ``sizes`` (strictly increasing),
    each warm-started from the previous plan (coefficients lifted by
    :func:`lift_coeffs`, the previous tf bracket as the first bracket). With
    the nonlinear inverse the first size starts from its linear plan.

    Args:
        scenario: the problem; its ``family`` unless ``family`` is given.
        sizes: basis functions per output, strictly increasing.
        inverse: "linear" or "nonlinear" (see :func:`plan`).
        options: the planner's options.
        warm: False plans every size from the cold start (for comparison).
        progress: called with each :class:`FamilyStep` as it is done.
    """
    if not isinstance(scenario, Scenario):
        raise InvalidParameterError(f"scenario must be a flexspace_rs.Scenario, got {type(scenario).__name__}")
    fam = scenario.family if family is None else family
    lo, hi = (1, 12) if fam == "harmonic" else (MIN_SPLINE_SIZE, MAX_SPLINE_SIZE)
    try:
        ns = [as_int("sizes[]", n, lo, hi) for n in sizes]
    except TypeError:
        raise InvalidParameterError(f"sizes must be an iterable of integers, got {sizes!r}") from None
    if not ns:
        raise InvalidParameterError("sizes must not be empty")
    if any(b <= a for a, b in zip(ns, ns[1:])):
        raise InvalidParameterError(f"sizes must be strictly increasing, got {ns}")
    opt = PlannerOptions() if options is None else options
    _, zd = model_of(scenario)
    limit = motion_time_limit(zd, scenario.y0, scenario.yf, scenario.eps_q)
    steps: list[FamilyStep] = []
    prev: Plan | None = None
    for n in ns:
        sc = scenario.replace(family=fam, n_harmonics=n)
        kw = {}
        t0 = time.perf_counter()
        seed = prev if warm else None
        if seed is None and inverse != "linear":
            # The nonlinear inverse starts from the linear plan (a cold nonlinear
            # search may ask for trajectories the nonlinear inverse cannot follow).
            seed = plan(sc, options=opt)
        if seed is not None:
            kw["initial_coeffs"] = lift_coeffs(seed, n)
            a, b = seed.tf_bracket if seed.tf_bracket is not None else (seed.tf, seed.tf)
            kw["initial_bracket"] = (max(opt.tf_min, a), min(opt.tf_max, b))
        p = plan(sc, options=opt, inverse=inverse, **kw)
        wall = time.perf_counter() - t0
        flown = None
        if inverse == "nonlinear":
            from ..compare import nonlinear_check

            flown = max(float(v.max()) for v in nonlinear_check(p).simulated.values())
        step = FamilyStep(
            size=n, tf=p.tf, wall_time=wall, iterations=sum(e.iterations for e in p.history),
            evaluations=len(p.history), verified=bool(p.verification.passed), warm=prev is not None and warm, plan=p,
            flown_peak=flown,
        )
        steps.append(step)
        if progress is not None:
            progress(step)
        prev = p
    return FamilySweep(family=fam, inverse=inverse, steps=tuple(steps), limit=limit)


__all__: Sequence[str] = ("FamilyStep", "FamilySweep", "lift_coeffs", "plan_family_sweep")
