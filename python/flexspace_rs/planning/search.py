"""The one-dimensional searches over the maneuver time tf.

W = 0 (the paper's case): the smallest feasible tf. With r*(tf) the smallest
peak ratio reachable at tf (:func:`scp.minimize_peak`), tf is feasible iff
r*(tf) <= 1. The search first brackets the root of g(tf) = r*(tf) - 1 (steps
guided by r ~ 1 / tf^2, the scaling of the dynamic signals), then shrinks the
bracket [infeasible, feasible] until it is narrower than ``tol`` (1e-3 s), by
bisection or, by default, by Brent's method (scipy's ``brentq``: a bracketing
method like bisection, whose bracket also shrinks to zero, but superlinearly),
finished by bisection if it stops early.
The result is the feasible end of the final bracket.

W > 0: the minimum of F(tf) = tf + J_e*(tf) over tf >= tf*_0 (the W = 0
optimum, below which nothing is feasible), with J_e*(tf) the smallest J_e at tf
(:func:`scp.minimize_energy`). The search brackets a minimum by expanding
steps from tf*_0 (5% of tf*_0, growing by the golden ratio until F rises), then
shrinks the bracket by golden-section search to ``tol`` (the objective has a
kink where the bound limiting J_e*(tf) lets go, so parabolic steps mislead);
the answer is the best tf evaluated.
It finds the global minimum when F is unimodal on the bracket (tf increases
linearly while J_e*(tf) decreases, the usual shape).
"""

from __future__ import annotations

import math
from typing import Callable, Protocol

import numpy as np

from ..errors import ConvergenceError

GOLDEN = (1 + math.sqrt(5)) / 2
#: Peak ratios above this enter Brent's interpolation as this (e.g. r = inf, a
#: tf whose fixed-tf loop could not start).
R_CAP = 4.0


class Evaluation(Protocol):
    tf: float
    r: float
    feasible: bool
    objective: float


def smallest_feasible_tf(
    evaluate: Callable[[float, str], Evaluation],
    tf_guess: float,
    tol: float,
    tf_max: float,
    tf_min: float,
    method: str = "brent",
    max_evaluations: int = 60,
) -> tuple[Evaluation | None, Evaluation | None, str]:
    """Bracket and shrink [last infeasible, first feasible] in tf.

    Args:
        evaluate: (tf [s], phase name) -> an evaluation with ``r`` and ``feasible``.
        tf_guess: first tf [s]; tol: final bracket width [s].
        tf_max, tf_min: [s] the search gives up beyond these.
        method: "brent" or "bisection".

    Returns:
        (feasible end or None if none found up to tf_max, infeasible end or
        None if feasible down to tf_min, status "optimal" or "evaluation_limit").
    """
    n = 0

    def ev(tf: float, phase: str) -> Evaluation:
        nonlocal n
        n += 1
        return evaluate(tf, phase)

    e = ev(tf_guess, "bracket")
    lo = hi = None
    if e.feasible:
        hi = e
        while lo is None:
            if hi.tf <= tf_min:
                return hi, None, "optimal"
            tf = max(tf_min, hi.tf * min(0.9, max(0.5, 0.98 * math.sqrt(max(hi.r, 1e-12)))))
            e = ev(tf, "bracket")
            if e.feasible:
                hi = e
            else:
                lo = e
    else:
        lo = e
        while hi is None:
            if lo.tf >= tf_max or n >= max_evaluations:
                return None, lo, "optimal"
            tf = min(tf_max, lo.tf * min(2.0, max(1.05, 1.02 * math.sqrt(lo.r))))
            e = ev(tf, "bracket")
            if e.feasible:
                hi = e
            else:
                lo = e
    a, b = lo, hi
    if method == "brent":
        from scipy.optimize import brentq

        seen = [a, b]

        def g(tf: float) -> float:
            # A loop that could not start (r = inf) counts as r = R_CAP: only the
            # sign matters to the bracket, and the interpolation stays finite.
            if tf == a.tf or tf == b.tf:
                return min((a if tf == a.tf else b).r, R_CAP) - 1.0
            if n >= max_evaluations:
                raise _Stop
            e = ev(tf, "brent")
            seen.append(e)
            return min(e.r, R_CAP) - 1.0

        try:
            brentq(g, a.tf, b.tf, xtol=tol, rtol=4 * np.finfo(float).eps, maxiter=max_evaluations)
        except _Stop:
            pass
        feasible = [e for e in seen if e.feasible]
        b = min(feasible, key=lambda e: e.tf)
        below = [e for e in seen if not e.feasible and e.tf < b.tf]
        a = max(below, key=lambda e: e.tf)
        method = "bisection"  # finish by bisection if Brent stopped early
    while b.tf - a.tf > tol:
        if n >= max_evaluations:
            return b, a, "evaluation_limit"
        e = ev(0.5 * (a.tf + b.tf), "bisection")
        if e.feasible:
            b = e
        else:
            a = e
    return b, a, "optimal"


class _Stop(Exception):
    pass


def minimize_objective(
    evaluate: Callable[[float, str], Evaluation],
    tf_lo: float,
    tol: float,
    tf_max: float,
    max_evaluations: int = 40,
) -> tuple[Evaluation, str]:
    """The tf >= tf_lo with the smallest objective tf + J_e*(tf) (see the module doc).

    Bracketing by growing steps, then golden-section search until the bracket
    is narrower than 2 tol. (Parabolic steps would mislead: the objective has
    a kink where the bound that limits J_e*(tf) lets go.)
    """
    seen: list[Evaluation] = []

    def F(tf: float) -> float:
        for e in seen:
            if abs(e.tf - tf) <= 1e-9 * tf:
                break
        else:
            e = evaluate(tf, "weighted")
            seen.append(e)
        return e.objective if e.feasible else math.inf

    xs, fs = [tf_lo], [F(tf_lo)]
    step = 0.05 * tf_lo
    while len(seen) < max_evaluations:
        x = min(tf_max, xs[-1] + step)
        if x <= xs[-1]:
            break
        xs.append(x)
        fs.append(F(x))
        step *= GOLDEN
        if fs[-1] >= fs[-2]:
            break
    k = min(range(len(xs)), key=lambda i: fs[i])
    a, b, c = xs[max(k - 1, 0)], xs[k], xs[min(k + 1, len(xs) - 1)]
    fb = fs[k]
    status = "optimal"
    while c - a > 2 * tol:
        if len(seen) >= max_evaluations:
            status = "evaluation_limit"
            break
        # Golden-section step into the larger side of the bracket.
        x = b + (1 - 1 / GOLDEN) * (c - b) if c - b >= b - a else b - (1 - 1 / GOLDEN) * (b - a)
        fx = F(x)
        if fx < fb:
            if x < b:
                c = b
            else:
                a = b
            b, fb = x, fx
        elif x < b:
            a = x
        else:
            c = x
    feasible = [e for e in seen if e.feasible]
    if not feasible:
        raise ConvergenceError(f"no feasible evaluation in the weighted search from tf = {tf_lo:.6g} s")
    return min(feasible, key=lambda e: e.objective), status
