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
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConvergenceError
from ..quadrature import trapezoid_weights
from .fixed_tf import FixedTf, Rows, Survey
from .grid import local_peaks
from .programs import Quadrature, solve_energy, solve_minimax


@dataclass(frozen=True)
class LoopOptions:
    """Tuning of the sequential convex loop.

    Attributes:
        max_iterations: SCP iterations per tf.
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
    """

    max_iterations: int = 30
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


@dataclass
class LoopResult:
    """The outcome of the loop at one tf.

    Attributes:
        c: (2 n,) the final iterate. r: its peak ratio. ratios, times: (K,)
        per component. J_e: the quadrature J_e at c (None for minimax).
        status: "converged", "iteration_limit" or "trust_region_collapsed".
        iterations: SCP iterations; subproblems: convex solves; rejected: rejected trials.
        trace: (iteration, accepted, r or J_e, predicted, delta, rows) per trial.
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


def _grid_violations(prob: FixedTf, X: np.ndarray, level: float, floor: float | None = None, halo: int = 0):
    """Grid samples (idx, col) of the affine components at their local peaks above
    ``level`` (or ``floor``), each with ``halo`` neighbours on both sides."""
    eps = prob.comps.eps[prob.affine_cols]
    R = X / eps
    thr = level * (1 + 1e-9) + 1e-12 if floor is None else floor
    idx, col = [], []
    m = prob.grid.size
    for k in range(R.shape[1]):
        pk = local_peaks(R[:, k], thr)
        if pk.size == 0:
            continue
        around = np.unique(np.clip(pk[:, None] + np.arange(-halo, halo + 1)[None, :], 0, m - 1))
        idx.append(around)
        col.append(np.full(around.size, prob.affine_cols[k]))
    if not idx:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    return np.concatenate(idx), np.concatenate(col)


def _add_grid_rows(prob: FixedTf, rows: Rows, c_lin: np.ndarray, idx: np.ndarray, col: np.ndarray) -> int:
    if idx.size == 0:
        return 0
    t, h, G = prob.dense_rows(c_lin, idx, col)
    return rows.add(t, col, h, G)


def _exchange(prob: FixedTf, rows: Rows, c_lin: np.ndarray, solve, level_of, opt: LoopOptions):
    """Solve; add the affine samples the solution violates; repeat.

    First on the dense grid (exact rows from the affine maps, no inverse call),
    then at the continuous peaks between its samples (refined by the inverse).
    Returns (solution, affine survey at it with derivatives, number of solves).
    """
    n = 0
    while True:
        sol = solve()
        n += 1
        level = level_of(sol)
        X = prob.affine_dense(sol.c)
        idx, col = _grid_violations(prob, X, level)
        if idx.size and n < opt.max_exchanges and _add_grid_rows(prob, rows, c_lin, idx, col):
            continue
        sv = prob.survey(sol.c, X, prob.affine_cols, floor=0.9 * level, derivatives=True)
        bad = sv.above(level * (1 + opt.exchange_tol) + 1e-12)
        if not np.any(bad) or n >= opt.max_exchanges:
            return sol, sv, n
        if prob.add_survey_rows(rows, c_lin, sv, bad, sol.c) == 0:
            return sol, sv, n


def _seed_rows(prob: FixedTf, rows: Rows, c: np.ndarray, floor: float) -> None:
    """Rows at the grid peaks of the affine components of c above ``floor``, with neighbours."""
    idx, col = _grid_violations(prob, prob.affine_dense(c), 0.0, floor=floor)
    _add_grid_rows(prob, rows, c, idx, col)


def minimize_peak(prob: FixedTf, c0: np.ndarray, opt: LoopOptions = LoopOptions()) -> LoopResult:
    """min over c of the peak ratio r(c) = max_k,t |x_k(t; c)| / eps_k at this tf."""
    t_start = time.perf_counter()
    c0 = np.asarray(c0, dtype=float).ravel()
    rows = Rows(prob.p)
    X0 = prob.affine_dense(c0)
    if prob.affine_cols.size:
        _seed_rows(prob, rows, c0, opt.seed * float(np.max(np.abs(X0) / prob.comps.eps[prob.affine_cols])))
    c_lin, c_k, r_k, X_other_k = c0, None, np.inf, None
    if prob.affine_cols.size == 0:
        # Nothing exact to start the working set from: start at c0 itself.
        X_other_k = prob.other_dense(c0)
        s0 = prob.survey(c0, X_other_k, prob.other_cols, floor=0.0, derivatives=True)
        c_k, r_k = c0, s0.r
        prob.add_survey_rows(rows, c0, s0, s0.peak_ratio >= opt.keep * r_k, c0)
    delta = opt.delta0
    n_sub = n_rej = 0
    status = "iteration_limit"
    trace = []
    it = 0
    for it in range(1, opt.max_iterations + 1):
        sol, sv_aff, n = _exchange(prob, rows, c_lin, lambda: solve_minimax(rows.G, rows.h, c_lin, delta, prob.eq),
                                   lambda s: s.value, opt)
        n_sub += n
        r_pred = sol.value
        if c_k is not None and r_k - r_pred <= opt.tol * max(1.0, r_k):
            status = "converged"
            trace.append((it, None, r_k, r_pred, delta, rows.size))
            break
        step = float(np.max(np.abs(sol.c - c_lin)))
        try:
            X_other = prob.other_dense(sol.c)
            sv_other = None
            if prob.other_cols.size:
                sv_other = prob.survey(sol.c, X_other, prob.other_cols, floor=opt.keep * r_pred, derivatives=True)
        except ConvergenceError:
            # An inverse that cannot follow the step's trajectory (the nonlinear
            # one, far from the last iterate): reject the step and shrink.
            if c_k is None:
                raise
            n_rej += 1
            delta = 0.5 * min(delta, step)
            trace.append((it, False, np.inf, r_pred, delta, rows.size))
            if delta < opt.delta_min:
                status = "trust_region_collapsed"
                break
            continue
        r_true = max(sv_aff.r, sv_other.r if sv_other else 0.0)
        if c_k is None or r_k - r_true >= opt.eta * (r_k - r_pred):
            rho = 1.0 if c_k is None else (r_k - r_true) / max(r_k - r_pred, 1e-300)
            prob.relinearize(rows, c_lin, sol.c)
            c_k, r_k, X_other_k = sol.c, r_true, X_other
            if opt.prune > 0:
                rows.select(np.abs(rows.h) >= opt.prune * r_k)
            if sv_other is not None:
                prob.add_survey_rows(rows, c_k, sv_other, sv_other.peak_ratio >= opt.keep * r_k, c_k)
            c_lin = c_k
            if rho > 0.75 and step > 0.9 * delta:
                delta = min(2 * delta, opt.delta_max)
            trace.append((it, True, r_true, r_pred, delta, rows.size))
        else:
            n_rej += 1
            added = prob.add_survey_rows(rows, c_lin, sv_other, sv_other.above(r_pred), sol.c) if sv_other else 0
            if not added:  # the model, not the working set, was wrong: shrink
                delta = 0.5 * min(delta, step)
            trace.append((it, False, r_true, r_pred, delta, rows.size))
            if delta < opt.delta_min:
                status = "trust_region_collapsed"
                break
    # Every component's peak at the final iterate, refined.
    final = _full_survey(prob, c_k, prob.affine_dense(c_k), X_other_k, None)
    ratios, times = _per_component(prob, final)
    r = max(r_k, float(ratios.max()))
    return LoopResult(c_k, r, ratios, times, None, status, it, n_sub, n_rej, time.perf_counter() - t_start, trace)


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
    n_sub = n_rej = 0
    status = "iteration_limit"
    trace = []
    it = 0
    for it in range(1, opt.max_iterations + 1):
        sol, sv_aff, n = _exchange(prob, rows, c_k, lambda: solve_energy(rows.G, rows.h, c_k, delta, quad, level, prob.eq),
                                   lambda s: level, opt)
        n_sub += n
        J_pred = sol.value
        if J_k - J_pred <= opt.energy_tol * max(J_k, 1e-12):
            status = "converged"
            trace.append((it, None, J_k, J_pred, delta, rows.size))
            break
        Xo = prob.other_dense(sol.c)
        sv_other = None
        if prob.other_cols.size:
            sv_other = prob.survey(sol.c, Xo, prob.other_cols, floor=opt.keep, derivatives=True)
        r_true = max(sv_aff.r, sv_other.r if sv_other else 0.0)
        J_true = J_of(prob.affine_dense(sol.c), Xo)
        step = float(np.max(np.abs(sol.c - c_k)))
        if r_true <= 1.0 and J_k - J_true >= opt.eta * (J_k - J_pred):
            rho = (J_k - J_true) / max(J_k - J_pred, 1e-300)
            prob.relinearize(rows, c_k, sol.c)
            c_k, J_k, Xo_k = sol.c, J_true, Xo
            if sv_other is not None:
                prob.add_survey_rows(rows, c_k, sv_other, sv_other.peak_ratio >= opt.keep, c_k)
            quad = quadrature(c_k)
            if rho > 0.75 and step > 0.9 * delta:
                delta = min(2 * delta, opt.delta_max)
            trace.append((it, True, J_true, J_pred, delta, rows.size))
        else:
            n_rej += 1
            added = prob.add_survey_rows(rows, c_k, sv_other, sv_other.above(level), sol.c) if sv_other else 0
            if not added:  # the model, not the working set, was wrong: shrink
                delta = 0.5 * min(delta, step)
            trace.append((it, False, J_true, J_pred, delta, rows.size))
            if delta < opt.delta_min:
                status = "trust_region_collapsed"
                break
    final = _full_survey(prob, c_k, prob.affine_dense(c_k), Xo_k, None)
    ratios, times = _per_component(prob, final)
    J_dense = energy(prob, prob.affine_dense(c_k), Xo_k, W_q, W_u)
    return LoopResult(c_k, float(ratios.max()), ratios, times, J_dense, status, it, n_sub, n_rej,
                      time.perf_counter() - t_start, trace)
