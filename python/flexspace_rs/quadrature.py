"""The one quadrature rule of the package: the trapezoid rule on samples, as
weights, so that sum_j w_j f(t_j) integrates f (J_e of (4), the norms of
Table 2, a plan's summary)."""

from __future__ import annotations

import numpy as np


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """w (m,) with sum_j w_j f(t_j) the trapezoid rule on the samples t [s]."""
    t = np.asarray(t, dtype=float)
    w = np.zeros(t.size)
    d = np.diff(t)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w
