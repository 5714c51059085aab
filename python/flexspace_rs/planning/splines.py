"""The spline family's coefficients seen from the planner: its knots, a smooth
rest-to-rest start, and the exact embedding of a smaller family in a larger one.

The family (``src/family/spline.rs``): ``y_d,k(t) = y0_k + dy_k sum_j c_jk B_j(t / tf)``
with the n clamped quintic B-splines on the knots
``0 (x6), g(1/S), ..., g((S-1)/S), 1 (x6)``, S = n - 5 spans, g the identity
(uniform knots) or graded toward both ends (:func:`~flexspace_rs.trajectory.spline_knots`,
the argument ``grading`` below).

- :func:`smooth_start`: the coefficients of the quintic rest-to-rest profile
  sigma(s) = 10 s^3 - 15 s^4 + 6 s^5 (a degree-5 polynomial, hence exactly in
  every size's span; sigma, sigma', sigma'' vanish at 0 and sigma - 1 and its
  two derivatives at 1, so the first three coefficients are exactly 0 and the
  last three 1). Its acceleration has no steep ends (unlike the Greville ramp
  of :meth:`Trajectory.spline`, whose ends are one knot span wide), so the
  nonlinear inverse converges on it at every size.
- :func:`knot_insertion`: for S | S', the knots of n = S + 5 are a subset of
  those of n' = S' + 5 (of the same grading: g maps i/S = (i S'/S)/S' alike), and Boehm's knot insertion gives the (n', n) matrix T
  with sum_j c_j B_j = sum_i (T c)_i B'_i exactly: every plan of the smaller
  family is a plan of the larger one, at the same tf, with the same signals.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidParameterError
from ..trajectory import SPLINE_DEGREE as DEGREE
from ..trajectory import spline_greville, spline_knots


def _basis_matrix(n: int, s: np.ndarray, grading: float) -> np.ndarray:
    """(len(s), n) the B-spline values B_j(s)."""
    from scipy.interpolate import BSpline

    return BSpline.design_matrix(np.asarray(s, dtype=float), spline_knots(n, grading), DEGREE).toarray()


def smooth_start(n: int, grading: float = 0.0) -> np.ndarray:
    """(n, 2) coefficients of sigma(s) = 10 s^3 - 15 s^4 + 6 s^5 in the n-spline
    family (both tip angles): interpolation at the Greville abscissae, exact
    because sigma is a quintic polynomial; the rest-to-rest entries exact 0 / 1."""
    g = spline_greville(n, grading)
    c = np.linalg.solve(_basis_matrix(n, g, grading), 10 * g**3 - 15 * g**4 + 6 * g**5)
    c[:3], c[-3:] = 0.0, 1.0
    return np.column_stack([c, c])


def nested(n: int, n_large: int) -> bool:
    """Whether the knots of the n-spline family are a subset of those of n_large
    (their span counts divide), so that :func:`knot_insertion` is exact."""
    return n_large >= n >= DEGREE + 2 and (n_large - DEGREE) % (n - DEGREE) == 0


def knot_insertion(n: int, n_large: int, grading: float = 0.0) -> np.ndarray:
    """(n_large, n) the matrix T of Boehm's knot insertion: the spline with
    coefficients c (n,) equals the one with T c (n_large,) on the larger family.

    Raises InvalidParameterError when the families are not nested (see :func:`nested`).
    """
    if not nested(n, n_large):
        raise InvalidParameterError(
            f"knot insertion needs nested knots: n - 5 must divide n_large - 5 (spans), got n = {n}, n_large = {n_large}"
        )
    t = list(spline_knots(n, grading))
    T = np.eye(n)
    for u in spline_knots(n_large, grading)[DEGREE + 1 : -(DEGREE + 1)]:
        if np.any(np.abs(np.asarray(t) - u) < 1e-12):
            continue
        k = int(np.searchsorted(t, u, side="right")) - 1  # t[k] <= u < t[k + 1]
        m = T.shape[0]
        new = np.zeros((m + 1, n))
        for i in range(m + 1):
            if i <= k - DEGREE:
                new[i] = T[i]
            elif i > k:
                new[i] = T[i - 1]
            else:
                a = (u - t[i]) / (t[i + DEGREE] - t[i])
                new[i] = (1 - a) * T[i - 1] + a * T[i]
        T = new
        t.insert(k + 1, float(u))
    return T


def embed(c: np.ndarray, n_large: int, grading: float = 0.0) -> np.ndarray:
    """(n_large, 2) coefficients c (n, 2) of the n-spline family, knot-inserted
    into the nested larger family of the same knot grading (the same trajectory)."""
    c = np.asarray(c, dtype=float).reshape(-1, 2)
    out = knot_insertion(c.shape[0], n_large, grading) @ c
    out[:3], out[-3:] = 0.0, 1.0  # exact already up to rounding
    return out


def nested_sizes(n: int, smallest: int = 10) -> list[int]:
    """The sizes m < n with ``nested(m, n)`` and m >= ``smallest`` (or the
    smallest nested one below it if none), increasing."""
    below = [m for m in range(DEGREE + 2, n) if nested(m, n)]
    big = [m for m in below if m >= smallest]
    return big if big else below[-1:]
