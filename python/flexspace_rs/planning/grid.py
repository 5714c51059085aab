"""Time grids for the "for all t" bounds, and the peaks on them.

A bound that must hold at all times is a semi-infinite constraint. The planner
keeps only the samples that matter: the local peaks of each bounded component
on a dense grid, each moved to the true (continuous) local maximum by a few
steps of parabolic interpolation, plus any sample an iterate violates.
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import numpy as np

from ..errors import InvalidParameterError

#: Default spacing of the dense grid [s]; the peaks are refined between its samples.
DEFAULT_SPACING = 0.01
#: At most this many intervals in the middle of [0, tf] (long maneuvers get a
#: coarser middle; the edges, where the fast tail dynamics act, keep the spacing).
MAX_MIDDLE_INTERVALS = 3000
#: The planner refuses a dense grid of more samples than this (estimated from
#: the horizon and the spacing before anything is allocated): the affine maps
#: hold (samples x components x coefficients) numbers, ~1 GB at the cap.
MAX_GRID_POINTS = 100_000


#: Samples per period of the fastest tail mode still alive (the floor is ``spacing``).
SAMPLES_PER_PERIOD = 20
#: A tail mode is dead once decayed by this factor (ln(1e6) of its e-foldings).
TAIL_E_FOLDINGS = math.log(1e6)


def _segment(a: float, b: float, h: float, min_intervals: int = 4) -> np.ndarray:
    if not b > a:
        return np.array([a])
    n = max(min_intervals, math.ceil((b - a) / h - 1e-9))
    return np.linspace(a, b, n + 1)


def _tail_segments(length: float, spacing: float, modes: np.ndarray | None) -> tuple[tuple[float, float, float, int], ...]:
    """The pieces (a, b, h, min_intervals) of :func:`tail_offsets`, without allocating them."""
    if length <= 0:
        return ()
    if modes is None or np.size(modes) == 0:
        return ((0.0, length, spacing, 4),)
    lam = np.ascontiguousarray(modes, dtype=complex).ravel()
    # The same tail (a scenario's, at every tf of its search) is asked for
    # four times per fixed-tf problem: its pieces are kept.
    return _graded_segments(float(length), float(spacing), lam.tobytes())


@functools.lru_cache(maxsize=64)
def _graded_segments(length: float, spacing: float, modes: bytes) -> tuple[tuple[float, float, float, int], ...]:
    lam = np.frombuffer(modes, dtype=complex)
    rate = np.maximum(np.abs(lam.real), 1e-300)
    alive_until = np.minimum(TAIL_E_FOLDINGS / rate, length)
    freq = np.abs(lam.imag)
    oscillates = freq > 1e-12 * np.abs(lam)
    need = 1.0 / (4 * rate)
    need[oscillates] = 2 * math.pi / (SAMPLES_PER_PERIOD * freq[oscillates])
    cuts = np.unique(np.concatenate([[0.0, length], alive_until]))
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        alive = alive_until > a
        h = max(spacing, float(need[alive].min())) if np.any(alive) else max(spacing, (b - a) / 8)
        out.append((float(a), float(b), h, 1))
    return tuple(out)


def _intervals(a: float, b: float, h: float, min_intervals: int) -> int:
    return max(min_intervals, math.ceil((b - a) / h - 1e-9)) if b > a else 0


def tail_offsets(length: float, spacing: float, modes: np.ndarray | None) -> np.ndarray:
    """Offsets 0 .. length [s] into a pre- or post-actuation tail, graded by its modes.

    A tail is a free response of the linear zero dynamics, a sum of modes
    e^(lambda tau). Mode k needs samples every 2 pi / (SAMPLES_PER_PERIOD |Im lambda_k|)
    (or 1 / (4 |Re lambda_k|) if real) until it has decayed by 1e-6, at
    tau = TAIL_E_FOLDINGS / |Re lambda_k|; never finer than ``spacing``. Short,
    fast tails (the paper's: about 1.5 s) are sampled at ``spacing`` throughout;
    long, slowly decaying ones get coarser as their fast modes die out.

    Args:
        modes: (k,) complex eigenvalues driving the tail (None: uniform ``spacing``).
    """
    if length <= 0:
        return np.array([0.0])
    if modes is None or np.size(modes) == 0:
        return _segment(0.0, length, spacing)
    parts = [np.array([0.0])]
    for a, b, h, k in _tail_segments(length, spacing, modes):
        parts.append(_segment(a, b, h, min_intervals=k)[1:])
    return np.concatenate(parts)


def constraint_grid(
    horizon: tuple[float, float],
    tf: float,
    spacing: float = DEFAULT_SPACING,
    edge: float = 2.0,
    tail_modes: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """The dense grid over the whole horizon [s], with 0 and tf among its samples.

    Args:
        horizon: (t_start, t_end) [s], t_start <= 0 < tf <= t_end.
        tf: maneuver time [s].
        spacing: sample spacing [s] within ``edge`` of 0 and tf, and the finest anywhere.
        edge: [s] width near 0 and tf kept at ``spacing`` (the fast tail modes act there).
        tail_modes: (pre, post) eigenvalues driving each tail (see :func:`tail_offsets`);
            None samples the tails at ``spacing``.
    """
    t0, t1 = horizon
    e = min(edge, tf / 3)
    h_mid = max(spacing, (tf - 2 * e) / MAX_MIDDLE_INTERVALS)
    check_grid_size(horizon, tf, spacing, edge, tail_modes)
    pre_modes, post_modes = tail_modes if tail_modes is not None else (None, None)
    parts = [
        (-tail_offsets(-t0, spacing, pre_modes))[::-1],
        _segment(0.0, e, spacing),
        _segment(e, tf - e, h_mid),
        _segment(tf - e, tf, spacing),
        tf + tail_offsets(t1 - tf, spacing, post_modes),
    ]
    parts[0][-1] = 0.0  # not -0.0
    return np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])


def grid_size(horizon: tuple[float, float], tf: float, spacing: float = DEFAULT_SPACING, edge: float = 2.0,
              tail_modes: tuple[np.ndarray, np.ndarray] | None = None) -> int:
    """The number of samples :func:`constraint_grid` makes, counted without allocating them."""
    t0, t1 = horizon
    e = min(edge, tf / 3)
    h_mid = max(spacing, (tf - 2 * e) / MAX_MIDDLE_INTERVALS)
    pre_modes, post_modes = tail_modes if tail_modes is not None else (None, None)
    n = 1 + _intervals(0.0, e, spacing, 4) + _intervals(e, tf - e, h_mid, 4) + _intervals(tf - e, tf, spacing, 4)
    for length, modes in ((-t0, pre_modes), (t1 - tf, post_modes)):
        n += sum(_intervals(a, b, h, k) for a, b, h, k in _tail_segments(length, spacing, modes))
    return int(n)


def check_grid_size(horizon: tuple[float, float], tf: float, spacing: float = DEFAULT_SPACING, edge: float = 2.0,
                    tail_modes: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Raise InvalidParameterError (naming ``spacing``, the size and the cap)
    when the dense grid would have more than :data:`MAX_GRID_POINTS` samples."""
    n = grid_size(horizon, tf, spacing, edge, tail_modes)
    if n > MAX_GRID_POINTS:
        t0, t1 = horizon
        raise InvalidParameterError(
            f"spacing = {spacing:g} s would make a dense grid of {n:,} samples over the horizon [{t0:.4g}, {t1:.4g}] s "
            f"(pre-actuation {-t0:.4g} s, tf = {tf:.4g} s, post-actuation {t1 - tf:.4g} s), past the planner's cap of "
            f"{MAX_GRID_POINTS:,} samples: use a larger spacing, or (long tails: slowly decaying zero dynamics) a "
            f"stiffer or more damped arm"
        )


def dense_grid(provider, spacing: float = DEFAULT_SPACING) -> np.ndarray:
    """The constraint grid of a provider at its tf (its horizon and, if it has them, its tail modes)."""
    return constraint_grid(provider.horizon, provider.tf, spacing, tail_modes=getattr(provider, "tail_modes", None))


def subdivide(t: np.ndarray, factor: int = 4) -> np.ndarray:
    """Every interval of t split into ``factor`` equal parts (a grid ``factor`` times finer)."""
    t = np.asarray(t, dtype=float)
    frac = np.arange(factor) / factor
    inner = (t[:-1, None] + np.diff(t)[:, None] * frac[None, :]).ravel()
    return np.append(inner, t[-1])


def local_peaks(x: np.ndarray, floor: float) -> np.ndarray:
    """Indices of the local maxima of |x| (m,) that reach ``floor`` (> 0), endpoints included."""
    a = np.abs(x)
    m = a.size
    if m == 1:
        return np.array([0]) if a[0] >= floor else np.array([], dtype=int)
    left = np.empty(m, dtype=bool)
    right = np.empty(m, dtype=bool)
    left[0], right[-1] = True, True
    left[1:] = a[1:] >= a[:-1]
    right[:-1] = a[:-1] > a[1:]
    right[:-1] |= (a[:-1] == a[1:]) & (a[:-1] > 0)
    return np.flatnonzero(left & right & (a >= floor))


def parabola_vertex(ta: np.ndarray, tb: np.ndarray, tc: np.ndarray, fa: np.ndarray, fb: np.ndarray, fc: np.ndarray) -> np.ndarray:
    """Abscissa of the vertex of the parabola through three points (vectorized), clipped to [ta, tc]."""
    p = (tb - ta) ** 2 * (fb - fc) - (tb - tc) ** 2 * (fb - fa)
    q = (tb - ta) * (fb - fc) - (tb - tc) * (fb - fa)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = tb - 0.5 * p / q
    x = np.where(np.isfinite(x), x, tb)
    return np.clip(x, ta, tc)


def refine_peaks(
    t: np.ndarray,
    index: np.ndarray,
    f_grid: np.ndarray,
    evaluate: Callable[[np.ndarray, np.ndarray], np.ndarray],
    rounds: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """Move grid peaks to the continuous local maxima of a signal.

    Args:
        t: (m,) the grid [s].
        index: (P,) grid indices of peaks (interior ones are refined; peaks at
            the grid's ends stay where they are).
        f_grid: (P, 3) the signal at t[index-1], t[index], t[index+1], each
            peak's own signal (signed so that the peak is a maximum).
        evaluate: (times (L,), peaks (L,) indices into ``index``) -> values (L,)
            of each of those peaks' own signal at those times.
        rounds: parabolic steps; each shrinks the bracket around the maximum.

    Returns:
        (times (P,), values (P,)): the best point found for each peak.
    """
    index = np.asarray(index)
    interior = (index > 0) & (index < t.size - 1)
    tb = t[index].astype(float)
    fb = f_grid[:, 1].copy()
    if not np.any(interior):
        return tb, fb
    ii = np.flatnonzero(interior)
    a, b, c = t[index[ii] - 1], t[index[ii]].astype(float), t[index[ii] + 1]
    fa, fbb, fc = f_grid[ii, 0], f_grid[ii, 1].copy(), f_grid[ii, 2]
    live = np.ones(ii.size, dtype=bool)
    for _ in range(rounds):
        x = parabola_vertex(a, b, c, fa, fbb, fc)
        step_ok = np.abs(x - b) > 1e-12 * np.maximum(1.0, np.abs(b))
        live &= step_ok
        if not np.any(live):
            break
        k = np.flatnonzero(live)
        fx = np.asarray(evaluate(x[k], ii[k]), dtype=float)
        xk, bk = x[k], b[k]
        better = fx > fbb[k]
        left = xk < bk
        # New bracket (a, b, c) with b the best point so far.
        na, nb, nc = a[k].copy(), b[k].copy(), c[k].copy()
        nfa, nfb, nfc = fa[k].copy(), fbb[k].copy(), fc[k].copy()
        m1 = better & left  # (a, x, b)
        nc[m1], nfc[m1], nb[m1], nfb[m1] = bk[m1], fbb[k][m1], xk[m1], fx[m1]
        m2 = better & ~left  # (b, x, c)
        na[m2], nfa[m2], nb[m2], nfb[m2] = bk[m2], fbb[k][m2], xk[m2], fx[m2]
        m3 = ~better & left  # (x, b, c)
        na[m3], nfa[m3] = xk[m3], fx[m3]
        m4 = ~better & ~left  # (a, b, x)
        nc[m4], nfc[m4] = xk[m4], fx[m4]
        a[k], b[k], c[k], fa[k], fbb[k], fc[k] = na, nb, nc, nfa, nfb, nfc
    tb[ii], fb[ii] = b, fbb
    return tb, fb
