"""``plan(scenario)``: the suboptimal trajectory planning of the paper (Sec. 3,
"Suboptimal Trajectory Planning"): min over tf and the coefficients C of
tf + J_e subject to the bounds on T_q(C), T_u(C), T_v(C), T_v'(C) at all
times, pre- and post-actuation included (MODEL.md Sec. 7)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .._validate import as_choice, as_float, as_int
from ..errors import ConvergenceError, InfeasibleError, InvalidParameterError
from ..scenario import GROUPS, Scenario
from .components import Components
from .fixed_tf import FixedTf, stacked_signals
from ..quadrature import trapezoid_weights
from .grid import DEFAULT_SPACING, dense_grid, subdivide
from ..trajectory import GUESS_TOL, check_rest_to_rest
from .provider import InverseProvider, family_constraints, inverse_provider, model_of
from .result import BOUND_TOL, ActiveConstraint, Plan, TfEvaluation, Verification
from .scp import LoopOptions, LoopResult, energy, minimize_energy, minimize_peak
from .search import minimize_objective, smallest_feasible_tf
from .nonlinear_provider import FINE_NODES, NonlinearInverse
from .causal import causal, check_causal_size
from .splines import embed, nested_sizes, smooth_start

Progress = Callable[[TfEvaluation], None]
#: Times the W = 0 search re-evaluates the infeasible end of its bracket from
#: the feasible plan above it (see :func:`plan`).
MAX_RECHECKS = 3


@dataclass(frozen=True)
class PlannerOptions:
    """How the planner searches.

    Attributes:
        spacing: dense-grid spacing [s] (peaks are refined between samples).
        tf_tol: width of the final tf bracket [s] (W = 0).
        tf_guess: first tf tried [s].
        tf_min, tf_max: [s] the search range; no feasible tf below tf_max is
            reported as infeasible.
        search: "brent" (default) or "bisection" inside the bracket.
        weighted_tol: tolerance on tf of the W > 0 search [s]; tf + J_e is
            flat at its minimum (the paper's case with W_q = 20, W_u = 0.3:
            under 3e-3 s more within +-0.05 s of tf = 14.98 s, J_e ~ 14.5 s).
        max_evaluations: tf evaluations per search.
        loop: the fixed-tf sequential convex loop's options.
    """

    spacing: float = DEFAULT_SPACING
    tf_tol: float = 1e-3
    tf_guess: float = 10.0
    tf_min: float = 0.1
    tf_max: float = 600.0
    search: str = "brent"
    weighted_tol: float = 0.05
    max_evaluations: int = 60
    loop: LoopOptions = field(default_factory=LoopOptions)

    def __post_init__(self) -> None:
        for name in ("spacing", "tf_tol", "tf_guess", "tf_min", "tf_max", "weighted_tol"):
            object.__setattr__(self, name, as_float(name, getattr(self, name), positive=True))
        if not self.tf_min < self.tf_max:
            raise InvalidParameterError(f"tf_min must be < tf_max, got {self.tf_min} and {self.tf_max}")
        as_choice("search", self.search, ("brent", "bisection"))
        as_int("max_evaluations", self.max_evaluations, 3, 10_000)
        if not isinstance(self.loop, LoopOptions):
            raise InvalidParameterError(f"loop must be a LoopOptions, got {type(self.loop).__name__}")


def station_floor(scenario: Scenario) -> np.ndarray:
    """(3,) the station's final (x0, y0, th0) [m, m, rad], the same for every trajectory and tf.

    With q back at rest, momentum conservation (6) integrated from rest leaves
    v(t_end) = S_y (yf - y0) = -M_v1^-1 M_y1 (yf - y0) (MODEL.md Sec. 5).
    """
    _, zd = model_of(scenario)
    return np.asarray(zd.S_y) @ scenario.delta


def check_station_floor(scenario: Scenario, comps: Components) -> None:
    """Raise InfeasibleError when a bound on v is below the final station displacement."""
    v_end = station_floor(scenario)
    names = ("x0", "y0", "th0")
    units = ("m", "m", "rad")
    for i in range(3):
        if abs(v_end[i]) > scenario.eps_v[i]:
            where = f"the {scenario.linearize_at}" if isinstance(scenario.linearize_at, str) else "the given tip angles"
            raise InfeasibleError(
                f"eps_v[{i}] (station {names[i]}) = {scenario.eps_v[i]:.6g} {units[i]} is below "
                f"|{names[i]}(t_end)| = {abs(v_end[i]):.6g} {units[i]}, the final station displacement that momentum "
                f"conservation forces for every trajectory and every tf (v(t_end) = -M_v1^-1 M_y1 (yf - y0), zero "
                f"dynamics linearized at {where}): no maneuver time is feasible. Raise eps_v[{i}] above "
                f"{abs(v_end[i]):.6g} {units[i]}."
            )


def _cycloid(n: int) -> np.ndarray:
    c = np.zeros((n, 2))
    c[0] = 1.0
    return c.ravel()


def initial_guess(scenario: Scenario) -> np.ndarray:
    """(2 n,) the cold start of the scenario's family: the cycloid (harmonics) or
    the quintic rest-to-rest profile 10 s^3 - 15 s^4 + 6 s^5 (splines,
    :func:`~.splines.smooth_start`: no steep ends, so that the nonlinear
    inverse converges on it at every size)."""
    if scenario.family == "spline":
        return smooth_start(scenario.n_harmonics, scenario.grading).ravel()
    return _cycloid(scenario.n_harmonics)


def _initial_coeffs(scenario: Scenario, c: np.ndarray | None) -> np.ndarray:
    n = scenario.n_harmonics
    if c is None:
        return initial_guess(scenario)
    try:
        a = np.array(c, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"initial_coeffs must be an ({n}, 2) array of numbers, got {c!r}"[:300]) from None
    if a.shape not in ((n, 2), (2 * n,)):
        raise InvalidParameterError(f"initial_coeffs must have shape ({n}, 2) (n_harmonics = {n}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError("initial_coeffs must be finite")
    A, b = family_constraints(scenario)
    check_rest_to_rest(scenario.family, a.reshape(n, 2), GUESS_TOL, "initial_coeffs")
    # Exactly onto A c = b (the trajectory checks it to 1e-9).
    return a.ravel() + A.T @ np.linalg.solve(A @ A.T, b - A @ a.ravel())


def _initial_bracket(bracket: tuple[float, float], opt: PlannerOptions) -> tuple[float, float]:
    try:
        a, b = (as_float("initial_bracket", x) for x in bracket)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"initial_bracket must be a pair (tf_lo, tf_hi) [s], got {bracket!r}") from None
    if not opt.tf_min <= a <= b <= opt.tf_max:
        raise InvalidParameterError(
            f"initial_bracket must have tf_min = {opt.tf_min:g} <= tf_lo <= tf_hi <= tf_max = {opt.tf_max:g} [s], got {bracket!r}"
        )
    return a, b


def _warm_bracket(evaluate: Callable[[float, str], TfEvaluation], bracket: tuple[float, float],
                  opt: PlannerOptions) -> tuple[float, float]:
    """The start of a warm W = 0 search from a guessed bracket (a, b).

    Evaluates b, then aims each next tf just past the root of r(tf) = 1 that
    r ~ tf^-p predicts from the last evaluation, p = 2 (the scaling the cold
    search brackets with) for the first step and afterwards the secant of
    log r through the last two measured loops (:func:`_secant_exponent`;
    p ~ 1.67 for 20 splines on the paper's case, one loop fewer), on the
    side not yet known, until [infeasible, feasible] is narrower than tf_tol:
    at most 8 evaluations (3 or 4 from a neighbour's bracket). Where r does not change with tf (the peak is a
    bound that tf cannot move, e.g. the station's final angle), it halves or
    doubles tf instead. Returns (tf_guess, tf_min) for
    :func:`smallest_feasible_tf`, which stops at once when the bracket is
    found and otherwise goes on as from a cold guess.
    """
    a, b = bracket
    h = 0.45 * opt.tf_tol
    seen = [evaluate(b, "warm")]

    def ends():
        hi = min((e for e in seen if e.feasible), key=lambda e: e.tf, default=None)
        lo = max((e for e in seen if not e.feasible and (hi is None or e.tf < hi.tf)), key=lambda e: e.tf, default=None)
        return hi, lo

    for _ in range(7):
        hi, lo = ends()
        if hi is not None and lo is not None and hi.tf - lo.tf <= opt.tf_tol:
            break
        last, prev = seen[-1], seen[-2] if len(seen) > 1 else None
        factor = math.sqrt(max(last.r, 1e-12))
        # Only r*(tf) of converged loops tells whether tf moves the peak at all.
        settled = prev is not None and last.status == prev.status == "converged" and \
            math.isfinite(last.r) and math.isfinite(prev.r) and min(last.r, prev.r) > 0
        if settled and prev.tf != last.tf and abs(math.log(last.r / prev.r)) < 0.25 * abs(math.log(last.tf / prev.tf)):
            factor = 0.5 if last.feasible else 2.0  # r does not move with tf: a bound tf cannot change is the peak
        else:
            # The secant of log r*(tf) through the last two measured loops: r ~ tf^-p
            # with the measured p (e.g. 1.67 for 20 splines on the paper's case, not 2),
            # so the next tf lands within ~1e-3 s of the root and the search saves
            # one or two fixed-tf loops, each seconds on the nonlinear inverse.
            k = _secant_exponent(prev, last)
            if k is not None:
                factor = max(last.r, 1e-12) ** (1.0 / k)
        p = last.tf * min(2.0, max(0.5, factor))
        if len(seen) == 1 and last.feasible and a < b and p >= a:
            x = a  # the guessed bracket still holds the predicted root
        elif hi is None:
            x = p + h
        elif lo is None:
            x = p - h
        else:
            x = p + h if p - lo.tf < hi.tf - p else p - h
            if not lo.tf < x < hi.tf:
                x = 0.5 * (lo.tf + hi.tf)
        x = min(opt.tf_max, max(opt.tf_min, x))
        if any(e.tf == x for e in seen):
            break
        seen.append(evaluate(x, "warm"))
    hi, lo = ends()
    if hi is None:
        return max(e.tf for e in seen), opt.tf_min
    return hi.tf, lo.tf if lo is not None else opt.tf_min


def _secant_exponent(prev: TfEvaluation | None, last: TfEvaluation | None) -> float | None:
    """p of r*(tf) ~ tf^-p through two loops that ended on a measured criterion
    ("converged" or "stalled", finite r) at different tf, clipped to [1, 3]
    (around the dynamic signals' 2); None when there are no such two."""
    ok = ("converged", "stalled")
    if prev is None or last is None or prev.status not in ok or last.status not in ok or prev.tf == last.tf:
        return None
    if not (math.isfinite(prev.r) and math.isfinite(last.r) and min(prev.r, last.r) > 0):
        return None
    k = -math.log(last.r / prev.r) / math.log(last.tf / prev.tf)
    return min(3.0, max(1.0, k))


#: Times :func:`_refine` may lengthen tf to hold the bounds on the finer solve.
MAX_REFINEMENTS = 3


def _refine(scenario: Scenario, comps: Components, opt: PlannerOptions, tf: float, c: np.ndarray,
            record: Callable[[float, str, LoopResult, str], TfEvaluation]) -> tuple[float, InverseProvider | None]:
    """The nonlinear plan at tf, checked on the finer solve (FINE_NODES): when
    its peaks there exceed the bounds (by the search solve's discretization
    error, ~1e-4 for 40 splines), the fixed-tf loop runs on the finer solve
    from it until r <= 1, at tf and, if that is not enough, at tf lengthened by
    the r ~ tf^-2 scaling. Returns the refined tf (recorded in the history,
    phase "refine"; the search's plan when it already holds) and the finer
    solve's provider at that tf, which holds the plan's solve for its
    verification (None when the refined tf is not the last one solved)."""
    loop = replace(opt.loop, target=1.0)
    eps = scenario.bounds()
    recorded = tf  # the last tf with a plan in the history
    for k in range(MAX_REFINEMENTS + 1):
        prov = causal(NonlinearInverse(scenario, tf, nodes=FINE_NODES))
        try:
            c_search, c = c, _causal_start(prov, c)  # causal: the equalities met on the finer solve too
        except ConvergenceError:  # (the plan's verification on the finer solve says how far off it is)
            return recorded, None
        prob = FixedTf(prov, comps, opt.spacing, c)
        s = prov.signals(c, subdivide(prob.grid, 4))
        if k == 0 and np.array_equal(c, c_search) and max(float((np.abs(s.values[g]) / eps[g]).max()) for g in GROUPS) <= 1 + BOUND_TOL:
            return tf, prov
        res = minimize_peak(prob, c, loop)
        record(tf, "refine", res, f"the plan on {FINE_NODES} nodes")
        recorded = tf
        if res.r <= 1.0 or k == MAX_REFINEMENTS:
            return tf, prov  # (not holding after the last: the plan's verification says so)
        tf, c = min(opt.tf_max, tf * math.sqrt(res.r) + 0.5 * opt.tf_tol), res.c
    return tf, None


def _causal_start(prov, c: np.ndarray) -> np.ndarray:
    """A start of the fixed-tf loop on the causal equalities of ``prov`` at its tf
    (they depend on tf: a plan at another tf, time-scaled, is moved onto them);
    c itself for a non-causal provider. Raises ConvergenceError (see
    :meth:`~.causal.CausalInverse.onto_constraints`)."""
    onto = getattr(prov, "onto_constraints", None)
    return np.asarray(c, dtype=float).ravel() if onto is None else onto(c)


def _diverged(comps: Components, c0: np.ndarray) -> LoopResult:
    """The result of a start the loop could not begin from: r = inf (not shown feasible)."""
    K = comps.size
    return LoopResult(np.asarray(c0, dtype=float).ravel(), np.inf, np.full(K, np.inf), np.zeros(K), None,
                      "start_diverged", 0, 0, 0, 0.0, [])


def _nonlinear_start(scenario: Scenario, opt: PlannerOptions) -> tuple[np.ndarray, str, tuple[float, float]] | None:
    """(coefficients, their name, initial bracket) of a cold nonlinear search,
    or None to start from the family's default start at ``tf_guess``.

    Splines with a nested smaller family (its knots a subset of this one's,
    :func:`~.splines.nested`): that family's nonlinear plan (planned cold the
    same way), knot-inserted. It is the same trajectory, so it is feasible here
    at its tf*, which therefore bounds this family's tf* from above; the search
    starts there. (Not the linear plan: flown on the nonlinear inverse it
    breaks the bounds by far, e.g. 1.72x for 10 splines, a worse start than
    the default.)
    """
    n = scenario.n_harmonics
    smaller = nested_sizes(n) if scenario.family == "spline" else []
    if not smaller:
        return None
    m = smaller[-1]
    try:
        small = plan(scenario.replace(n_harmonics=m), options=opt, inverse="nonlinear")
    except InfeasibleError:
        return None
    lo = small.tf_bracket[0] if small.tf_bracket is not None else small.tf
    return embed(small.coeffs, n, scenario.grading).ravel(), f"the {m}-spline plan (knot-inserted)", (max(opt.tf_min, lo), small.tf)


def _infeasible_message(scenario: Scenario, comps: Components, opt: PlannerOptions, res: LoopResult, tf: float,
                        history: list[TfEvaluation], inverse: str) -> str:
    """Why no tf up to tf_max was shown feasible: the bound that forces it, and what to try."""
    failed = sorted({e.status for e in history if e.status in ("subproblem_failed", "start_diverged", "row_limit")})
    note = ""
    if failed:
        note = (f" Some fixed-tf loops ended early ({', '.join(failed)}; see Plan.history): those tf were not shown "
                f"feasible, not proven infeasible.")
    if not np.isfinite(res.r):
        return (f"no maneuver time up to tf_max = {opt.tf_max:g} s was shown feasible: at tf = {tf:.6g} s the "
                f"{inverse} stable inverse could not "
                f"follow any start of the family ({scenario.family}, n = {scenario.n_harmonics}). Try a larger tf_max, "
                f"a smaller maneuver or the linear inverse." + note)
    k = _binding(res.ratios)
    return (
        f"no maneuver time up to tf_max = {opt.tf_max:g} s satisfies the bounds: at tf = {tf:.6g} s the best "
        f"trajectory of the family ({scenario.family}, n = {scenario.n_harmonics}) still puts {comps.label(k)} at "
        f"{res.ratios[k]:.4f} of its bound (peak at t = {res.times[k]:.3f} s). Loosen that bound or raise tf_max." + note
    )


#: Ratios within this (relative) of the largest are a tie: a minimax optimum
#: equalizes its binding peaks, and the solver's last digits should not pick
#: which bound a message or result names.
TIE = 1e-6


def _binding(ratios: np.ndarray) -> int:
    """The component with the largest ratio; of a tie (:data:`TIE`), the first in the components' order."""
    ratios = np.asarray(ratios, dtype=float)
    top = float(np.max(ratios))
    return int(np.flatnonzero(ratios >= top - TIE * abs(top))[0])


def _active(comps: Components, ratios: np.ndarray, times: np.ndarray) -> ActiveConstraint:
    k = _binding(ratios)
    return ActiveConstraint(comps.groups[k], int(comps.index[k]), comps.names[k], comps.label(k), float(ratios[k]), float(times[k]))


def energy_cost(scenario: Scenario, tf: float, coeffs: np.ndarray, spacing: float = DEFAULT_SPACING, inverse: str = "linear") -> float:
    """J_e (4) [s] of a trajectory with the scenario's weights, by the trapezoid
    rule on the planner's dense grid over the whole horizon."""
    prov = inverse_provider(scenario, tf, inverse)
    grid = dense_grid(prov, spacing)
    s = prov.signals(np.ravel(coeffs), grid, groups=("q", "u"))
    w = trapezoid_weights(grid)
    return float(w @ (scenario.W_q * np.linalg.norm(s.values["q"], axis=1) + scenario.W_u * np.linalg.norm(s.values["u"], axis=1)))


def _verify(scenario: Scenario, comps: Components, tf: float, c: np.ndarray, spacing: float, inverse: str,
            fine: InverseProvider | None = None):
    # A nonlinear plan is verified on the finer solve it was refined on
    # (``fine``: _refine's provider at tf, which has solved c already).
    if fine is not None:
        prov = fine
    elif inverse == "nonlinear":
        prov = causal(NonlinearInverse(scenario, tf, nodes=FINE_NODES))
    else:
        prov = inverse_provider(scenario, tf, inverse)
    grid = dense_grid(prov, spacing)
    inv = prov.inverse(c, grid)
    t_fine = subdivide(grid, 4)
    _, X_fine, _ = stacked_signals(prov, comps, c, t_fine, False, GROUPS)  # every component, in table order
    values = {g: X_fine[:, comps.columns[g]] for g in GROUPS}
    eps = scenario.bounds()
    peaks = {g: np.abs(getattr(inv, g)).max(axis=0) / eps[g] for g in GROUPS}
    fine_peaks = {g: np.abs(values[g]).max(axis=0) / eps[g] for g in GROUPS}
    ok = all(float(v.max()) <= 1 + BOUND_TOL for d in (peaks, fine_peaks) for v in d.values())
    return inv, Verification(grid.size, t_fine.size, peaks, fine_peaks, ok)


#: The robust planner, registered by flexspace_rs.robustness on import: plan()
#: hands it every scenario with an uncertainty (issue 15).
ROBUST_PLANNER: Callable[..., Plan] | None = None


def plan(
    scenario: Scenario,
    *,
    options: PlannerOptions | None = None,
    progress: Progress | None = None,
    inverse: str = "linear",
    initial_coeffs: np.ndarray | None = None,
    initial_bracket: tuple[float, float] | None = None,
) -> Plan:
    """Plan the fastest (W = 0) or cheapest (W > 0: min tf + J_e) maneuver of a scenario.

    Args:
        scenario: the problem, e.g. ``Scenario.paper()``.
        options: :class:`PlannerOptions` (grid, tolerances, search method).
        progress: called with every :class:`TfEvaluation` as the search runs.
        inverse: "linear" (the closed-form inverse of the linearized zero
            dynamics, the paper's) or "nonlinear" (the exact inverse of the
            nonlinear zero dynamics; see :func:`inverse_provider`).
        initial_coeffs: (n, 2) coefficients of the scenario's family to
            start the first fixed-tf loop from instead of the cycloid
            (harmonics) or the spline ramp (a warm start, e.g. a neighbouring
            scenario's ``Plan.coeffs``; same family and n_harmonics; they must
            satisfy the family's rest-to-rest equalities A c = b to 1e-6).
        initial_bracket: (tf_lo, tf_hi) [s], a guess of the W = 0 search's
            final bracket [infeasible, feasible], e.g. a neighbouring
            scenario's ``Plan.tf_bracket``: the search starts at tf_hi and
            aims at tf* by r ~ tf^-p, p measured (see :func:`_warm_bracket`)
            instead of bracketing from ``options.tf_guess``. The answer is the
            same to ``options.tf_tol``; only the number of evaluations differs.

    Returns:
        a :class:`Plan`; with ``scenario.uncertainty`` set, a
        :class:`~flexspace_rs.robustness.RobustPlan` (bounds tightened
        until its tracking controller holds them on a Monte Carlo of the set).

    Raises:
        InfeasibleError: no tf up to ``options.tf_max`` satisfies the bounds;
            the message names the bound and why.
        InvalidParameterError: bad arguments.
    """
    t_start = time.perf_counter()
    if not isinstance(scenario, Scenario):
        raise InvalidParameterError(f"scenario must be a flexspace_rs.Scenario, got {type(scenario).__name__}")
    if scenario.causal and scenario.uncertainty is not None:
        raise InvalidParameterError("causal plans of a scenario with an uncertainty are not supported yet: set causal = "
                                    "false or remove the uncertainty")
    if scenario.uncertainty is not None and ROBUST_PLANNER is not None:  # issue 15: flexspace_rs/robustness.py
        return ROBUST_PLANNER(scenario, options=options, progress=progress, inverse=inverse)
    opt = PlannerOptions() if options is None else options
    if not isinstance(opt, PlannerOptions):
        raise InvalidParameterError(f"options must be a PlannerOptions, got {type(opt).__name__}")
    if progress is not None and not callable(progress):
        raise InvalidParameterError(f"progress must be None or a callable taking a TfEvaluation, got {progress!r}"[:200])
    if not isinstance(inverse, str):
        raise InvalidParameterError(f"inverse must be \"linear\" or \"nonlinear\", got {inverse!r}"[:200])
    inverse_provider(scenario, 1.0, inverse)  # validates ``inverse`` early
    if scenario.causal:
        check_causal_size(scenario)
        if inverse == "nonlinear" and scenario.weighted:
            raise InvalidParameterError("causal plans with the nonlinear inverse are minimum-time only (W_q = W_u = 0): "
                                        "the energy subproblem does not carry the linearized causal equalities yet")
    comps = Components.of(scenario)
    check_station_floor(scenario, comps)
    # Refuses a grid past its cap, before any work (the non-causal grid: the larger).
    dense_grid(inverse_provider(scenario.replace(causal=False), opt.tf_max, "linear"), opt.spacing)
    c_start = _initial_coeffs(scenario, initial_coeffs)
    start_name = "the given coefficients" if initial_coeffs is not None else "the family's default start"
    bracket0 = None if initial_bracket is None else _initial_bracket(initial_bracket, opt)
    tf_guess0 = min(opt.tf_max, max(opt.tf_min, opt.tf_guess))
    if inverse == "nonlinear" and initial_coeffs is None and initial_bracket is None:
        seed = _nonlinear_start(scenario, opt)
        if seed is not None:
            c_start, start_name, bracket0 = seed
    results: dict[float, tuple[TfEvaluation, LoopResult]] = {}
    history: list[TfEvaluation] = []

    def starts(tf: float, want_feasible: bool) -> list[tuple[str, np.ndarray, Any]]:
        """Where the loop at tf may start, best first: the feasible plan at the
        nearest larger tf (time-scaled: the same coefficients), the nearest plan,
        the plan's start, the family's default start (when the inverse cannot
        follow one, the next is tried); each with the working set of the loop
        that ended there (None for the given starts)."""
        out: list[tuple[str, np.ndarray, Any]] = []
        above = [(t, r) for t, (e, r) in results.items() if e.feasible and t >= tf]
        if above:
            t, r = min(above, key=lambda x: x[0])
            out.append((f"the feasible plan at tf = {t:.6g} s, time-scaled", r.c, r.working_set))
        near = [(t, r) for t, (e, r) in results.items() if (e.feasible or not want_feasible) and np.isfinite(e.r)]
        if near:
            t, r = min(near, key=lambda x: abs(x[0] - tf))
            out.append((f"the plan at tf = {t:.6g} s", r.c, r.working_set))
        out.append((start_name, c_start, None))
        out.append(("the family's default start", initial_guess(scenario), None))
        unique: list[tuple[str, np.ndarray, Any]] = []
        for name, c, ws in out:
            if not any(np.array_equal(c, u) for _, u, _ in unique):
                unique.append((name, c, ws))
        return unique

    def record(tf: float, phase: str, res: LoopResult, start: str) -> TfEvaluation:
        J = res.J_e if res.J_e is not None else 0.0
        k = _binding(res.ratios)
        ev = TfEvaluation(
            tf=tf, r=res.r, feasible=res.r <= 1.0, J_e=J, objective=tf + J, active=comps.label(k), status=res.status,
            phase=phase, iterations=res.iterations, subproblems=res.subproblems, wall_time=res.wall_time, start=start,
        )
        results[tf] = (ev, res)
        history.append(ev)
        if progress is not None:
            progress(ev)
        return ev

    def run(tf: float, phase: str, want_feasible: bool, loop: Callable[[FixedTf, np.ndarray, Any], LoopResult]) -> TfEvaluation:
        prov = inverse_provider(scenario, tf, inverse)
        prob = None
        for name, c0, ws in starts(tf, want_feasible):
            try:
                c0 = _causal_start(prov, c0)
            except ConvergenceError:  # a start the causal equalities cannot be met from: as one the inverse cannot follow
                res = _diverged(comps, c0)
                continue
            prob = prob or FixedTf(prov, comps, opt.spacing, c0)
            res = loop(prob, c0, ws)
            if res.status != "start_diverged":
                break
        return record(tf, phase, res, name)

    def fastest(tf: float, phase: str) -> TfEvaluation:
        return run(tf, phase, False, lambda prob, c0, ws: minimize_peak(prob, c0, opt.loop, ws))

    def fastest_once(tf: float, phase: str) -> TfEvaluation:
        return results[tf][0] if tf in results else fastest(tf, phase)

    tf_guess, tf_floor = (tf_guess0, opt.tf_min) if bracket0 is None else _warm_bracket(fastest_once, bracket0, opt)
    for _ in range(MAX_RECHECKS + 1):
        hi, lo, status = smallest_feasible_tf(
            fastest_once, tf_guess, opt.tf_tol, opt.tf_max, tf_floor, opt.search, opt.max_evaluations
        )
        if hi is None or lo is None or lo.start.startswith("the feasible plan at"):
            break
        # The infeasible end of the bracket was not started from the feasible
        # plan above it: its verdict may be the start's, not the tf's. Start it
        # again from that plan, time-scaled; if feasible, search on below it.
        del results[lo.tf]
        again = fastest(lo.tf, "recheck")
        if not again.feasible:
            break
        tf_guess = lo.tf
    if hi is None:
        raise InfeasibleError(_infeasible_message(scenario, comps, opt, results[lo.tf][1], lo.tf, history, inverse))
    best_tf, fine = hi.tf, None
    if inverse == "nonlinear" and not scenario.weighted:
        best_tf, fine = _refine(scenario, comps, opt, hi.tf, results[hi.tf][1].c, record)
    bracket = (lo.tf, best_tf) if lo is not None else None
    if scenario.weighted:
        fastest_c = results[hi.tf][1].c

        def cheapest(tf: float, phase: str) -> TfEvaluation:
            if tf == hi.tf:
                # At tf*_0 the feasible set has shrunk to (a neighbourhood of
                # width ~tf_tol of) the W = 0 solution itself: take its J_e.
                prob = FixedTf(inverse_provider(scenario, tf, inverse), comps, opt.spacing, fastest_c)
                res = results[hi.tf][1]
                J = energy(prob, prob.affine_dense(fastest_c), prob.other_dense(fastest_c), scenario.W_q, scenario.W_u)
                return record(tf, phase, LoopResult(fastest_c, res.r, res.ratios, res.times, J, res.status, 0, 0, 0, 0.0),
                              "the fastest plan")

            def peak_then_energy(prob: FixedTf, c0: np.ndarray, ws: Any) -> LoopResult:
                start = minimize_peak(prob, c0, opt.loop, ws)
                if start.r > 1.0:
                    return start
                return minimize_energy(prob, start.c, scenario.W_q, scenario.W_u, opt.loop)

            return run(tf, phase, True, peak_then_energy)

        best, st = minimize_objective(cheapest, hi.tf, opt.weighted_tol, opt.tf_max, opt.max_evaluations)
        best_tf = best.tf
        status = st if status == "optimal" else status
    ev, res = results[best_tf]
    c = res.c
    inv, ver = _verify(scenario, comps, best_tf, c, opt.spacing, inverse, fine if fine is not None and fine.tf == best_tf else None)
    peaks = comps.peaks_by_group(res.ratios)
    peak_times = comps.peaks_by_group(res.times)
    J_e = energy_cost(scenario, best_tf, c, opt.spacing, inverse) if scenario.weighted else 0.0
    return Plan(
        scenario=scenario,
        tf=best_tf,
        coeffs=c.reshape(scenario.n_harmonics, 2),
        trajectory=inv.trajectory,
        inverse=inv,
        status=status,
        active=_active(comps, res.ratios, res.times),
        peaks=peaks,
        peak_times=peak_times,
        J_e=J_e,
        objective=best_tf + J_e,
        tf_bracket=bracket,
        history=tuple(history),
        verification=ver,
        wall_time=time.perf_counter() - t_start,
    )
