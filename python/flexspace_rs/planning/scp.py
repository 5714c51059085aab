"""The sequential convex loop at fixed tf.

Each iteration linearizes the torque u (15) around the current iterate c_k
(q, v, v' are affine in c and need no linearization), solves a convex
subproblem inside a box trust region, and accepts the trial point on the TRUE
(nonlinear-u) constraint values, measured on the dense grid and at the refined
peaks between its samples. Inside an iteration, an exchange loop adds to the
working set every sample of q, v, v' the trial point violates, until the
subproblem's solution holds on the whole dense grid.

- :func:`minimize_peak` (W = 0): min over c of r = max |x(t)| / eps over every
  bounded component and time. The scenario is feasible at this tf iff r <= 1.
- :func:`minimize_energy` (W > 0): min J_e (4) s.t. r <= 1, from a feasible start.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .. import _core
from ..errors import ConvergenceError
from ..quadrature import trapezoid_weights
from .fixed_tf import FixedTf, Rows, Survey
from .programs import Quadrature, solve_energy, solve_minimax


@dataclass(frozen=True)
class LoopOptions:
    """Tuning of the sequential convex loop.

    Attributes:
        max_iterations: SCP iterations per tf (a safety cap: the loops stop
            on their measured criteria, ``tol`` and the stall test, long before).
        max_exchanges: exchange rounds per iteration.
        delta0: initial trust-region half-width on the coefficients.
        delta_min: the loop stops when the trust region is smaller.
        eta: accept a trial when it achieves this fraction of the predicted decrease.
        tol: stop when the predicted decrease is below tol (ratio units for
            minimax, relative for J_e).
        energy_tol: stop the J_e loop when the predicted decrease is below
            energy_tol * J_e.
        exchange_tol: relative violation of a continuous peak tolerated by
            the exchange (the true peaks are measured regardless).
        keep: peaks of u above keep * r enter the working set.
        seed: grid peaks of q, v, v' above seed * r start the working set.
        delta_max: largest trust region.
        quadrature_points: about this many samples for J_e's quadrature.
        prune: after an accepted step, the minimax working set keeps only the
            rows at or above prune * r (0: keep every row). The exchange adds
            back any sample a later solution violates, so this only keeps the
            subproblems small (their cost grows like rows x coefficients^2).
        stall_window, stall_tol: the loop stops ("stalled") when its last
            ``stall_window`` accepted steps improved the objective by less than
            ``stall_tol`` of it (an inexact model's floor, e.g. a reused
            nonlinear Jacobian, where the predicted decrease never vanishes).
        stall_gap: :func:`minimize_peak` also stops ("stalled") when those
            steps improved r by less than ``stall_gap`` of |r - 1|: the
            feasibility verdict would not change within 1 / stall_gap such steps.
        max_rows: the loop stops ("row_limit") when its working set grows past
            this many rows (a bound on its work and memory).
        target: :func:`minimize_peak` stops ("target_reached") at the first
            iterate with r <= target (None: minimize r).
        extra_rows: None, or a callable taking the :class:`FixedTf` and
            returning constraints beyond the scenario's bounds (the corner
            models of a robust plan, :mod:`flexspace_rs.robustness`): an
            object with ``rows(c, X_aff, X_other) -> (h, G)`` (rows in the
            units of the working set, linearized at c) and ``ratio(c, X_aff,
            X_other) -> float`` (their true worst |row| at c), both given the
            dense values at c. :func:`minimize_peak` adds the rows to every
            subproblem and counts the ratio in r.
    """

    max_iterations: int = 60
    max_exchanges: int = 12
    delta0: float = 2.0
    delta_min: float = 1e-7
    eta: float = 0.1
    tol: float = 1e-7
    exchange_tol: float = 1e-7
    energy_tol: float = 1e-5
    keep: float = 0.5
    seed: float = 0.3
    delta_max: float = 10.0
    quadrature_points: int = 200
    prune: float = 0.5
    stall_window: int = 3
    stall_tol: float = 1e-6
    stall_gap: float = 0.01
    max_rows: int = 20_000
    target: float | None = None
    extra_rows: Callable[[FixedTf], Any] | None = None


@dataclass
class LoopResult:
    """The outcome of the loop at one tf.

    Attributes:
        c: (2 n,) the final iterate. r: its peak ratio. ratios, times: (K,)
        per component. J_e: the quadrature J_e at c (None for minimax).
        status: what stopped the loop: "converged", "stalled",
            "trust_region_collapsed", "subproblem_failed", "row_limit",
            "iteration_limit" or "start_diverged" (the inverse cannot follow the start).
        iterations: SCP iterations; subproblems: convex solves; rejected: rejected trials.
        trace: (iteration, accepted, r or J_e, predicted, delta, rows) per trial.
        working_set: (tf, t, col) of the final working set of :func:`minimize_peak`
            on an inverse with affine groups (None otherwise): where the loop at
            a neighbouring tf may start its own (``carried``).
    """

    c: np.ndarray
    r: float
    ratios: np.ndarray
    times: np.ndarray
    J_e: float | None
    status: str
    iterations: int
    subproblems: int
    rejected: int
    wall_time: float
    trace: list[tuple] = field(default_factory=list)
    working_set: tuple[float, np.ndarray, np.ndarray] | None = None


def _full_survey(prob: FixedTf, c: np.ndarray, X_aff: np.ndarray, X_other: np.ndarray, floor: float | None) -> Survey:
    """Peaks of every component at c (the affine and the other groups together)."""
    sa = prob.survey(c, X_aff, prob.affine_cols, floor)
    if prob.other_cols.size == 0:
        return sa
    so = prob.survey(c, X_other, prob.other_cols, floor)
    cat = lambda a, b: np.concatenate([a, b])  # noqa: E731
    return Survey(cat(sa.cols, so.cols), cat(sa.ratios, so.ratios), cat(sa.times, so.times),
                  cat(sa.peak_t, so.peak_t), cat(sa.peak_col, so.peak_col), cat(sa.peak_ratio, so.peak_ratio))


def _per_component(prob: FixedTf, s: Survey) -> tuple[np.ndarray, np.ndarray]:
    K = prob.comps.size
    ratios, times = np.zeros(K), np.zeros(K)
    ratios[s.cols], times[s.cols] = s.ratios, s.times
    return ratios, times


def _grid_level(level: float) -> float:
    """The grid value that violates ``level``: above it by more than the LP's rounding."""
    return level * (1 + 1e-9) + 1e-12


def _grid_violations(prob: FixedTf, X: np.ndarray, level: float, floor: float | None = None,
                     cols: np.ndarray | None = None):
    """Grid samples (idx, col) of components ``cols`` (default: the affine ones),
    dense values X (m, len(cols)), at their local peaks above ``level`` (or
    ``floor``), component by component (one core call: ``src/survey.rs``)."""
    cols = prob.affine_cols if cols is None else cols
    thr = _grid_level(level) if floor is None else floor
    idx, k = _core.grid_peaks_of(X / prob.comps.eps[cols], np.full(cols.size, float(thr)))
    return idx, cols[k]


def _add_grid_rows(prob: FixedTf, rows: Rows, c_lin: np.ndarray, idx: np.ndarray, col: np.ndarray) -> int:
    if idx.size == 0:
        return 0
    t, h, G = prob.dense_rows(c_lin, idx, col)
    return rows.add(t, col, h, G)


def _dense_violations(prob: FixedTf, c: np.ndarray, level: float, floor: float | None = None):
    """Grid samples (idx, col) where c violates ``level`` on the affine maps and
    (when set, :meth:`FixedTf.set_model`) on the model of the other groups."""
    idx, col = _grid_violations(prob, prob.affine_dense(c), level, floor)
    Xm = prob.model_dense(c)
    if Xm is None:
        return idx, col
    i2, c2 = _grid_violations(prob, Xm, level, floor, cols=prob.other_cols)
    return np.concatenate([idx, i2]), np.concatenate([col, c2])


def _exchange(prob: FixedTf, rows: Rows, c_lin: np.ndarray, solve, level_of, opt: LoopOptions):
    """Solve; add the samples the solution violates; repeat.

    First on the dense grid (exact rows from the affine maps, and rows of the
    model of the other groups when one is set; no inverse call), then at the
    continuous peaks of the affine groups between its samples (refined by the
    inverse). Returns (solution, affine survey at it with derivatives, number of solves).
    """
    n = 0
    while True:
        sol = solve()
        n += 1
        level = level_of(sol)
        # The grid samples at the level, or the survey when there are none: one core call on the linear inverse.
        rnd = prob.exchange_round(sol.c, _grid_level(level), floor=0.9 * level)
        idx, col, sv = (*_dense_violations(prob, sol.c, level), None) if rnd is None else rnd
        if idx.size and n < opt.max_exchanges and _add_grid_rows(prob, rows, c_lin, idx, col):
            continue
        if sv is None:
            sv = prob.survey(sol.c, prob.affine_dense(sol.c), prob.affine_cols, floor=0.9 * level, derivatives=True)
        bad = sv.above(level * (1 + opt.exchange_tol) + 1e-12)
        if not np.any(bad) or n >= opt.max_exchanges:
            return sol, sv, n
        if prob.add_survey_rows(rows, c_lin, sv, bad, sol.c) == 0:
            return sol, sv, n


def _seed_rows(prob: FixedTf, rows: Rows, c: np.ndarray, floor: float) -> None:
    """Rows at the grid peaks of c above ``floor`` (affine maps, and the model when set)."""
    idx, col = _dense_violations(prob, c, 0.0, floor=floor)
    _add_grid_rows(prob, rows, c, idx, col)


def _carry_rows(prob: FixedTf, rows: Rows, c0: np.ndarray, carried: tuple[float, np.ndarray, np.ndarray]) -> None:
    """Rows at the times of another tf's working set (tf_old, t, col), time-scaled
    to this tf (t in [0, tf_old] by tf / tf_old, as the start c0 is; the tails
    shifted with the ends they hang from), moved to the nearest dense-grid
    sample and linearized at c0. Any row is a true sample of a bound, so the
    loop's optimum does not depend on them: they only spare the exchange the
    rounds that would find them again."""
    tf_old, t, col = carried
    t = np.where(t < 0, t, np.where(t > tf_old, t - tf_old + prob.tf, t * (prob.tf / tf_old)))
    g = prob.grid
    j = np.clip(np.searchsorted(g, t), 1, g.size - 1)
    idx = np.where(t - g[j - 1] < g[j] - t, j - 1, j)
    idx, col = np.unique(np.stack([idx, col]), axis=1)
    aff = prob.affine[col]
    _add_grid_rows(prob, rows, c0, idx[aff], col[aff])
    prob.add_rows(rows, c0, g[idx[~aff]], col[~aff])


def _certified(prob: FixedTf, rows: Rows, c_lin: np.ndarray, sol, delta: float, step: float, r_true: float,
               tol: float) -> bool:
    """Whether a trial ``sol`` is the minimum of the peak ratio r over every c,
    to ``tol``, shown by its own subproblem: when the trust box and every
    linearized (non-affine) row are slack at its solution, the solution also
    minimizes the LP over the exact (affine) rows alone (an LP's optimum keeps
    its value when inactive constraints are dropped). Those rows are true
    samples of the bounds, so no c has r below ``sol.value``; a trial whose
    true r is within ``tol`` of it is optimal to ``tol``, and the subproblem
    the loop would solve next only confirms it. The margins (0.1% of r, of
    delta) keep the solver's complementarity tolerance out of the test."""
    if not prob.affine_cols.size or step > 0.999 * delta:
        return False
    lin = ~prob.affine[rows.col]
    if np.any(np.abs(rows.h[lin] + rows.G[lin] @ (sol.c - c_lin)) > (1 - 1e-3) * sol.value):
        return False
    return r_true - sol.value <= tol * max(1.0, r_true)


def _counters() -> tuple[int, int, str, list[tuple], list[float]]:
    """A loop's counters at its start: (subproblems, rejected trials, status,
    trace of trials, objective after each accepted step)."""
    return 0, 0, "iteration_limit", [], []


def _accepted(f_k: float, f_true: float, f_pred: float, eta: float) -> tuple[bool, float]:
    """The trust-region test of a trial: accepted when its true decrease of the
    objective is at least ``eta`` of the decrease its model predicted. Returns
    (accepted, rho = true / predicted decrease); a first iterate (f_k = inf) is accepted."""
    if not np.isfinite(f_k):
        return True, 1.0
    rho = (f_k - f_true) / max(f_k - f_pred, 1e-300)
    return bool(f_k - f_true >= eta * (f_k - f_pred)), float(rho)


def _radius(delta: float, step: float, accepted: bool, rho: float, shrink: bool, opt: LoopOptions) -> float:
    """The next trust-region half-width: doubled after a good, full step
    (rho > 0.75 at the boundary), halved below the step after a rejection
    whose model (not working set) was wrong (``shrink``), else kept."""
    if accepted:
        return min(2 * delta, opt.delta_max) if rho > 0.75 and step > 0.9 * delta else delta
    return 0.5 * min(delta, step) if shrink else delta


def _stalled(values: list[float], opt: LoopOptions, level: float | None = None) -> bool:
    """Whether the last ``opt.stall_window`` accepted steps together improved
    the objective by less than ``opt.stall_tol`` of it (a measured stall;
    rejected trials shrink the trust region instead, down to ``delta_min``),
    or, with a ``level`` (the peak ratio 1 that decides feasibility), by less
    than ``opt.stall_gap`` of its distance to that level: at that rate the
    verdict r <= 1 would not change within 1 / stall_gap more such steps."""
    w = opt.stall_window
    if len(values) <= w:
        return False
    gain = values[-1 - w] - values[-1]
    floor = opt.stall_tol * max(abs(values[-1]), 1e-12)
    if level is not None:
        floor = max(floor, opt.stall_gap * abs(values[-1] - level))
    return gain <= floor


def _shrinks(added: int, trace: list[tuple]) -> bool:
    """Whether a rejected trial shrinks the trust region: when the model, not
    the working set, was wrong (no rows added), and after two rejections in a
    row whatever their rows (so that the loop ends)."""
    return not added or bool(trace and trace[-1][1] is False)


def _close_trial(trace: list[tuple], best: list[float], entry: tuple, f_k: float, rows: Rows, opt: LoopOptions,
                 level: float | None = None) -> str | None:
    """Record a trial ``entry`` = (iteration, accepted, true, predicted, delta,
    rows); return what stops the loop after it, or None to go on."""
    trace.append(entry)
    if entry[1]:
        best.append(f_k)
        if level is not None and opt.target is not None and f_k <= opt.target:
            return "target_reached"
    if entry[4] < opt.delta_min:
        return "trust_region_collapsed"
    if _stalled(best, opt, level):
        return "stalled"
    if rows.size > opt.max_rows:
        return "row_limit"
    return None


def _result_at(prob: FixedTf, c: np.ndarray, X_other: np.ndarray | None, status: str, it: int, n_sub: int, n_rej: int,
               t_start: float, trace: list) -> LoopResult:
    """The loop's result at c, every component's peak refined (None X_other: evaluated here)."""
    X_other = prob.other_dense(c) if X_other is None else X_other
    final = _full_survey(prob, c, prob.affine_dense(c), X_other, None)
    ratios, times = _per_component(prob, final)
    return LoopResult(c, float(ratios.max()), ratios, times, None, status, it, n_sub, n_rej,
                      time.perf_counter() - t_start, trace)


def _diverged_start(prob: FixedTf, c0: np.ndarray, t_start: float) -> LoopResult:
    """The result of a loop whose start the inverse cannot follow: r = inf (not shown feasible)."""
    K = prob.comps.size
    return LoopResult(c0, np.inf, np.full(K, np.inf), np.zeros(K), None, "start_diverged", 0, 0, 0,
                      time.perf_counter() - t_start, [])


def _trial(prob: FixedTf, c: np.ndarray, sv_aff: Survey, floor: float):
    """A trial point's other (non-affine) groups on the dense grid, their survey
    above ``floor`` and the true peak ratio with the affine survey ``sv_aff``;
    raises ConvergenceError where the inverse cannot follow the trial."""
    X_other = prob.other_dense(c)
    sv_other = None
    if prob.other_cols.size:
        sv_other = prob.survey(c, X_other, prob.other_cols, floor=floor, derivatives=prob.trial_derivatives)
    return X_other, sv_other, max(sv_aff.r, sv_other.r if sv_other else 0.0)


def minimize_peak(prob: FixedTf, c0: np.ndarray, opt: LoopOptions = LoopOptions(),
                  carried: tuple[float, np.ndarray, np.ndarray] | None = None) -> LoopResult:
    """min over c of the peak ratio r(c) = max_k,t |x_k(t; c)| / eps_k at this tf.

    Stops (``LoopResult.status``) when the predicted decrease is below
    ``opt.tol`` or the provider's ``resolution`` ("converged"), when the last ``opt.stall_window`` trials
    improved r by less than ``opt.stall_tol`` ("stalled"), when the trust region
    collapses, when a convex subproblem fails ("subproblem_failed": the best
    iterate so far is returned), or at ``opt.max_iterations``. A start that the
    (nonlinear) inverse cannot follow gives r = inf ("start_diverged"); a trial
    it cannot follow is a rejected step.

    ``carried``: another tf's :attr:`LoopResult.working_set` (the loop whose
    plan, time-scaled, is c0), added to the start's working set (on an inverse
    with affine groups; ignored otherwise).
    """
    t_start = time.perf_counter()
    c0 = np.asarray(c0, dtype=float).ravel()
    rows = Rows(prob.p)
    X0 = prob.affine_dense(c0)
    if prob.affine_cols.size:
        _seed_rows(prob, rows, c0, opt.seed * float(np.max(np.abs(X0) / prob.comps.eps[prob.affine_cols])))
        if carried is not None:
            _carry_rows(prob, rows, c0, carried)
    c_lin, c_k, r_k, X_other_k = c0, None, np.inf, None
    extra = opt.extra_rows(prob) if opt.extra_rows is not None else None
    if prob.affine_cols.size == 0:
        # Nothing exact to start the working set from: start at c0 itself.
        try:
            X_other_k = prob.other_dense(c0)
            s0 = prob.survey(c0, X_other_k, prob.other_cols, floor=0.0, derivatives=True)
            prob.set_model(c0, X_other_k)
        except ConvergenceError:  # the values or their tangents at c0
            return _diverged_start(prob, c0, t_start)
        c_k, r_k = c0, s0.r if extra is None else max(s0.r, extra.ratio(c0, X0, X_other_k))
        prob.add_survey_rows(rows, c0, s0, s0.peak_ratio >= opt.keep * r_k, c0)
        _seed_rows(prob, rows, c0, opt.seed * r_k)
    delta = opt.delta0
    # Converged when the model predicts less than the inverse can resolve.
    tol = max(opt.tol, getattr(prob.provider, "resolution", 0.0))
    n_sub, n_rej, status, trace, best = _counters()
    it = 0
    # The extra rows (robustness.py's corner models), linearized at c_lin (again at every accepted step).
    h_x, G_x = (np.zeros(0), np.zeros((0, prob.p))) if extra is None else \
        extra.rows(c_lin, prob.affine_dense(c_lin), prob.other_dense(c_lin) if X_other_k is None else X_other_k)
    # Causal plans (planning/causal.py): the equalities linearized at c_lin, and
    # each trial moved back onto them before it is surveyed.
    eq_at = getattr(prob.provider, "equalities", None)
    onto = getattr(prob.provider, "onto_constraints", None)
    for it in range(1, opt.max_iterations + 1):
        try:
            eq = prob.eq if eq_at is None else eq_at(c_lin)
            sol, sv_aff, n = _exchange(prob, rows, c_lin, lambda: solve_minimax(np.vstack([rows.G, G_x]), np.concatenate(
                [rows.h, h_x]), c_lin, delta, eq), lambda s: s.value, opt)
        except ConvergenceError:
            status = "subproblem_failed"
            break
        n_sub += n
        r_pred = sol.value
        if c_k is not None and r_k - r_pred <= tol * max(1.0, r_k):
            status = "converged"
            trace.append((it, None, r_k, r_pred, delta, rows.size))
            break
        step = float(np.max(np.abs(sol.c - c_lin)))
        try:
            if onto is not None:
                sol = replace(sol, c=onto(sol.c))
            X_other, sv_other, r_true = _trial(prob, sol.c, sv_aff, opt.keep * r_pred)
        except ConvergenceError:
            # An inverse that cannot follow the step's trajectory (the nonlinear
            # one, far from the last iterate): a rejected step.
            X_other, sv_other, r_true = None, None, np.inf
        if extra is not None and X_other is not None:
            r_true = max(r_true, extra.ratio(sol.c, prob.affine_dense(sol.c), X_other))
        ok, rho = _accepted(r_k, r_true, r_pred, opt.eta)
        if ok and prob.affine_cols.size == 0:
            try:
                prob.set_model(sol.c, X_other)
            except ConvergenceError:  # no tangents at the trial: a rejected step
                ok, sv_other, r_true = False, None, np.inf
        shrink = False
        exact = extra is None and eq_at is None and onto is None
        if ok and exact and _certified(prob, rows, c_lin, sol, delta, step, r_true, tol):
            c_k, r_k, X_other_k = sol.c, r_true, X_other
            status = "converged"
            trace.append((it, True, r_true, r_pred, delta, rows.size))
            break
        if ok:
            prob.relinearize(rows, c_lin, sol.c)
            c_k, r_k, X_other_k = sol.c, r_true, X_other
            if opt.prune > 0:
                rows.select(np.abs(rows.h) >= opt.prune * r_k)
            if sv_other is not None:
                prob.add_survey_rows(rows, c_k, sv_other, sv_other.peak_ratio >= opt.keep * r_k, c_k)
            c_lin = c_k
            if extra is not None:
                h_x, G_x = extra.rows(c_lin, prob.affine_dense(c_lin), X_other_k)
        else:
            n_rej += 1
            added = prob.add_survey_rows(rows, c_lin, sv_other, sv_other.above(r_pred), sol.c) if sv_other else 0
            # A trial worse than the iterate itself (rho < 0): the model, not only
            # its working set, was wrong that far out; re-solving at the same
            # radius with the added rows lands next to the same trial (measured on
            # the nonlinear inverse: each such pair cost one more solve).
            shrink = _shrinks(added, trace) or rho < 0
        delta = _radius(delta, step, ok, rho, shrink, opt)
        stop = _close_trial(trace, best, (it, ok, r_true, r_pred, delta, rows.size), r_k, rows, opt, level=1.0)
        if stop:
            status = stop
            break
    if c_k is None:  # no iterate accepted (a subproblem failed at once): report the start
        c_k = c0
    # Every component's peak at the final iterate, refined.
    res = _result_at(prob, c_k, X_other_k, status, it, n_sub, n_rej, t_start, trace)
    res.r = max(r_k, res.r) if np.isfinite(r_k) else res.r
    if prob.affine_cols.size:
        res.working_set = (prob.tf, rows.t.copy(), rows.col.copy())
    if extra is not None:
        res.r = max(res.r, extra.ratio(c_k, prob.affine_dense(c_k), prob.other_dense(c_k) if X_other_k is None else X_other_k))
    return res


def _quadrature_indices(m: int, points: int) -> tuple[np.ndarray, int]:
    step = max(1, int(np.ceil((m - 1) / max(points - 1, 1))))
    idx = np.arange(0, m, step)
    if idx[-1] != m - 1:
        idx = np.append(idx, m - 1)
    return idx, step


def energy(prob: FixedTf, X_aff: np.ndarray, X_other: np.ndarray, W_q: float, W_u: float) -> float:
    """J_e (4) by the trapezoid rule on the dense grid, from dense values at one c."""
    w = trapezoid_weights(prob.grid)
    q, u = prob.group_values("q", X_aff, X_other), prob.group_values("u", X_aff, X_other)
    return float(w @ (W_q * np.linalg.norm(q, axis=1) + W_u * np.linalg.norm(u, axis=1)))


def minimize_energy(prob: FixedTf, c0: np.ndarray, W_q: float, W_u: float, opt: LoopOptions = LoopOptions()) -> LoopResult:
    """min J_e(c) (4) s.t. r(c) <= 1 at this tf, from a feasible c0 (r(c0) <= 1)."""
    t_start = time.perf_counter()
    level = 1.0 - 1e-7
    idx, _ = _quadrature_indices(prob.grid.size, opt.quadrature_points)
    tq = prob.grid[idx]
    wq = trapezoid_weights(tq)

    def linearized(g: str, c_lin: np.ndarray, W: float) -> tuple[np.ndarray, np.ndarray]:
        """Group g at the quadrature points: values (M, k) and Jacobians (M, k, p) at c_lin."""
        k = prob.comps.columns[g].size
        if W == 0:
            return np.zeros((idx.size, k)), np.zeros((idx.size, k, prob.p))
        if g in prob.affine_groups:
            cols = np.searchsorted(prob.affine_cols, prob.comps.columns[g])
            return prob.affine_dense(c_lin)[idx][:, cols], prob._J_ref[idx][:, cols, :]
        _, V, J = prob.evaluate(c_lin, tq, (g,), derivatives=True)
        return V, J

    def quadrature(c_lin: np.ndarray) -> Quadrature:
        (qv, qj), (uv, uj) = linearized("q", c_lin, W_q), linearized("u", c_lin, W_u)
        return Quadrature(wq, W_q, W_u, qv, qj, uv, uj)

    def J_of(Xa: np.ndarray, Xo: np.ndarray) -> float:
        q, u = prob.group_values("q", Xa, Xo)[idx], prob.group_values("u", Xa, Xo)[idx]
        return Quadrature(wq, W_q, W_u, None, None, None, None).value(q, u)

    c_k = np.asarray(c0, dtype=float).ravel()
    Xa_k, Xo_k = prob.affine_dense(c_k), prob.other_dense(c_k)
    J_k = J_of(Xa_k, Xo_k)
    rows = Rows(prob.p)
    _seed_rows(prob, rows, c_k, opt.keep)
    if prob.other_cols.size:
        so = prob.survey(c_k, Xo_k, prob.other_cols, floor=opt.keep, derivatives=True)
        prob.add_survey_rows(rows, c_k, so, so.peak_ratio >= opt.keep, c_k)
    quad = quadrature(c_k)
    delta = opt.delta0 / 4
    n_sub, n_rej, status, trace, best = _counters()
    it = 0
    for it in range(1, opt.max_iterations + 1):
        try:
            sol, sv_aff, n = _exchange(prob, rows, c_k, lambda: solve_energy(rows.G, rows.h, c_k, delta, quad, level, prob.eq),
                                       lambda s: level, opt)
        except ConvergenceError:
            status = "subproblem_failed"
            break
        n_sub += n
        J_pred = sol.value
        if J_k - J_pred <= opt.energy_tol * max(J_k, 1e-12):
            status = "converged"
            trace.append((it, None, J_k, J_pred, delta, rows.size))
            break
        step = float(np.max(np.abs(sol.c - c_k)))
        try:
            Xo, sv_other, r_true = _trial(prob, sol.c, sv_aff, opt.keep)
            J_true = J_of(prob.affine_dense(sol.c), Xo)
        except ConvergenceError:  # the inverse cannot follow the trial: rejected
            Xo, sv_other, r_true, J_true = None, None, np.inf, np.inf
        ok, rho = _accepted(J_k, J_true, J_pred, opt.eta)
        ok = ok and r_true <= 1.0
        shrink = False
        if ok:
            prob.relinearize(rows, c_k, sol.c)
            c_k, J_k, Xo_k = sol.c, J_true, Xo
            if sv_other is not None:
                prob.add_survey_rows(rows, c_k, sv_other, sv_other.peak_ratio >= opt.keep, c_k)
            quad = quadrature(c_k)
        else:
            n_rej += 1
            added = prob.add_survey_rows(rows, c_k, sv_other, sv_other.above(level), sol.c) if sv_other else 0
            shrink = _shrinks(added, trace)
        delta = _radius(delta, step, ok, rho, shrink, opt)
        stop = _close_trial(trace, best, (it, ok, J_true, J_pred, delta, rows.size), J_k, rows, opt)
        if stop:
            status = stop
            break
    final = _full_survey(prob, c_k, prob.affine_dense(c_k), Xo_k, None)
    ratios, times = _per_component(prob, final)
    J_dense = energy(prob, prob.affine_dense(c_k), Xo_k, W_q, W_u)
    return LoopResult(c_k, float(ratios.max()), ratios, times, J_dense, status, it, n_sub, n_rej,
                      time.perf_counter() - t_start, trace)
